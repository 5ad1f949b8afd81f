# Faults during a run (issue 12), tests/test_reliability.c: run-folder lock (concurrent solve,
# plan, report; SIGKILLed holder), SIGINT/SIGTERM then --resume, SIGKILL at 3 random points then
# --resume, two plans byte-identical.  Coarse reference patient solved to 200 h (about 25
# steps, 10-15 s per solve on 2 busy cores); the whole entry takes about 2 minutes.
bcs_add_test(test_reliability SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_reliability.c
             LIBS bcs_common TIMEOUT 900)
add_dependencies(test_reliability bcsplan)
