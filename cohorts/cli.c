/* cli.c - `bcsplan cohort`: options, then one of
 *   run the study locally (every pending row, --jobs at once, then collect),
 *   --row I (one row: the per-row command of Slurm, GNU parallel or xargs),
 *   --slurm (write DIR/design.json and DIR/cohort.sbatch; nothing runs),
 *   --collect DIR (cohort.csv / cohort.json from the row folders and DIR/design.json).
 * The whole design is validated before anything is written (--row: its row). */
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_patient.h"
#include "bcs_pipeline.h"

static int int_arg(const char *opt, const char *v, int lo, int hi, int *out, bcs_err *e) {
  char *end;
  long x = v ? strtol(v, &end, 10) : 0;
  if (!v || !*v || *end || x < lo || x > hi)
    return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted an integer %d-%d", opt, v ? v : "", lo, hi);
  *out = (int)x;
  return BCS_OK;
}

static int copy_arg(const char *opt, const char *v, char *out, size_t n, bcs_err *e) {
  if (!v || !*v || strlen(v) >= n)
    return bcs_fail(e, BCS_EINPUT, "%s needs a value (at most %zu characters)", opt, n - 1);
  snprintf(out, n, "%s", v);
  return BCS_OK;
}

static int parse(int argc, char **argv, bcs_cohort_opts *o, bcs_err *e) {
  memset(o, 0, sizeof *o);
  o->row = -1;
  int have_design = 0, have_out = 0;
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--retry-failed")) o->retry_failed = 1;
    else if (!strcmp(a, "--slurm")) o->slurm = 1;
    else if (!strcmp(a, "--out")) {
      BCS_TRY(copy_arg(a, v, o->out, sizeof o->out, e));
      have_out = 1; i++;
    }
    else if (!strcmp(a, "--collect")) {
      BCS_TRY(copy_arg(a, v, o->out, sizeof o->out, e));
      o->collect = 1, have_out = 1, i++;
    } else if (!strcmp(a, "--jobs")) {
      BCS_TRY(int_arg(a, v, 1, 1024, &o->jobs, e));
      i++;
    }
    else if (!strcmp(a, "--row")) {
      BCS_TRY(int_arg(a, v, 0, BCS_COHORT_MAX_ROWS - 1, &o->row, e));
      i++;
    }
    else if (!strcmp(a, "--cpus")) {
      BCS_TRY(int_arg(a, v, 1, 1024, &o->cpus, e));
      i++;
    }
    else if (!strcmp(a, "--chunk")) {
      BCS_TRY(int_arg(a, v, 1, BCS_COHORT_MAX_ROWS, &o->chunk, e));
      i++;
    }
    else if (!strcmp(a, "--partition")) {
      BCS_TRY(copy_arg(a, v, o->partition, sizeof o->partition, e));
      i++;
    }
    else if (!strcmp(a, "--time")) {
      BCS_TRY(copy_arg(a, v, o->time, sizeof o->time, e));
      i++;
    }
    else if (!strcmp(a, "--fidelity")) {
      BCS_TRY(copy_arg(a, v, o->dopt.fidelity, sizeof o->dopt.fidelity, e));
      if (!bcs_fidelity_valid(v))
        return bcs_fail(e, BCS_EINPUT, "--fidelity '%s': accepted coarse, standard or fine, "
                        "optionally with -p2 (tet10), e.g. coarse", v);
      o->dopt.has_fidelity = 1, i++;
    } else if (!strcmp(a, "--until")) {
      char *end;
      double x = v ? strtod(v, &end) : NAN;
      if (!v || end == v || *end || !(x >= BCS_UNTIL_MIN_H && x <= BCS_UNTIL_MAX_H))
        return bcs_fail(e, BCS_EINPUT, "--until '%s': accepted %g-%g h (end time of every row; "
                        "2688 h = 16 weeks)", v ? v : "", BCS_UNTIL_MIN_H, BCS_UNTIL_MAX_H);
      o->dopt.has_until = 1, o->dopt.until_h = x, i++;
    } else if (a[0] == '-' && a[1]) {
      return bcs_fail(e, BCS_EINPUT, "unknown option '%s' for `bcsplan cohort` (see bcsplan --help)", a);
    } else {
      if (have_design)
        return bcs_fail(e, BCS_EINPUT, "unexpected extra argument '%s' (`bcsplan cohort` takes one "
                        "design file)", a);
      BCS_TRY(copy_arg("design file", a, o->design, sizeof o->design, e));
      have_design = 1;
    }
  }
  if (o->collect) {
    if (have_design || o->slurm || o->row >= 0 || o->dopt.has_until || o->dopt.has_fidelity)
      return bcs_fail(e, BCS_EINPUT, "`bcsplan cohort --collect DIR` takes nothing else: it reads "
                      "DIR/design.json and the row folders");
    return BCS_OK;
  }
  if (!have_design)
    return bcs_fail(e, BCS_EINPUT, "missing design file: `bcsplan cohort DESIGN --out DIR` (or "
                    "`bcsplan cohort --collect DIR`)");
  if (!have_out)
    return bcs_fail(e, BCS_EINPUT, "missing --out DIR: the study folder (rows go to DIR/rows/NNNN)");
  if (o->slurm && o->row >= 0)
    return bcs_fail(e, BCS_EINPUT, "--slurm writes the job script and --row runs one row: give one");
  if (!o->slurm && (o->partition[0] || o->time[0] || o->cpus || o->chunk))
    return bcs_fail(e, BCS_EINPUT, "--partition, --time, --cpus and --chunk go with --slurm");
  return BCS_OK;
}

int bcs_cohort_main(int argc, char **argv, bcs_err *e) {
  static bcs_cohort_opts o;
  BCS_TRY(parse(argc, argv, &o, e));
  bcs_design d;
  int counts[4], rc;
  if (o.collect) {
    char path[4300];
    bcs_path(path, sizeof path, o.out, "design.json");
    if (!bcs_exists(path))
      return bcs_fail(e, BCS_ESTATE, "%s is not a study folder (no design.json): run `bcsplan "
                      "cohort DESIGN --out %s` (or --slurm) first", o.out, o.out);
    BCS_TRY(bcs_design_load(path, NULL, &d, e));
    double t0 = bcs_wtime();
    rc = bcs_cohort_collect(&d, o.out, counts, e);
    if (!rc) rc = bcs_cohort_report(&d, o.out, e);
    if (!rc)
      printf("bcsplan: cohort: collected %d rows in %.2f s: %d complete, %d failed, %d running, "
             "%d pending -> %s/cohort.csv, cohort.json, cohort.html\n", d.nrows, bcs_wtime() - t0,
             counts[BCS_ROW_COMPLETE], counts[BCS_ROW_FAILED], counts[BCS_ROW_RUNNING],
             counts[BCS_ROW_PENDING], o.out);
    bcs_design_free(&d);
    return rc;
  }
  BCS_TRY(bcs_design_load(o.design, &o.dopt, &d, e));
  rc = bcs_design_validate(&d, o.row, e);
  if (rc) {
    bcs_design_free(&d);
    return rc;
  }
  if (o.row >= 0) {
    bcs_row_state s;
    rc = bcs_cohort_run_row(&d, o.row, &o, &s, e);
    if (!rc) {
      char row[4200];
      bcs_row_dir(o.out, o.row, d.nrows, row, sizeof row);
      printf("bcsplan: cohort: row %d %s (%.1f s)%s%s -> %s\n", o.row, bcs_row_status_name(s.status),
             s.wall_s, s.error[0] ? ": " : "", s.error, row);
      if (s.status == BCS_ROW_FAILED)
        rc = bcs_fail(e, BCS_ESTATE, "row %d failed: %s%s", o.row, s.error,
                      o.retry_failed ? "" : " (re-run it with --retry-failed)");
    }
    bcs_design_free(&d);
    return rc;
  }
  rc = bcs_cohort_write_design(&d, o.out, e);
  if (!rc && o.slurm) {
    rc = bcs_cohort_write_sbatch(&d, &o, e);
    if (!rc)
      printf("bcsplan: cohort: %d rows -> %s/cohort.sbatch; submit with `sbatch %s/cohort.sbatch`, "
             "then `bcsplan cohort --collect %s`\n", d.nrows, o.out, o.out, o.out);
    bcs_design_free(&d);
    return rc;
  }
  int nfailed = 0;
  if (!rc) rc = bcs_cohort_run_all(&d, &o, &nfailed, e);
  if (!rc) rc = bcs_cohort_collect(&d, o.out, counts, e);
  if (!rc) rc = bcs_cohort_report(&d, o.out, e);
  if (!rc) {
    printf("bcsplan: cohort: %d rows: %d complete, %d failed, %d running, %d pending -> "
           "%s/cohort.csv, cohort.json, cohort.html\n", d.nrows, counts[BCS_ROW_COMPLETE],
           counts[BCS_ROW_FAILED], counts[BCS_ROW_RUNNING], counts[BCS_ROW_PENDING], o.out);
    if (counts[BCS_ROW_FAILED])
      rc = bcs_fail(e, BCS_ESTATE, "%d of %d rows failed (their errors are in %s/cohort.csv and "
                    "each row's run.log; re-run them with --retry-failed)", counts[BCS_ROW_FAILED],
                    d.nrows, o.out);
  }
  bcs_design_free(&d);
  return rc;
}
