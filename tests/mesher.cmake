# Mesher (issue 2, mesher part): mesher/ library.
# test_mesher_unit: CGAL volume/distance, quality, boundaries, tet10, XDMF (no gmsh, < 5 s).
# test_mesher: gmsh meshes of the breast model (coarse except one standard-fidelity check).
bcs_add_test(test_mesher_unit SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mesher_unit.c
             LIBS bcs_mesher bcs_common TIMEOUT 60)
bcs_add_test(test_mesher SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mesher.c
             LIBS bcs_mesher bcs_common TIMEOUT 400)
