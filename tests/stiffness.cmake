bcs_add_test(test_stiffness SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_stiffness.c LIBS bcs_solver bcs_common TIMEOUT 60)
