/* bcs_results.h - internal: the solver's run-folder writers (results, curves, solve.json,
 * checkpoint).  Layouts are the public ones documented in bcs_solver.h; this header is only
 * for solver/ and its tests.
 *
 * Atomicity: fields.h5 is built as DIR/fields.h5.tmp during the run and renamed (together
 * with a freshly written DIR/fields.xdmf) by bcs_results_commit; a killed run leaves only
 * *.tmp files behind.  The checkpoint is one file, DIR/checkpoint.h5, written to a .tmp and
 * renamed; it carries a copy of every saved step so that a resumed run rebuilds
 * fields.h5.tmp exactly as it was at the checkpoint.
 */
#ifndef BCS_RESULTS_H
#define BCS_RESULTS_H

#include <stdint.h>

#include "bcs_error.h"
#include "bcs_mesh.h"

/* Fields of one saved time: nodal u[3N], rho[N], c[N]; per element phi, kappa, Jp, Je [E]
 * and a0[3E] (element averages of the integration-point values). */
typedef struct bcs_result_fields {
  const double *u, *rho, *c;
  const double *phi, *kappa, *Jp, *Je, *a0;
} bcs_result_fields;

typedef struct bcs_results bcs_results;

/* Create DIR/fields.h5.tmp (truncating any old one) with the mesh under /mesh
 * (nodes, cells, region) and an empty /times. */
int bcs_results_create(bcs_results **R, const char *dir, const bcs_mesh *m, bcs_err *e);
/* /intact/u[N,3]. */
int bcs_results_write_intact(bcs_results *R, const double *u, bcs_err *e);
/* Append /step_%06d (index = number saved so far) with attribute time_h, and /times. */
int bcs_results_write_step(bcs_results *R, double t_h, const bcs_result_fields *f, bcs_err *e);
int bcs_results_nsaved(const bcs_results *R);
double bcs_results_time(const bcs_results *R, int k);
/* Close fields.h5.tmp, write DIR/fields.xdmf atomically and rename fields.h5.tmp to
 * fields.h5.  R stays allocated (destroy it). */
int bcs_results_commit(bcs_results *R, bcs_err *e);
/* Close (if open) and free; an uncommitted fields.h5.tmp is left in place. */
void bcs_results_destroy(bcs_results *R);

/* Write DIR/fields.xdmf for an existing fields file holding nsaved steps (exposed for
 * tests). */
int bcs_results_write_xdmf(const char *xdmf_path, const char *h5_name, const bcs_mesh *m,
                           const double *times, int nsaved, int has_intact, bcs_err *e);

/* Checkpoint variables: named double arrays (scalars are n = 1; integer counters are
 * stored as doubles, exact below 2^53). */
typedef struct bcs_ckpt_var {
  const char *name;
  double *data;
  int64_t n;
} bcs_ckpt_var;

/* Write DIR/checkpoint.h5 atomically: every var under /state, the curves text as /curves
 * (bytes), and a copy of every step saved in R (and /intact) under /fields. */
int bcs_checkpoint_write(const char *dir, const bcs_ckpt_var *v, int nv, const char *curves,
                         bcs_results *R, bcs_err *e);
/* Read DIR/checkpoint.h5 into the vars (sizes must match: a mismatch is BCS_ESTATE naming
 * the variable), return the curves text (malloc'd) and copy the saved steps and /intact
 * into R (freshly created). */
int bcs_checkpoint_read(const char *dir, const bcs_ckpt_var *v, int nv, char **curves,
                        bcs_results *R, bcs_err *e);

#endif
