# Faults during a run (issue 12), tests/test_reliability.c: run-folder lock (concurrent solve,
# plan, report; SIGKILLed holder), SIGINT/SIGTERM then --resume, SIGKILL at 3 random points then
# --resume, two plans byte-identical, disk full, the folder made read-only mid-run.  Coarse
# reference patient solved to 200 h (about 25 steps, 10-15 s per solve on 2 busy cores); the
# whole entry takes about 2.5 minutes.
bcs_add_test(test_reliability SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_reliability.c
             LIBS bcs_common TIMEOUT 900)
add_dependencies(test_reliability bcsplan)
# A cohort is deterministic (tests/test_cohort_determinism.c): one 3-row design, coarse to 6 h,
# run twice with --jobs 1 (each with its own mesh cache) and once with --jobs 2: cohort.csv
# byte-identical without its wall_s column, every row's curves.csv and metrics.csv identical.
# Three studies of about 20 s each on 2 busy cores.
bcs_add_test(test_cohort_determinism SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_cohort_determinism.c
             TIMEOUT 600)
add_dependencies(test_cohort_determinism bcsplan)
