# Cohort studies (issue 10): the pure parts (CSV, Latin hypercube, design expansion and
# validation, collection) in test_cohort_unit; studies through the real binary ($BCSPLAN,
# coarse rows to a few hours) in test_cohort_cli; a real local Slurm in test_cohort_slurm
# (skipped, saying why, when slurmctld/slurmd/munged cannot be started).
bcs_add_test(test_cohort_unit SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_unit.c
             LIBS bcs_cohort TIMEOUT 60)
bcs_add_test(test_cohort_cli SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_cli.c TIMEOUT 600)
add_dependencies(test_cohort_cli bcsplan)
bcs_add_test(test_cohort_slurm SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_slurm.c TIMEOUT 900)
add_dependencies(test_cohort_slurm bcsplan)
# cohort.html (test_cohort_cli's CBVP x fibroglandular grid) in headless Chromium: every image
# loads, the contour map is there and rendered, nothing but data: URIs, no console output
set_tests_properties(test_cohort_cli PROPERTIES FIXTURES_SETUP cohort_report)
add_test(NAME test_cohort_html
         COMMAND sh ${CMAKE_CURRENT_LIST_DIR}/report_html_check.sh
                 ${CMAKE_BINARY_DIR}/tests/cohort_report.html
                 ${CMAKE_BINARY_DIR}/tests/cohort_html_artefacts
                 "contour map of V/V0 at")
set_tests_properties(test_cohort_html PROPERTIES FIXTURES_REQUIRED cohort_report
                     SKIP_RETURN_CODE 77 TIMEOUT 180)
# test_cohort_import (issue 13): the geometry-import options as patient-file keys (same inputs
# as the command line, overrides, relative paths, every bad value: exit 2 naming the key and
# file, no run folder) and cohorts on imported geometry (a .msh grid over the density, a
# --surface table with an embedded cavity: shared meshes, computed CBVP, a changed geometry
# file invalidates resume); coarse rows to 4 h / 24 h.
bcs_add_test(test_cohort_import SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_import.c
             LIBS bcs_cohort TIMEOUT 1200)
add_dependencies(test_cohort_import bcsplan)
