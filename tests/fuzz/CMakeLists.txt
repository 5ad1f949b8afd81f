# libFuzzer targets (issue 12): one per parser bcsplan applies to files it did not write itself
# or re-reads from a run folder.  Seeds: tests/fuzz/corpus/<target>/.
#   fuzz_patient      patient file (pipeline/inputs.c, with the parameter set resolved)
#   fuzz_paramset     user parameter-set file (solver/paramset.c)
#   fuzz_runfolder    patient.json / params.json / curves.csv as solve and report re-read them
#   fuzz_mesh_import  --mesh FILE (mesher/mesh_import.c through gmsh's reader)
#   fuzz_mesh_mphtxt  --mesh FILE.mphtxt (mesher/mesh_mphtxt.c, bcsplan's own parser)
#   fuzz_surface      --surface FILE (STL reader and topology / self-intersection checks of
#                     mesher/mesh_surface.c)
#   fuzz_cohort_design  cohort design file (cohorts/design.c, csv.c, lhs.c; every row validated,
#                     none run), with an optional rows.csv after a NUL byte
# Each CTest entry fuzz_<name> runs the target for BCS_FUZZ_SECONDS (default 45) from the seed
# corpus (tests/fuzz/run.sh) and fails on any crash, leak, timeout or sanitizer report; the
# input that caused it is left in build-fuzz/fuzz/artifacts/ (add it to the seed corpus with
# the fix: the replay tests of tests/fuzz.cmake then keep it fixed).
set(BCS_FUZZ_SECONDS 45 CACHE STRING "seconds per fuzz target in ctest")
set(S ${CMAKE_SOURCE_DIR})
file(GLOB BCS_FZ_REPORT_SRC CONFIGURE_DEPENDS ${S}/report/*.c)
set(fz_patient_SRC ${S}/pipeline/inputs.c ${S}/pipeline/inputs_surface.c ${S}/pipeline/rotation.c ${S}/solver/paramset.c)
set(fz_paramset_SRC ${S}/solver/paramset.c)
set(fz_runfolder_SRC ${S}/solver/paramset.c ${BCS_FZ_REPORT_SRC})
set(fz_mesh_import_SRC)
set(fz_mesh_mphtxt_SRC)
set(fz_surface_SRC)
set(fz_cohort_design_SRC ${S}/cohorts/design.c ${S}/cohorts/csv.c ${S}/cohorts/lhs.c
    ${S}/pipeline/inputs.c ${S}/pipeline/inputs_surface.c ${S}/pipeline/rotation.c ${S}/solver/paramset.c)
foreach(t patient paramset runfolder mesh_import mesh_mphtxt cohort_design surface)
  add_executable(fuzz_${t} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${t}.c ${fz_${t}_SRC})
  target_include_directories(fuzz_${t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${S}/pipeline
                             ${S}/solver ${S}/report ${S}/cohorts ${CAIRO_INC})
  target_link_libraries(fuzz_${t} PRIVATE bcs_common ${CAIRO_LIB} m)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  add_test(NAME fuzz_${t}
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/run.sh $<TARGET_FILE:fuzz_${t}>
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t} ${CMAKE_CURRENT_BINARY_DIR}
                   ${BCS_FUZZ_SECONDS})
  math(EXPR fz_timeout "${BCS_FUZZ_SECONDS} * 3 + 120")
  set_tests_properties(fuzz_${t} PROPERTIES TIMEOUT ${fz_timeout} LABELS fuzz)
endforeach()
target_link_libraries(fuzz_mesh_import PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_mesh_mphtxt PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_surface PRIVATE bcs_mesher ${GMSH_LIB})
target_link_libraries(fuzz_cohort_design PRIVATE GSL::gsl)
