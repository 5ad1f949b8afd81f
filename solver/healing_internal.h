/* healing_internal.h - internal to the healing files, not part of bcs_healing.h: the context
 * of a run (hctx), the result of one trial step (step_info), the constants of the time loop and
 * the functions the files share (hl_*).
 *   healing.c       tolerances per fidelity, setup, the time loop and its step-size controller
 *   healing_step.c  one trial step: the staggered coupling, acceptance tests, error estimate
 *   healing_io.c    curves, fields, solve.json, the checkpoint, progress lines
 */
#ifndef BCS_HEALING_INTERNAL_H
#define BCS_HEALING_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "bcs_healing.h"
#include "bcs_mech.h"
#include "bcs_parfor.h"
#include "bcs_results.h"
#include "bcs_transport.h"

/* ------------------------------------------------------------------ constants */

#define NQV 14 /* doubles per packed bcs_ipstate */
#define NSCAL 48 /* doubles in the checkpoint's "scalars" record */
/* Lazy local update: from the second stagger iteration of a step on, a point whose inputs
 * (C, rho/rho_phys, c/c_max) changed by at most LAZY_FRAC * stagger_tol since its last
 * evaluation keeps that result.  The local update is Lipschitz in its inputs with a constant
 * of order dt * rate <= 1 for accepted steps, so the skipped change is below 0.1 stagger_tol:
 * the fixed point is still met to the stagger tolerance, and far from the cavity (where
 * nothing moves between iterations) most points are skipped. */
#define LAZY_FRAC 0.1
#define STALL_ACCEPT 10.0 /* see stall_rule: stalled stagger accepted within this x tolerance */
/* After a step is cut for its error estimate, a stalled stagger or a change bound, the next
 * FAIL_MEMORY accepted steps stay below 0.9 x the failed dt.  The error estimate against the
 * linear predictor is noisy where V/V0 turns (1-3 weeks): the plain controller doubled dt
 * after every small estimate and had a third of those steps cut (standard fidelity, 330-370 h:
 * accepted at 2.7 h, cut at 5.4 h, every other step). */
#define FAIL_MEMORY 5
#define CK_BOUNDARY 5 /* steps between the points where a checkpoint may be taken */
/* Negative rho or c beyond -NEG_TOL (scaled) cut the step.  Smaller undershoots are clamped
 * to 0 on acceptance: they come from the Newton tolerance (1e-10) and, on Delaunay meshes
 * with obtuse tetrahedra (no discrete maximum principle for the lumped P1 transport, see
 * bcs_transport.h), from the sharp initial cytokine front, where the undershoot is
 * proportional to dt and cutting the step cannot remove it.  The clamped amount is tracked
 * (solve.json "clamped_max") so that it can be checked to be negligible. */
#define NEG_TOL 1e-3
/* Measured (env BCS_NEG_TOL=1e-2, quick-p2, BDF2, harbin2023, 16 weeks): the negative cuts go
 * (12 -> 2 rejected, 75 -> 58 steps, clamped_max 2.8e-3), but the steps they were holding back
 * in the first week then carry the quick tolerance's time error: V/V0 at 168 h 0.8708 -> 0.8594
 * (dt -> 0 on that mesh: 0.872).  Kept at 1e-3 until the controller bounds the growth phase's
 * accumulated error (see README "Time discretisation"). */
/* Default of bcs_solve_opts.fbar for tet4 meshes (1 = F-bar patches on): plain tet4 locks
 * volumetrically at k1/k0 ~ 50 (bcs_mech.h; t = 0+ cavity contraction of the reference
 * patient at standard fidelity 1.80 % plain, 2.15 % F-bar, 2.18 % tet10; coarse 1.44 % plain,
 * 2.46 % F-bar, 2.47 % coarse-p2).  Cost on this 2-core machine, measured under the
 * cbm2023-code constants: the standard 16-week reference run took 246 s instead of 127 s
 * (wider mechanics pattern: mechanics 100 s vs 41 s; more stagger iterations, 426 vs 297).
 * Under harbin2023 the F-bar run takes 388 s (bench/calibration.sh --fidelity standard). */
#define BCS_FBAR_DEFAULT 1

/* ------------------------------------------------------------------ context */

typedef struct hctx {
  const char *dir;
  const bcs_mesh *m;
  const bcs_patient *p;
  const bcs_solve_opts *o;
  bcs_healing_tols tol;
  char fidelity[32];
  bcs_params par[3];
  bcs_mech *M;
  bcs_transport *T;
  bcs_newton_opts nopt;
  int nthreads, nqp;
  int64_t N, E, nq;
  const double *qw;
  double until, max_dt, save_every;
  /* states: accepted at t (n), at t - dt_prev (n1), trial (t), previous stagger iterate (k) */
  double *u, *rho, *c;
  bcs_ipstate *q;
  double *u1, *rho1, *c1;
  bcs_ipstate *q1;
  /* BDF2 (time_order 2): the state before n1 (n2) and the step's effective old values
   * x* = a1 x_n - a2 x_{n1} (rhos, cs; qs: phi, kappa, lp of q*, the frame of q_n) */
  int order;
  double *rho2, *c2;
  bcs_ipstate *q2;
  double *rhos, *cs;
  bcs_ipstate *qs;
  double dte; /* the step's effective backward-Euler step b dt (dt for order 1) */
  int bdf;    /* the current trial step is BDF2 (order 2 and a previous step exists) */
  double *ut, *rhot, *ct;
  bcs_ipstate *qt;
  double *uk, *rhok, *ck;
  bcs_ipstate *qk;
  double *lu_chg;          /* per point: change of q in the last stagger iteration */
  unsigned char *lu_frozen; /* per point: 1 = frozen for the rest of the step (cycling) */
  double frozen_points;    /* statistics: point-steps frozen */
  double omega_last; /* final Aitken factor of the last accepted step (0 = none) */
  double dt_failed;  /* last step cut for error, stagger or bound, and for how many more */
  int failed_left;   /* accepted steps the next dt stays below 0.9 dt_failed */
  double stalled_n, stalled_max; /* steps accepted with a small stall, largest change */
  double t_mass, t_mfac; /* mechanics: assembly and factorisation seconds (this session) */
  double *C, *phi_qp, *Je_qp, *Je_nod, *rho_qp, *c_qp;
  double *ur; /* previous stagger residual u~ - u (Aitken) */
  double *ephi, *ekap, *eJp, *eJe, *ea0;
  unsigned char *cav_node;
  unsigned char *wall_elem; /* element with a face on the cavity surface (jp_wall_mean) */
  int64_t centre_node, centre_elem;
  double V0_cav, V0_breast;
  int has_cavity;
  /* time and controller */
  double t, dt, dt_prev, Vc, Vc1;
  int have_prev, after_cut;
  double dt_prev2, Vc2; /* the step before dt_prev and V/V0 at n2 (BDF2) */
  int have_prev2;
  /* counters */
  double steps, rejected, cuts[BCS_CUT_NREASONS], newton, stagger, factorizations, tr_iters;
  double wall_before, rho_peak, rho_peak_t;
  double clamped_max; /* largest negative undershoot clamped to 0 (scaled), see NEG_TOL */
  double neg_tol;     /* NEG_TOL, or env BCS_NEG_TOL (measuring) */
  double t_local, t_transport, t_mech; /* seconds in the three sub-solves (this session) */
  /* 1 on tet4 meshes: the local update is evaluated once per element, at the mean rho and c of
   * its 4 points, and the result given to all 4.  C is constant in a tet4 (F-bar included), so
   * only the rho, c variation inside an element is averaged (an O(h^2) quadrature change of the
   * point ODEs); it cuts the local update 4x (quick 16 weeks: 29 -> 9 s of a 45 -> 27 s run) and
   * moved V/V0 by at most 0.3 point (quick; the level's own mesh error is 5.8).  The points of
   * an element then keep equal states.  BCS_LU_ALLPOINTS=1 evaluates every point (tet10
   * always does: F varies inside a tet10). */
  int lu_onepoint;
  int last_stagger, last_newton;
  double last_err;
  int ck_every; /* checkpoint boundary period (steps) */
  int ck_steps; /* accepted steps between checkpoints (opts, or env BCS_CHECKPOINT_EVERY) */
  double tol_scale; /* opts.tol_scale times env BCS_TOL_SCALE */
  int fbar;         /* tet4 F-bar patches on (bcs_mech_set_fbar) */
  double test_invert_h; /* test hook BCS_TEST_INVERT_AT_H (< 0: off), see hl_test_invert */
  double last_ckpt_step;
  /* local update failures (per thread, smallest index) */
  int64_t lu_bad[BCS_PARFOR_MAX_THREADS];
  bcs_err lu_err[BCS_PARFOR_MAX_THREADS];
  double lu_skipped[BCS_PARFOR_MAX_THREADS], lu_evals; /* lazy-update statistics */
  double *C_lu, *rho_lu, *c_lu;    /* inputs of the last evaluation per point (this step) */
  /* output */
  char *curves;
  size_t clen, ccap;
  bcs_results *R;
  double wall0, last_ckpt_wall;
  double t_session0;
  int progress_shown;
} hctx;

/* ------------------------------------------------------------------ one step */

/* What one trial step did (hl_try_step). */
typedef struct step_info {
  int stagger, newton, factorizations, transport_its;
  double err;   /* error estimate / tolerance (0 if no estimate) */
  int err_order; /* order of the method the estimate is for (1, or 2: BDF2 with n2) */
  double bound; /* max change / bound */
  const char *err_field, *bound_field; /* which quantity set err / bound */
  double omega;   /* last Aitken factor of the step */
  double stalled; /* > 0: accepted as a small stall, with this change (see stall_rule) */
  char why[BCS_ERR_MSG + 256];
} step_info;

/* ------------------------------------------------------------------ shared functions */

/* healing_step.c */
/* Try the step t -> t + dt.  Returns -1 if the step may be accepted (info filled), else
 * the cut reason (info->why says what happened). */
int hl_try_step(hctx *H, double dt, step_info *si);
/* Je and phi at the points of (H->C, qs) into H->Je_qp, H->phi_qp; -1 if a Je is not finite. */
int hl_compute_kin(hctx *H, const bcs_ipstate *qs);

/* healing_io.c */
int hl_curves_start(hctx *H); /* the header line of curves.csv */
/* One curves row for the accepted state at H->t (also tracks the peak of rho at the centre). */
int hl_write_curve_row(hctx *H, double dt, int newton, int stagger);
int hl_write_curves(hctx *H, bcs_err *e); /* DIR/curves.csv */
int hl_save_fields(hctx *H, bcs_err *e);  /* the fields of the accepted state at H->t */
int hl_write_solve_json(hctx *H, const char *status, bcs_err *e);
/* Writes (write = 1) or restores (0) the complete state of the run at a step boundary. */
int hl_checkpoint_io(hctx *H, int write, bcs_err *e);
void hl_progress(hctx *H, int final);
void hl_report_cut(hctx *H, double dt, int reason, const char *why);
/* Where node a is, for messages: "node A at (x, y, z) mm, element K (region R)" (healing.c). */
void hl_node_where(const hctx *H, int64_t a, char *buf, size_t n);
/* Region name of element el ("breast", "cavity", "chest wall"). */
const char *hl_region_name(const hctx *H, int64_t el);

#endif
