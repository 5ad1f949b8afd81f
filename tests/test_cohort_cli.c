/* test_cohort_cli.c - `bcsplan cohort` through the real binary ($BCSPLAN) on coarse rows to a
 * few hours: a bad design writes nothing; an interrupted study (BCS_STOP_AFTER_STEPS) records
 * failures, keeps them without --retry-failed, resumes an interrupted row from its checkpoint
 * (bitwise equal to an uninterrupted plan), is idempotent, and --collect / --row agree; a stage
 * that crashes (SIGSEGV sent to it) fails its row only; two-variable designs get the contour
 * map (two numeric inputs) and the risk heat map (rows the categorical input); a `--row` task
 * killed mid-run (SIGKILL, as a preempted or requeued array task) resumes from its checkpoint
 * when run again, byte-identical to an uninterrupted run. */
#include <dirent.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "test_run_util.h"

static int setup(void **st) {
  (void)st;
  return tmp_setup("bcs_cohort_cli");
}

static int teardown(void **st) {
  (void)st;
  return tmp_teardown();
}

/* Count lines of cohort.csv whose status field is `status`. */
static int count_status(const char *csv, const char *status) {
  int n = 0;
  char pat[64];
  snprintf(pat, sizeof pat, ",%s,", status);
  for (const char *l = strchr(csv, '\n'); l && l[1]; l = strchr(l + 1, '\n')) {
    const char *eol = strchr(l + 1, '\n');
    const char *p = strstr(l + 1, pat);
    if (p && (!eol || p < eol)) n++;
  }
  return n;
}

static void test_bad_design_writes_nothing(void **st) {
  (void)st;
  char des[4200], out[4200];
  snprintf(des, sizeof des, "%s/bad.json", TMP);
  snprintf(out, sizeof out, "%s/bad_study", TMP);
  put(des, "{\"kind\": \"table\", \"fidelity\": \"coarse\", \"rows\": [{\"cbvp\": 3}, {\"cbvp\": 4}, "
           "{\"cbvp\": 4, \"side\": \"middle\"}]}");
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, NULL}), 2);
  assert_non_null(strstr(ERR, "\"side\" (design row 2) 'middle': accepted left or right"));
  assert_int_equal(access(out, F_OK), -1);
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--jobs", "0", NULL}), 2);
  assert_non_null(strstr(ERR, "--jobs '0'"));
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--until", "0.5", NULL}), 2);
  assert_non_null(strstr(ERR, "--until '0.5': accepted 1-5376 h"));
  assert_int_equal(access(out, F_OK), -1);
  assert_int_equal(run((const char *[]){"cohort", "--collect", out, NULL}), 8);
  assert_non_null(strstr(ERR, "not a study folder"));
}

static void test_interrupt_resume_retry_idempotent(void **st) {
  (void)st;
  char des[4200], out[4200], path[4400];
  snprintf(des, sizeof des, "%s/study.json", TMP);
  snprintf(out, sizeof out, "%s/study", TMP);
  /* one geometry (one mesh), three stiffnesses */
  put(des, "{\"kind\": \"grid\", \"name\": \"density\", \"fixed\": {\"cbvp\": 3}, \"vary\": "
           "{\"density\": [\"A\", \"C\", \"D\"]}}");
  const char *base[] = {"cohort", des, "--out", out, "--fidelity", "coarse", "--until", "6", NULL};
  /* 1: every row stops after 4 steps (a checkpoint, and a failure) */
  setenv("BCS_STOP_AFTER_STEPS", "4", 1);
  assert_int_equal(run(base), 8);
  unsetenv("BCS_STOP_AFTER_STEPS");
  assert_non_null(strstr(ERR, "3 of 3 rows failed"));
  snprintf(path, sizeof path, "%s/cohort.csv", out);
  char *csv = slurp(path);
  assert_non_null(csv);
  assert_int_equal(count_status(csv, "failed"), 3);
  assert_non_null(strstr(csv, "stopped after"));
  free(csv);
  /* 2: failed rows are kept without --retry-failed */
  assert_int_equal(run(base), 8);
  assert_non_null(strstr(OUT, "0 to run"));
  /* 3: row 1 looks killed (running, its process gone): resumed from its checkpoint */
  char host[128] = "", status[512];
  gethostname(host, sizeof host - 1);
  snprintf(status, sizeof status, "{\"status\": \"running\", \"attempts\": 1, \"wall_s\": 1, "
           "\"host\": \"%s\", \"pid\": 999999999}", host);
  snprintf(path, sizeof path, "%s/rows/0001/status.json", out);
  put(path, status);
  assert_int_equal(run(base), 8);
  assert_non_null(strstr(OUT, "1 to run (1 resumed from checkpoints)"));
  snprintf(path, sizeof path, "%s/rows/0001/run.log", out);
  char *log = slurp(path);
  assert_non_null(strstr(log, "resuming from the checkpoint"));
  free(log);
  snprintf(path, sizeof path, "%s/cohort.csv", out);
  csv = slurp(path);
  assert_int_equal(count_status(csv, "complete"), 1);
  assert_int_equal(count_status(csv, "failed"), 2);
  free(csv);
  /* 4: --retry-failed, two jobs: everything completes */
  const char *retry[] = {"cohort", des, "--out", out, "--fidelity", "coarse", "--until", "6",
                         "--retry-failed", "--jobs", "2", NULL};
  assert_int_equal(run(retry), 0);
  csv = slurp(path);
  assert_int_equal(count_status(csv, "complete"), 3);
  assert_non_null(strstr(csv, "\n2,rows/0002,D,complete,"));
  /* a resumed row equals an uninterrupted plan of the same patient file */
  char fresh[4200], in[4400], a[4400], b[4400];
  snprintf(fresh, sizeof fresh, "%s/fresh", TMP);
  snprintf(in, sizeof in, "%s/rows/0002/input.json", out);
  assert_int_equal(run((const char *[]){"plan", in, "--out", fresh, NULL}), 0);
  snprintf(a, sizeof a, "%s/curves.csv", fresh);
  snprintf(b, sizeof b, "%s/rows/0002/curves.csv", out);
  char *ca = slurp(a), *cb = slurp(b);
  assert_string_equal(ca, cb);
  free(ca), free(cb);
  /* 5: idempotent: nothing runs, the same cohort.csv */
  assert_int_equal(run(base), 0);
  assert_non_null(strstr(OUT, "3 complete, 0 failed"));
  assert_non_null(strstr(OUT, "0 to run"));
  char *csv2 = slurp(path);
  assert_string_equal(csv, csv2);
  free(csv2);
  /* --collect and --row agree */
  assert_int_equal(run((const char *[]){"cohort", "--collect", out, NULL}), 0);
  csv2 = slurp(path);
  assert_string_equal(csv, csv2);
  free(csv2);
  snprintf(a, sizeof a, "%s/design.json", out);
  assert_int_equal(run((const char *[]){"cohort", a, "--out", out, "--row", "1", NULL}), 0);
  assert_non_null(strstr(OUT, "row 1 complete"));
  assert_int_equal(run((const char *[]){"cohort", a, "--out", out, "--row", "3", NULL}), 2);
  assert_non_null(strstr(ERR, "rows 0-2"));
  free(csv);
  /* the cohort report: self-contained, the contraction curves drawn, the grid table */
  snprintf(path, sizeof path, "%s/cohort.html", out);
  char *html = slurp(path);
  assert_non_null(html);
  assert_non_null(strstr(html, "<img alt=\"cavity volume V/V0 against time"));
  assert_non_null(strstr(html, "src=\"data:image/png;base64,"));
  assert_non_null(strstr(html, "Published trends"));
  assert_null(strstr(html, "<script"));
  assert_null(strstr(html, TMP)); /* no absolute path */
  free(html);
  snprintf(path, sizeof path, "%s/cohort.json", out);
  char *js = slurp(path);
  assert_non_null(strstr(js, "\"complete\": 3"));
  assert_non_null(strstr(js, "\"design\": {"));
  free(js);
}

/* Two-variable designs in cohort.html: over two numeric inputs on a full grid (CBVP x
 * fibroglandular) the contour map of V/V0, axes named with units; over a numeric and a
 * categorical input (CBVP x density) the risk heat map with the categorical input as rows and
 * the numeric one as columns in increasing order.  The first report is kept for the browser
 * check (test_cohort_html), which requires the contour map to render. */
static void test_two_variable_report(void **st) {
  (void)st;
  char des[4200], out[4200], path[4400];
  snprintf(des, sizeof des, "%s/grid2.json", TMP);
  snprintf(out, sizeof out, "%s/grid2", TMP);
  put(des, "{\"kind\": \"grid\", \"name\": \"cbvp x fibroglandular\", \"fidelity\": \"coarse\", "
           "\"until\": 6, \"vary\": {\"cbvp\": [6, 2], \"fibroglandular\": [10, 50, 90]}}");
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--jobs", "2", NULL}), 0);
  snprintf(path, sizeof path, "%s/cohort.html", out);
  char *html = slurp(path);
  assert_non_null(html);
  /* the curves end at 6 h: the map is of V/V0 at that common last time, and says so */
  assert_non_null(strstr(html, "<img alt=\"contour map of V/V0 at 6 h over cbvp and fibroglandular\" "
                               "src=\"data:image/png;base64,"));
  assert_non_null(strstr(html, "they end before 4 weeks"));
  assert_non_null(strstr(html, "2 x 3 grid of cbvp and fibroglandular"));
  /* the risk table: both numeric, so rows the first variable, columns the second, sorted */
  assert_non_null(strstr(html, "<h2>Risk category over fibroglandular (%) x CBVP (%)</h2>"));
  const char *r2 = strstr(html, "<tr><th>2</th>"), *r6 = strstr(html, "<tr><th>6</th>");
  assert_true(r2 && r6 && r2 < r6);
  assert_non_null(strstr(html, "<th>10</th><th>50</th><th>90</th></tr>"));
  assert_null(strstr(html, "<script"));
  char cmd[8800];
  snprintf(cmd, sizeof cmd, "cp '%s' cohort_report.html", path);
  assert_int_equal(system(cmd), 0);
  free(html);
  /* numeric x categorical, categorical first in the design: rows density, columns CBVP */
  snprintf(des, sizeof des, "%s/grid_cat.json", TMP);
  snprintf(out, sizeof out, "%s/grid_cat", TMP);
  put(des, "{\"kind\": \"grid\", \"fidelity\": \"coarse\", \"until\": 6, "
           "\"vary\": {\"cbvp\": [6, 2], \"density\": [\"D\", \"A\"]}}");
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--jobs", "2", NULL}), 0);
  snprintf(path, sizeof path, "%s/cohort.html", out);
  html = slurp(path);
  assert_non_null(html);
  assert_null(strstr(html, "<img alt=\"contour map"));
  assert_non_null(strstr(html, "<h2>Risk category over CBVP (%) x density</h2>"));
  assert_non_null(strstr(html, "<tr><th>density \\ CBVP (%)</th><th>2</th><th>6</th></tr>"));
  const char *rd = strstr(html, "<tr><th>D</th><td class=\"n "), *ra = strstr(html, "<tr><th>A</th><td class=\"n ");
  assert_true(rd && ra && rd < ra); /* design order for a categorical variable */
  free(html);
}

/* The pid of a child of pid (Linux /proc), 0 if none. */
static long child_of(long pid) {
  char p[128];
  snprintf(p, sizeof p, "/proc/%ld/task/%ld/children", pid, pid);
  FILE *f = fopen(p, "r");
  long c = 0;
  if (f) {
    if (fscanf(f, "%ld", &c) != 1) c = 0;
    fclose(f);
  }
  return c;
}

static void test_crash_fails_only_its_row(void **st) {
  (void)st;
  char des[4200], out[4200], path[4400];
  snprintf(des, sizeof des, "%s/crash.json", TMP);
  snprintf(out, sizeof out, "%s/crash", TMP);
  put(des, "{\"kind\": \"table\", \"fidelity\": \"coarse\", \"until\": 48, \"rows\": [{\"cbvp\": 3}, "
           "{\"cbvp\": 3, \"density\": \"D\"}]}");
  /* start the study, wait for row 0's stage process, and crash it */
  char *argv[] = {(char *)BIN, "cohort", des, "--out", out, "--jobs", "1", NULL};
  char fo[4200];
  snprintf(fo, sizeof fo, "%s/crash.out", TMP);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, fo, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid;
  assert_int_equal(posix_spawn(&pid, BIN, &fa, NULL, argv, environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  long stage = 0;
  for (int k = 0; k < 600 && !stage; k++) { /* 60 s at most */
    long sup = child_of(pid);
    if (sup) stage = child_of(sup);
    if (!stage) nanosleep(&(struct timespec){0, 100000000}, NULL);
  }
  assert_true(stage > 0);
  kill((pid_t)stage, SIGSEGV);
  int ws;
  waitpid(pid, &ws, 0);
  assert_true(WIFEXITED(ws));
  assert_int_equal(WEXITSTATUS(ws), 8);
  snprintf(path, sizeof path, "%s/cohort.csv", out);
  char *csv = slurp(path);
  assert_non_null(csv);
  assert_non_null(strstr(csv, "\n0,rows/0000,3,,failed,crashed: killed by signal 11"));
  assert_non_null(strstr(csv, "\n1,rows/0001,3,D,complete,"));
  free(csv);
}

/* A requeued or preempted array task: `--row 0` is killed mid-run (SIGKILL to its process
 * group: the supervisor and the solve stage at once, as when a node is taken away), after the
 * row's first checkpoint; the same `--row 0` command then resumes the row from that checkpoint
 * and its curves.csv is byte-identical to an uninterrupted plan of the row's patient file.
 * (test_cohort_slurm does the same through `scontrol requeue` when a local Slurm starts.) */
static void test_row_killed_resumes(void **st) {
  (void)st;
  char des[4200], out[4200], path[4400], ckpt[4400], curves[4400], fo[4200];
  snprintf(des, sizeof des, "%s/kill.json", TMP);
  snprintf(out, sizeof out, "%s/kill", TMP);
  put(des, "{\"kind\": \"table\", \"fidelity\": \"coarse\", \"until\": 168, \"rows\": [{\"cbvp\": 3, "
           "\"max_dt\": 3}]}");
  snprintf(ckpt, sizeof ckpt, "%s/rows/0000/checkpoint.h5", out);
  snprintf(curves, sizeof curves, "%s/rows/0000/curves.csv", out);
  snprintf(fo, sizeof fo, "%s/kill.out", TMP);
  char *argv[] = {(char *)BIN, "cohort", des, "--out", out, "--row", "0", NULL};
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, fo, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  posix_spawnattr_t at;
  posix_spawnattr_init(&at);
  posix_spawnattr_setflags(&at, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&at, 0); /* its own process group, killed whole */
  pid_t pid;
  assert_int_equal(posix_spawn(&pid, BIN, &fa, &at, argv, environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&at);
  /* wait for the first checkpoint (every 25 steps; at least 56 steps of 3 h at most to 168 h),
   * then a little more solving after it (120 s at most) */
  int ok = 0, ws;
  for (int k = 0; k < 1200 && !ok; k++) {
    ok = access(ckpt, F_OK) == 0;
    assert_int_equal(waitpid(pid, &ws, WNOHANG), 0); /* still running: not finished early */
    nanosleep(&(struct timespec){0, 100000000}, NULL);
  }
  assert_true(ok);
  nanosleep(&(struct timespec){0, 700000000}, NULL);
  assert_int_equal(waitpid(pid, &ws, WNOHANG), 0);
  assert_int_equal(kill(-pid, SIGKILL), 0);
  assert_int_equal(waitpid(pid, &ws, 0), pid);
  assert_true(WIFSIGNALED(ws) && WTERMSIG(ws) == SIGKILL);
  snprintf(path, sizeof path, "%s/rows/0000/status.json", out);
  char *s = slurp(path);
  assert_non_null(strstr(s, "\"running\"")); /* as the killed task left it */
  free(s);
  /* the requeued task: the same command */
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--row", "0", NULL}), 0);
  assert_non_null(strstr(OUT, "row 0 complete"));
  snprintf(path, sizeof path, "%s/rows/0000/run.log", out);
  char *log = slurp(path);
  assert_non_null(strstr(log, "resuming from the checkpoint"));
  free(log);
  char fresh[4200], in[4400], a[4400];
  snprintf(fresh, sizeof fresh, "%s/kill_fresh", TMP);
  snprintf(in, sizeof in, "%s/rows/0000/input.json", out);
  assert_int_equal(run((const char *[]){"plan", in, "--out", fresh, NULL}), 0);
  snprintf(a, sizeof a, "%s/curves.csv", fresh);
  char *ca = slurp(a), *cb = slurp(curves);
  assert_non_null(ca);
  assert_non_null(cb);
  assert_string_equal(ca, cb);
  free(ca), free(cb);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_bad_design_writes_nothing),
      cmocka_unit_test(test_interrupt_resume_retry_idempotent),
      cmocka_unit_test(test_crash_fails_only_its_row),
      cmocka_unit_test(test_two_variable_report),
      cmocka_unit_test(test_row_killed_resumes),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
