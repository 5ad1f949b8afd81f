# Parameter sets as data (issue 8): solver/paramset.c compiled directly (it depends only on
# bcs_common and the data folder, found through the BCS_DATA_DIR compile definition).
bcs_add_test(test_paramset SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_paramset.c
             ${CMAKE_SOURCE_DIR}/solver/paramset.c LIBS bcs_common TIMEOUT 60)
target_include_directories(test_paramset PRIVATE ${CMAKE_SOURCE_DIR}/solver)
