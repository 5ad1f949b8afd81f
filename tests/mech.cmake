# Mechanics core (issue 3): tests and the (non-test) benchmark executable.
bcs_add_test(test_mech SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mech.c LIBS bcs_solver bcs_common TIMEOUT 120)
