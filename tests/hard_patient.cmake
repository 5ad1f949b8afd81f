# Hard cases of issue 4 on real patient geometry (gmsh mesher, coarse), tests/test_hard_patient.c.
# Three CTest entries (a: 48 h cap over 16 weeks; b: cavity 3 mm above the chest wall, then
# 3 mm under the skin; c: flattened ellipsoid, soft breast, fast traction + plasticity) so
# ctest -j2 overlaps them.  Since 2026-12-16 every case runs the calibrated harbin2023 set and
# deforms strongly (V/V0 down to 0.12-0.30).  Measured 2026-12-16 within the whole suite
# (ctest -j2, nthreads 1; entry wall time, solve time per case): a 88 s (maxdt48 87 s);
# b 64 s (chest wall 42 s, skin case to 300 h 22 s); c 220 s (flat 107 s, soft 38 s, fast
# 74 s); the whole suite 244 s wall.  Under the load of other sessions' runs the same suite
# took about twice that (a 181 s, c 437 s).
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
