/* row.c - the state of one cohort row folder DIR/rows/NNNN, read from its files:
 *   input.json   the row's patient file (written by the runner before the first stage)
 *   geometry.txt the content hashes of the geometry files input.json names (bcs_design
 *                row_geom; absent for a parametric row): a changed mesh makes the row stale
 *   status.json  {"status": "running"|"complete"|"failed", "attempts", "wall_s", "error",
 *                 "exit_code", "signal", "pid", "host"} (written atomically by the runner)
 *   run.log      stdout and stderr of the row's stage processes, every attempt appended
 * plus the ordinary run-folder files (checkpoint.h5, solve.json, report.json, metrics.csv).
 * "running" whose process is gone (same host, no such pid) is an interrupted row: pending,
 * resumed from checkpoint.h5 when there is one (so is a failed row retried with
 * --retry-failed); so is a row "failed" because its supervisor was killed by a signal (the
 * runner's record when the session or the machine stopped it: not the model's failure). */
#include <errno.h>
#include <json-c/json.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"

const char *bcs_row_status_name(int s) {
  switch (s) {
    case BCS_ROW_RUNNING: return "running";
    case BCS_ROW_COMPLETE: return "complete";
    case BCS_ROW_FAILED: return "failed";
    default: return "pending";
  }
}

void bcs_row_dir(const char *out_dir, int i, int nrows, char *buf, size_t n) {
  int w = 4;
  for (long long m = 10000; m < nrows; m *= 10) w++;
  snprintf(buf, n, "%s/rows/%0*d", out_dir, w, i);
}

/* Whole small file, or NULL. */
static char *slurp(const char *dir, const char *name) {
  char path[4300];
  bcs_path(path, sizeof path, dir, name);
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  size_t cap = 4096, n = 0;
  char *s = malloc(cap);
  while (s) {
    size_t k = fread(s + n, 1, cap - n - 1, f);
    n += k;
    if (n < cap - 1) break;
    char *t = realloc(s, cap *= 2);
    if (!t) free(s);
    s = t;
  }
  fclose(f);
  if (s) s[n] = '\0';
  return s;
}

void bcs_row_state_read(const char *row_dir, const char *row_json, const char *row_geom,
                        bcs_row_state *s) {
  memset(s, 0, sizeof *s);
  s->status = BCS_ROW_PENDING;
  if (row_json) {
    char *in = slurp(row_dir, "input.json");
    s->stale = in && strcmp(in, row_json) != 0;
    /* the same row text naming a geometry file whose content changed is a changed row too */
    if (in && !s->stale && row_geom) {
      char *g = slurp(row_dir, "geometry.txt");
      s->stale = strcmp(g ? g : "", row_geom) != 0;
      free(g);
    }
    free(in);
    if (s->stale) return; /* the design changed this row: everything is re-run */
  }
  char *st = slurp(row_dir, "status.json");
  json_object *o = st ? json_tokener_parse(st) : NULL, *v;
  free(st);
  char status[32] = "";
  if (o) {
    if (json_object_object_get_ex(o, "status", &v))
      snprintf(status, sizeof status, "%s", json_object_get_string(v));
    if (json_object_object_get_ex(o, "wall_s", &v)) s->wall_s = json_object_get_double(v);
    if (json_object_object_get_ex(o, "attempts", &v)) s->attempts = json_object_get_int(v);
    if (json_object_object_get_ex(o, "error", &v))
      snprintf(s->error, sizeof s->error, "%s", json_object_get_string(v));
    if (json_object_object_get_ex(o, "host", &v))
      snprintf(s->host, sizeof s->host, "%s", json_object_get_string(v));
    if (json_object_object_get_ex(o, "pid", &v)) s->pid = (long)json_object_get_int64(v);
    json_object_put(o);
  }
  char path[4300];
  if (!strcmp(status, "complete")) {
    if (bcs_exists(bcs_path(path, sizeof path, row_dir, "report.json"))) s->status = BCS_ROW_COMPLETE;
  } else if (!strcmp(status, "failed")) {
    /* the runner records a supervisor that was killed (the session or the machine stopped it,
     * not the model) as failed; that is an interruption: pending again */
    if (strncmp(s->error, "row supervisor killed by signal", 31)) s->status = BCS_ROW_FAILED;
  } else if (!strcmp(status, "running")) {
    char host[128] = "";
    gethostname(host, sizeof host - 1);
    int alive = strcmp(host, s->host) != 0 || /* another machine: cannot tell */
                (s->pid > 0 && (kill((pid_t)s->pid, 0) == 0 || errno == EPERM));
    if (alive) s->status = BCS_ROW_RUNNING;
  }
  if (s->status == BCS_ROW_PENDING || s->status == BCS_ROW_FAILED)
    s->interrupted = bcs_exists(bcs_path(path, sizeof path, row_dir, "checkpoint.h5"));
}
