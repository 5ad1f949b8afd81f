# Patient-specific geometry (issue 13).
# test_cavity_rotation: rotated ellipsoidal cavities - rotation matrix, exact rotated fit test,
#   --cavity-rotation / "cavity_rotation" inputs, one standard-fidelity mesh (volume within 1 %,
#   principal axes of the meshed cavity by LAPACKE dsyev within 3 degrees).
bcs_add_test(test_cavity_rotation SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_cavity_rotation.c
             ${CMAKE_SOURCE_DIR}/pipeline/inputs.c ${CMAKE_SOURCE_DIR}/solver/paramset.c
             LIBS bcs_mesher bcs_common ${LAPACKE_LIB} ${OPENBLAS_LIB} TIMEOUT 300)
target_include_directories(test_cavity_rotation PRIVATE ${CMAKE_SOURCE_DIR}/pipeline
                           ${CMAKE_SOURCE_DIR}/solver ${LAPACKE_INC})
