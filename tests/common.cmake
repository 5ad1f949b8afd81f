bcs_add_test(test_fem_mesh SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_fem_mesh.c LIBS bcs_solver bcs_common TIMEOUT 60)
