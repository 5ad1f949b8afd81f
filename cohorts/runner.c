/* runner.c - running cohort rows: one row (the per-row command `bcsplan cohort DESIGN --out DIR
 * --row I`, also what each local job does) and the local scheduler (--jobs N).
 *
 * A row's stages run as child processes of the bcsplan binary (/proc/self/exe), stdout and
 * stderr appended to ROW/run.log, so a crash of a stage is recorded as that row's failure:
 *   fresh row (or a changed design row):   bcsplan plan ROW/input.json --out ROW
 *   interrupted row with a checkpoint:      bcsplan solve ROW --resume ; bcsplan report ROW
 *   solved row without a report:            bcsplan report ROW
 * The local scheduler forks one supervisor per row (at most --jobs at once); each runs
 * bcs_cohort_run_row and exits; a supervisor that dies is recorded as a failure by the
 * scheduler.  Rows are independent: a failure never stops the others. */
#include <errno.h>
#include <fcntl.h>
#include <json-c/json.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"

extern char **environ;

int bcs_cohort_default_jobs(void) {
  long nc = sysconf(_SC_NPROCESSORS_ONLN);
  int j = nc > 1 ? (int)(nc / 2) : 1;
  return j < 1 ? 1 : j;
}

static void exe_path(const bcs_cohort_opts *o, char *out, size_t n) {
  if (o->exe[0]) {
    snprintf(out, n, "%s", o->exe);
    return;
  }
  ssize_t k = readlink("/proc/self/exe", out, n - 1);
  if (k > 0) out[k] = '\0';
  else snprintf(out, n, "/proc/self/exe");
}

/* ROW/status.json, atomically. */
static int write_status(const char *row, const char *status, const bcs_row_state *s, int exit_code,
                        int sig, bcs_err *e) {
  bcs_sbuf b = {0};
  char host[128] = "";
  gethostname(host, sizeof host - 1);
  bcs_sb_printf(&b, "{\n  \"status\": \"%s\",\n  \"attempts\": %d,\n  \"wall_s\": %.3f,\n", status,
                s->attempts, s->wall_s);
  bcs_sb_printf(&b, "  \"exit_code\": %d,\n  \"signal\": %d,\n  \"error\": ", exit_code, sig);
  bcs_sb_json_str(&b, s->error);
  bcs_sb_printf(&b, ",\n  \"host\": ");
  bcs_sb_json_str(&b, host);
  bcs_sb_printf(&b, ",\n  \"pid\": %ld\n}\n", (long)getpid());
  char path[4300];
  int rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "status.json: out of memory")
                 : bcs_write_text(bcs_path(path, sizeof path, row, "status.json"), b.s, e);
  free(b.s);
  return rc;
}

/* Run exe with args, stdout + stderr appended to log; returns the wait status, -1 if it could
 * not start. */
static int spawn_wait(const char *exe, const char *const *args, const char *log) {
  char *argv[16];
  int n = 0;
  argv[n++] = (char *)exe;
  for (int i = 0; args[i] && n < 15; i++) argv[n++] = (char *)args[i];
  argv[n] = NULL;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log, O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid;
  int rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) return -1;
  int st;
  while (waitpid(pid, &st, 0) < 0)
    if (errno != EINTR) return -1;
  return st;
}

static void log_line(const char *log, const char *fmt, const char *a, const char *b) {
  FILE *f = fopen(log, "a");
  if (!f) return;
  fprintf(f, fmt, a, b);
  fclose(f);
}

/* Last "bcsplan: error: " message in log after byte offset off. */
static void last_error(const char *log, long off, char *out, size_t n) {
  FILE *f = fopen(log, "r");
  if (!f) return;
  fseek(f, off, SEEK_SET);
  char line[4096];
  while (fgets(line, sizeof line, f)) {
    const char *p = strstr(line, "bcsplan: error: ");
    if (!p) continue;
    snprintf(out, n, "%s", p + 16);
    out[strcspn(out, "\r\n")] = '\0';
  }
  fclose(f);
}

static long file_size(const char *path) {
  FILE *f = fopen(path, "r");
  if (!f) return 0;
  fseek(f, 0, SEEK_END);
  long k = ftell(f);
  fclose(f);
  return k < 0 ? 0 : k;
}

/* 1 if ROW/solve.json says the solve reached its end. */
static int solve_complete(const char *row) {
  char path[4300];
  json_object *o = json_object_from_file(bcs_path(path, sizeof path, row, "solve.json")), *v;
  int ok = o && json_object_object_get_ex(o, "status", &v) &&
           !strcmp(json_object_get_string(v), "complete");
  if (o) json_object_put(o);
  return ok;
}

int bcs_cohort_run_row(const bcs_design *d, int i, const bcs_cohort_opts *o, bcs_row_state *st,
                       bcs_err *e) {
  char row[4200], path[4300], log[4300], exe[4096];
  bcs_row_dir(o->out, i, d->nrows, row, sizeof row);
  BCS_TRY(bcs_mkdirs(row, e));
  bcs_row_state_read(row, d->row_json[i], d->row_geom ? d->row_geom[i] : NULL, st);
  if (st->status == BCS_ROW_COMPLETE) return BCS_OK;
  if (st->status == BCS_ROW_FAILED && !o->retry_failed) return BCS_OK;
  /* a row still marked running is taken over: the caller owns it (the scheduler skips rows
   * that run elsewhere; an array task owns its rows) */
  bcs_path(log, sizeof log, row, "run.log");
  if (st->stale) {
    static const char *old[] = {"status.json", "checkpoint.h5", "solve.json", "report.json"};
    for (size_t k = 0; k < sizeof old / sizeof *old; k++) remove(bcs_path(path, sizeof path, row, old[k]));
    st->attempts = 0;
    st->wall_s = 0;
    log_line(log, "== bcsplan cohort: the design's row (or a geometry file it names) changed%s%s: "
             "re-running from scratch\n", "", "");
  }
  BCS_TRY(bcs_write_text(bcs_path(path, sizeof path, row, "input.json"), d->row_json[i], e));
  bcs_path(path, sizeof path, row, "geometry.txt");
  if (d->row_geom && d->row_geom[i] && d->row_geom[i][0])
    BCS_TRY(bcs_write_text(path, d->row_geom[i], e));
  else
    remove(path);
  st->attempts++;
  st->error[0] = '\0';
  BCS_TRY(write_status(row, "running", st, 0, 0, e));
  exe_path(o, exe, sizeof exe); /* for the log; the stages exec the running binary itself */
  const char *run_exe = o->exe[0] ? o->exe : "/proc/self/exe"; /* immune to a rebuild meanwhile */
  long off = file_size(log);
  double t0 = bcs_wtime();
  int resume = !st->stale && bcs_exists(bcs_path(path, sizeof path, row, "checkpoint.h5")) &&
               bcs_exists(bcs_path(path, sizeof path, row, "patient.json"));
  int ws = 0;
  char inp[4300];
  bcs_path(inp, sizeof inp, row, "input.json");
  if (resume) {
    if (!solve_complete(row)) {
      const char *a[] = {"solve", row, "--resume", NULL};
      log_line(log, "== bcsplan cohort: resuming from the checkpoint: %s solve %s --resume\n", exe, row);
      ws = spawn_wait(run_exe, a, log);
    }
    if (ws == 0) {
      const char *a[] = {"report", row, NULL};
      log_line(log, "== bcsplan cohort: %s report %s\n", exe, row);
      ws = spawn_wait(run_exe, a, log);
    }
  } else {
    const char *a[] = {"plan", inp, "--out", row, NULL};
    log_line(log, "== bcsplan cohort: %s plan input.json --out %s\n", exe, row);
    ws = spawn_wait(run_exe, a, log);
  }
  st->wall_s += bcs_wtime() - t0;
  int code = 0, sig = 0;
  if (ws == -1) {
    snprintf(st->error, sizeof st->error, "cannot start %.900s", exe);
    code = -1;
  } else if (WIFSIGNALED(ws)) {
    sig = WTERMSIG(ws);
    snprintf(st->error, sizeof st->error, "crashed: killed by signal %d (%s); see run.log", sig,
             strsignal(sig));
  } else if (WIFEXITED(ws) && WEXITSTATUS(ws) != 0) {
    code = WEXITSTATUS(ws);
    last_error(log, off, st->error, sizeof st->error);
    if (!st->error[0]) snprintf(st->error, sizeof st->error, "exit status %d; see run.log", code);
  }
  int failed = ws != 0;
  if (!failed && !bcs_exists(bcs_path(path, sizeof path, row, "report.json"))) {
    failed = 1;
    snprintf(st->error, sizeof st->error, "the stages ended without report.json; see run.log");
  }
  st->status = failed ? BCS_ROW_FAILED : BCS_ROW_COMPLETE;
  return write_status(row, failed ? "failed" : "complete", st, code, sig, e);
}

static void fmt_time(double s, char *out, size_t n) {
  if (!(s >= 0) || s > 1e8) {
    snprintf(out, n, "?");
    return;
  }
  long t = (long)(s + 0.5);
  if (t >= 3600) snprintf(out, n, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else snprintf(out, n, "%ld:%02ld", t / 60, t % 60);
}

int bcs_cohort_run_all(const bcs_design *d, const bcs_cohort_opts *o, int *nfailed, bcs_err *e) {
  int n = d->nrows, jobs = o->jobs > 0 ? o->jobs : bcs_cohort_default_jobs();
  int *queue = malloc((size_t)n * sizeof *queue);
  pid_t *pid_of = calloc((size_t)jobs, sizeof *pid_of);
  int *row_of = calloc((size_t)jobs, sizeof *row_of);
  if (!queue || !pid_of || !row_of) {
    free(queue), free(pid_of), free(row_of);
    return bcs_fail(e, BCS_ENOMEM, "cohort: out of memory");
  }
  int nq = 0, ncomplete = 0, nfail = 0, nrun = 0, nresume = 0;
  for (int i = 0; i < n; i++) {
    char row[4200];
    bcs_row_state s;
    bcs_row_dir(o->out, i, n, row, sizeof row);
    bcs_row_state_read(row, d->row_json[i], d->row_geom ? d->row_geom[i] : NULL, &s);
    if (s.status == BCS_ROW_COMPLETE) ncomplete++;
    else if (s.status == BCS_ROW_RUNNING) nrun++;
    else if (s.status == BCS_ROW_FAILED && !o->retry_failed) nfail++;
    else {
      queue[nq++] = i;
      nresume += s.interrupted && !s.stale;
    }
  }
  int tty = isatty(1);
  printf("bcsplan: cohort: %d rows: %d complete, %d failed%s, %d running elsewhere; %d to run "
         "(%d resumed from checkpoints) with %d job%s -> %s/rows\n", n, ncomplete, nfail,
         nfail ? " (kept; --retry-failed re-runs them)" : "", nrun, nq, nresume, jobs,
         jobs == 1 ? "" : "s", o->out);
  fflush(stdout);
  int next = 0, active = 0, done = 0, newfail = 0;
  double t0 = bcs_wtime();
  while (next < nq || active > 0) {
    while (active < jobs && next < nq) {
      int i = queue[next++];
      fflush(stdout);
      fflush(stderr);
      pid_t p = fork();
      if (p < 0) {
        /* cannot fork: run it here (still recorded like any other row) */
        bcs_row_state s;
        bcs_err re;
        bcs_err_clear(&re);
        bcs_cohort_run_row(d, i, o, &s, &re);
        done++;
        newfail += s.status != BCS_ROW_COMPLETE;
        continue;
      }
      if (p == 0) {
        bcs_row_state s;
        bcs_err re;
        bcs_err_clear(&re);
        int rc = bcs_cohort_run_row(d, i, o, &s, &re);
        if (rc) fprintf(stderr, "bcsplan: cohort: row %d: %s\n", i, re.msg);
        fflush(stdout);
        _exit(rc ? 3 : s.status == BCS_ROW_COMPLETE ? 0 : 1);
      }
      int slot = 0;
      while (pid_of[slot]) slot++;
      pid_of[slot] = p;
      row_of[slot] = i;
      active++;
    }
    int ws;
    pid_t p = waitpid(-1, &ws, 0);
    if (p < 0) {
      if (errno == EINTR) continue;
      break;
    }
    int slot = -1;
    for (int k = 0; k < jobs; k++)
      if (pid_of[k] == p) slot = k;
    if (slot < 0) continue;
    int i = row_of[slot];
    pid_of[slot] = 0;
    active--;
    done++;
    char row[4200];
    bcs_row_dir(o->out, i, n, row, sizeof row);
    bcs_row_state s;
    bcs_row_state_read(row, NULL, NULL, &s);
    if (!WIFEXITED(ws) || WEXITSTATUS(ws) > 1) { /* the supervisor itself died */
      bcs_err we;
      bcs_err_clear(&we);
      snprintf(s.error, sizeof s.error, "row supervisor %s %d", WIFSIGNALED(ws) ? "killed by signal"
               : "ended with status", WIFSIGNALED(ws) ? WTERMSIG(ws) : WEXITSTATUS(ws));
      write_status(row, "failed", &s, WIFEXITED(ws) ? WEXITSTATUS(ws) : 0,
                   WIFSIGNALED(ws) ? WTERMSIG(ws) : 0, &we);
      s.status = BCS_ROW_FAILED;
    }
    if (s.status != BCS_ROW_COMPLETE) newfail++;
    double el = bcs_wtime() - t0;
    char eta[32], wall[32];
    fmt_time(done < nq ? el / done * (nq - done) : 0, eta, sizeof eta);
    fmt_time(s.wall_s, wall, sizeof wall);
    if (tty)
      printf("bcsplan: cohort: [%d/%d] %d failed, ETA %s | row %d %s in %s%s%s\n", done, nq,
             newfail, eta, i, bcs_row_status_name(s.status), wall, s.error[0] ? ": " : "", s.error);
    else
      printf("bcsplan: cohort: row %d %s (%s, %d/%d)%s%s\n", i, bcs_row_status_name(s.status), wall,
             done, nq, s.error[0] ? ": " : "", s.error);
    fflush(stdout);
  }
  free(queue), free(pid_of), free(row_of);
  *nfailed = nfail + newfail;
  return BCS_OK;
}

int bcs_cohort_write_design(const bcs_design *d, const char *out_dir, bcs_err *e) {
  char path[4300];
  BCS_TRY(bcs_mkdirs(out_dir, e));
  return bcs_write_text(bcs_path(path, sizeof path, out_dir, "design.json"), d->design_json, e);
}
