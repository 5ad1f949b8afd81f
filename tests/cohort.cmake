# Cohort studies (issue 10): the pure parts (CSV, Latin hypercube, design expansion and
# validation, collection) in test_cohort_unit; studies through the real binary ($BCSPLAN,
# coarse rows to a few hours) in test_cohort_cli; a real local Slurm in test_cohort_slurm
# (skipped, saying why, when slurmctld/slurmd/munged cannot be started).
bcs_add_test(test_cohort_unit SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_unit.c
             LIBS bcs_cohort TIMEOUT 60)
bcs_add_test(test_cohort_cli SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_cli.c TIMEOUT 300)
add_dependencies(test_cohort_cli bcsplan)
bcs_add_test(test_cohort_slurm SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_cohort_slurm.c TIMEOUT 300)
add_dependencies(test_cohort_slurm bcsplan)
# cohort.html in headless Chromium: every image loads, nothing but data: URIs, no console output
set_tests_properties(test_cohort_cli PROPERTIES FIXTURES_SETUP cohort_report)
add_test(NAME test_cohort_html
         COMMAND sh ${CMAKE_CURRENT_LIST_DIR}/report_html_check.sh
                 ${CMAKE_BINARY_DIR}/tests/cohort_report.html
                 ${CMAKE_BINARY_DIR}/tests/cohort_html_artefacts)
set_tests_properties(test_cohort_html PROPERTIES FIXTURES_REQUIRED cohort_report
                     SKIP_RETURN_CODE 77 TIMEOUT 180)
