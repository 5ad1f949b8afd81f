# Patient inputs, patient.json and the bcsplan driver (issue 2, inputs part).
# test_inputs compiles pipeline/inputs.c and solver/paramset.c directly (they depend only on
# bcs_common), so it does not wait for the other stages to build; test_cli runs the real driver ($BCSPLAN).
bcs_add_test(test_inputs SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_inputs.c
             ${CMAKE_SOURCE_DIR}/pipeline/inputs.c ${CMAKE_SOURCE_DIR}/pipeline/inputs_surface.c ${CMAKE_SOURCE_DIR}/pipeline/rotation.c ${CMAKE_SOURCE_DIR}/solver/paramset.c
             LIBS bcs_common TIMEOUT 60)
target_include_directories(test_inputs PRIVATE ${CMAKE_SOURCE_DIR}/pipeline ${CMAKE_SOURCE_DIR}/solver)
bcs_add_test(test_cli SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.c
             ${CMAKE_SOURCE_DIR}/solver/paramset.c LIBS bcs_common TIMEOUT 300)
target_include_directories(test_cli PRIVATE ${CMAKE_SOURCE_DIR}/solver)
add_dependencies(test_cli bcsplan)
