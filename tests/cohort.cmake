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
