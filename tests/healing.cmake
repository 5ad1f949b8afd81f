# Coupled healing simulation (solver/healing.c, results.c, solver.c): issue 4.
# Experiment helper (not a test): build-*/tests/healing_box DIR [until_h] [nx ny nz] ...
add_executable(healing_box ${CMAKE_CURRENT_LIST_DIR}/healing_box.c)
target_include_directories(healing_box PRIVATE ${CMAKE_CURRENT_LIST_DIR})
target_link_libraries(healing_box PRIVATE bcs_solver bcs_common m)
bcs_add_test(test_healing SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_healing.c
             LIBS bcs_solver bcs_common TIMEOUT 300)
target_include_directories(test_healing PRIVATE ${CMAKE_CURRENT_LIST_DIR})
