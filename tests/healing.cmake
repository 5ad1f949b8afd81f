# Coupled healing simulation (solver/healing.c, results.c, solver.c): issue 4.
# Experiment helper (not a test): build-*/tests/healing_box DIR [until_h] [nx ny nz] ...
add_executable(healing_box ${CMAKE_CURRENT_LIST_DIR}/healing_box.c)
target_include_directories(healing_box PRIVATE ${CMAKE_CURRENT_LIST_DIR})
target_link_libraries(healing_box PRIVATE bcs_solver bcs_common m)
bcs_add_test(test_healing SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_healing.c
             LIBS bcs_solver bcs_common TIMEOUT 300)
target_include_directories(test_healing PRIVATE ${CMAKE_CURRENT_LIST_DIR})
# Hard cases, split in two halves so that ctest -j2 runs them side by side.
add_executable(test_healing_hard ${CMAKE_CURRENT_LIST_DIR}/test_healing_hard.c)
target_include_directories(test_healing_hard PRIVATE ${CMOCKA_INC} ${CMAKE_CURRENT_LIST_DIR})
target_link_libraries(test_healing_hard PRIVATE bcs_solver bcs_common ${CMOCKA_LIB} m)
foreach(half a b)
  add_test(NAME test_healing_hard_${half} COMMAND test_healing_hard ${half}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(test_healing_hard_${half} PROPERTIES TIMEOUT 400
    ENVIRONMENT "BCS_SOURCE_DIR=${CMAKE_SOURCE_DIR};BCS_BINARY_DIR=${CMAKE_BINARY_DIR};BCS_SHARED_DIR=${CMAKE_SOURCE_DIR}/../shared")
endforeach()
