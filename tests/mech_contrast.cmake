bcs_add_test(test_mech_contrast SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mech_contrast.c LIBS bcs_solver bcs_common TIMEOUT 120)
