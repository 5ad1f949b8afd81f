# Mechanics core (issue 3): tests and the (non-test) benchmark executable.
bcs_add_test(test_mech SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mech.c LIBS bcs_solver bcs_common TIMEOUT 120)
bcs_add_test(test_mech_sphere SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mech_sphere.c LIBS bcs_solver bcs_common TIMEOUT 180)
bcs_add_test(test_mech_patient SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mech_patient.c LIBS bcs_mesher bcs_solver bcs_common TIMEOUT 120)
# Benchmark (not a test): bench/mech_bench.sh runs it.
add_executable(mech_bench ${CMAKE_SOURCE_DIR}/bench/mech_bench.c)
target_link_libraries(mech_bench PRIVATE bcs_mesher bcs_solver bcs_common m)
