# Hard cases of issue 4 on real patient geometry (gmsh mesher, coarse), tests/test_hard_patient.c.
# Three CTest entries (a: 48 h cap over 16 weeks; b: cavity near the skin / chest wall;
# c: flattened ellipsoid, soft breast, fast traction + plasticity) so ctest -j2 overlaps them.
# Measured 2026-12-14 (CPU user time, nthreads 1): a 29 s, b 28 s, c 67 s; ctest -j2 took
# 126 s wall while other engineers' tests loaded the machine (idle: bounded below by c, ~72 s).
add_executable(test_hard_patient ${CMAKE_CURRENT_LIST_DIR}/test_hard_patient.c)
target_include_directories(test_hard_patient PRIVATE ${CMOCKA_INC} ${CMAKE_CURRENT_LIST_DIR})
target_link_libraries(test_hard_patient PRIVATE bcs_pipeline bcs_mesher bcs_solver bcs_common
                      ${CMOCKA_LIB} m)
foreach(part a b c)
  add_test(NAME test_hard_patient_${part} COMMAND test_hard_patient ${part}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(test_hard_patient_${part} PROPERTIES TIMEOUT 600
    ENVIRONMENT "BCS_SOURCE_DIR=${CMAKE_SOURCE_DIR};BCS_BINARY_DIR=${CMAKE_BINARY_DIR};BCS_SHARED_DIR=${CMAKE_SOURCE_DIR}/../shared")
endforeach()
