# Radial reduced model (solver/bcs_radial.h): verification tests and the convergence study.
add_executable(radial_convergence ${CMAKE_SOURCE_DIR}/bench/radial_convergence.c)
target_link_libraries(radial_convergence PRIVATE bcs_solver bcs_common m)
bcs_add_test(test_radial SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_radial.c
             LIBS bcs_solver bcs_common TIMEOUT 600)
