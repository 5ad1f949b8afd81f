# Fuzz regressions (issue 12): every fuzz target of tests/fuzz/ is also built with the normal
# compiler against tests/fuzz/replay_main.c and run once over its committed corpus
# (tests/fuzz/corpus/<target>/: seeds and every input that once crashed it), in this build
# and in build-asan ("fast").  The fuzzing itself is the fuzz build (tests/fuzz/CMakeLists.txt).
set(FZ ${CMAKE_SOURCE_DIR}/tests/fuzz)
file(GLOB BCS_FZR_REPORT_SRC CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/report/*.c)
set(fzr_patient_SRC ${CMAKE_SOURCE_DIR}/pipeline/inputs.c ${CMAKE_SOURCE_DIR}/pipeline/inputs_surface.c ${CMAKE_SOURCE_DIR}/pipeline/rotation.c ${CMAKE_SOURCE_DIR}/solver/paramset.c)
set(fzr_paramset_SRC ${CMAKE_SOURCE_DIR}/solver/paramset.c)
set(fzr_runfolder_SRC ${CMAKE_SOURCE_DIR}/solver/paramset.c ${BCS_FZR_REPORT_SRC})
set(fzr_mesh_import_SRC)
set(fzr_mesh_mphtxt_SRC)
set(fzr_surface_SRC)
set(fzr_cohort_design_SRC ${CMAKE_SOURCE_DIR}/cohorts/design.c ${CMAKE_SOURCE_DIR}/cohorts/csv.c
    ${CMAKE_SOURCE_DIR}/cohorts/lhs.c ${CMAKE_SOURCE_DIR}/pipeline/inputs.c ${CMAKE_SOURCE_DIR}/pipeline/inputs_surface.c ${CMAKE_SOURCE_DIR}/pipeline/rotation.c
    ${CMAKE_SOURCE_DIR}/solver/paramset.c)
foreach(t patient paramset runfolder mesh_import mesh_mphtxt cohort_design surface)
  add_executable(fuzz_replay_${t} ${FZ}/fuzz_${t}.c ${FZ}/replay_main.c ${fzr_${t}_SRC})
  target_include_directories(fuzz_replay_${t} PRIVATE ${FZ} ${CMAKE_SOURCE_DIR}/pipeline
                             ${CMAKE_SOURCE_DIR}/solver ${CMAKE_SOURCE_DIR}/report
                             ${CMAKE_SOURCE_DIR}/cohorts ${CAIRO_INC})
  target_link_libraries(fuzz_replay_${t} PRIVATE bcs_common ${CAIRO_LIB} m)
  add_test(NAME fuzz_replay_${t} COMMAND fuzz_replay_${t} ${FZ}/corpus/${t})
  set_tests_properties(fuzz_replay_${t} PROPERTIES TIMEOUT 120 LABELS fast
                       ENVIRONMENT "${BCS_SAN_ENV}")
endforeach()
target_link_libraries(fuzz_replay_mesh_import PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_replay_mesh_mphtxt PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_replay_surface PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_replay_cohort_design PRIVATE GSL::gsl)
