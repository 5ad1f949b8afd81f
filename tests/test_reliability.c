/* test_reliability.c - faults during a run, through the real `bcsplan` binary ($BCSPLAN), on
 * coarse run folders solved to UNTIL_H (issue 12):
 *   - lock: a second `solve` and a second `plan` on a folder being solved are refused (status
 *     8) with a message naming the first (pid, command line, start time); after the holder is
 *     SIGKILLed the folder is usable at once (the lock dies with its process);
 *   - SIGINT and SIGTERM during the solve: status 9 (BCS_ESTOPPED) with a message naming the
 *     signal, solve.json "interrupted", a checkpoint; `solve --resume` then ends with a
 *     curves.csv byte-identical to an uninterrupted run, the same fields.h5 values (h5diff)
 *     and the same solve.json up to wall times;
 *   - SIGKILL at KILLS random step counts of one run (seed printed; BCS_TEST_SEED replays it),
 *     each followed by `solve --resume` (or a fresh `solve` while no checkpoint exists): the
 *     end is again byte-identical to the uninterrupted run;
 *   - determinism: two `plan`s of the same inputs give byte-identical files (solve.json,
 *     report.json, report.html up to their wall times; checkpoint.h5 compared value by value
 *     through h5diff except its scalars' wall-time entry).
 *   - numerical failure at the smallest step, three cases (a negative density beyond the clamp
 *     tolerance; the mechanics Newton failing mid-run at a physical cavity collapse; an element
 *     inverted mid-run through the solver's test hook): status 6, a message naming time,
 *     cause, element and region, solve.json "partial", the last good state in fields.h5,
 *     curves.csv and checkpoint.h5, the report marked partial.
 *   - disk full during the solve (file-size limit): status 3 naming the file, nothing left
 *     half-written, no crash at exit.
 *   - the run folder made read-only during the solve (the run as uid 65534 when the test is
 *     root, which ignores permission bits): status 3 naming the checkpoint and "Permission
 *     denied", nothing half-written; `solve --resume` once writable ends like the reference.
 *     Only with --readonly (its own CTest entry, which exits 77 = skipped where the
 *     unprivileged run is impossible); the numerical failures only with --numerical.
 * BCS_TEST_ONLY=NAME runs one test (cmocka's filter, wildcards allowed).
 * Checkpoints every 5 accepted steps (env BCS_CHECKPOINT_EVERY, the solver's test hook), so
 * a kill loses at most 5 steps of work.
 */
#define _DEFAULT_SOURCE /* setgroups */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <grp.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static void sleep_us(long us) {
  struct timespec ts = {us / 1000000, (us % 1000000) * 1000};
  nanosleep(&ts, NULL);
}

#include <hdf5.h>

#include "bcs_fs.h"

extern char **environ;

#include "test_run_util.h"

#define UNTIL "100"
#define KILLS 3

static char REF[4200]; /* uninterrupted reference run folder (solved once, in main) */

static char *slurp_len(const char *path, size_t *len) {
  char *t = NULL;
  size_t n = 0;
  bcs_err e;
  if (bcs_read_text(path, &t, &n, &e) != BCS_OK) return NULL;
  if (len) *len = n;
  return t;
}

/* 1 if dir_a/name and dir_b/name have the same bytes. */
static int same_file(const char *da, const char *db, const char *name) {
  char pa[4300], pb[4300];
  size_t na = 0, nb = 0;
  char *a = slurp_len(bcs_path(pa, sizeof pa, da, name), &na);
  char *b = slurp_len(bcs_path(pb, sizeof pb, db, name), &nb);
  int same = a && b && na == nb && memcmp(a, b, na) == 0;
  if (!same) fprintf(stderr, "differs: %s vs %s\n", pa, pb);
  free(a);
  free(b);
  return same;
}

/* Drop every line holding a wall time or a cache hit ("wall", "t_mesh_s", "\"cached\"") from
 * text (in place). */
static int timing_line(const char *s, size_t n) {
  static const char *const key[] = {"wall", "t_mesh_s", "\"cached\""};
  for (size_t k = 0; k < 3; k++)
    for (size_t i = 0, m = strlen(key[k]); i + m <= n; i++)
      if (!memcmp(s + i, key[k], m)) return 1;
  return 0;
}
static void drop_wall_lines(char *t) {
  char *w = t;
  for (char *s = t; *s;) {
    char *nl = strchr(s, '\n');
    size_t n = nl ? (size_t)(nl - s + 1) : strlen(s);
    if (!timing_line(s, n)) memmove(w, s, n), w += n;
    s += n;
  }
  *w = '\0';
}

/* Start $BCSPLAN args in the background, stdout/stderr to TMP/<tag>.out/.err, with extra
 * environment entries (NULL-terminated, may be NULL). */
static pid_t spawn_bg(const char *tag, const char *const *args, const char *const *env_extra) {
  char *argv[64], *envp[512];
  int n = 0;
  argv[n++] = (char *)BIN;
  for (int i = 0; args[i] && n < 63; i++) argv[n++] = (char *)args[i];
  argv[n] = NULL;
  int k = 0;
  for (int i = 0; env_extra && env_extra[i] && k < 500; i++) envp[k++] = (char *)env_extra[i];
  for (char **v = environ; *v && k < 510; v++) envp[k++] = *v;
  envp[k] = NULL;
  char fo[4300], fe[4300];
  snprintf(fo, sizeof fo, "%s/%s.out", TMP, tag);
  snprintf(fe, sizeof fe, "%s/%s.err", TMP, tag);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, fo, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, fe, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid;
  if (posix_spawn(&pid, BIN, &fa, NULL, argv, envp) != 0) fail_msg("cannot start %s", BIN);
  posix_spawn_file_actions_destroy(&fa);
  return pid;
}

/* Accepted steps the background run <tag> has reported so far (-v lines on stderr). */
static int steps_seen(const char *tag) {
  char fe[4300];
  snprintf(fe, sizeof fe, "%s/%s.err", TMP, tag);
  char *t = slurp_len(fe, NULL);
  int n = 0;
  for (char *s = t; s && (s = strstr(s, "bcsplan solve: t = ")); s++) n++;
  free(t);
  return n;
}

/* Wait (at most 300 s) until run <tag> (pid) has reported >= steps steps; returns 1, or 0 if
 * it ended first (its status in *status). */
static int wait_steps(pid_t pid, const char *tag, int steps, int *status) {
  for (int i = 0; i < 30000; i++) {
    int st;
    pid_t w = waitpid(pid, &st, WNOHANG);
    if (w == pid) {
      *status = st;
      return 0;
    }
    if (steps_seen(tag) >= steps) return 1;
    sleep_us(10000);
  }
  fail_msg("run %s made no progress in 300 s", tag);
  return 0;
}

static int wait_exit(pid_t pid, int *sig) {
  int st;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  *sig = WIFSIGNALED(st) ? WTERMSIG(st) : 0;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static const char *err_of(const char *tag) {
  static char buf[8192];
  char fe[4300];
  snprintf(fe, sizeof fe, "%s/%s.err", TMP, tag);
  char *t = slurp_len(fe, NULL);
  snprintf(buf, sizeof buf, "%s", t ? t : "");
  free(t);
  return buf;
}

/* A fresh meshed coarse run folder TMP/name (the mesh comes from bcsplan's mesh cache). */
static void mesh_folder(char *dir, size_t n, const char *name) {
  snprintf(dir, n, "%s/%s", TMP, name);
  char cmd[4400];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  assert_int_equal(system(cmd), 0);
  const char *a[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  if (run(a) != 0) fail_msg("mesh %s failed: %s", dir, ERR);
}

static const char *const CK_ENV[] = {"BCS_CHECKPOINT_EVERY=5", NULL};

/* The resumed/interrupted folder ends exactly like the reference. */
static void assert_same_as_ref(const char *dir) {
  assert_true(same_file(REF, dir, "curves.csv"));
  /* fields.h5: the same values (h5diff, exact); a resumed writer lays the file out anew, so
   * its bytes may differ */
  char cmd[9000];
  snprintf(cmd, sizeof cmd, "h5diff '%.4300s/fields.h5' '%.4300s/fields.h5'", REF, dir);
  if (system(cmd) != 0) fail_msg("fields differ: %s", cmd);
  char pa[4300], pb[4300];
  char *a = slurp_len(bcs_path(pa, sizeof pa, REF, "solve.json"), NULL);
  char *b = slurp_len(bcs_path(pb, sizeof pb, dir, "solve.json"), NULL);
  assert_non_null(a);
  assert_non_null(b);
  drop_wall_lines(a);
  drop_wall_lines(b);
  assert_string_equal(a, b);
  free(a);
  free(b);
}

static void test_lock(void **state) {
  (void)state;
  char dir[4200];
  mesh_folder(dir, sizeof dir, "lock");
  const char *sa[] = {"solve", dir, "--until", UNTIL, "-v", NULL};
  pid_t pid = spawn_bg("lock_holder", sa, NULL);
  int st = 0;
  if (!wait_steps(pid, "lock_holder", 1, &st)) fail_msg("holder ended early: %s", err_of("lock_holder"));
  char want[128];
  snprintf(want, sizeof want, "(pid %ld, ", (long)pid);
  const char *second[][8] = {{"solve", dir, NULL},
                             {"solve", "--resume", dir, NULL},
                             {"plan", "--fidelity", "coarse", "--out", dir, NULL},
                             {"report", dir, NULL}};
  for (size_t i = 0; i < sizeof second / sizeof second[0]; i++) {
    int rc = run(second[i]);
    fprintf(stderr, "second %s: status %d: %s", second[i][0], rc, ERR);
    assert_int_equal(rc, 8);
    assert_non_null(strstr(ERR, "is in use by another bcsplan"));
    assert_non_null(strstr(ERR, want));
    assert_non_null(strstr(ERR, "bcsplan solve "));
    assert_non_null(strstr(ERR, " UTC)"));
  }
  /* the holder was not disturbed; SIGKILL it: the lock must not outlive it */
  assert_int_equal(kill(pid, SIGKILL), 0);
  int sig;
  wait_exit(pid, &sig);
  assert_int_equal(sig, SIGKILL);
  const char *again[] = {"solve", dir, "--until", "24", NULL};
  int rc = run(again);
  if (rc != 0) fail_msg("solve after the holder was killed: status %d: %s", rc, ERR);
}

static void interrupt_and_resume(int signo, const char *name) {
  char dir[4200];
  mesh_folder(dir, sizeof dir, name);
  const char *sa[] = {"solve", dir, "--until", UNTIL, "-v", NULL};
  pid_t pid = spawn_bg(name, sa, CK_ENV);
  int st = 0;
  if (!wait_steps(pid, name, 2, &st)) fail_msg("run ended before the signal: %s", err_of(name));
  assert_int_equal(kill(pid, signo), 0);
  int sig;
  int rc = wait_exit(pid, &sig);
  const char *err = err_of(name);
  fprintf(stderr, "%s: status %d; last line: %s\n", name, rc, strrchr(err, '\n') ? err : err);
  assert_int_equal(sig, 0);
  assert_int_equal(rc, 9);
  assert_non_null(strstr(err, signo == SIGINT ? "stopped by SIGINT" : "stopped by SIGTERM"));
  assert_non_null(strstr(err, "--resume"));
  char p[4300];
  char *sj = slurp_len(bcs_path(p, sizeof p, dir, "solve.json"), NULL);
  assert_non_null(sj);
  assert_non_null(strstr(sj, "\"status\": \"interrupted\""));
  free(sj);
  assert_true(bcs_exists(bcs_path(p, sizeof p, dir, "checkpoint.h5")));
  const char *ra[] = {"solve", "--resume", dir, NULL};
  rc = run(ra);
  if (rc != 0) fail_msg("resume after %s: status %d: %s", name, rc, ERR);
  assert_same_as_ref(dir);
}

static void test_sigint_resume(void **state) {
  (void)state;
  interrupt_and_resume(SIGINT, "sigint");
}

static void test_sigterm_resume(void **state) {
  (void)state;
  interrupt_and_resume(SIGTERM, "sigterm");
}

static void test_sigkill_random(void **state) {
  (void)state;
  char dir[4200], p[4300];
  mesh_folder(dir, sizeof dir, "sigkill");
  const char *se = getenv("BCS_TEST_SEED");
  unsigned seed = se ? (unsigned)strtoul(se, NULL, 10) : (unsigned)time(NULL) ^ (unsigned)getpid();
  fprintf(stderr, "SIGKILL points: seed %u (BCS_TEST_SEED=%u replays them)\n", seed, seed);
  srand(seed);
  /* the reference run's accepted steps (curves.csv rows after the header and t = 0) */
  char *cv = slurp_len(bcs_path(p, sizeof p, REF, "curves.csv"), NULL);
  assert_non_null(cv);
  int rows = 0;
  for (char *s = cv; *s; s++) rows += *s == '\n';
  free(cv);
  int nsteps = rows - 2;
  assert_true(nsteps > 8);
  /* kill point k: a random number of steps into the session, each session resuming from the
   * last checkpoint (every 5 steps) before the previous kill point */
  int resumed_at = 0; /* step the session starts from (checkpointed) */
  for (int k = 0; k < KILLS; k++) {
    int have_ck = bcs_exists(bcs_path(p, sizeof p, dir, "checkpoint.h5"));
    const char *fresh[] = {"solve", dir, "--until", UNTIL, "-v", NULL};
    const char *resume[] = {"solve", "--resume", dir, "-v", NULL};
    char tag[32];
    snprintf(tag, sizeof tag, "kill%d", k);
    pid_t pid = spawn_bg(tag, have_ck ? resume : fresh, CK_ENV);
    int left = nsteps - resumed_at; /* steps this session has to do */
    int at = 1 + (left > 2 ? rand() % (left - 1) : 0);
    int st = 0;
    if (!wait_steps(pid, tag, at, &st)) { /* the run finished first: the end is checked below */
      fprintf(stderr, "%s ended (status %d) before step %d of its session\n", tag, st, at);
      break;
    }
    sleep_us(rand() % 200000); /* anywhere in the step after it (or in its checkpoint) */
    assert_int_equal(kill(pid, SIGKILL), 0);
    int sig;
    wait_exit(pid, &sig);
    int reached = resumed_at + steps_seen(tag);
    fprintf(stderr, "%s: %s at step %d, SIGKILLed after step %d (%d in this session; signal %d)\n",
            tag, have_ck ? "resumed" : "fresh", resumed_at, reached, reached - resumed_at, sig);
    if (reached >= nsteps) break; /* it finished before the kill landed */
    resumed_at = reached - reached % 5;
  }
  int have_ck = bcs_exists(bcs_path(p, sizeof p, dir, "checkpoint.h5"));
  const char *fresh[] = {"solve", dir, "--until", UNTIL, NULL};
  const char *resume[] = {"solve", "--resume", dir, NULL};
  int rc = run(have_ck ? resume : fresh);
  if (rc != 0) fail_msg("final %s: status %d: %s", have_ck ? "resume" : "solve", rc, ERR);
  assert_same_as_ref(dir);
}

/* /state/scalars of a checkpoint (n values; 0 if unreadable). */
static int read_scalars(const char *dir, double *v, int cap) {
  char p[4300];
  hid_t f = H5Fopen(bcs_path(p, sizeof p, dir, "checkpoint.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return 0;
  hid_t d = H5Dopen2(f, "/state/scalars", H5P_DEFAULT);
  int n = 0;
  if (d >= 0) {
    hid_t sp = H5Dget_space(d);
    hssize_t k = H5Sget_simple_extent_npoints(sp);
    if (k > 0 && k <= cap && H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) >= 0)
      n = (int)k;
    H5Sclose(sp);
    H5Dclose(d);
  }
  H5Fclose(f);
  return n;
}

/* checkpoint.h5 of two runs: every dataset equal (h5diff, exact) and the scalars equal bit
 * for bit except the wall time (scalars[CK_WALL], healing_io.c ckpt_put_scalars). */
#define CK_WALL 13
static void assert_same_checkpoint(const char *da, const char *db) {
  char cmd[9000];
  snprintf(cmd, sizeof cmd, "h5diff --exclude-path /state/scalars '%s/checkpoint.h5' "
           "'%s/checkpoint.h5'", da, db);
  if (system(cmd) != 0) fail_msg("checkpoints differ: %s", cmd);
  double a[256], b[256];
  int na = read_scalars(da, a, 256), nb = read_scalars(db, b, 256);
  assert_true(na > CK_WALL && na == nb);
  for (int i = 0; i < na; i++)
    if (i != CK_WALL && memcmp(&a[i], &b[i], sizeof a[i]))
      fail_msg("checkpoint scalar %d differs: %.17g vs %.17g", i, a[i], b[i]);
}

static void test_determinism(void **state) {
  (void)state;
  char d[2][4200];
  for (int i = 0; i < 2; i++) {
    snprintf(d[i], sizeof d[i], "%s/determinism_%d", TMP, i);
    char cmd[4400];
    snprintf(cmd, sizeof cmd, "rm -rf '%.4300s'", d[i]);
    assert_int_equal(system(cmd), 0);
    const char *a[] = {"plan", "--fidelity", "coarse", "--until", "100", "--cbvp", "12",
                       "--location", "UIQ", "--side", "left", "--out", d[i], NULL};
    if (run(a) != 0) fail_msg("plan %d failed: %s", i, ERR);
  }
  const char *same[] = {"patient.json", "params.json", "mesh.msh", "mesh.h5",
                        "mesh.xdmf", "stiffness.h5", "stiffness.json", "stiffness.xdmf",
                        "fields.h5", "fields.xdmf", "curves.csv", "metrics.csv",
                        "figures/contraction.png", "figures/cavity_rho.png",
                        "figures/cavity_phi.png", "figures/section_jp.png",
                        "figures/skin_frontal.png", "figures/skin_lateral.png"};
  for (size_t i = 0; i < sizeof same / sizeof same[0]; i++)
    if (!same_file(d[0], d[1], same[i])) fail_msg("%s differs between two plans", same[i]);
  /* the second plan's mesh comes from the mesh cache: mesh.json differs in t_mesh_s, cached */
  const char *walls[] = {"solve.json", "report.json", "mesh.json"};
  for (size_t i = 0; i < 3; i++) {
    char pa[4300], pb[4300];
    char *a = slurp_len(bcs_path(pa, sizeof pa, d[0], walls[i]), NULL);
    char *b = slurp_len(bcs_path(pb, sizeof pb, d[1], walls[i]), NULL);
    assert_non_null(a);
    assert_non_null(b);
    drop_wall_lines(a);
    drop_wall_lines(b);
    if (strcmp(a, b)) fail_msg("%s differs (beyond wall times) between two plans", walls[i]);
    free(a);
    free(b);
  }
  /* report.html: the same apart from two wall-time cells, the solver wall time and the mesh
   * time (the first plan may mesh afresh, 0.9 s, where the second reads the mesh cache, 0.00 s:
   * so in a fresh build folder; with a warm cache both read it) */
  char pa[4300], pb[4300];
  size_t na = 0, nb = 0;
  char *a = slurp_len(bcs_path(pa, sizeof pa, d[0], "report.html"), &na);
  char *b = slurp_len(bcs_path(pb, sizeof pb, d[1], "report.html"), &nb);
  assert_non_null(a);
  assert_non_null(b);
  size_t ja = 0, jb = 0;
  int diffs = 0;
  while (ja < na && jb < nb) {
    if (a[ja] == b[jb]) {
      ja++, jb++;
      continue;
    }
    /* a differing run of digits/points inside "<td>... s</td>" is a wall time */
    while (ja < na && (a[ja] == '.' || (a[ja] >= '0' && a[ja] <= '9'))) ja++;
    while (jb < nb && (b[jb] == '.' || (b[jb] >= '0' && b[jb] <= '9'))) jb++;
    if (ja + 6 > na || jb + 6 > nb || strncmp(a + ja, " s</td>", 7) || strncmp(b + jb, " s</td>", 7))
      fail_msg("report.html differs beyond a wall time at byte %zu", ja);
    diffs++;
  }
  assert_true(ja == na && jb == nb);
  assert_true(diffs <= 2);
  free(a);
  free(b);
  assert_same_checkpoint(d[0], d[1]);
}

/* A numerical failure that persists at the smallest step: plan ends with status 6 and a message
 * naming the time, the cause, the element and the region; solve.json "partial" at that time;
 * the last good state in fields.h5 (its last time), curves.csv (its last row) and
 * checkpoint.h5 (readable, at that time); the report (which plan still writes) marks the run
 * partial.  The failures are the solver's own checks; env (NULL-terminated "NAME=VALUE", the
 * solver's test hooks) is set for the plan: BCS_DT_MIN makes the smallest step larger, so the
 * case ends after a few cuts instead of the ~10 halvings to 1e-3 h. */
/* The message prints the time with %g (6 significant digits): relative rounding <= 5e-6. */
#define TPRINT 1e-5

static void numerical_failure(const char *name, const char *const *args, const char *const *env,
                              const char *reason, const char *const *want) {
  char dir[4200], p[4300];
  snprintf(dir, sizeof dir, "%s/%s", TMP, name);
  char cmd[4400];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  assert_int_equal(system(cmd), 0);
  const char *a[24];
  int n = 0;
  a[n++] = "plan";
  for (int i = 0; args[i]; i++) a[n++] = args[i];
  a[n++] = "--out";
  a[n++] = dir;
  a[n] = NULL;
  char kv[8][128];
  int nenv = 0;
  for (; env[nenv] && nenv < 8; nenv++) {
    snprintf(kv[nenv], sizeof kv[nenv], "%s", env[nenv]);
    char *eq = strchr(kv[nenv], '=');
    assert_non_null(eq);
    *eq = '\0';
    setenv(kv[nenv], eq + 1, 1);
  }
  int rc = run(a);
  for (int i = 0; i < nenv; i++) unsetenv(kv[i]);
  fprintf(stderr, "%s: status %d: %s", name, rc, ERR);
  assert_int_equal(rc, 6);
  assert_non_null(strstr(ERR, "no convergence even at the smallest time step"));
  assert_non_null(strstr(ERR, reason));
  for (int i = 0; want[i]; i++)
    if (!strstr(ERR, want[i])) fail_msg("%s: the message does not name '%s'", name, want[i]);
  const char *at = strstr(ERR, "at t = ");
  assert_non_null(at);
  double t = atof(at + 7);
  assert_true(t > 0);
  char *sj = slurp_len(bcs_path(p, sizeof p, dir, "solve.json"), NULL);
  assert_non_null(sj);
  assert_non_null(strstr(sj, "\"status\": \"partial\""));
  const char *tr = strstr(sj, "\"t_reached_h\": ");
  assert_non_null(tr);
  assert_true(fabs(atof(tr + 15) - t) <= TPRINT * fmax(1.0, t));
  free(sj);
  /* checkpoint.h5 readable, at the last good state */
  double sc[256];
  int nsc = read_scalars(dir, sc, 256);
  if (nsc <= CK_WALL) fail_msg("%s: checkpoint.h5 missing or unreadable", name);
  assert_true(fabs(sc[0] - t) <= TPRINT * fmax(1.0, t));
  /* fields.h5's last saved time is the last good state */
  snprintf(cmd, sizeof cmd, "h5dump -d /times -w 1 -y '%.4000s/fields.h5' | grep -q '%.6g'",
           dir, t);
  if (system(cmd) != 0) fail_msg("fields.h5 of %s lacks the last good state t = %g h", name, t);
  /* curves.csv ends at it */
  char *cv = slurp_len(bcs_path(p, sizeof p, dir, "curves.csv"), NULL);
  assert_non_null(cv);
  size_t L = strlen(cv);
  while (L > 0 && cv[L - 1] == '\n') cv[--L] = '\0';
  char *last = strrchr(cv, '\n');
  assert_non_null(last);
  assert_true(fabs(atof(last + 1) - t) <= TPRINT * fmax(1.0, t));
  free(cv);
  char *rj = slurp_len(bcs_path(p, sizeof p, dir, "report.json"), NULL);
  assert_non_null(rj);
  assert_non_null(strstr(rj, "\"partial\":true"));
  free(rj);
  assert_non_null(strstr(OUT, "PARTIAL"));
}

static void test_failure_negative_density(void **state) {
  (void)state;
  /* The first cut of this run is a cytokine undershoot below the clamp tolerance (t = 15.75 h
   * with p_rho = 0.3 /h) of the plain discretisation, pinned by BCS_TRANSPORT_DMP=0 (the
   * transport's discrete upwinding, off by default, would keep c non-negative on the obtuse
   * tets of this Delaunay mesh and remove the case); with BCS_DT_MIN=1000 the cut is final. */
  const char *args[] = {"--fidelity", "coarse", "--until", "100", "--set", "p_rho=0.3", NULL};
  const char *env[] = {"BCS_DT_MIN=1000", "BCS_TRANSPORT_DMP=0", NULL};
  const char *want[] = {"negative density beyond the clamp tolerance", "node ", "element ",
                        "(region ", NULL};
  numerical_failure("fail_negative", args, env, "last cut: negative", want);
}

/* The mechanics cannot converge in the middle of a run, a physical case: with the cytokine-driven
 * proliferation p_rho_c = 0.3 /h (6.5x the top of the paper's calibration range) fibroblasts
 * fill the cavity within hours (rho at the centre 1000 -> ~1e5 cells/mm^3), their traction
 * outgrows the still collagen-poor cavity's passive stiffness (uniform compression W ~
 * ln(lambda) (2 T f - 6 k0 phi), unbounded below once T f(phi) > 3 k0 phi) and the cavity
 * collapses: V/V0 0.97 -> 0.13 by t = 17 h, where equilibrium is lost and Newton fails at every
 * step size (measured: with the default smallest step the same failure, V/V0 creeping to 0.09
 * with ever smaller steps).  BCS_DT_MIN=0.1 ends it after three mechanics cuts (the error-
 * estimate cuts before it stay above 0.29 h).  Coarse, about 33 steps. */
static void test_failure_newton(void **state) {
  (void)state;
  const char *args[] = {"--fidelity", "coarse", "--until", "200", "--set", "p_rho_c=0.3", NULL};
  const char *env[] = {"BCS_DT_MIN=0.1", NULL};
  const char *want[] = {"Newton did not converge", "largest residual", " at node ",
                        ", element ", "(region ", NULL};
  numerical_failure("fail_newton", args, env, "last cut: mechanics", want);
  /* mid-run, not at t = 0+: many hours and many accepted steps in */
  const char *at = strstr(ERR, "at t = ");
  assert_true(atof(at + 7) > 10.0);
}

/* An element inverts in the middle of a run.  No physical case inverts one (see
 * hl_test_invert in solver/healing_step.c: the collapse above loses equilibrium first, its
 * smallest element volume ratio still 0.07-0.13), so the solver's test hook
 * BCS_TEST_INVERT_AT_H=24 inverts the cavity-centre element in the predictor of every step
 * that starts at t >= 24 h (the first step from t >= 24 h, after some 8 accepted steps); the
 * solver's own check (det F <= 0 at the step's first evaluation of the deformation) cuts the
 * step like any inversion, a few times down to below BCS_DT_MIN=1 h, and the run ends. */
static void test_failure_inverted(void **state) {
  (void)state;
  const char *args[] = {"--fidelity", "coarse", "--until", "100", NULL};
  const char *env[] = {"BCS_DT_MIN=1", "BCS_TEST_INVERT_AT_H=24", NULL};
  const char *want[] = {"is inverted: det F = ", "<= 0", "element ", ", cavity)", NULL};
  numerical_failure("fail_inverted", args, env, "last cut: inverted", want);
  const char *at = strstr(ERR, "at t = ");
  assert_true(atof(at + 7) >= 24.0);
}

/* Disk full while the solve writes (a 1 MB file-size limit, SIGXFSZ ignored so writes fail
 * with EFBIG): an I/O error (status 3) naming the file, no crash at exit, no temporary file
 * left, no result file half-written. */
static void test_disk_full(void **state) {
  (void)state;
  char dir[4200], p[4300];
  mesh_folder(dir, sizeof dir, "diskfull");
  struct rlimit old, lim;
  assert_int_equal(getrlimit(RLIMIT_FSIZE, &old), 0);
  lim = old;
  lim.rlim_cur = 1 << 20;
  void (*prev)(int) = signal(SIGXFSZ, SIG_IGN);
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &lim), 0);
  const char *a[] = {"solve", dir, "--until", "24", NULL};
  int rc = run(a);
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
  signal(SIGXFSZ, prev);
  fprintf(stderr, "disk full: status %d: %s", rc, ERR);
  assert_int_equal(rc, 3);
  assert_non_null(strstr(ERR, ".h5.tmp"));
  const char *none[] = {"checkpoint.h5.tmp", "fields.h5.tmp", "checkpoint.h5", "fields.h5",
                        "solve.json.tmp", "curves.csv.tmp"};
  for (size_t i = 0; i < sizeof none / sizeof none[0]; i++)
    if (bcs_exists(bcs_path(p, sizeof p, dir, none[i]))) fail_msg("%s was left", none[i]);
}

/* The read-only case runs bcsplan as an unprivileged user when the test is root (root ignores
 * permission bits).  That user may not be able to reach the checkout or the build folder (e.g.
 * a checkout under /root, mode 700), so the case stages what the run needs in a private folder
 * of its own under /tmp (mode 0755): a copy of the binary (linked against system libraries
 * only), of the data folder (BCS_DATA_DIR) and of the LSan suppressions, and the run folder
 * itself.  If the child still cannot drop its privileges (no CAP_SETUID, e.g. a restricted
 * container) the case is reported as SKIPPED: its own CTest entry, test_reliability_readonly,
 * exits 77 (SKIP_RETURN_CODE), never passes silently. */
static char STAGE[512];        /* the private folder, "" until staged */
static char STAGE_BIN[600];    /* the binary's copy */
static char STAGE_DATA[600];   /* BCS_DATA_DIR=<copy of the data folder> */
static char STAGE_LSAN[1200];  /* LSAN_OPTIONS with the suppressions' copy, or "" */
static int readonly_skipped;   /* main returns 77 when the only test run was skipped */

static void sh(const char *fmt, ...) {
  char cmd[8192];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(cmd, sizeof cmd, fmt, ap);
  va_end(ap);
  if (system(cmd) != 0) fail_msg("failed: %s", cmd);
}

static void stage_unprivileged(void) {
  snprintf(STAGE, sizeof STAGE, "/tmp/bcs_readonly_XXXXXX");
  if (!mkdtemp(STAGE)) fail_msg("mkdtemp %s: %s", STAGE, strerror(errno));
  assert_int_equal(chmod(STAGE, 0755), 0);
  snprintf(STAGE_BIN, sizeof STAGE_BIN, "%s/bcsplan", STAGE);
  sh("cp '%s' '%s' && chmod 0755 '%s'", BIN, STAGE_BIN, STAGE_BIN);
  const char *src = getenv("BCS_SOURCE_DIR");
  if (!src) fail_msg("BCS_SOURCE_DIR is not set (the data folder to stage)");
  const char *dd = getenv("BCS_DATA_DIR");
  char data[4200];
  if (dd && *dd) snprintf(data, sizeof data, "%s", dd);
  else snprintf(data, sizeof data, "%s/data", src);
  sh("cp -r '%s' '%s/data' && chmod -R a+rX '%s/data'", data, STAGE, STAGE);
  snprintf(STAGE_DATA, sizeof STAGE_DATA, "BCS_DATA_DIR=%s/data", STAGE);
  STAGE_LSAN[0] = '\0';
  const char *lo = getenv("LSAN_OPTIONS");
  const char *sp = lo ? strstr(lo, "suppressions=") : NULL;
  if (sp) { /* copy the suppressions file, keep the other options */
    char path[1024];
    size_t k = strcspn(sp + 13, ":");
    snprintf(path, sizeof path, "%.*s", (int)(k < sizeof path ? k : sizeof path - 1), sp + 13);
    sh("cp '%s' '%s/lsan.supp' && chmod 0644 '%s/lsan.supp'", path, STAGE, STAGE);
    snprintf(STAGE_LSAN, sizeof STAGE_LSAN, "LSAN_OPTIONS=%.*ssuppressions=%s/lsan.supp%s",
             (int)(sp - lo), lo, STAGE, sp + 13 + k);
  }
}

/* Start the staged binary with args in the background like spawn_bg, as uid/gid 65534 when
 * the test runs as root (the folder dir handed to it), from the staged folder.  The child
 * exits 125 if it cannot drop privileges, 126 if it cannot start the binary. */
static pid_t spawn_unprivileged(const char *tag, const char *dir, const char *const *args,
                                const char *const *env_extra) {
  char *argv[64];
  int n = 0;
  argv[n++] = STAGE_BIN;
  for (int i = 0; args[i] && n < 63; i++) argv[n++] = (char *)args[i];
  argv[n] = NULL;
  char fo[4300], fe[4300];
  snprintf(fo, sizeof fo, "%s/%s.out", TMP, tag);
  snprintf(fe, sizeof fe, "%s/%s.err", TMP, tag);
  int fdo = open(fo, O_WRONLY | O_CREAT | O_TRUNC, 0644), fde = open(fe, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  assert_true(fdo >= 0 && fde >= 0);
  if (geteuid() == 0) sh("chown -R 65534:65534 '%s'", dir);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    dup2(fdo, 1), dup2(fde, 2);
    for (int i = 0; env_extra && env_extra[i]; i++) putenv((char *)env_extra[i]);
    putenv(STAGE_DATA);
    if (STAGE_LSAN[0]) putenv(STAGE_LSAN);
    if (chdir(STAGE) != 0) _exit(126);
    if (geteuid() == 0 && (setgroups(0, NULL) != 0 || setgid(65534) != 0 || setuid(65534) != 0)) {
      fprintf(stderr, "cannot drop privileges: %s\n", strerror(errno));
      _exit(125);
    }
    execv(STAGE_BIN, argv);
    fprintf(stderr, "cannot start %s as uid %ld: %s\n", STAGE_BIN, (long)getuid(), strerror(errno));
    _exit(126);
  }
  close(fdo), close(fde);
  return pid;
}

/* The run folder becomes read-only during the solve (chmod 0555 after the first checkpoint,
 * step 5; the run is unprivileged, see stage_unprivileged): the next checkpoint cannot be
 * written, the run ends with an I/O error (status 3) naming the file and the cause, nothing
 * half-written is left; once the folder is writable again, `solve --resume` ends exactly like
 * the uninterrupted reference (nothing lost). */
static void test_readonly_folder(void **state) {
  (void)state;
  char dir[4200], p[4300];
  stage_unprivileged();
  snprintf(dir, sizeof dir, "%s/readonly", STAGE);
  const char *ma[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  if (run(ma) != 0) fail_msg("mesh %s failed: %s", dir, ERR);
  const char *sa[] = {"solve", dir, "--until", UNTIL, "-v", NULL};
  pid_t pid = spawn_unprivileged("readonly", dir, sa, CK_ENV);
  int st = 0;
  /* after the first checkpoint (step 5): the run has a state to resume from */
  if (!wait_steps(pid, "readonly", 6, &st)) {
    if (WIFEXITED(st) && WEXITSTATUS(st) == 125) { /* no CAP_SETUID: cannot test it here */
      fprintf(stderr, "read-only folder: SKIPPED (reported to CTest): %s", err_of("readonly"));
      readonly_skipped = 1;
      sh("rm -rf '%s'", STAGE);
      skip();
    }
    fail_msg("run ended before the folder became read-only (status %d): %s",
             WIFEXITED(st) ? WEXITSTATUS(st) : -1, err_of("readonly"));
  }
  if (!bcs_exists(bcs_path(p, sizeof p, dir, "checkpoint.h5"))) fail_msg("no checkpoint after 6 steps");
  assert_int_equal(chmod(dir, 0555), 0);
  int sig;
  int rc = wait_exit(pid, &sig);
  const char *err = err_of("readonly");
  const char *last = err + strlen(err);
  while (last > err && last[-1] == '\n') last--;
  while (last > err && last[-1] != '\n') last--;
  fprintf(stderr, "read-only folder (run as uid %d): status %d: %s", geteuid() == 0 ? 65534 :
          (int)geteuid(), rc, last);
  assert_int_equal(chmod(dir, 0755), 0);
  assert_int_equal(sig, 0);
  assert_int_equal(rc, 3);
  assert_non_null(strstr(last, "Permission denied"));
  assert_non_null(strstr(last, dir));
  const char *none[] = {"checkpoint.h5.tmp", "fields.h5.tmp", "solve.json.tmp", "curves.csv.tmp",
                        "fields.h5", "curves.csv"};
  for (size_t i = 0; i < sizeof none / sizeof none[0]; i++)
    if (bcs_exists(bcs_path(p, sizeof p, dir, none[i]))) fail_msg("%s was left", none[i]);
  const char *ra[] = {"solve", "--resume", dir, NULL};
  rc = run(ra);
  if (rc != 0) fail_msg("resume after the read-only folder: status %d: %s", rc, ERR);
  assert_same_as_ref(dir);
  sh("rm -rf '%s'", STAGE);
}

/* test_reliability [--readonly | --numerical]: without an option the lock, signal, SIGKILL,
 * determinism and disk-full cases; --readonly only the read-only folder (its own CTest entry,
 * so that a skip shows as skipped, see stage_unprivileged); --numerical only the three
 * numerical failures (their own entry, which needs no reference run). */
int main(int argc, char **argv) {
  const char *mode = argc > 1 ? argv[1] : "";
  int readonly_only = !strcmp(mode, "--readonly"), numerical = !strcmp(mode, "--numerical");
  BIN = getenv("BCSPLAN");
  if (!BIN) {
    fprintf(stderr, "BCSPLAN (path of the bcsplan binary) is not set\n");
    return 1;
  }
  const char *bin = getenv("BCS_BINARY_DIR");
  snprintf(TMP, sizeof TMP, "%s/test_reliability_tmp%s", bin ? bin : ".",
           readonly_only ? "_ro" : numerical ? "_num" : "");
  bcs_err e;
  if (bcs_mkdirs(TMP, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  if (!numerical) { /* the uninterrupted reference, checkpointing as the interrupted runs do */
    mesh_folder(REF, sizeof REF, "reference");
    const char *sa[] = {"solve", REF, "--until", UNTIL, "-v", NULL};
    pid_t pid = spawn_bg("reference", sa, CK_ENV);
    int sig;
    if (wait_exit(pid, &sig) != 0) {
      fprintf(stderr, "reference solve failed: %s\n", err_of("reference"));
      return 1;
    }
  }
  const struct CMUnitTest faults[] = {
      cmocka_unit_test(test_lock),
      cmocka_unit_test(test_sigint_resume),
      cmocka_unit_test(test_sigterm_resume),
      cmocka_unit_test(test_sigkill_random),
      cmocka_unit_test(test_determinism),
      cmocka_unit_test(test_disk_full),
  };
  const struct CMUnitTest failures[] = {
      cmocka_unit_test(test_failure_negative_density),
      cmocka_unit_test(test_failure_newton),
      cmocka_unit_test(test_failure_inverted),
  };
  const struct CMUnitTest readonly[] = {
      cmocka_unit_test(test_readonly_folder),
  };
  if (getenv("BCS_TEST_ONLY")) cmocka_set_test_filter(getenv("BCS_TEST_ONLY")); /* by name */
  int rc = readonly_only ? cmocka_run_group_tests(readonly, NULL, NULL)
           : numerical   ? cmocka_run_group_tests(failures, NULL, NULL)
                         : cmocka_run_group_tests(faults, NULL, NULL);
  return rc == 0 && readonly_skipped ? 77 : rc; /* CTest: SKIP_RETURN_CODE 77 */
}
