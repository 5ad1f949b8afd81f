/* healing.c - the coupled 16-week healing simulation (MODEL.md sections 3-8).
 *
 * Coupling scheme: STAGGERED WITH ITERATIONS TO A TOLERANCE.  One backward-Euler step
 * t_n -> t_{n+1} = t_n + dt iterates, from a predictor (u linearly extrapolated from the two
 * last accepted states, rho, c, q from t_n):
 *   1. transport: rho, c at t_{n+1} (bcs_transport_step) with C(u^k), phi(q^k) and the nodal
 *      projection of Je(u^k, q^k) frozen;
 *   2. mechanics: equilibrium u^{k+1} with the point states q_n of t_n and the new rho, c
 *      (bcs_mech_solve, Newton); from the second iteration on only to 5 % of the last stagger
 *      change of u (inexact stagger);
 *   3. local update at every integration point (bcs_local_update_guess, implicit backward
 *      Euler from q_n with C(u^{k+1}), rho, c at t_{n+1}, started from q^k); the chest-wall
 *      slab (region 3) keeps its initial microstructure.  Points whose update alternates
 *      between roots are frozen for the rest of the step (freeze_cycling), and a stall within
 *      STALL_ACCEPT x the tolerance is accepted (try_step); both are counted in solve.json.
 * (Tried and measured, then removed: condensing the plastic stretches into the mechanics with
 * a closed-form lp(C) and its consistent tangent.  Fewer stagger iterations early, but where
 * the plastic flow saturates the condensed law is nearly perfectly plastic, the tangent nearly
 * singular, and the mechanics needed 50-75 Newton iterations per step: coarse 16 weeks slower
 * than this scheme.)  Env BCS_STAGGER_LOG=1 prints the changes of every stagger iteration.
 * until the scaled changes between two iterations of u (|du|_inf / max(1 mm, |u|_inf)),
 * rho/rho_phys, c/c_max and of the internal variables (phi, kappa, lp) are all below
 * tols.stagger_tol.  Then the accepted u_{n+1} is re-solved to the full mechanics tolerance
 * with the converged point states q_{n+1} (always, so that every accepted state is an
 * equilibrium of its own q, rho, c and the next step starts from a residual that vanishes
 * with dt).  So transport and the local update are backward Euler at t_{n+1}, but the plastic
 * state enters the mechanics ONE-PASS: q_{n+1} is computed at the equilibrium of q_n, and
 * u_{n+1} is the equilibrium of q_{n+1} (a first-order splitting of the u-q coupling).
 * Iterating that coupling too (q^k instead of q_n in step 2: the fully coupled backward-Euler
 * fixed point) was measured on the coarse reference patient (nthreads 1, two runs side by
 * side): 16 weeks with --max-dt 48 take 496 s instead of 190 s (852 stagger iterations
 * instead of 283; the u-q fixed-point map expands unrelaxed, Aitken needs ~5 iterations, and
 * 85k point-steps freeze, 55 steps are accepted as stalls) for V/V0 0.8495 / 0.2729 / 0.3818
 * at 168 / 384 / 672 h instead of 0.8497 / 0.2791 / 0.3763; the fast case of the hard tests
 * (t_rho at its maximum, tau_lp at its minimum, 500 h) 671 s instead of 140 s (one-pass,
 * measured before the final solve was made unconditional), V/V0 within 0.7 points.  The splitting error (<= 0.7 points of V/V0 there) is below the coarse error
 * tolerance; the 3-5x cost is not affordable for the 16-week standard run (issue 8: under
 * 10 minutes).  Monolithic Newton would converge in fewer iterations but needs a
 * non-symmetric coupled matrix (no CHOLMOD, and the mechanics factor could no longer be
 * reused); the coupling rho/c -> u is one-way inside a step except through C^-1 and H(Je),
 * both weak.
 *
 * Time-step control: a step is REJECTED and retried with a smaller dt (x0.5, or less when
 * the error estimate asks for it) when any sub-solve fails, the stagger does not converge,
 * a value is non-finite, an element inverts, rho/c/phi turn negative, a change per step
 * exceeds its bound (tols.bound), or the error estimate exceeds the tolerance.  The error
 * estimate of backward Euler is the distance to the linear predictor through the two last
 * accepted states, est = dt/(dt + dt_prev) |x_{n+1} - x_pred| (the leading truncation-error
 * term, Hairer-Wanner style), taken over rho/rho_phys, c/c_max, phi, lp, kappa (max norm) and
 * the cavity volume fraction.  The next dt is dt * min(2, 0.9 sqrt(tol/est)) (bounded by the
 * change bounds), at most tols.dt_max_h and the user cap, and shortened to land exactly on
 * every save time (multiples of save_every_h, and 384 h and 672 h: the calibration targets)
 * and on until_h.  No unconverged step is ever accepted.
 *
 * Determinism: every per-point loop is split statically over threads and writes disjoint
 * outputs; every reduction is done afterwards in index order.  Mechanics and transport are
 * deterministic for a fixed thread count (their assembly colours elements).  A resumed run
 * restores the complete state, including the predictor history and the controller, from
 * the checkpoint taken at a step boundary, so it repeats the uninterrupted run bitwise.
 */
#include "bcs_healing.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mech.h"
#include "bcs_paramset.h"
#include "bcs_results.h"
#include "bcs_solver.h"
#include "bcs_transport.h"

/* OpenBLAS (used by CHOLMOD/UMFPACK) runs its own busy-waiting thread pool; next to the
 * solver's threads (assembly, local updates) on two cores it doubled the wall time of a run
 * (coarse reference to 672 h: 45 s -> 20.7 s with one BLAS thread, CPU 22 s -> 13 s) for
 * the same results.  The time loop therefore runs BLAS single-threaded. */
extern void openblas_set_num_threads(int num_threads);

#define NQV 14 /* doubles per packed bcs_ipstate */
#define NSCAL 48
/* Lazy local update: from the second stagger iteration of a step on, a point whose inputs
 * (C, rho/rho_phys, c/c_max) changed by at most LAZY_FRAC * stagger_tol since its last
 * evaluation keeps that result.  The local update is Lipschitz in its inputs with a constant
 * of order dt * rate <= 1 for accepted steps, so the skipped change is below 0.1 stagger_tol:
 * the fixed point is still met to the stagger tolerance, and far from the cavity (where
 * nothing moves between iterations) most points are skipped. */
#define LAZY_FRAC 0.1
#define STALL_ACCEPT 10.0 /* see try_step: stalled stagger accepted within this x tolerance */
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
/* Default of bcs_solve_opts.fbar for tet4 meshes (1 = F-bar patches on): plain tet4 locks
 * volumetrically at k1/k0 ~ 50 (bcs_mech.h; t = 0+ cavity contraction of the reference
 * patient at standard fidelity 1.80 % plain, 2.15 % F-bar, 2.18 % tet10; coarse 1.44 % plain,
 * 2.46 % F-bar, 2.47 % coarse-p2).  Cost on this 2-core machine: the standard 16-week
 * reference run takes 246 s instead of 127 s (wider mechanics pattern: mechanics 100 s vs
 * 41 s; and more stagger iterations, 426 vs 297), well under the 10-minute budget. */
#define BCS_FBAR_DEFAULT 1

const char *bcs_cut_reason_name(int r) {
  static const char *n[BCS_CUT_NREASONS] = {"mechanics", "inverted", "transport",
                                            "local",     "stagger",  "nan",
                                            "negative",  "bound",    "error"};
  return (r >= 0 && r < BCS_CUT_NREASONS) ? n[r] : "unknown";
}

int bcs_healing_tols_for(const char *fidelity, bcs_healing_tols *t, bcs_err *e) {
  memset(t, 0, sizeof *t);
  t->dt0_h = 0.25;
  t->dt_min_h = 1e-3;
  t->stagger_max = 30;
  const char *f = fidelity && *fidelity ? fidelity : "standard";
  if (!strncmp(f, "coarse", 6)) {
    t->dt_max_h = 96.0;
    t->err_tol = 1e-2;
    t->stagger_tol = 1e-4;
    t->mech_atol = 1e-6;
    t->mech_utol = 1e-5;
  } else if (!strncmp(f, "standard", 8)) {
    t->dt_max_h = 72.0;
    t->err_tol = 5e-3;
    t->stagger_tol = 3e-5;
    t->mech_atol = 3e-7;
    t->mech_utol = 3e-6;
  } else if (!strncmp(f, "fine", 4)) {
    t->dt_max_h = 48.0;
    t->err_tol = 2e-3;
    t->stagger_tol = 1e-5;
    t->mech_atol = 1e-7;
    t->mech_utol = 1e-6;
  } else {
    return bcs_fail(e, BCS_EINPUT, "unknown fidelity '%s': use coarse, standard or fine "
                    "(optionally with -p2)", f);
  }
  /* Hard bounds on the change per step (scaled units).  They keep every step inside the
   * region where the predictor-based estimate is meaningful; the error estimate is what
   * normally limits dt. */
  t->bound[0] = 0.5;  /* rho / rho_phys */
  t->bound[1] = 0.25; /* c / c_max */
  t->bound[2] = 0.1;  /* phi */
  t->bound[3] = 0.05; /* lp */
  t->bound[4] = 0.05; /* kappa */
  return BCS_OK;
}

/* ------------------------------------------------------------------ parallel loops */

typedef void (*range_fn)(void *ctx, int64_t lo, int64_t hi, int tid);
typedef struct {
  range_fn fn;
  void *ctx;
  int64_t lo, hi;
  int tid;
} par_job;

static void *par_main(void *a) {
  par_job *j = a;
  j->fn(j->ctx, j->lo, j->hi, j->tid);
  return NULL;
}

/* Static split of [0, n) into nthreads contiguous chunks (deterministic). */
static void parfor(int nthreads, int64_t n, range_fn fn, void *ctx) {
  if (nthreads < 2 || n < 256) {
    fn(ctx, 0, n, 0);
    return;
  }
  if (nthreads > 16) nthreads = 16;
  pthread_t th[16];
  par_job job[16];
  int started[16] = {0};
  for (int i = 0; i < nthreads; i++) {
    job[i].fn = fn;
    job[i].ctx = ctx;
    job[i].lo = n * i / nthreads;
    job[i].hi = n * (i + 1) / nthreads;
    job[i].tid = i;
  }
  for (int i = 1; i < nthreads; i++)
    started[i] = pthread_create(&th[i], NULL, par_main, &job[i]) == 0;
  par_main(&job[0]);
  for (int i = 1; i < nthreads; i++) {
    if (started[i]) pthread_join(th[i], NULL);
    else par_main(&job[i]); /* could not start a thread: do its share here */
  }
}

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
  /* counters */
  double steps, rejected, cuts[BCS_CUT_NREASONS], newton, stagger, factorizations, tr_iters;
  double wall_before, rho_peak, rho_peak_t;
  double clamped_max; /* largest negative undershoot clamped to 0 (scaled), see NEG_TOL */
  double t_local, t_transport, t_mech; /* seconds in the three sub-solves (this session) */
  int last_stagger, last_newton;
  double last_err;
  int ck_every; /* checkpoint boundary period (steps) */
  double tol_scale; /* opts.tol_scale times env BCS_TOL_SCALE */
  int fbar;         /* tet4 F-bar patches on (bcs_mech_set_fbar) */
  double last_ckpt_step;
  /* local update failures (per thread, smallest index) */
  int64_t lu_bad[16];
  bcs_err lu_err[16];
  double lu_skipped[16], lu_evals; /* lazy-update statistics */
  double *C_lu, *rho_lu, *c_lu;    /* inputs of the last evaluation per point (this step) */
  /* output */
  char *curves;
  size_t clen, ccap;
  bcs_results *R;
  double wall0, last_ckpt_wall;
  double t_session0;
  int progress_shown;
} hctx;

static void *xcalloc(size_t n, size_t sz, int *bad) {
  void *p = calloc(n ? n : 1, sz);
  if (!p) *bad = 1;
  return p;
}

static void pack_q(const bcs_ipstate *q, int64_t n, double *out) {
  for (int64_t i = 0; i < n; i++) {
    double *o = out + NQV * i;
    o[0] = q[i].phi;
    o[1] = q[i].kappa;
    for (int d = 0; d < 3; d++) {
      o[2 + d] = q[i].lp[d];
      o[5 + d] = q[i].a0[d];
      o[8 + d] = q[i].s0[d];
      o[11 + d] = q[i].n0[d];
    }
  }
}

static void unpack_q(const double *in, int64_t n, bcs_ipstate *q) {
  for (int64_t i = 0; i < n; i++) {
    const double *o = in + NQV * i;
    q[i].phi = o[0];
    q[i].kappa = o[1];
    for (int d = 0; d < 3; d++) {
      q[i].lp[d] = o[2 + d];
      q[i].a0[d] = o[5 + d];
      q[i].s0[d] = o[8 + d];
      q[i].n0[d] = o[11 + d];
    }
  }
}

static double vmaxabs(const double *a, int64_t n) {
  double m = 0;
  for (int64_t i = 0; i < n; i++) {
    double v = fabs(a[i]);
    if (!(v <= m)) m = v; /* NaN propagates */
  }
  return m;
}

static double vmaxdiff(const double *a, const double *b, int64_t n) {
  double m = 0;
  for (int64_t i = 0; i < n; i++) {
    double v = fabs(a[i] - b[i]);
    if (!(v <= m)) m = v;
  }
  return m;
}

static int all_finite(const double *a, int64_t n) {
  for (int64_t i = 0; i < n; i++)
    if (!isfinite(a[i])) return 0;
  return 1;
}

/* ------------------------------------------------------------------ curves */

static int curves_append(hctx *H, const char *line) {
  size_t n = strlen(line);
  if (H->clen + n + 1 > H->ccap) {
    size_t nc = H->ccap ? 2 * H->ccap : 65536;
    while (nc < H->clen + n + 1) nc *= 2;
    char *b = realloc(H->curves, nc);
    if (!b) return -1;
    H->curves = b;
    H->ccap = nc;
  }
  memcpy(H->curves + H->clen, line, n + 1);
  H->clen += n;
  return 0;
}

/* ------------------------------------------------------------------ point-wise loops */

typedef struct {
  hctx *H;
  double dt;
  double lazy; /* 0 = evaluate every point, else the input-change threshold */
} lu_ctx;

static void lu_range(void *vc, int64_t lo, int64_t hi, int tid) {
  lu_ctx *L = vc;
  hctx *H = L->H;
  const double rs = 1.0 / H->par[0].rho_phys, cs = 1.0 / H->par[0].c_max;
  int64_t skipped = 0;
  for (int64_t i = lo; i < hi; i++) {
    int64_t k = i / H->nqp;
    int reg = H->m->region[k];
    if (reg == BCS_REGION_CHEST) {
      H->qt[i] = H->q[i];
      continue;
    }
    if (H->lu_frozen[i]) { /* cycling point, see freeze_cycling */
      H->qt[i] = H->qk[i];
      continue;
    }
    /* Lazy update (see LAZY_FRAC): inputs unchanged since the last evaluation at this point
     * in this step -> keep its result (qt still holds it). */
    double *Cl = H->C_lu + 9 * i;
    if (L->lazy) {
      double d = fmax(fabs(H->rho_qp[i] - H->rho_lu[i]) * rs, fabs(H->c_qp[i] - H->c_lu[i]) * cs);
      for (int j = 0; j < 9; j++) d = fmax(d, fabs(H->C[9 * i + j] - Cl[j]));
      if (d <= L->lazy) {
        skipped++;
        continue;
      }
    }
    memcpy(Cl, H->C + 9 * i, 9 * sizeof(double));
    H->rho_lu[i] = H->rho_qp[i];
    H->c_lu[i] = H->c_qp[i];
    const bcs_params *par = &H->par[reg >= 1 && reg <= 3 ? reg - 1 : 0];
    bcs_err e;
    bcs_err_clear(&e);
    int s = bcs_local_update_guess(par, L->dt, H->rho_qp[i], H->c_qp[i], H->C + 9 * i, &H->q[i],
                                   &H->qk[i], &H->qt[i], NULL, &e);
    if (s && H->lu_bad[tid] < 0) {
      H->lu_bad[tid] = i;
      H->lu_err[tid] = e;
    }
  }
  H->lu_skipped[tid] += skipped;
}

/* Je and phi at the points of (C, qs) into Je_qp, phi_qp. */
typedef struct {
  hctx *H;
  const bcs_ipstate *qs;
  int bad;
} kin_ctx;

static void kin_range(void *vc, int64_t lo, int64_t hi, int tid) {
  (void)tid;
  kin_ctx *K = vc;
  hctx *H = K->H;
  for (int64_t i = lo; i < hi; i++) {
    bcs_kin kk;
    H->phi_qp[i] = K->qs[i].phi;
    if (bcs_kinematics(&K->qs[i], H->C + 9 * i, &kk)) {
      H->Je_qp[i] = NAN;
    } else {
      H->Je_qp[i] = kk.Je;
    }
  }
}

static int compute_kin(hctx *H, const bcs_ipstate *qs) {
  kin_ctx K = {H, qs, 0};
  parfor(H->nthreads, H->nq, kin_range, &K);
  return all_finite(H->Je_qp, H->nq) ? 0 : -1;
}

/* Element averages (quadrature weights) of phi, kappa, Jp, Je, a0 for state qs at C. */
static void element_fields(hctx *H, const bcs_ipstate *qs) {
  int nqp = H->nqp;
  for (int64_t k = 0; k < H->E; k++) {
    double w = 0, sp = 0, sk = 0, sj = 0, se = 0, a[3] = {0, 0, 0};
    const bcs_ipstate *q0 = &qs[k * nqp];
    for (int g = 0; g < nqp; g++) {
      int64_t i = k * nqp + g;
      double wi = H->qw[i];
      const bcs_ipstate *qi = &qs[i];
      w += wi;
      sp += wi * qi->phi;
      sk += wi * qi->kappa;
      sj += wi * qi->lp[0] * qi->lp[1] * qi->lp[2];
      se += wi * H->Je_qp[i];
      /* a0 and -a0 are the same fibre: align with the element's first point */
      double sg = qi->a0[0] * q0->a0[0] + qi->a0[1] * q0->a0[1] + qi->a0[2] * q0->a0[2];
      sg = sg < 0 ? -1.0 : 1.0;
      for (int d = 0; d < 3; d++) a[d] += wi * sg * qi->a0[d];
    }
    if (w <= 0) w = 1;
    H->ephi[k] = sp / w;
    H->ekap[k] = sk / w;
    H->eJp[k] = sj / w;
    H->eJe[k] = se / w;
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int d = 0; d < 3; d++) H->ea0[3 * k + d] = na > 0 ? a[d] / na : q0->a0[d];
  }
}

/* ------------------------------------------------------------------ outputs */

static double jp_cavity_mean(const hctx *H, const bcs_ipstate *qs) {
  double w = 0, s = 0;
  for (int64_t k = 0; k < H->E; k++) {
    if (H->m->region[k] != BCS_REGION_CAVITY) continue;
    for (int g = 0; g < H->nqp; g++) {
      int64_t i = k * H->nqp + g;
      w += H->qw[i];
      s += H->qw[i] * qs[i].lp[0] * qs[i].lp[1] * qs[i].lp[2];
    }
  }
  return w > 0 ? s / w : NAN;
}

/* Volume-weighted mean J^p over the elements with a face on the cavity surface (both sides:
 * the wall of the healing cavity, where the paper reports J^p ~ 0.85 at 1 week). */
static double jp_wall_mean(const hctx *H, const bcs_ipstate *qs) {
  double w = 0, s = 0;
  for (int64_t k = 0; k < H->E; k++) {
    if (!H->wall_elem[k]) continue;
    for (int g = 0; g < H->nqp; g++) {
      int64_t i = k * H->nqp + g;
      w += H->qw[i];
      s += H->qw[i] * qs[i].lp[0] * qs[i].lp[1] * qs[i].lp[2];
    }
  }
  return w > 0 ? s / w : NAN;
}

static int write_curve_row(hctx *H, double dt, int newton, int stagger) {
  double vc = H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) / H->V0_cav : NAN;
  double vb = (bcs_mech_volume(H->M, H->u, BCS_REGION_BREAST) +
               (H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) : 0.0)) /
              H->V0_breast;
  double rc = H->rho[H->centre_node], cc = H->c[H->centre_node];
  double pc = 0, w = 0;
  for (int g = 0; g < H->nqp; g++) {
    int64_t i = H->centre_elem * H->nqp + g;
    pc += H->qw[i] * H->q[i].phi;
    w += H->qw[i];
  }
  pc = w > 0 ? pc / w : NAN;
  if (rc > H->rho_peak) {
    H->rho_peak = rc;
    H->rho_peak_t = H->t;
  }
  char line[512];
  snprintf(line, sizeof line, "%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%d,%d,%.12g\n",
           H->t, dt, vc, vb, rc, cc, pc, jp_cavity_mean(H, H->q), newton, stagger,
           jp_wall_mean(H, H->q));
  return curves_append(H, line) ? -1 : 0;
}

static int save_fields(hctx *H, bcs_err *e) {
  /* Je of the accepted state */
  if (bcs_mech_qp_C(H->M, H->u, H->C, e)) return bcs_err_context(e, "saving fields at t = %g h", H->t);
  compute_kin(H, H->q);
  element_fields(H, H->q);
  bcs_result_fields f = {H->u, H->rho, H->c, H->ephi, H->ekap, H->eJp, H->eJe, H->ea0};
  return bcs_results_write_step(H->R, H->t, &f, e);
}

static int write_text_file(const char *dir, const char *name, const char *text, bcs_err *e) {
  char path[4200];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  return bcs_write_text(path, text, e);
}

static const char *CURVES_HEADER =
    "time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,c_centre,phi_centre,"
    "jp_cavity_mean,newton_iterations,stagger_iterations,jp_wall_mean\n";

static double curve_value_at(const hctx *H, double t, int col, int *found) {
  /* value of column col in the curves row with time_h == t (exact save times) */
  const char *s = H->curves;
  *found = 0;
  while (s && *s) {
    const char *nl = strchr(s, '\n');
    if (*s >= '0' && *s <= '9') {
      double v[10];
      if (sscanf(s, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3], &v[4],
                 &v[5], &v[6], &v[7], &v[8], &v[9]) >= col + 1 &&
          fabs(v[0] - t) < 1e-9) {
        *found = 1;
        return v[col];
      }
    }
    if (!nl) break;
    s = nl + 1;
  }
  return NAN;
}

static int write_solve_json(hctx *H, const char *status, bcs_err *e) {
  char buf[8192], pname[160];
  /* the set's name may be a user's file name: keep it a plain JSON string */
  snprintf(pname, sizeof pname, "%s", H->o->params_name ? H->o->params_name : "(test hook)");
  for (char *c = pname; *c; c++)
    if (*c == '"' || *c == '\\' || (unsigned char)*c < 0x20) *c = '_';
  int n = 0;
  double wall = H->wall_before + (bcs_wtime() - H->wall0);
  n += snprintf(buf + n, sizeof buf - n,
                "{\n  \"status\": \"%s\",\n  \"t_reached_h\": %.12g,\n  \"until_h\": %.12g,\n"
                "  \"steps\": %.0f,\n  \"rejected_steps\": %.0f,\n  \"cuts_by_reason\": {",
                status, H->t, H->until, H->steps, H->rejected);
  for (int r = 0; r < BCS_CUT_NREASONS; r++)
    n += snprintf(buf + n, sizeof buf - n, "%s\"%s\": %.0f", r ? ", " : "", bcs_cut_reason_name(r),
                  H->cuts[r]);
  int f1, f2, f3;
  double v168 = curve_value_at(H, 168, 2, &f1), v384 = curve_value_at(H, 384, 2, &f2),
         v672 = curve_value_at(H, 672, 2, &f3);
  n += snprintf(buf + n, sizeof buf - n,
                "},\n  \"newton_iterations\": %.0f,\n  \"stagger_iterations\": %.0f,\n"
                "  \"factorizations\": %.0f,\n  \"transport_iterations\": %.0f,\n"
                "  \"wall_s\": %.3f,\n  \"wall_s_local_update\": %.3f,\n"
                "  \"wall_s_transport\": %.3f,\n  \"wall_s_mechanics\": %.3f,\n"
                "  \"fidelity\": \"%s\",\n  \"nnodes\": %lld,\n"
                "  \"nelem\": %lld,\n  \"ndof\": %lld,\n  \"order\": %d,\n  \"fbar\": %s,\n"
                "  \"nthreads\": %d,\n  \"params\": \"%s\",\n  \"params_hash\": \"%016llx\",\n",
                H->newton, H->stagger, H->factorizations, H->tr_iters, wall, H->t_local,
                H->t_transport, H->t_mech, H->fidelity,
                (long long)H->N, (long long)H->E, (long long)(5 * H->N), H->m->order,
                H->fbar ? "true" : "false", H->nthreads,
                pname, H->o->params_hash);
  char tmp[64];
#define JNUM(x, f) (f && isfinite(x) ? (snprintf(tmp, sizeof tmp, "%.8g", x), tmp) : "null")
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_168h\": %s,\n",
                JNUM(v168, f1));
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_384h\": %s,\n",
                JNUM(v384, f2));
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_672h\": %s,\n",
                JNUM(v672, f3));
  n += snprintf(buf + n, sizeof buf - n, "  \"clamped_max\": %.3g,\n", H->clamped_max);
  double skipped = 0;
  for (int i = 0; i < 16; i++) skipped += H->lu_skipped[i];
  n += snprintf(buf + n, sizeof buf - n, "  \"local_update_skipped_fraction\": %.4f,\n",
                H->lu_evals > 0 ? skipped / H->lu_evals : 0.0);
  n += snprintf(buf + n, sizeof buf - n, "  \"local_update_frozen_points\": %.0f,\n",
                H->frozen_points);
  n += snprintf(buf + n, sizeof buf - n, "  \"stagger_stalled_accepted\": %.0f,\n"
                "  \"stagger_stalled_max\": %.3g,\n", H->stalled_n, H->stalled_max);
  n += snprintf(buf + n, sizeof buf - n, "  \"rho_centre_peak\": %s,\n", JNUM(H->rho_peak, 1));
  n += snprintf(buf + n, sizeof buf - n, "  \"rho_centre_peak_time_h\": %s\n}\n",
                JNUM(H->rho_peak_t, 1));
#undef JNUM
  return write_text_file(H->dir, "solve.json", buf, e);
}

/* ------------------------------------------------------------------ checkpoint */

static int checkpoint_io(hctx *H, int write, bcs_err *e) {
  double sc[NSCAL];
  memset(sc, 0, sizeof sc);
  double *qa = malloc((size_t)H->nq * NQV * sizeof(double));
  double *qb = malloc((size_t)H->nq * NQV * sizeof(double));
  if (!qa || !qb) {
    free(qa);
    free(qb);
    return bcs_fail(e, BCS_ENOMEM, "out of memory for the checkpoint");
  }
  if (write) {
    int j = 0;
    sc[j++] = H->t;
    sc[j++] = H->dt;
    sc[j++] = H->dt_prev;
    sc[j++] = H->Vc;
    sc[j++] = H->Vc1;
    sc[j++] = H->have_prev;
    sc[j++] = H->after_cut;
    sc[j++] = H->steps;
    sc[j++] = H->rejected;
    sc[j++] = H->newton;
    sc[j++] = H->stagger;
    sc[j++] = H->factorizations;
    sc[j++] = H->tr_iters;
    sc[j++] = H->wall_before + (bcs_wtime() - H->wall0);
    sc[j++] = H->rho_peak;
    sc[j++] = H->rho_peak_t;
    sc[j++] = H->clamped_max;
    sc[j++] = (double)H->N;
    sc[j++] = (double)H->E;
    for (int r = 0; r < BCS_CUT_NREASONS; r++) sc[j++] = H->cuts[r];
    sc[j++] = H->fbar + 1; /* 0 in checkpoints older than the F-bar option */
    /* parameter-set hash in two exact 32-bit halves, +1 so that 0 means "not recorded" */
    sc[j++] = (double)(H->o->params_hash >> 32) + 1.0;
    sc[j++] = (double)(H->o->params_hash & 0xffffffffULL) + 1.0;
    sc[j++] = H->frozen_points;
    sc[j++] = H->stalled_n;
    sc[j++] = H->stalled_max;
    sc[j++] = H->omega_last;
    sc[j++] = H->dt_failed;
    sc[j++] = H->failed_left;
    pack_q(H->q, H->nq, qa);
    pack_q(H->q1, H->nq, qb);
  }
  bcs_ckpt_var v[] = {{"scalars", sc, NSCAL},          {"u", H->u, 3 * H->N},
                      {"rho", H->rho, H->N},           {"c", H->c, H->N},
                      {"q", qa, NQV * H->nq},          {"u_prev", H->u1, 3 * H->N},
                      {"rho_prev", H->rho1, H->N},     {"c_prev", H->c1, H->N},
                      {"q_prev", qb, NQV * H->nq}};
  int nv = (int)(sizeof v / sizeof v[0]);
  int rc;
  if (write) {
    rc = bcs_checkpoint_write(H->dir, v, nv, H->curves, H->R, e);
  } else {
    char *cv = NULL;
    rc = bcs_checkpoint_read(H->dir, v, nv, &cv, H->R, e);
    if (!rc) {
      free(H->curves);
      H->curves = cv;
      H->clen = strlen(cv);
      H->ccap = H->clen + 1;
      int j = 0;
      H->t = sc[j++];
      H->dt = sc[j++];
      H->dt_prev = sc[j++];
      H->Vc = sc[j++];
      H->Vc1 = sc[j++];
      H->have_prev = (int)sc[j++];
      H->after_cut = (int)sc[j++];
      H->steps = sc[j++];
      H->rejected = sc[j++];
      H->newton = sc[j++];
      H->stagger = sc[j++];
      H->factorizations = sc[j++];
      H->tr_iters = sc[j++];
      H->wall_before = sc[j++];
      H->rho_peak = sc[j++];
      H->rho_peak_t = sc[j++];
      H->clamped_max = sc[j++];
      if ((int64_t)sc[j] != H->N || (int64_t)sc[j + 1] != H->E)
        rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' is for another mesh; start again "
                      "without --resume", H->dir);
      j += 2;
      for (int r = 0; r < BCS_CUT_NREASONS; r++) H->cuts[r] = sc[j++];
      if (!rc && sc[j] != 0 && (int)sc[j] != H->fbar + 1)
        rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with F-bar %s; resume with "
                      "the same setting (BCS_FBAR=%d) or start again without --resume", H->dir,
                      (int)sc[j] == 2 ? "on" : "off", (int)sc[j] - 1);
      j++;
      if (!rc && sc[j] != 0) {
        unsigned long long h = ((unsigned long long)(sc[j] - 1.0) << 32) |
                               (unsigned long long)(sc[j + 1] - 1.0);
        if (h != H->o->params_hash)
          rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with another parameter "
                        "set (hash %016llx, this run %s %016llx); start again without --resume",
                        H->dir, h, H->o->params_name ? H->o->params_name : "(unnamed)",
                        H->o->params_hash);
      }
      j += 2;
      H->frozen_points = sc[j++];
      H->stalled_n = sc[j++];
      H->stalled_max = sc[j++];
      H->omega_last = sc[j++];
      H->dt_failed = sc[j++];
      H->failed_left = (int)sc[j++];
      unpack_q(qa, H->nq, H->q);
      unpack_q(qb, H->nq, H->q1);
    }
  }
  free(qa);
  free(qb);
  return rc;
}

/* ------------------------------------------------------------------ progress */

static void progress(hctx *H, int final) {
  if (!H->o->progress) return;
  double wall = bcs_wtime() - H->wall0;
  double done = H->t - H->t_session0, left = H->until - H->t;
  double eta = done > 0 ? wall / done * left : 0;
  fprintf(stderr,
          "\r\033[Kbcsplan solve: t = %7.1f h (%5.2f wk) of %.0f h  dt = %7.3g h  stagger %2d  "
          "newton %3d  steps %.0f (%.0f cut)  wall %.0f s  ETA %.0f s",
          H->t, H->t / 168.0, H->until, H->dt_prev, H->last_stagger, H->last_newton, H->steps,
          H->rejected, wall, eta);
  if (final) fputc('\n', stderr);
  fflush(stderr);
  H->progress_shown = 1;
}

static void report_cut(hctx *H, double dt, int reason, const char *why) {
  if (!H->o->progress && !H->o->verbose) return;
  fprintf(stderr, "%sbcsplan solve: step t = %.4g h, dt = %.4g h cut (%s): %s\n",
          H->progress_shown ? "\r\033[K" : "", H->t, dt, bcs_cut_reason_name(reason), why);
}

/* ------------------------------------------------------------------ one step */

typedef struct step_info {
  int stagger, newton, factorizations, transport_its;
  double err;   /* error estimate / tolerance (0 if no estimate) */
  double bound; /* max change / bound */
  const char *err_field, *bound_field; /* which quantity set err / bound */
  double omega;   /* last Aitken factor of the step */
  double stalled; /* > 0: accepted as a small stall, with this change (see try_step) */
  char why[BCS_ERR_MSG + 256];
} step_info;

static int mech_reason(const bcs_err *e) {
  return (strstr(e->msg, "invert") || strstr(e->msg, "det F")) ? BCS_CUT_INVERTED
                                                                  : BCS_CUT_MECH;
}

/* Max change of the internal variables between two point states: [0] phi, [1] lp, [2] kappa */
static void q_change(const hctx *H, const bcs_ipstate *a, const bcs_ipstate *b, double out[3]) {
  out[0] = out[1] = out[2] = 0;
  for (int64_t i = 0; i < H->nq; i++) {
    double d = fabs(a[i].phi - b[i].phi);
    if (!(d <= out[0])) out[0] = d;
    for (int j = 0; j < 3; j++) {
      d = fabs(a[i].lp[j] - b[i].lp[j]);
      if (!(d <= out[1])) out[1] = d;
    }
    d = fabs(a[i].kappa - b[i].kappa);
    if (!(d <= out[2])) out[2] = d;
  }
}

/* Points whose local update does not contract under the stagger.  Where the backward-Euler
 * frame equations have several roots (bcs_kernels.h: largest eigenvalues of Ce nearly equal
 * while Fp is anisotropic, seen in the strongly contracted cavity) the root returned can
 * switch between two neighbours from one stagger iteration to the next, so the iteration
 * cycles with a fixed amplitude at those few points and never meets the tolerance.  From the
 * third iteration on, a point whose change of (phi, lp, kappa) stays above the stagger
 * tolerance and shrank by less than 10 % since the previous iteration keeps its current
 * state for the rest of the step (one of the two alternating roots, each a converged local
 * update at a C within the cycle's amplitude).  Deterministic; the number of such
 * point-steps is counted (solve.json "local_update_frozen_points"). */
static void freeze_cycling(hctx *H, int k) {
  const double tol = H->tol.stagger_tol;
  for (int64_t i = 0; i < H->nq; i++) {
    const bcs_ipstate *a = &H->qt[i], *b = &H->qk[i];
    double d = fabs(a->phi - b->phi);
    for (int j = 0; j < 3; j++) d = fmax(d, fabs(a->lp[j] - b->lp[j]));
    d = fmax(d, fabs(a->kappa - b->kappa));
    if (k >= 3 && !H->lu_frozen[i] && d > tol && d > 0.9 * H->lu_chg[i]) {
      H->lu_frozen[i] = 1;
      H->frozen_points += 1;
    }
    H->lu_chg[i] = d;
  }
}

/* Try the step t -> t + dt.  Returns -1 if the step may be accepted (info filled), else
 * the cut reason (info->why says what happened). */
static int try_step(hctx *H, double dt, step_info *si) {
  memset(si, 0, sizeof *si);
  const int64_t N = H->N, nq = H->nq;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  bcs_err e;
  bcs_err_clear(&e);
  /* predictor */
  double r = H->have_prev ? dt / H->dt_prev : 0.0;
  for (int64_t i = 0; i < 3 * N; i++) H->ut[i] = H->u[i] + r * (H->u[i] - H->u1[i]);
  memcpy(H->rhot, H->rho, (size_t)N * sizeof(double));
  memcpy(H->ct, H->c, (size_t)N * sizeof(double));
  memcpy(H->qk, H->q, (size_t)nq * sizeof(bcs_ipstate));
  memset(H->lu_frozen, 0, (size_t)nq);
  int converged = 0;
  double hist[4] = {0, 0, 0, 0}, omega = 1.0, du_prev_abs = 0.0;
  for (int k = 1; k <= H->tol.stagger_max; k++) {
    si->stagger = k;
    memcpy(H->uk, H->ut, (size_t)(3 * N) * sizeof(double));
    memcpy(H->rhok, H->rhot, (size_t)N * sizeof(double));
    memcpy(H->ck, H->ct, (size_t)N * sizeof(double));
    /* 1. transport with C(u^k), phi(q^k), Je(u^k, q^k) */
    if (bcs_mech_qp_C(H->M, H->ut, H->C, &e)) {
      snprintf(si->why, sizeof si->why, "C at iteration %d: %s", k, e.msg);
      return mech_reason(&e);
    }
    if (compute_kin(H, H->qk)) {
      snprintf(si->why, sizeof si->why, "non-finite Je at iteration %d (inverted element?)", k);
      return BCS_CUT_INVERTED;
    }
    bcs_transport_qp_to_nodes(H->T, 1, H->Je_qp, 0, H->Je_nod);
    bcs_transport_stats ts;
    double tw0 = bcs_wtime();
    int s = bcs_transport_step(H->T, dt, H->rho, H->c, H->C, H->phi_qp, H->Je_nod, H->rhot, H->ct,
                               &ts, &e);
    si->transport_its += ts.iterations;
    H->t_transport += bcs_wtime() - tw0;
    if (s) {
      snprintf(si->why, sizeof si->why, "transport at iteration %d: %s", k, e.msg);
      return BCS_CUT_TRANSPORT;
    }
    if (!all_finite(H->rhot, N) || !all_finite(H->ct, N)) {
      snprintf(si->why, sizeof si->why, "non-finite rho or c at iteration %d", k);
      return BCS_CUT_NAN;
    }
    /* see NEG_TOL */
    if (ts.min_rho < -NEG_TOL * rp || ts.min_c < -NEG_TOL * cm) {
      snprintf(si->why, sizeof si->why, "negative density: min rho = %.3g, min c = %.3g",
               ts.min_rho, ts.min_c);
      return BCS_CUT_NEGATIVE;
    }
    /* 2. mechanics: equilibrium u^{k+1} with the point states of the last iterate and
     *    rho, c at t_{n+1} */
    bcs_transport_nodes_to_qp(H->T, H->rhot, 1, H->rho_qp);
    bcs_transport_nodes_to_qp(H->T, H->ct, 1, H->c_qp);
    bcs_newton_stats ms;
    memset(&ms, 0, sizeof ms);
    tw0 = bcs_wtime();
    /* Inexact stagger: from the second iteration on, the mechanics only needs to be solved
     * well below the change the coupling still makes (its update to 5 % of the last stagger
     * change of u, the residual down by 1e-2), since the next iteration moves u again; the
     * accepted state gets a full-tolerance solve below. */
    bcs_newton_opts nk = H->nopt;
    if (k > 1 && du_prev_abs > 0) {
      nk.utol = fmax(H->nopt.utol, 0.05 * du_prev_abs);
      nk.rtol = fmax(H->nopt.rtol, 1e-2);
      nk.atol = fmax(H->nopt.atol, 0.05 * du_prev_abs * H->nopt.atol / H->nopt.utol);
    }
    s = bcs_mech_solve(H->M, H->q, H->rhot, H->ct, H->ut, &nk, &ms, &e);
    H->t_mech += bcs_wtime() - tw0;
    H->t_mass += ms.t_assemble;
    H->t_mfac += ms.t_factor;
    si->newton += ms.iterations;
    si->factorizations += ms.factorizations;
    if (s) {
      snprintf(si->why, sizeof si->why, "mechanics at iteration %d: %s", k, e.msg);
      return mech_reason(&e);
    }
    if (!all_finite(H->ut, 3 * N)) {
      snprintf(si->why, sizeof si->why, "non-finite displacement at iteration %d", k);
      return BCS_CUT_NAN;
    }
    /* 3. the local update at the equilibrium C (starts at the mechanics' last result) */
    if (bcs_mech_qp_C(H->M, H->ut, H->C, &e)) {
      snprintf(si->why, sizeof si->why, "C at iteration %d: %s", k, e.msg);
      return mech_reason(&e);
    }
    for (int i = 0; i < 16; i++) H->lu_bad[i] = -1;
    lu_ctx L = {H, dt, k > 1 ? LAZY_FRAC * H->tol.stagger_tol : 0.0};
    H->lu_evals += (double)nq;
    double tw = bcs_wtime();
    parfor(H->nthreads, nq, lu_range, &L);
    H->t_local += bcs_wtime() - tw;
    int64_t bad = -1;
    int bt = -1;
    for (int i = 0; i < 16; i++)
      if (H->lu_bad[i] >= 0 && (bad < 0 || H->lu_bad[i] < bad)) {
        bad = H->lu_bad[i];
        bt = i;
      }
    if (bad >= 0) {
      snprintf(si->why, sizeof si->why, "local update at element %lld (region %d), iteration %d: %s",
               (long long)(bad / H->nqp), H->m->region[bad / H->nqp], k, H->lu_err[bt].msg);
      return BCS_CUT_LOCAL;
    }
    freeze_cycling(H, k);
    double dq[3];
    q_change(H, H->qt, H->qk, dq);
    memcpy(H->qk, H->qt, (size_t)nq * sizeof(bcs_ipstate));
    du_prev_abs = vmaxdiff(H->ut, H->uk, 3 * N);
    double du = du_prev_abs / fmax(1.0, vmaxabs(H->ut, 3 * N));
    double drho = vmaxdiff(H->rhot, H->rhok, N) / rp;
    double dc = vmaxdiff(H->ct, H->ck, N) / cm;
    double ch = fmax(fmax(du, drho), fmax(dc, fmax(dq[0], fmax(dq[1], dq[2]))));
    if (H->o->verbose > 1 || getenv("BCS_STAGGER_LOG"))
      fprintf(stderr, "  stagger %d: du %.2e drho %.2e dc %.2e dphi %.2e dlp %.2e dkappa %.2e "
              "(newton %d, omega %.3g)\n", k, du, drho, dc, dq[0], dq[1], dq[2], ms.iterations,
              omega);
    if (!(ch == ch)) {
      snprintf(si->why, sizeof si->why, "non-finite stagger change at iteration %d", k);
      return BCS_CUT_NAN;
    }
    if (ch <= H->tol.stagger_tol) {
      converged = 1;
      break;
    }
    /* A stalled iteration: no progress over the last iterations.  Where the plastic flow is
     * saturated (beta = dt r/tau_lp >> 1 the condensed law is nearly perfectly plastic, so the
     * equilibrium is ill-conditioned along the flow) and at the few points whose local update
     * alternates between roots below the freeze threshold, the iterates keep moving by a small
     * fixed amount.  If that amount is within STALL_ACCEPT x the stagger tolerance (and so at
     * least 10x below the step's error tolerance), the step is accepted: its state is one of
     * the iterates, within that amount of the others.  Counted and the largest such change
     * recorded (solve.json "stagger_stalled_accepted", "stagger_stalled_max").  A larger
     * stall cuts the step. */
    hist[k % 4] = ch;
    if (k >= 6) {
      double best = fmin(hist[(k - 1) % 4], fmin(hist[(k - 2) % 4], hist[(k - 3) % 4]));
      if (ch > 0.5 * best) {
        if (ch <= STALL_ACCEPT * H->tol.stagger_tol &&
            ch <= 0.1 * H->tol.err_tol * H->tol_scale) {
          si->stalled = ch;
          converged = 1;
          break;
        }
        snprintf(si->why, sizeof si->why, "staggered coupling stalled: change %.2e at iteration "
                 "%d, best of the three before %.2e", ch, k, best);
        return BCS_CUT_STAGGER;
      }
    }
    /* Aitken dynamic relaxation of the fixed point u -> u~ (Irons-Tuck / Kuettler-Wall):
     * r_k = u~_k - u_k, omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2,
     * next input u_k + omega_k r_k.  It removes the slowest mode of the coupling (the fibre
     * rotation / dispersion feedback through the mechanics can contract by only ~0.99 per
     * iteration at large steps).  omega is bounded to [0.1, 10]; the accepted state is always
     * an unrelaxed mechanical equilibrium u~ with the point state computed from its input. */
    double *r = H->ut; /* becomes the next input below */
    double num = 0, den = 0;
    for (int64_t i = 0; i < 3 * N; i++) {
      double ri = r[i] - H->uk[i];
      if (k > 1) {
        double d = ri - H->ur[i];
        num += H->ur[i] * d;
        den += d * d;
      }
      H->ur[i] = ri;
    }
    /* the first relaxation starts from the factor the previous step ended with (the slow
     * mode of the coupling changes little from step to step), at most 1 */
    if (k > 1 && den > 0) omega = fmin(10.0, fmax(0.1, -omega * num / den));
    else omega = k == 1 && H->omega_last > 0 ? fmin(1.0, fmax(0.1, H->omega_last)) : 1.0;
    si->omega = omega;
    for (int64_t i = 0; i < 3 * N; i++) H->ut[i] = H->uk[i] + omega * H->ur[i];
  }
  if (!converged) {
    snprintf(si->why, sizeof si->why, "staggered coupling not converged in %d iterations",
             H->tol.stagger_max);
    return BCS_CUT_STAGGER;
  }
  {
    /* the accepted u (the last iterate's unrelaxed u~, an equilibrium of q_n) is made an
     * equilibrium of the converged point states q_{n+1} (and that iterate's rho, c) to the
     * full mechanics tolerance.  Unconditional: skipping it when the last solve was already
     * at full tolerance left u_{n+1} an equilibrium of q_n, so the next step started from
     * the residual of a whole step's plastic change whatever its dt (20 % CBVP skin case:
     * ~1.5 N at dt = 0.03 h near 405 h, where that run ended with dt < 1e-3 h; with this
     * solve it ends near 366 h instead, where the model's compressed tissue collapses: see
     * tests/test_hard_patient.c). */
    bcs_newton_stats ms;
    memset(&ms, 0, sizeof ms);
    double tw0 = bcs_wtime();
    int s = bcs_mech_solve(H->M, H->qk, H->rhot, H->ct, H->ut, &H->nopt, &ms, &e);
    H->t_mech += bcs_wtime() - tw0;
    si->newton += ms.iterations;
    si->factorizations += ms.factorizations;
    if (s) {
      snprintf(si->why, sizeof si->why, "mechanics (final solve): %s", e.msg);
      return mech_reason(&e);
    }
  }
  /* admissibility */
  for (int64_t i = 0; i < nq; i++) {
    const bcs_ipstate *qi = &H->qt[i];
    if (!isfinite(qi->phi) || !isfinite(qi->kappa) || !isfinite(qi->lp[0]) ||
        !isfinite(qi->lp[1]) || !isfinite(qi->lp[2])) {
      snprintf(si->why, sizeof si->why, "non-finite internal variable at element %lld",
               (long long)(i / H->nqp));
      return BCS_CUT_NAN;
    }
    if (qi->phi < 0) {
      snprintf(si->why, sizeof si->why, "phi = %.3g < 0 at element %lld", qi->phi,
               (long long)(i / H->nqp));
      return BCS_CUT_NEGATIVE;
    }
  }
  /* change bounds */
  double ch[5], dq[3];
  ch[0] = vmaxdiff(H->rhot, H->rho, N) / rp;
  ch[1] = vmaxdiff(H->ct, H->c, N) / cm;
  q_change(H, H->qt, H->q, dq);
  ch[2] = dq[0];
  ch[3] = dq[1];
  ch[4] = dq[2];
  static const char *fname[5] = {"rho/rho_phys", "c/c_max", "phi", "lp", "kappa"};
  double ts = H->tol_scale;
  si->bound = 0;
  int worst = 0;
  for (int f = 0; f < 5; f++) {
    double b = ch[f] / (H->tol.bound[f] * ts);
    if (b > si->bound) {
      si->bound = b;
      worst = f;
    }
  }
  si->bound_field = fname[worst];
  if (si->bound > 1.0) {
    snprintf(si->why, sizeof si->why, "change of %s = %.3g above its bound %.3g", fname[worst],
             ch[worst], H->tol.bound[worst] * ts);
    return BCS_CUT_BOUND;
  }
  /* error estimate against the linear predictor */
  if (H->have_prev) {
    double a = dt / H->dt_prev, fe = dt / (dt + H->dt_prev);
    double est[6] = {0, 0, 0, 0, 0, 0};
    for (int64_t i = 0; i < N; i++) {
      double pr = H->rho[i] + a * (H->rho[i] - H->rho1[i]);
      double pc = H->c[i] + a * (H->c[i] - H->c1[i]);
      est[0] = fmax(est[0], fabs(H->rhot[i] - pr) / rp);
      est[1] = fmax(est[1], fabs(H->ct[i] - pc) / cm);
    }
    for (int64_t i = 0; i < nq; i++) {
      const bcs_ipstate *x = &H->qt[i], *x0 = &H->q[i], *x1 = &H->q1[i];
      est[2] = fmax(est[2], fabs(x->phi - (x0->phi + a * (x0->phi - x1->phi))));
      for (int j = 0; j < 3; j++)
        est[3] = fmax(est[3], fabs(x->lp[j] - (x0->lp[j] + a * (x0->lp[j] - x1->lp[j]))));
      est[4] = fmax(est[4], fabs(x->kappa - (x0->kappa + a * (x0->kappa - x1->kappa))));
    }
    if (H->has_cavity) {
      double v = bcs_mech_volume(H->M, H->ut, BCS_REGION_CAVITY) / H->V0_cav;
      est[5] = fabs(v - (H->Vc + a * (H->Vc - H->Vc1)));
    }
    static const char *ename[6] = {"rho/rho_phys", "c/c_max", "phi", "lp", "kappa", "V/V0"};
    int we = 0;
    for (int f = 0; f < 6; f++) {
      double v = fe * est[f] / (H->tol.err_tol * ts);
      if (v > si->err) {
        si->err = v;
        we = f;
      }
    }
    si->err_field = ename[we];
    if (si->err > 1.0) {
      snprintf(si->why, sizeof si->why, "estimated error of %s %.3g above tolerance %.3g",
               ename[we], si->err * H->tol.err_tol * ts, H->tol.err_tol * ts);
      return BCS_CUT_ERROR;
    }
  }
  return -1;
}

/* ------------------------------------------------------------------ setup */

static int64_t nearest_node(const bcs_mesh *m, const double x[3]) {
  int64_t best = 0;
  double bd = INFINITY;
  for (int64_t a = 0; a < m->nnodes; a++) {
    double d = 0;
    for (int i = 0; i < 3; i++) d += (m->x[3 * a + i] - x[i]) * (m->x[3 * a + i] - x[i]);
    if (d < bd) {
      bd = d;
      best = a;
    }
  }
  return best;
}

/* Element containing x (straight-sided barycentric test), else the nearest centroid. */
static int64_t containing_element(const bcs_mesh *m, const double x[3]) {
  int64_t best = 0;
  double bd = INFINITY;
  for (int64_t k = 0; k < m->nelem; k++) {
    const int64_t *cn = m->cells + k * m->npe;
    double P[4][3], cen[3] = {0, 0, 0};
    for (int a = 0; a < 4; a++)
      for (int i = 0; i < 3; i++) {
        P[a][i] = m->x[3 * cn[a] + i];
        cen[i] += 0.25 * P[a][i];
      }
    double J[3][3], r[3];
    for (int i = 0; i < 3; i++) {
      for (int j = 0; j < 3; j++) J[i][j] = P[j + 1][i] - P[0][i];
      r[i] = x[i] - P[0][i];
    }
    double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
                 J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
                 J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
    if (fabs(det) > 0) {
      double L[3];
      for (int c = 0; c < 3; c++) { /* Cramer */
        double A[3][3];
        memcpy(A, J, sizeof A);
        for (int i = 0; i < 3; i++) A[i][c] = r[i];
        L[c] = (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
                A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0])) /
               det;
      }
      double L0 = 1 - L[0] - L[1] - L[2];
      if (L0 >= -1e-12 && L[0] >= -1e-12 && L[1] >= -1e-12 && L[2] >= -1e-12) return k;
    }
    double d = 0;
    for (int i = 0; i < 3; i++) d += (cen[i] - x[i]) * (cen[i] - x[i]);
    if (d < bd) {
      bd = d;
      best = k;
    }
  }
  return best;
}

static void set_initial(hctx *H) {
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  for (int64_t k = 0; k < H->E; k++) {
    int cav = H->m->region[k] == BCS_REGION_CAVITY;
    for (int g = 0; g < H->nqp; g++) {
      bcs_ipstate *q = &H->q[k * H->nqp + g];
      if (cav) bcs_ipstate_cavity(&H->par[BCS_REGION_CAVITY - 1], q);
      else bcs_ipstate_healthy(q);
    }
  }
  const double rw = H->par[0].rho_wound;
  for (int64_t a = 0; a < H->N; a++) {
    H->rho[a] = H->cav_node[a] ? rw : rp;
    H->c[a] = H->cav_node[a] ? cm : 0.0;
  }
  /* the Dirichlet values of the clamp (rho = rho_phys, c = 0) win over the cavity state, so
   * that the initial fields are consistent with the boundary conditions */
  const bcs_mesh *m = H->m;
  for (int64_t t = 0; t < m->ntri; t++) {
    if (m->tri_tag[t] != BCS_FACE_CLAMP) continue;
    for (int i = 0; i < m->tri_npe; i++) {
      int64_t a = m->tris[(int64_t)m->tri_npe * t + i];
      H->rho[a] = rp;
      H->c[a] = 0.0;
    }
  }
  memset(H->u, 0, (size_t)(3 * H->N) * sizeof(double));
}

/* Equilibrium for (qs, rho, c) from u (in/out).  If Newton fails from the initial guess, the
 * active stress (linear in rho) is ramped up in increments (continuation). */
static int equilibrium(hctx *H, const bcs_ipstate *qs, const double *rho, const double *c,
                       double *u, int *newton, bcs_err *e) {
  bcs_newton_stats ms;
  memset(&ms, 0, sizeof ms);
  double *u0 = malloc((size_t)(3 * H->N) * sizeof(double));
  double *rs = malloc((size_t)H->N * sizeof(double));
  if (!u0 || !rs) {
    free(u0);
    free(rs);
    return bcs_fail(e, BCS_ENOMEM, "out of memory in the equilibrium solve");
  }
  memcpy(u0, u, (size_t)(3 * H->N) * sizeof(double));
  int s = bcs_mech_solve(H->M, qs, rho, c, u, &H->nopt, &ms, e);
  *newton += ms.iterations;
  H->factorizations += ms.factorizations;
  for (int nr = 4; s && nr <= 64; nr *= 2) {
    if (H->o->verbose)
      fprintf(stderr, "bcsplan solve: equilibrium failed (%s); ramping the active stress in %d "
              "increments\n", e->msg, nr);
    memcpy(u, u0, (size_t)(3 * H->N) * sizeof(double));
    s = 0;
    for (int j = 1; j <= nr && !s; j++) {
      for (int64_t a = 0; a < H->N; a++) rs[a] = rho[a] * (double)j / nr;
      s = bcs_mech_solve(H->M, qs, rs, c, u, &H->nopt, &ms, e);
      *newton += ms.iterations;
      H->factorizations += ms.factorizations;
    }
  }
  free(u0);
  free(rs);
  return s;
}

static void hctx_free(hctx *H) {
  void *ptrs[] = {H->u,      H->rho,    H->c,      H->q,     H->u1,    H->rho1,  H->c1,
                  H->q1,     H->ut,     H->rhot,   H->ct,    H->qt,    H->uk,    H->rhok,
                  H->ck,     H->qk,     H->C,      H->phi_qp, H->Je_qp, H->Je_nod, H->rho_qp,
                  H->c_qp,   H->ephi,   H->ekap,   H->eJp,   H->eJe,   H->ea0,   H->cav_node,
                  H->curves, H->wall_elem, H->lu_chg, H->lu_frozen, H->C_lu, H->rho_lu, H->c_lu, H->ur};
  for (size_t i = 0; i < sizeof ptrs / sizeof ptrs[0]; i++) free(ptrs[i]);
  if (H->R) bcs_results_destroy(H->R);
  if (H->M) bcs_mech_destroy(H->M);
  if (H->T) bcs_transport_destroy(H->T);
}

/* Next time the step must land on exactly: save times, calibration targets, until. */
static double next_target(const hctx *H) {
  double t = H->t, eps = 1e-9 * fmax(1.0, t);
  double nt = H->until;
  double se = H->save_every;
  double ks = floor((t + eps) / se) + 1;
  if (ks * se < nt) nt = ks * se;
  static const double targets[] = {168.0, 384.0, 672.0};
  for (int i = 0; i < 3; i++)
    if (targets[i] > t + eps && targets[i] < nt) nt = targets[i];
  return nt;
}

static int is_save_time(const hctx *H, double t) {
  double se = H->save_every;
  double r = t / se;
  if (fabs(r - floor(r + 0.5)) < 1e-9) return 1;
  if (fabs(t - 384.0) < 1e-9 || fabs(t - H->until) < 1e-9) return 1;
  return 0;
}

/* ------------------------------------------------------------------ main loop */

int bcs_healing_run(const char *dir, const bcs_mesh *m, const bcs_patient *p,
                    const bcs_solve_opts *o, bcs_err *e) {
  hctx HH;
  hctx *H = &HH;
  memset(H, 0, sizeof *H);
  H->dir = dir;
  H->m = m;
  H->p = p;
  H->o = o;
  H->wall0 = bcs_wtime();
  openblas_set_num_threads(1);
  const char *fid = o->fidelity && *o->fidelity ? o->fidelity : p->fidelity;
  snprintf(H->fidelity, sizeof H->fidelity, "%s", fid && *fid ? fid : "standard");
  BCS_TRY(bcs_healing_tols_for(H->fidelity, &H->tol, e));
  H->until = o->until_h > 0 ? o->until_h : (p->until_h > 0 ? p->until_h : 2688.0);
  H->max_dt = o->max_dt_h > 0 ? o->max_dt_h : p->max_dt_h;
  H->save_every = o->save_every_h > 0 ? o->save_every_h : 168.0;
  long nc = sysconf(_SC_NPROCESSORS_ONLN);
  H->nthreads = o->nthreads > 0 ? o->nthreads : (nc > 0 ? (int)nc : 1);
  if (H->nthreads > 16) H->nthreads = 16;
  H->ck_every = CK_BOUNDARY;
  H->tol_scale = o->tol_scale > 0 ? o->tol_scale : 1.0;
  const char *tse = getenv("BCS_TOL_SCALE"); /* refinement studies through the CLI */
  if (tse && atof(tse) > 0) H->tol_scale *= atof(tse);
  int stop_after = o->stop_after_steps;
  const char *env = getenv("BCS_STOP_AFTER_STEPS");
  if (stop_after <= 0 && env && *env) stop_after = atoi(env);

  /* parameters */
  bcs_params base;
  if (o->params) {
    base = *o->params;
  } else { /* bcs_solver_run always passes the run's set; direct callers get the default */
    BCS_TRY(bcs_params_named(BCS_PARAMS_DEFAULT, &base, e));
    if (p->k0_MPa > 0 && p->k1_MPa > 0) base.k0 = p->k0_MPa, base.k1 = p->k1_MPa;
  }
  for (int r = 0; r < 3; r++) H->par[r] = base;
  /* Per-region moduli from the stiffness-map stage (DIR/stiffness.json) when it ran; the
   * test hook o->params (params_name NULL) takes precedence. */
  int rc = BCS_OK;
  if (!o->params || o->params_name) {
    double k0[3], k1[3];
    int found = 0;
    rc = bcs_stiffness_read(dir, k0, k1, &found, e);
    if (rc) goto done;
    for (int r = 0; found && r < 3; r++) {
      H->par[r].k0 = k0[r];
      H->par[r].k1 = k1[r];
    }
  }

  rc = bcs_mech_create(&H->M, m, H->par, H->nthreads, e);
  if (rc) goto done;
  /* Tet4 F-bar patches (see BCS_FBAR_DEFAULT).  With them on, bcs_mech_qp_C returns Cbar, the
   * C the material sees, and the whole loop uses it: the local update (its internal variables
   * belong to the stress law, so they must evolve with the same C), Je = J/Jp for H (the
   * elastic volume change the stress sees) and C^-1 in the transport (the smoothed patch
   * volume ratio instead of the per-element det F, which F-bar leaves unconstrained and
   * noisy).  Volumes (cavity/breast fractions) are integrals of the true det F
   * (bcs_mech_volume), i.e. the actual deformed mesh volume. */
  H->fbar = 0;
  if (m->order == 1) {
    int want = o->fbar;
    const char *fe = getenv("BCS_FBAR"); /* benchmarks through the CLI */
    if (want < 0 && fe && *fe) want = atoi(fe) != 0;
    if (want < 0) want = BCS_FBAR_DEFAULT;
    H->fbar = want != 0;
    rc = bcs_mech_set_fbar(H->M, H->fbar, e);
    if (rc) goto done;
  }
  rc = bcs_transport_create(&H->T, m, &H->par[0], e);
  if (rc) goto done;
  bcs_newton_opts_default(&H->nopt);
  /* Modified Newton: the mechanics factor is kept across Newton iterations, stagger
   * iterations and steps, and refreshed when convergence slows (bcs_mech.h).  It is dropped
   * deterministically at every checkpoint boundary (steps % checkpoint_every == 0), the only
   * places a checkpoint can be written, so that a resumed run repeats the same solves. */
  H->nopt.reuse_factor = 1;
  /* Mechanics tolerances: inside a step the first residual of a stagger iteration is already
   * small, so the relative test alone would ask for ever tighter absolute accuracy.  Absolute
   * residual atol (N) and update utol (mm) per fidelity keep the displacement error (~ res /
   * stiffness, stiffness ~ E h ~ 0.1 N/mm) two orders below the stagger tolerance on u. */
  H->nopt.atol = H->tol.mech_atol;
  H->nopt.utol = H->tol.mech_utol;
  H->nopt.verbose = o->verbose > 2;
  H->nqp = bcs_mech_nqp(H->M);
  if (H->nqp != bcs_transport_nqp(H->T)) {
    rc = bcs_fail(e, BCS_ESTATE, "mechanics (%d) and transport (%d) use different integration "
                  "points", H->nqp, bcs_transport_nqp(H->T));
    goto done;
  }
  H->N = m->nnodes;
  H->E = m->nelem;
  H->nq = H->E * H->nqp;
  H->qw = bcs_mech_qp_w(H->M);
  {
    int bad = 0;
    size_t N = (size_t)H->N, nq = (size_t)H->nq, E = (size_t)H->E;
    H->u = xcalloc(3 * N, sizeof(double), &bad);
    H->u1 = xcalloc(3 * N, sizeof(double), &bad);
    H->ut = xcalloc(3 * N, sizeof(double), &bad);
    H->uk = xcalloc(3 * N, sizeof(double), &bad);
    H->rho = xcalloc(N, sizeof(double), &bad);
    H->rho1 = xcalloc(N, sizeof(double), &bad);
    H->rhot = xcalloc(N, sizeof(double), &bad);
    H->rhok = xcalloc(N, sizeof(double), &bad);
    H->c = xcalloc(N, sizeof(double), &bad);
    H->c1 = xcalloc(N, sizeof(double), &bad);
    H->ct = xcalloc(N, sizeof(double), &bad);
    H->ck = xcalloc(N, sizeof(double), &bad);
    H->Je_nod = xcalloc(N, sizeof(double), &bad);
    H->q = xcalloc(nq, sizeof(bcs_ipstate), &bad);
    H->q1 = xcalloc(nq, sizeof(bcs_ipstate), &bad);
    H->qt = xcalloc(nq, sizeof(bcs_ipstate), &bad);
    H->qk = xcalloc(nq, sizeof(bcs_ipstate), &bad);
    H->lu_chg = xcalloc(nq, sizeof(double), &bad);
    H->lu_frozen = xcalloc(nq, 1, &bad);
    H->wall_elem = xcalloc(E, 1, &bad);
    H->C = xcalloc(9 * nq, sizeof(double), &bad);
    H->ur = xcalloc(3 * N, sizeof(double), &bad);
    H->C_lu = xcalloc(9 * nq, sizeof(double), &bad);
    H->rho_lu = xcalloc(nq, sizeof(double), &bad);
    H->c_lu = xcalloc(nq, sizeof(double), &bad);
    H->phi_qp = xcalloc(nq, sizeof(double), &bad);
    H->Je_qp = xcalloc(nq, sizeof(double), &bad);
    H->rho_qp = xcalloc(nq, sizeof(double), &bad);
    H->c_qp = xcalloc(nq, sizeof(double), &bad);
    H->ephi = xcalloc(E, sizeof(double), &bad);
    H->ekap = xcalloc(E, sizeof(double), &bad);
    H->eJp = xcalloc(E, sizeof(double), &bad);
    H->eJe = xcalloc(E, sizeof(double), &bad);
    H->ea0 = xcalloc(3 * E, sizeof(double), &bad);
    if (bad) {
      rc = bcs_fail(e, BCS_ENOMEM, "out of memory for the fields of %lld nodes, %lld elements",
                    (long long)H->N, (long long)H->E);
      goto done;
    }
  }
  rc = bcs_mesh_node_in_region(m, BCS_REGION_CAVITY, &H->cav_node, e);
  if (rc) goto done;
  for (int64_t k = 0; k < H->E; k++)
    if (m->region[k] == BCS_REGION_CAVITY) H->has_cavity = 1;
  {
    /* wall elements: three corner nodes on the cavity surface (a face on it) */
    unsigned char *on = calloc((size_t)H->N, 1);
    if (!on) {
      rc = bcs_fail(e, BCS_ENOMEM, "out of memory for the cavity-wall flags");
      goto done;
    }
    for (int64_t t = 0; t < m->ntri; t++)
      if (m->tri_tag[t] == BCS_FACE_CAVITY)
        for (int i = 0; i < 3; i++) on[m->tris[(int64_t)m->tri_npe * t + i]] = 1;
    for (int64_t k = 0; k < H->E; k++) {
      int n = 0;
      for (int i = 0; i < 4; i++) n += on[m->cells[(int64_t)m->npe * k + i]];
      H->wall_elem[k] = n >= 3 && m->region[k] != BCS_REGION_CHEST;
    }
    free(on);
  }
  H->centre_node = nearest_node(m, p->centre_mm);
  H->centre_elem = containing_element(m, p->centre_mm);
  H->V0_cav = H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) : 0;
  H->V0_breast = bcs_mech_volume(H->M, H->u, BCS_REGION_BREAST) + H->V0_cav;
  H->rho_peak = -INFINITY;
  H->rho_peak_t = 0;

  rc = bcs_results_create(&H->R, dir, m, e);
  if (rc) goto done;

  if (o->resume) {
    rc = checkpoint_io(H, 0, e);
    if (rc) goto done;
    H->t_session0 = H->t;
    if (o->progress || o->verbose)
      fprintf(stderr, "bcsplan solve: resuming from t = %.4g h (%.0f steps)\n", H->t, H->steps);
  } else {
    set_initial(H);
    int newton = 0;
    /* intact breast: every element healthy, rho = rho_phys, c = 0 everywhere */
    if (H->has_cavity) {
      for (int64_t i = 0; i < H->nq; i++) bcs_ipstate_healthy(&H->qt[i]);
      for (int64_t a = 0; a < H->N; a++) {
        H->rhot[a] = H->par[0].rho_phys;
        H->ct[a] = 0;
      }
      memset(H->ut, 0, (size_t)(3 * H->N) * sizeof(double));
      rc = equilibrium(H, H->qt, H->rhot, H->ct, H->ut, &newton, e);
      if (rc) {
        bcs_err_context(e, "intact-breast equilibrium (for the surface metrics)");
        goto done;
      }
      rc = bcs_results_write_intact(H->R, H->ut, e);
      if (rc) goto done;
    }
    /* t = 0+: equilibrium with the initial fields (the pre-stress contraction) */
    rc = equilibrium(H, H->q, H->rho, H->c, H->u, &newton, e);
    if (rc) {
      bcs_err_context(e, "t = 0+ equilibrium");
      goto done;
    }
    if (!H->has_cavity) {
      rc = bcs_results_write_intact(H->R, H->u, e);
      if (rc) goto done;
    }
    H->newton += newton;
    H->t = 0;
    H->dt = H->tol.dt0_h;
    H->Vc = H->Vc1 = H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) / H->V0_cav : 0;
    memcpy(H->u1, H->u, (size_t)(3 * H->N) * sizeof(double));
    memcpy(H->rho1, H->rho, (size_t)H->N * sizeof(double));
    memcpy(H->c1, H->c, (size_t)H->N * sizeof(double));
    memcpy(H->q1, H->q, (size_t)H->nq * sizeof(bcs_ipstate));
    curves_append(H, CURVES_HEADER);
    if (write_curve_row(H, 0.0, newton, 0)) {
      rc = bcs_fail(e, BCS_ENOMEM, "out of memory for curves");
      goto done;
    }
    rc = save_fields(H, e);
    if (rc) goto done;
  }
  H->last_ckpt_wall = bcs_wtime();
  H->last_ckpt_step = H->steps;

  /* ---- time loop ---- */
  double dt_user = H->max_dt > 0 ? H->max_dt : INFINITY;
  int steps_session = 0;
  while (H->t < H->until - 1e-9 * fmax(1.0, H->until)) {
    double dt_nat = fmin(fmin(H->dt, H->tol.dt_max_h), dt_user);
    double tgt = next_target(H);
    double dt = dt_nat;
    int clipped = 0;
    if (H->t + dt >= tgt - 1e-9 * tgt) {
      dt = tgt - H->t;
      clipped = 1;
    } else if (H->t + 1.5 * dt > tgt) {
      dt = 0.5 * (tgt - H->t);
      clipped = 1;
    }
    if (((long)H->steps % H->ck_every) == 0) bcs_mech_forget_factor(H->M);
    step_info si;
    int reason = try_step(H, dt, &si);
    H->newton += si.newton;
    H->stagger += si.stagger;
    H->factorizations += si.factorizations;
    H->tr_iters += si.transport_its;
    if (reason >= 0) {
      H->rejected += 1;
      H->cuts[reason] += 1;
      report_cut(H, dt, reason, si.why);
      double fac = 0.5;
      if (reason == BCS_CUT_ERROR) fac = fmin(0.5, fmax(0.1, 0.9 / sqrt(si.err)));
      if (reason == BCS_CUT_BOUND) fac = fmin(0.5, fmax(0.1, 0.9 / si.bound));
      H->dt = dt * fac;
      H->after_cut = 1;
      /* remember the step that failed: the next steps stay below it (see FAIL_MEMORY) */
      if (reason == BCS_CUT_ERROR || reason == BCS_CUT_STAGGER || reason == BCS_CUT_BOUND) {
        H->dt_failed = dt;
        H->failed_left = FAIL_MEMORY;
      }
      if (H->dt < H->tol.dt_min_h) {
        rc = bcs_fail(e, BCS_ENUM, "the time step fell below %g h at t = %.6g h (last cut: %s: "
                      "%s); the run stops here with status partial", H->tol.dt_min_h, H->t,
                      bcs_cut_reason_name(reason), si.why);
        goto partial;
      }
      continue;
    }
    /* accept (clamp the solver-noise negatives, see NEG_TOL) */
    for (int64_t a = 0; a < H->N; a++) {
      if (H->rhot[a] < 0) {
        H->clamped_max = fmax(H->clamped_max, -H->rhot[a] / H->par[0].rho_phys);
        H->rhot[a] = 0;
      }
      if (H->ct[a] < 0) {
        H->clamped_max = fmax(H->clamped_max, -H->ct[a] / H->par[0].c_max);
        H->ct[a] = 0;
      }
    }
    double Vt = H->has_cavity ? bcs_mech_volume(H->M, H->ut, BCS_REGION_CAVITY) / H->V0_cav : 0;
    double *sw;
    bcs_ipstate *qs;
#define ROT3(a, b, c) (sw = a, a = b, b = c, c = sw)
    /* n1 <- n, n <- trial, trial buffer <- old n1 */
    ROT3(H->u1, H->u, H->ut);
    ROT3(H->rho1, H->rho, H->rhot);
    ROT3(H->c1, H->c, H->ct);
#undef ROT3
    qs = H->q1;
    H->q1 = H->q;
    H->q = H->qt;
    H->qt = qs;
    H->Vc1 = H->Vc;
    H->Vc = Vt;
    H->t = clipped && fabs(H->t + dt - tgt) < 1e-9 * fmax(1.0, tgt) ? tgt : H->t + dt;
    H->dt_prev = dt;
    H->have_prev = 1;
    H->steps += 1;
    steps_session++;
    H->last_stagger = si.stagger;
    H->last_newton = si.newton;
    H->last_err = si.err;
    if (si.omega > 0) H->omega_last = si.omega;
    if (si.stalled > 0) {
      H->stalled_n += 1;
      H->stalled_max = fmax(H->stalled_max, si.stalled);
    }
    /* next step size */
    double fac = 2.0;
    if (si.err > 0) fac = fmin(fac, 0.9 / sqrt(si.err));
    if (si.bound > 0) fac = fmin(fac, 0.9 / si.bound);
    if (si.stagger > H->tol.stagger_max / 2) fac = fmin(fac, 1.0);
    if (H->after_cut) fac = fmin(fac, 1.0);
    fac = fmax(fac, 0.2);
    H->after_cut = 0;
    double dnext = dt * fac;
    if (clipped && fac >= 1.0) dnext = fmax(dnext, dt_nat);
    if (H->failed_left > 0) {
      dnext = fmin(dnext, 0.9 * H->dt_failed);
      H->failed_left--;
    }
    H->dt = dnext;
    if (write_curve_row(H, dt, si.newton, si.stagger)) {
      rc = bcs_fail(e, BCS_ENOMEM, "out of memory for curves");
      goto done;
    }
    if (H->o->verbose)
      fprintf(stderr, "%sbcsplan solve: t = %.6g h dt = %.4g h stagger %d newton %d err %.2f (%s) "
              "bound %.2f (%s) V/V0 %.4f  [factorisations %d; wall %.1f s: local %.1f transport "
              "%.1f mechanics %.1f (assembly %.1f, factor %.1f)]\n",
              H->progress_shown ? "\r\033[K" : "", H->t, dt,
              si.stagger, si.newton, si.err, si.err_field ? si.err_field : "-", si.bound,
              si.bound_field ? si.bound_field : "-", H->Vc, si.factorizations,
              bcs_wtime() - H->wall0, H->t_local, H->t_transport, H->t_mech, H->t_mass, H->t_mfac);
    if (is_save_time(H, H->t)) {
      rc = save_fields(H, e);
      if (rc) goto done;
    }
    progress(H, 0);
    /* checkpoints (and forced stops) only at checkpoint boundaries, see reuse_factor */
    int boundary = ((long)H->steps % H->ck_every) == 0;
    int ck_due = boundary && ((o->checkpoint_every > 0 &&
                               H->steps - H->last_ckpt_step >= o->checkpoint_every) ||
                              (o->checkpoint_minutes > 0 &&
                               bcs_wtime() - H->last_ckpt_wall > 60.0 * o->checkpoint_minutes));
    int stop_now = boundary && stop_after > 0 && steps_session >= stop_after;
    if (ck_due || stop_now) {
      rc = checkpoint_io(H, 1, e);
      if (rc) goto done;
      H->last_ckpt_wall = bcs_wtime();
      H->last_ckpt_step = H->steps;
    }
    if (stop_now) {
      if (H->progress_shown) fputc('\n', stderr);
      rc = bcs_fail(e, BCS_ESTATE, "stopped after %d steps at t = %.6g h as requested "
                    "(BCS_STOP_AFTER_STEPS); continue with `bcsplan solve --resume %s`",
                    steps_session, H->t, dir);
      goto done;
    }
  }
  progress(H, 1);
  /* complete */
  {
    char path[4200];
    rc = checkpoint_io(H, 1, e); /* lets a later --resume --until extend the run */
    if (rc) goto done;
    snprintf(path, sizeof path, "%s/curves.csv", dir);
    rc = bcs_write_text(path, H->curves, e);
    if (rc) goto done;
    rc = bcs_results_commit(H->R, e);
    if (rc) goto done;
    rc = write_solve_json(H, "complete", e);
  }
  goto done;

partial : {
  /* the run cannot go on: keep what was reached (status partial), report the failure */
  bcs_err e2;
  bcs_err_clear(&e2);
  char path[4200];
  progress(H, 1);
  snprintf(path, sizeof path, "%s/curves.csv", dir);
  if (!bcs_write_text(path, H->curves, &e2) && !bcs_results_commit(H->R, &e2))
    write_solve_json(H, "partial", &e2);
}

done:
  hctx_free(H);
  return rc;
}
