/* bcs_cohort.h - cohort studies (issue 10): a design file names what varies, every row becomes
 * an ordinary run folder DIR/rows/NNNN run through the same stages as `bcsplan plan`, and the
 * results are collected into DIR/cohort.csv and DIR/cohort.json.
 *
 * Design file (JSON; README "Cohort studies"):
 *   {"kind": "table", "csv": "rows.csv"}            CSV file (relative to the design file),
 *   {"kind": "table", "rows": [{"cbvp": 1}, ...]}   or inline rows (objects);
 *   {"kind": "grid", "vary": {"cbvp": [1, 4], "density": ["A", "D"]}}   product of the lists,
 *                                                    the first key varying slowest;
 *   {"kind": "lhs", "ranges": {"cbvp": [0.43, 8.7], "location": ["UOQ", "LIQ"]},
 *    "samples": 20, "seed": 1, "maximin": true, "candidates": 100}
 *                                                    Latin hypercube: two numbers are a
 *                                                    continuous range [lo, hi], a list of
 *                                                    strings equally likely levels; values are
 *                                                    rounded to 6 significant digits;
 *   and in every kind: "fixed": {patient keys, "params", "set"} (values of every row),
 *   "until": H, "fidelity": "coarse" (shorthands for fixed keys), "name": "...".
 * A variable (column, grid or range key) is a patient-file key (pipeline/bcs_pipeline.h;
 * the geometry-import keys included: a relative "mesh", "surface" or "cavity_surface" path is
 * relative to the design's folder and made absolute in the rows and design.json), or
 * "params" (the parameter-set name or file), or else the name of a model parameter of the set
 * (it goes into the row's "set").  Rows are numbered from 0 in design order.  The command
 * line's --until / --fidelity override the design.  Every row is validated by the patient
 * inputs' own code (bcs_patient_input_from_json + bcs_inputs_resolve_full) before anything
 * runs; messages name the row (and the CSV line) and the field.
 */
#ifndef BCS_COHORT_H
#define BCS_COHORT_H

#include <stddef.h>

#include "bcs_error.h"

#define BCS_COHORT_MAX_VARS 32
#define BCS_COHORT_MAX_ROWS 1000000

/* ---- CSV (cohorts/csv.c) ---- */
typedef struct bcs_csv_table {
  int ncols, nrows;  /* header cells, data rows */
  char **cell;       /* [(nrows + 1) * ncols]: row 0 is the header */
  int *line;         /* [nrows + 1] 1-based line number of each row in the text */
  char *store;       /* backing storage */
} bcs_csv_table;
/* Parse RFC-4180-style CSV (quoted fields with "" escapes, CRLF or LF, blank lines skipped;
 * every row must have as many cells as the header).  what names the file in messages. */
int bcs_csv_parse(const char *text, const char *what, bcs_csv_table *t, bcs_err *e);
const char *bcs_csv_get(const bcs_csv_table *t, int row, int col); /* row 0 = header */
void bcs_csv_free(bcs_csv_table *t);
/* Append s to b as a CSV field (quoted when it holds a comma, quote or line break). */
struct bcs_sbuf;
void bcs_csv_field(struct bcs_sbuf *b, const char *s);

/* ---- Latin hypercube (cohorts/lhs.c) ---- */
/* n points in [0, 1)^d, u[i * d + j]: in every dimension each of the n strata [k/n, (k+1)/n)
 * holds exactly one point (uniform within it).  With candidates > 1 the design with the
 * largest smallest pairwise distance among that many independent ones is kept (maximin).
 * Deterministic for a seed (GSL mt19937).  *min_dist (may be NULL) = that distance. */
int bcs_lhs(int n, int d, unsigned long seed, int candidates, double *u, double *min_dist,
            bcs_err *e);
/* Smallest Euclidean distance between two of the n points (INFINITY for n < 2). */
double bcs_lhs_min_distance(const double *u, int n, int d);

/* ---- design (cohorts/design.c) ---- */
typedef struct bcs_cohort_var {
  char name[64];
  int is_param;   /* 1: a model parameter (goes into "set") */
} bcs_cohort_var;

typedef struct bcs_design {
  char path[4096];       /* design file as given */
  char kind[8];          /* table | grid | lhs */
  char name[128];
  int nvars;
  bcs_cohort_var var[BCS_COHORT_MAX_VARS];
  int nrows;
  char **row_json;       /* [nrows] the row's patient file (JSON text, fixed + varied) */
  char **row_geom;       /* [nrows] content hashes of the geometry files the row names
                          * ("mesh FILE HASH" lines; "" if none): a changed file re-runs it */
  char **row_val;        /* [nrows * nvars] each varied value as text ("" = not given) */
  int *row_line;         /* [nrows] CSV line of the row (0 if not from a CSV) */
  char csv[256];         /* the CSV file's name as the design gives it ("" if none) */
  char *design_json;     /* the design, self-contained (a CSV table inlined as "rows") */
  int samples, candidates;
  unsigned long seed;
  double lhs_min_dist;   /* lhs: smallest pairwise distance in [0,1)^d */
} bcs_design;

typedef struct bcs_design_opts {
  int has_until, has_fidelity;  /* command-line overrides of every row */
  double until_h;
  char fidelity[24];
} bcs_design_opts;

/* Read and expand a design file (nothing is validated against the patient rules yet). */
int bcs_design_load(const char *path, const bcs_design_opts *o, bcs_design *d, bcs_err *e);
/* The same from JSON text; path (may be NULL) is what relative "csv" and "params" file paths
 * are relative to. */
int bcs_design_parse(const char *text, const char *path, const bcs_design_opts *o,
                     bcs_design *d, bcs_err *e);
/* Validate row i (i < 0: every row, stopping at the first bad one) with the patient inputs'
 * rules and the parameter set's. */
int bcs_design_validate(const bcs_design *d, int i, bcs_err *e);
/* "design row 3" or "design row 3 (rows.csv line 5)". */
void bcs_design_row_name(const bcs_design *d, int i, char *out, size_t n);
void bcs_design_free(bcs_design *d);

/* ---- rows on disk (cohorts/row.c) ---- */
enum bcs_row_status {
  BCS_ROW_PENDING = 0,  /* not started, or interrupted (resumable) */
  BCS_ROW_RUNNING,      /* status.json says running and its process is alive (or unknown host) */
  BCS_ROW_COMPLETE,
  BCS_ROW_FAILED
};
typedef struct bcs_row_state {
  int status;            /* bcs_row_status */
  int interrupted;       /* pending or failed with a checkpoint: runs resume from it */
  int stale;             /* input.json differs from the design's row (re-run from scratch) */
  double wall_s;         /* wall time of the attempts so far */
  int attempts;
  char error[1024];      /* failed: the error */
  char host[128];
  long pid;
} bcs_row_state;
const char *bcs_row_status_name(int status);
/* Folder of row i in a study of n rows: DIR/rows/0003 (at least 4 digits). */
void bcs_row_dir(const char *out_dir, int i, int nrows, char *buf, size_t n);
/* State of a row folder; row_json (may be NULL) is the row's patient file to compare, and
 * row_geom (may be NULL: not compared) the content hashes of its geometry files
 * (bcs_design.row_geom) to compare with ROW/geometry.txt (absent = ""). */
void bcs_row_state_read(const char *row_dir, const char *row_json, const char *row_geom,
                        bcs_row_state *s);

/* ---- running (cohorts/runner.c) ---- */
typedef struct bcs_cohort_opts {
  char design[4096], out[4096];
  bcs_design_opts dopt;
  int jobs;              /* 0 = default (cores / 2, at least 1) */
  int retry_failed;
  int row;               /* >= 0: run only this row (the per-row command) */
  int collect;           /* --collect DIR */
  int slurm;
  char partition[128], time[64];
  int cpus, chunk;
  char exe[4096];        /* the bcsplan binary for children ("" = /proc/self/exe) */
} bcs_cohort_opts;

/* Parse `bcsplan cohort ...` (argv[1] == "cohort") and run it. */
int bcs_cohort_main(int argc, char **argv, bcs_err *e);
/* Run (or resume, or skip) row i of d in its folder; *st receives its final state. */
int bcs_cohort_run_row(const bcs_design *d, int i, const bcs_cohort_opts *o, bcs_row_state *st,
                       bcs_err *e);
/* Every pending row with up to o->jobs at once; progress on stdout. */
int bcs_cohort_run_all(const bcs_design *d, const bcs_cohort_opts *o, int *nfailed, bcs_err *e);
/* Default --jobs: half the online cores (the solver assembles with two threads), >= 1. */
int bcs_cohort_default_jobs(void);
/* DIR/design.json: the design the rows were made from (self-contained). */
int bcs_cohort_write_design(const bcs_design *d, const char *out_dir, bcs_err *e);

/* ---- collection (cohorts/collect.c) ---- */
/* DIR/cohort.csv and DIR/cohort.json from the row folders; counts (may be NULL) receive the
 * number of rows per bcs_row_status. */
int bcs_cohort_collect(const bcs_design *d, const char *out_dir, int counts[4], bcs_err *e);
/* V/V0 (column cavity_volume_fraction) at time t from curves.csv text, linear in time; NAN if
 * t is after the last row or the text has no such column. */
double bcs_curves_value_at(const char *curves_text, const char *column, double t);

/* ---- report (cohorts/report.c) ---- */
/* DIR/cohort.html (self-contained) from DIR/cohort.csv and the complete rows' curves.csv. */
int bcs_cohort_report(const bcs_design *d, const char *out_dir, bcs_err *e);

/* ---- Slurm (cohorts/slurm.c) ---- */
/* DIR/cohort.sbatch: a job array, each task running `bcsplan cohort DIR/design.json --out DIR
 * --row I` for its chunk of rows. */
int bcs_cohort_write_sbatch(const bcs_design *d, const bcs_cohort_opts *o, bcs_err *e);

#endif
