/* healing_step.c - one trial step t_n -> t_{n+1} of the coupled healing simulation
 * (hl_try_step, called by the time loop in healing.c).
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
 *      STALL_ACCEPT x the tolerance is accepted (stall_rule); both are counted in solve.json.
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
 * (Tried and measured, then removed: condensing the plastic stretches into the mechanics with
 * a closed-form lp(C) and its consistent tangent.  Fewer stagger iterations early, but where
 * the plastic flow saturates the condensed law is nearly perfectly plastic, the tangent nearly
 * singular, and the mechanics needed 50-75 Newton iterations per step: coarse 16 weeks slower
 * than this scheme.)  Env BCS_STAGGER_LOG=1 prints the changes of every stagger iteration.
 *
 * Time order (bcs_solve_opts.time_order, --time-order): 1 = backward Euler as above; 2 =
 * variable-step BDF2 for the transport and the point ODEs (bdf_setup), with its own error
 * estimate (check_error_bdf2).  Measured on the quick-p2 reference mesh, harbin2023, 672 h
 * (bench/time_convergence.sh): backward Euler's time error of V/V0 at 168 / 384 / 672 h is
 * -1.4 / -1.2 / -1.0 points at the standard time tolerance (147 steps) and -1.1 / -0.8 / -0.6
 * at the fine one (289 steps), because it is first order and the per-step estimate does not
 * see the accumulated lag of the growth phase; BDF2 at the standard tolerance: -0.1 / +0.5 /
 * -0.3 (127 steps).  Fixed 8 h steps: backward Euler -1.2 / -0.7 / -1.2, BDF2 -0.1 / +0.9 /
 * -0.4 (what remains first order in BDF2 is the frame and the u-q splitting).
 *
 * Time-step control: a step is REJECTED and retried with a smaller dt (x0.5, or less when
 * the error estimate asks for it) when any sub-solve fails, the stagger does not converge,
 * a value is non-finite, an element inverts, rho/c/phi turn negative, a change per step
 * exceeds its bound (tols.bound), or the error estimate exceeds the tolerance.  The error
 * estimate of backward Euler is the distance to the linear predictor through the two last
 * accepted states, est = dt/(dt + dt_prev) |x_{n+1} - x_pred| (the leading truncation-error
 * term, Hairer-Wanner style), taken over rho/rho_phys, c/c_max, phi, lp, kappa (max norm) and
 * the cavity volume fraction.  A rejected step is retried, and the next dt chosen, by the time
 * loop (healing.c).  No unconverged step is ever accepted.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "healing_internal.h"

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

/* ------------------------------------------------------------------ point-wise loops */

typedef struct {
  hctx *H;
  double dt;
  double lazy; /* 0 = evaluate every point, else the input-change threshold */
} lu_ctx;

/* The old point state of the step's backward-Euler equations: q_n, or q* for BDF2. */
#define QOLD(H, i) ((H)->bdf ? &(H)->qs[i] : &(H)->q[i])

static void lu_range(void *vc, int64_t lo, int64_t hi, int tid) {
  lu_ctx *L = vc;
  hctx *H = L->H;
  const double rs = 1.0 / H->par[0].rho_phys, cs = 1.0 / H->par[0].c_max;
  int64_t skipped = 0;
  for (int64_t i = lo; i < hi; i++) {
    int64_t k = i / H->nqp;
    int reg = H->m->region[k];
    if (H->lu_onepoint && reg != BCS_REGION_CHEST) {
      /* tet4: one evaluation per element (see hctx.lu_onepoint); the element's first point
       * computes and writes all four, whichever thread's range the others fall in */
      if (i % 4) continue;
      if (H->lu_frozen[i]) { /* cycling element, see freeze_cycling */
        for (int g = 0; g < 4; g++) H->qt[i + g] = H->qk[i + g];
        continue;
      }
      double rm = 0.25 * (H->rho_qp[i] + H->rho_qp[i + 1] + H->rho_qp[i + 2] + H->rho_qp[i + 3]);
      double cm = 0.25 * (H->c_qp[i] + H->c_qp[i + 1] + H->c_qp[i + 2] + H->c_qp[i + 3]);
      const bcs_params *par = &H->par[reg >= 1 && reg <= 3 ? reg - 1 : 0];
      bcs_err e;
      bcs_err_clear(&e);
      int s = bcs_local_update_bdf(par, H->dte, L->dt, rm, cm, H->C + 9 * i, QOLD(H, i),
                                   &H->qk[i], &H->qt[i], NULL, &e);
      for (int g = 1; g < 4; g++) H->qt[i + g] = H->qt[i];
      if (s && H->lu_bad[tid] < 0) {
        H->lu_bad[tid] = i;
        H->lu_err[tid] = e;
      }
      continue;
    }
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
    int s = bcs_local_update_bdf(par, H->dte, L->dt, H->rho_qp[i], H->c_qp[i], H->C + 9 * i,
                                 QOLD(H, i), &H->qk[i], &H->qt[i], NULL, &e);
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

int hl_compute_kin(hctx *H, const bcs_ipstate *qs) {
  kin_ctx K = {H, qs, 0};
  bcs_parfor(H->nthreads, H->nq, kin_range, &K);
  return all_finite(H->Je_qp, H->nq) ? 0 : -1;
}

/* ------------------------------------------------------------------ one step */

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

/* The predictor: u linearly extrapolated from the two last accepted states, rho, c, q from
 * t_n; no point frozen yet. */
static void hl_test_invert(hctx *H);

static void predictor(hctx *H, double dt) {
  const int64_t N = H->N, nq = H->nq;
  double r = H->have_prev ? dt / H->dt_prev : 0.0;
  for (int64_t i = 0; i < 3 * N; i++) H->ut[i] = H->u[i] + r * (H->u[i] - H->u1[i]);
  memcpy(H->rhot, H->rho, (size_t)N * sizeof(double));
  memcpy(H->ct, H->c, (size_t)N * sizeof(double));
  memcpy(H->qk, H->q, (size_t)nq * sizeof(bcs_ipstate));
  memset(H->lu_frozen, 0, (size_t)nq);
  if (H->test_invert_h >= 0 && H->t >= H->test_invert_h) hl_test_invert(H);
}

/* Test hook (env BCS_TEST_INVERT_AT_H, see init_options): the first vertex of the element at
 * the cavity centre is reflected through the plane of its other three vertices in the
 * predictor, so the element starts the step inverted (det F < 0).  The step then fails where
 * a real inversion would be caught (the mechanics assembly at the initial guess), is cut like
 * one, and at the smallest step ends the run as a numerical failure.  No physical case was
 * found that inverts an element: accepted states are equilibria with det F > 0 everywhere,
 * the Newton line search never accepts det F <= 0, and the collapses tried (p_rho_c 0.15-0.3,
 * tests/test_reliability.c) lose equilibrium (the mechanics Newton fails) while the smallest
 * element volume ratio is still 0.07-0.13. */
static void hl_test_invert(hctx *H) {
  const bcs_mesh *m = H->m;
  int64_t k = H->centre_elem >= 0 ? H->centre_elem : 0;
  int64_t a[4];
  double x[4][3];
  for (int i = 0; i < 4; i++) {
    a[i] = m->cells[(int64_t)m->npe * k + i];
    for (int j = 0; j < 3; j++) x[i][j] = m->x[3 * a[i] + j] + H->ut[3 * a[i] + j];
  }
  double e1[3], e2[3], nv[3];
  for (int j = 0; j < 3; j++) e1[j] = x[2][j] - x[1][j], e2[j] = x[3][j] - x[1][j];
  nv[0] = e1[1] * e2[2] - e1[2] * e2[1];
  nv[1] = e1[2] * e2[0] - e1[0] * e2[2];
  nv[2] = e1[0] * e2[1] - e1[1] * e2[0];
  double nn = sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]), d = 0;
  for (int j = 0; j < 3; j++) nv[j] /= nn, d += (x[0][j] - x[1][j]) * nv[j];
  for (int j = 0; j < 3; j++) H->ut[3 * a[0] + j] -= 2.0 * d * nv[j];
}

/* Stagger iteration k, step 1: rho, c at t_{n+1} (over the step H->dte from the old values,
 * see bdf_setup).  Returns -1, or the cut reason. */
static int transport_solve(hctx *H, int k, step_info *si, bcs_err *e) {
  const int64_t N = H->N;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  /* 1. transport with C(u^k), phi(q^k), Je(u^k, q^k) */
  if (bcs_mech_qp_C(H->M, H->ut, H->C, e)) {
    snprintf(si->why, sizeof si->why, "C at iteration %d: %s", k, e->msg);
    return mech_reason(e);
  }
  if (hl_compute_kin(H, H->qk)) {
    snprintf(si->why, sizeof si->why, "non-finite Je at iteration %d (inverted element?)", k);
    return BCS_CUT_INVERTED;
  }
  bcs_transport_qp_to_nodes(H->T, 1, H->Je_qp, 0, H->Je_nod);
  bcs_transport_stats ts;
  double tw0 = bcs_wtime();
  int s = bcs_transport_step(H->T, H->dte, H->bdf ? H->rhos : H->rho, H->bdf ? H->cs : H->c,
                             H->C, H->phi_qp, H->Je_nod, H->rhot, H->ct, &ts, e);
  si->transport_its += ts.iterations;
  H->t_transport += bcs_wtime() - tw0;
  if (s) {
    snprintf(si->why, sizeof si->why, "transport at iteration %d: %s", k, e->msg);
    return BCS_CUT_TRANSPORT;
  }
  if (!all_finite(H->rhot, N) || !all_finite(H->ct, N)) {
    snprintf(si->why, sizeof si->why, "non-finite rho or c at iteration %d", k);
    return BCS_CUT_NAN;
  }
  /* see NEG_TOL */
  if (ts.min_rho < -H->neg_tol * rp || ts.min_c < -H->neg_tol * cm) {
    int64_t worst = 0; /* the node of the largest scaled undershoot */
    for (int64_t a = 1; a < N; a++)
      if (fmin(H->rhot[a] / rp, H->ct[a] / cm) < fmin(H->rhot[worst] / rp, H->ct[worst] / cm))
        worst = a;
    char where[256];
    hl_node_where(H, worst, where, sizeof where);
    snprintf(si->why, sizeof si->why, "negative density beyond the clamp tolerance (%g of the "
             "physiological value): min rho = %.3g, min c = %.3g; worst at %s", H->neg_tol,
             ts.min_rho, ts.min_c, where);
    return BCS_CUT_NEGATIVE;
  }
  return -1;
}

/* Stagger iteration k, step 2 (du_prev_abs: |du|_inf of the iteration before).  Returns -1, or
 * the cut reason; *its = its Newton iterations. */
static int mechanics_solve(hctx *H, int k, double du_prev_abs, step_info *si, int *its,
                           bcs_err *e) {
  const int64_t N = H->N;
  /* 2. mechanics: equilibrium u^{k+1} with the point states of the last iterate and
   *    rho, c at t_{n+1} */
  bcs_transport_nodes_to_qp(H->T, H->rhot, 1, H->rho_qp);
  bcs_transport_nodes_to_qp(H->T, H->ct, 1, H->c_qp);
  bcs_newton_stats ms;
  memset(&ms, 0, sizeof ms);
  double tw0 = bcs_wtime();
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
  int s = bcs_mech_solve(H->M, H->q, H->rhot, H->ct, H->ut, &nk, &ms, e);
  H->t_mech += bcs_wtime() - tw0;
  H->t_mass += ms.t_assemble;
  H->t_mfac += ms.t_factor;
  si->newton += ms.iterations;
  si->factorizations += ms.factorizations;
  *its = ms.iterations;
  if (s) {
    snprintf(si->why, sizeof si->why, "mechanics at iteration %d: %s", k, e->msg);
    return mech_reason(e);
  }
  if (!all_finite(H->ut, 3 * N)) {
    snprintf(si->why, sizeof si->why, "non-finite displacement at iteration %d", k);
    return BCS_CUT_NAN;
  }
  return -1;
}

/* Stagger iteration k, step 3: the point states q^{k+1} into H->qt.  Returns -1, or the cut
 * reason. */
static int local_update(hctx *H, double dt, int k, step_info *si, bcs_err *e) {
  const int64_t nq = H->nq;
  /* 3. the local update at the equilibrium C (starts at the mechanics' last result) */
  if (bcs_mech_qp_C(H->M, H->ut, H->C, e)) {
    snprintf(si->why, sizeof si->why, "C at iteration %d: %s", k, e->msg);
    return mech_reason(e);
  }
  for (int i = 0; i < BCS_PARFOR_MAX_THREADS; i++) H->lu_bad[i] = -1;
  lu_ctx L = {H, dt, k > 1 ? LAZY_FRAC * H->tol.stagger_tol : 0.0};
  H->lu_evals += (double)nq;
  double tw = bcs_wtime();
  bcs_parfor(H->nthreads, nq, lu_range, &L);
  H->t_local += bcs_wtime() - tw;
  int64_t bad = -1;
  int bt = -1;
  for (int i = 0; i < BCS_PARFOR_MAX_THREADS; i++)
    if (H->lu_bad[i] >= 0 && (bad < 0 || H->lu_bad[i] < bad)) {
      bad = H->lu_bad[i];
      bt = i;
    }
  if (bad >= 0) {
    snprintf(si->why, sizeof si->why, "local update at element %lld (region %d), iteration %d: %s",
             (long long)(bad / H->nqp), H->m->region[bad / H->nqp], k, H->lu_err[bt].msg);
    return BCS_CUT_LOCAL;
  }
  return -1;
}

/* After the three solves of iteration k: freezes the cycling points, takes q^k <- q^{k+1} and
 * returns the scaled change of the iteration (the largest over u, rho, c, phi, lp, kappa);
 * *du_abs = |du|_inf for the next mechanics tolerance.  mech_its and omega are for the log. */
static double stagger_change(hctx *H, int k, int mech_its, double omega, double *du_abs) {
  const int64_t N = H->N, nq = H->nq;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  freeze_cycling(H, k);
  double dq[3];
  q_change(H, H->qt, H->qk, dq);
  memcpy(H->qk, H->qt, (size_t)nq * sizeof(bcs_ipstate));
  *du_abs = vmaxdiff(H->ut, H->uk, 3 * N);
  double du = *du_abs / fmax(1.0, vmaxabs(H->ut, 3 * N));
  double drho = vmaxdiff(H->rhot, H->rhok, N) / rp;
  double dc = vmaxdiff(H->ct, H->ck, N) / cm;
  double ch = fmax(fmax(du, drho), fmax(dc, fmax(dq[0], fmax(dq[1], dq[2]))));
  if (H->o->verbose > 1 || getenv("BCS_STAGGER_LOG"))
    fprintf(stderr, "  stagger %d: du %.2e drho %.2e dc %.2e dphi %.2e dlp %.2e dkappa %.2e "
            "(newton %d, omega %.3g)\n", k, du, drho, dc, dq[0], dq[1], dq[2], mech_its,
            omega);
  return ch;
}

/* A stalled iteration: no progress over the last iterations.  Where the plastic flow is
 * saturated (beta = dt r/tau_lp >> 1 the condensed law is nearly perfectly plastic, so the
 * equilibrium is ill-conditioned along the flow) and at the few points whose local update
 * alternates between roots below the freeze threshold, the iterates keep moving by a small
 * fixed amount.  If that amount is within STALL_ACCEPT x the stagger tolerance (and so at
 * least 10x below the step's error tolerance), the step is accepted: its state is one of
 * the iterates, within that amount of the others.  Counted and the largest such change
 * recorded (solve.json "stagger_stalled_accepted", "stagger_stalled_max").  A larger
 * stall cuts the step.
 * Returns -1 (iterate on; *accept = 1: accept the step as such a stall) or BCS_CUT_STAGGER. */
static int stall_rule(const hctx *H, double hist[4], int k, double ch, step_info *si,
                      int *accept) {
  hist[k % 4] = ch;
  if (k >= 6) {
    double best = fmin(hist[(k - 1) % 4], fmin(hist[(k - 2) % 4], hist[(k - 3) % 4]));
    if (ch > 0.5 * best) {
      if (ch <= STALL_ACCEPT * H->tol.stagger_tol &&
          ch <= 0.1 * H->tol.err_tol * H->tol_scale) {
        si->stalled = ch;
        *accept = 1;
        return -1;
      }
      snprintf(si->why, sizeof si->why, "staggered coupling stalled: change %.2e at iteration "
               "%d, best of the three before %.2e", ch, k, best);
      return BCS_CUT_STAGGER;
    }
  }
  return -1;
}

/* Aitken dynamic relaxation of the fixed point u -> u~ (Irons-Tuck / Kuettler-Wall):
 * r_k = u~_k - u_k, omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2,
 * next input u_k + omega_k r_k.  It removes the slowest mode of the coupling (the fibre
 * rotation / dispersion feedback through the mechanics can contract by only ~0.99 per
 * iteration at large steps).  omega is bounded to [0.1, 10]; the accepted state is always
 * an unrelaxed mechanical equilibrium u~ with the point state computed from its input.
 * The first relaxation starts from the factor the previous step ended with (the slow
 * mode of the coupling changes little from step to step), at most 1.
 * Relaxes H->ut in place and returns the new omega. */
static double aitken_relax(hctx *H, int k, double omega) {
  const int64_t N = H->N;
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
  if (k > 1 && den > 0) omega = fmin(10.0, fmax(0.1, -omega * num / den));
  else omega = k == 1 && H->omega_last > 0 ? fmin(1.0, fmax(0.1, H->omega_last)) : 1.0;
  for (int64_t i = 0; i < 3 * N; i++) H->ut[i] = H->uk[i] + omega * H->ur[i];
  return omega;
}

/* The accepted u (the last iterate's unrelaxed u~, an equilibrium of q_n) is made an
 * equilibrium of the converged point states q_{n+1} (and that iterate's rho, c) to the
 * full mechanics tolerance.  Unconditional: skipping it when the last solve was already
 * at full tolerance left u_{n+1} an equilibrium of q_n, so the next step started from
 * the residual of a whole step's plastic change whatever its dt (20 % CBVP skin case:
 * ~1.5 N at dt = 0.03 h near 405 h, where that run ended with dt < 1e-3 h; with this
 * solve it ends near 366 h instead, where the model's compressed tissue collapses: see
 * tests/test_hard_patient.c). */
static int final_solve(hctx *H, step_info *si, bcs_err *e) {
  bcs_newton_stats ms;
  memset(&ms, 0, sizeof ms);
  double tw0 = bcs_wtime();
  int s = bcs_mech_solve(H->M, H->qk, H->rhot, H->ct, H->ut, &H->nopt, &ms, e);
  H->t_mech += bcs_wtime() - tw0;
  si->newton += ms.iterations;
  si->factorizations += ms.factorizations;
  if (s) {
    snprintf(si->why, sizeof si->why, "mechanics (final solve): %s", e->msg);
    return mech_reason(e);
  }
  return -1;
}

/* Admissibility of the converged point states: finite, phi >= 0. */
static int check_admissible(const hctx *H, step_info *si) {
  const int64_t nq = H->nq;
  for (int64_t i = 0; i < nq; i++) {
    const bcs_ipstate *qi = &H->qt[i];
    if (!isfinite(qi->phi) || !isfinite(qi->kappa) || !isfinite(qi->lp[0]) ||
        !isfinite(qi->lp[1]) || !isfinite(qi->lp[2])) {
      snprintf(si->why, sizeof si->why, "non-finite internal variable at element %lld (region "
               "%s)", (long long)(i / H->nqp), hl_region_name(H, i / H->nqp));
      return BCS_CUT_NAN;
    }
    if (qi->phi < 0) {
      snprintf(si->why, sizeof si->why, "phi = %.3g < 0 at element %lld (region %s)", qi->phi,
               (long long)(i / H->nqp), hl_region_name(H, i / H->nqp));
      return BCS_CUT_NEGATIVE;
    }
  }
  return -1;
}

/* The change bounds per step (tols.bound x tol_scale); si->bound = the largest change / its
 * bound. */
static int check_bounds(const hctx *H, step_info *si) {
  const int64_t N = H->N;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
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
  return -1;
}

/* The error estimate against the linear predictor (two accepted states needed); si->err = the
 * largest estimate / its tolerance. */
/* The largest of fe * est[f] / tolerance over the six estimated quantities into si->err (and
 * its name); BCS_CUT_ERROR above 1, else -1. */
static int error_verdict(const hctx *H, double fe, const double est[6], step_info *si) {
  const double ts = H->tol_scale;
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
  return -1;
}

static int check_error_bdf2(const hctx *H, double dt, step_info *si);

static int check_error(const hctx *H, double dt, step_info *si) {
  if (H->bdf && H->have_prev2) return check_error_bdf2(H, dt, si);
  const int64_t N = H->N, nq = H->nq;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  double a = dt / H->dt_prev, fe = dt / (dt + H->dt_prev);
  double est[6] = {0, 0, 0, 0, 0, 0};
  si->err_order = 1;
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
  return error_verdict(H, fe, est, si);
}

/* BDF2 (time_order 2, from the second step on): with omega = dt/dt_prev the variable-step
 * formula x_{n+1} - a1 x_n + a2 x_{n-1} = b dt f(x_{n+1}), a1 = (1+omega)^2/(1+2 omega),
 * a2 = omega^2/(1+2 omega), b = (1+omega)/(1+2 omega), is backward Euler with the step b dt
 * from the old value x* = a1 x_n - a2 x_{n-1}.  So the transport and the local update run
 * unchanged on (x*, b dt): rho, c and the point variables phi, kappa, lp.  The exceptions:
 * x* is clipped to the variables' ranges (rho, c, phi >= 0; kappa in [0, 1/3]; lp >= 1e-3;
 * a clipped point is first order there), and the fibre frame keeps backward Euler (its
 * equation turns the frame of t_n; local_update passes it the step dt).  The mechanics has
 * no time derivative.  The u-q splitting of the stagger (header) stays first order. */
static void bdf_setup(hctx *H, double dt) {
  H->bdf = H->order == 2 && H->have_prev;
  H->dte = dt;
  if (!H->bdf) return;
  double w = dt / H->dt_prev, d = 1.0 + 2.0 * w;
  double a1 = (1.0 + w) * (1.0 + w) / d, a2 = w * w / d;
  H->dte = dt * (1.0 + w) / d;
  for (int64_t i = 0; i < H->N; i++) {
    H->rhos[i] = fmax(0.0, a1 * H->rho[i] - a2 * H->rho1[i]);
    H->cs[i] = fmax(0.0, a1 * H->c[i] - a2 * H->c1[i]);
  }
  for (int64_t i = 0; i < H->nq; i++) {
    const bcs_ipstate *x0 = &H->q[i], *x1 = &H->q1[i];
    bcs_ipstate *y = &H->qs[i];
    *y = *x0;
    y->phi = fmax(0.0, a1 * x0->phi - a2 * x1->phi);
    y->kappa = fmin(1.0 / 3.0, fmax(0.0, a1 * x0->kappa - a2 * x1->kappa));
    for (int j = 0; j < 3; j++) y->lp[j] = fmax(1e-3, a1 * x0->lp[j] - a2 * x1->lp[j]);
  }
}

/* The error estimate of a BDF2 step (three accepted states needed): the distance to the
 * quadratic through x_{n-2}, x_{n-1}, x_n extrapolated to t_{n+1} is x''' h (h + h1)
 * (h + h1 + h2)/6 to leading order; BDF2's local error is (2/9) h^3 x''' at constant steps,
 * so est = (4/3) h^2 / ((h + h1)(h + h1 + h2)) |x_{n+1} - P2| (= 2/9 |x - P2| at constant
 * steps), over the same quantities as check_error.  The controller then uses the exponent
 * 1/3 (si->err_order = 2). */
static int check_error_bdf2(const hctx *H, double dt, step_info *si) {
  const int64_t N = H->N, nq = H->nq;
  const double rp = H->par[0].rho_phys, cm = H->par[0].c_max;
  const double h = dt, h1 = H->dt_prev, h2 = H->dt_prev2;
  const double w0 = (h + h1) * (h + h1 + h2) / (h1 * (h1 + h2)),
               w1 = -h * (h + h1 + h2) / (h1 * h2), w2 = h * (h + h1) / ((h1 + h2) * h2);
  const double fe = (4.0 / 3.0) * h * h / ((h + h1) * (h + h1 + h2));
  double est[6] = {0, 0, 0, 0, 0, 0};
  si->err_order = 2;
#define P2(x0, x1, x2) (w0 * (x0) + w1 * (x1) + w2 * (x2))
  for (int64_t i = 0; i < N; i++) {
    est[0] = fmax(est[0], fabs(H->rhot[i] - P2(H->rho[i], H->rho1[i], H->rho2[i])) / rp);
    est[1] = fmax(est[1], fabs(H->ct[i] - P2(H->c[i], H->c1[i], H->c2[i])) / cm);
  }
  for (int64_t i = 0; i < nq; i++) {
    const bcs_ipstate *x = &H->qt[i], *x0 = &H->q[i], *x1 = &H->q1[i], *x2 = &H->q2[i];
    est[2] = fmax(est[2], fabs(x->phi - P2(x0->phi, x1->phi, x2->phi)));
    for (int j = 0; j < 3; j++)
      est[3] = fmax(est[3], fabs(x->lp[j] - P2(x0->lp[j], x1->lp[j], x2->lp[j])));
    est[4] = fmax(est[4], fabs(x->kappa - P2(x0->kappa, x1->kappa, x2->kappa)));
  }
  if (H->has_cavity) {
    double v = bcs_mech_volume(H->M, H->ut, BCS_REGION_CAVITY) / H->V0_cav;
    est[5] = fabs(v - P2(H->Vc, H->Vc1, H->Vc2));
  }
#undef P2
  return error_verdict(H, fe, est, si);
}

/* Try the step t -> t + dt.  Returns -1 if the step may be accepted (info filled), else
 * the cut reason (info->why says what happened). */
int hl_try_step(hctx *H, double dt, step_info *si) {
  memset(si, 0, sizeof *si);
  const int64_t N = H->N;
  bcs_err e;
  bcs_err_clear(&e);
  predictor(H, dt);
  bdf_setup(H, dt);
  int converged = 0;
  double hist[4] = {0, 0, 0, 0}, omega = 1.0, du_prev_abs = 0.0;
  for (int k = 1; k <= H->tol.stagger_max; k++) {
    si->stagger = k;
    memcpy(H->uk, H->ut, (size_t)(3 * N) * sizeof(double));
    memcpy(H->rhok, H->rhot, (size_t)N * sizeof(double));
    memcpy(H->ck, H->ct, (size_t)N * sizeof(double));
    int mech_its = 0;
    int reason = transport_solve(H, k, si, &e);
    if (reason < 0) reason = mechanics_solve(H, k, du_prev_abs, si, &mech_its, &e);
    if (reason < 0) reason = local_update(H, dt, k, si, &e);
    if (reason >= 0) return reason;
    double ch = stagger_change(H, k, mech_its, omega, &du_prev_abs);
    if (!(ch == ch)) {
      snprintf(si->why, sizeof si->why, "non-finite stagger change at iteration %d", k);
      return BCS_CUT_NAN;
    }
    if (ch <= H->tol.stagger_tol) {
      converged = 1;
      break;
    }
    int accept = 0;
    reason = stall_rule(H, hist, k, ch, si, &accept);
    if (reason >= 0) return reason;
    if (accept) {
      converged = 1;
      break;
    }
    omega = aitken_relax(H, k, omega);
    si->omega = omega;
  }
  if (!converged) {
    snprintf(si->why, sizeof si->why, "staggered coupling not converged in %d iterations",
             H->tol.stagger_max);
    return BCS_CUT_STAGGER;
  }
  int reason = final_solve(H, si, &e);
  if (reason < 0) reason = check_admissible(H, si);
  if (reason < 0) reason = check_bounds(H, si);
  if (reason < 0 && H->have_prev) reason = check_error(H, dt, si);
  return reason;
}
