# Hard cases of issue 4 on real patient geometry (gmsh mesher, coarse), tests/test_hard_patient.c.
# Three CTest entries (a: 48 h cap over 16 weeks; b: cavity 3 mm above the chest wall, then
# 3 mm under the skin; c: flattened ellipsoid, soft breast, fast traction + plasticity) so
# ctest -j2 overlaps them.  Since 2026-12-16 every case runs the calibrated harbin2023 set and
# deforms strongly (V/V0 down to 0.12-0.30).  Measured 2026-12-16 within the whole suite
# (ctest -j2, nthreads 1; solve times per case): a 181 s (maxdt48 180 s); b 463 s (chest wall
# 60 s, then the skin case fails at 366 h after ~400 s: see test_cbvp20_near_skin); c 437 s
# (flat 241 s, soft 76 s, fast 118 s).  The whole suite took 916 s wall.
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
