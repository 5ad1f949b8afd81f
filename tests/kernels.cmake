# Pointwise physics kernels (solver/params.c, material.c, biology.c): finite-difference,
# analytic and invariance checks.  Each runs in a few seconds.  The kernel sources are
# compiled into the tests directly (they are pure functions depending only on bcs_common),
# so these tests do not depend on the rest of the solver library.
# paramset.c reads the parameter sets (data/params, found through BCS_DATA_DIR).
set(BCS_KERNEL_SRC ${CMAKE_SOURCE_DIR}/solver/params.c ${CMAKE_SOURCE_DIR}/solver/paramset.c
                   ${CMAKE_SOURCE_DIR}/solver/material.c ${CMAKE_SOURCE_DIR}/solver/biology.c)
bcs_add_test(test_material SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_material.c ${BCS_KERNEL_SRC}
             LIBS bcs_common TIMEOUT 120)
target_include_directories(test_material PRIVATE ${CMAKE_SOURCE_DIR}/solver)
bcs_add_test(test_biology SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_biology.c ${BCS_KERNEL_SRC}
             LIBS bcs_common TIMEOUT 300)
target_include_directories(test_biology PRIVATE ${CMAKE_SOURCE_DIR}/solver)
# The solver's persistent thread team (solver/parfor.c): coverage, barrier, nesting.
bcs_add_test(test_parfor SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_parfor.c
             ${CMAKE_SOURCE_DIR}/solver/parfor.c LIBS Threads::Threads TIMEOUT 120)
target_include_directories(test_parfor PRIVATE ${CMAKE_SOURCE_DIR}/solver)
