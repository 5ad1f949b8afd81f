# Study program (not a test): 1-D radial fibroblast-infiltration study of the lumped versus
# one-point (published tet4 centroid rule) mass/reaction discretisation.
# bench/infiltration.sh builds and runs it.
add_executable(infiltration_1d ${CMAKE_SOURCE_DIR}/bench/infiltration_1d.c)
target_link_libraries(infiltration_1d PRIVATE bcs_solver bcs_common m)
