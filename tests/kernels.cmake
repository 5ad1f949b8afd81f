# Pointwise physics kernels (solver/params.c, material.c, biology.c): finite-difference,
# analytic and invariance checks.  Each runs in a few seconds.
bcs_add_test(test_material SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_material.c LIBS bcs_solver TIMEOUT 120)
if(EXISTS ${CMAKE_CURRENT_LIST_DIR}/test_biology.c)
  bcs_add_test(test_biology SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_biology.c LIBS bcs_solver TIMEOUT 300)
endif()
