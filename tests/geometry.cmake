# Patient-specific geometry (issue 13).
# test_cavity_rotation: rotated ellipsoidal cavities - rotation matrix, exact rotated fit test,
#   --cavity-rotation / "cavity_rotation" inputs, one standard-fidelity mesh (volume within 1 %,
#   principal axes of the meshed cavity by LAPACKE dsyev within 3 degrees).
bcs_add_test(test_cavity_rotation SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_cavity_rotation.c
             ${CMAKE_SOURCE_DIR}/pipeline/inputs.c ${CMAKE_SOURCE_DIR}/pipeline/inputs_surface.c ${CMAKE_SOURCE_DIR}/pipeline/rotation.c ${CMAKE_SOURCE_DIR}/solver/paramset.c
             LIBS bcs_mesher bcs_common ${LAPACKE_LIB} ${OPENBLAS_LIB} TIMEOUT 300)
target_include_directories(test_cavity_rotation PRIVATE ${CMAKE_SOURCE_DIR}/pipeline
                           ${CMAKE_SOURCE_DIR}/solver ${LAPACKE_INC})
# test_mesh_import: --mesh FILE - in-memory round trips of the coarse reference mesh (tet4 and
#   tet10, .msh 4.1 and 2.2, clamp by group / default rule / planes), the CLI round trip
#   (plan --until 48 generated vs imported: same curves.csv), and every validation error
#   triggered by a .msh file built in the test (exit 2, no run folder).
bcs_add_test(test_mesh_import SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mesh_import.c
             LIBS bcs_mesher bcs_common ${GMSH_LIB} TIMEOUT 300)
target_include_directories(test_mesh_import PRIVATE ${GMSH_INC})
add_dependencies(test_mesh_import bcsplan)
# test_mesh_mphtxt: COMSOL .mphtxt import/export (tet2 order, reference round trips in memory
#   and through `plan --until 24`, identical curves.csv), --fixed-region (u = 0 exactly on the
#   held region in fields.h5), the quality floor and --remesh, each .mphtxt validation error
#   (exit 2, no run folder), report surface metrics on imported geometry (analytic shrink and
#   rigid shift).
bcs_add_test(test_mesh_mphtxt SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mesh_mphtxt.c
             LIBS bcs_report bcs_mesher bcs_common TIMEOUT 1800)
# (150 s of wall time at load average ~7 on the 2 shared cores, 599 s at ~9: four plan runs)
add_dependencies(test_mesh_mphtxt bcsplan)
# test_surface_import: --surface FILE - a ptotic half-ellipsoid made by gmsh in the test (binary
#   and ASCII STL, .msh): volumes within 1 % (standard fidelity), a rotated ellipsoidal cavity
#   (volume within 1 %, principal axes within 3 degrees), tilted / closed / clipped inputs,
#   every validation error from a file built to cause it (exit 2, no run folder), and a short
#   coarse plan with a --cavity-surface cavity.
bcs_add_test(test_surface_import SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_surface_import.c
             LIBS bcs_mesher bcs_common ${GMSH_LIB} ${LAPACKE_LIB} ${OPENBLAS_LIB} TIMEOUT 1800)
target_include_directories(test_surface_import PRIVATE ${GMSH_INC} ${LAPACKE_INC})
add_dependencies(test_surface_import bcsplan)
# test_report_frame: the report's surface metrics on an imported breast are the same when the
#   mesh is moved rigidly (chest wall tilted 30 degrees and translated): the chest-wall frame
#   from the skin's rim (bcs_chest_frame); two coarse plan runs to 24 h.
bcs_add_test(test_report_frame SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_report_frame.c
             LIBS bcs_common TIMEOUT 900)
add_dependencies(test_report_frame bcsplan)
