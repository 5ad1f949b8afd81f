/* healing.c - the coupled 16-week healing simulation (MODEL.md sections 3-8): the tolerances
 * per fidelity, the setup of a run and its time loop with the step-size controller.  One trial
 * step (the coupling scheme, its acceptance tests and error estimate) is in healing_step.c,
 * the outputs and the checkpoint in healing_io.c, the context the three share in
 * healing_internal.h.
 *
 * Time-step control: a step that hl_try_step rejects is retried with a smaller dt (x0.5, or
 * less when the error estimate asks for it).  After an accepted step the next dt is
 * dt * min(2, 0.9 sqrt(tol/est)) (bounded by the change bounds), at most tols.dt_max_h and the
 * user cap, and shortened to land exactly on every save time (multiples of save_every_h, and
 * 384 h and 672 h: the calibration targets) and on until_h.
 *
 * Determinism: every per-point loop is split statically over threads (bcs_parfor.h) and writes
 * disjoint outputs; every reduction is done afterwards in index order.  Mechanics and transport
 * are deterministic for a fixed thread count (their assembly colours elements).  A resumed run
 * restores the complete state, including the predictor history and the controller, from
 * the checkpoint taken at a step boundary, so it repeats the uninterrupted run bitwise.
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "bcs_solver.h"
#include "healing_internal.h"

/* OpenBLAS (used by CHOLMOD/UMFPACK) runs its own busy-waiting thread pool; next to the
 * solver's threads (assembly, local updates) on two cores it doubled the wall time of a run
 * (coarse reference to 672 h: 45 s -> 20.7 s with one BLAS thread, CPU 22 s -> 13 s) for
 * the same results.  The time loop therefore runs BLAS single-threaded. */
extern void openblas_set_num_threads(int num_threads);

/* The stop request of bcs_solver_request_stop (written by a signal handler, read at step
 * boundaries). */
static volatile sig_atomic_t stop_signal;
void bcs_solver_request_stop(int sig) { stop_signal = sig > 0 ? sig : SIGTERM; }
int bcs_solver_stop_signal(void) { return (int)stop_signal; }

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
  if (!strncmp(f, "quick", 5)) { /* the coarse mesh, time tolerances and bounds x3 */
    t->dt_max_h = 168.0;
    t->err_tol = 3e-2;
    t->stagger_tol = 3e-4;
    t->mech_atol = 1e-5;
    t->mech_utol = 1e-4; /* 1e-4 mm on a 30 mm cavity: V/V0 to ~1e-5 */
  } else if (!strncmp(f, "coarse", 6)) {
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
    return bcs_fail(e, BCS_EINPUT, "unknown fidelity '%s': use quick, coarse, standard or fine "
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
  if (!strncmp(f, "quick", 5)) /* the bounds, not the error estimate, limited quick's steps */
    for (int i = 0; i < 5; i++) t->bound[i] *= 3.0;
  return BCS_OK;
}

static void *xcalloc(size_t n, size_t sz, int *bad) {
  void *p = calloc(n ? n : 1, sz);
  if (!p) *bad = 1;
  return p;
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
                  H->curves, H->wall_elem, H->lu_chg, H->lu_frozen, H->C_lu, H->rho_lu, H->c_lu, H->ur,
                  H->rho2,   H->c2,     H->q2,     H->rhos,  H->cs,    H->qs};
  for (size_t i = 0; i < sizeof ptrs / sizeof ptrs[0]; i++) free(ptrs[i]);
  if (H->R) bcs_results_destroy(H->R);
  if (H->M) bcs_mech_destroy(H->M);
  if (H->T) bcs_transport_destroy(H->T);
}

/* ------------------------------------------------------------------ run */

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

/* Options of the run: fidelity and its tolerances, end time, step cap, save period, threads,
 * tolerance scale; *stop_after = forced stop after that many steps of this session (0: none). */
static int init_options(hctx *H, int *stop_after, bcs_err *e) {
  const bcs_patient *p = H->p;
  const bcs_solve_opts *o = H->o;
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
  const char *the = getenv("BCS_THREADS"); /* e.g. 1 per run when a cohort runs several */
  if (o->nthreads <= 0 && the && atoi(the) > 0) H->nthreads = atoi(the);
  if (H->nthreads > BCS_PARFOR_MAX_THREADS) H->nthreads = BCS_PARFOR_MAX_THREADS;
  H->ck_every = CK_BOUNDARY;
  H->tol_scale = o->tol_scale > 0 ? o->tol_scale : 1.0;
  /* the option, else patient.json's (--time-order), else env BCS_TIME_ORDER (benchmarks),
   * else backward Euler */
  H->order = o->time_order;
  const char *toe = getenv("BCS_TIME_ORDER");
  if (H->order == 0 && p->time_order == 2) H->order = 2;
  if (H->order == 0) H->order = (toe && !strcmp(toe, "2")) ? 2 : 1;
  if (H->order != 1 && H->order != 2)
    return bcs_fail(e, BCS_EINPUT, "time order %d: use 1 (backward Euler) or 2 (BDF2)", H->order);
  const char *nte = getenv("BCS_NEG_TOL"); /* measuring the clamp tolerance through the CLI */
  H->neg_tol = nte && atof(nte) > 0 ? atof(nte) : NEG_TOL;
  const char *tse = getenv("BCS_TOL_SCALE"); /* refinement studies through the CLI */
  if (tse && atof(tse) > 0) H->tol_scale *= atof(tse);
  *stop_after = o->stop_after_steps;
  const char *env = getenv("BCS_STOP_AFTER_STEPS");
  if (*stop_after <= 0 && env && *env) *stop_after = atoi(env);
  /* test hook: a larger smallest step, so a test can reach "no convergence at the smallest
   * step" with a few cuts instead of the ~10 halvings from 0.25 h to 1e-3 h */
  const char *dme = getenv("BCS_DT_MIN");
  if (dme && atof(dme) > 0) H->tol.dt_min_h = atof(dme);
  /* test hook: every trial step starting at t >= this time begins from a predictor with one
   * element inverted (healing_step.c, hl_test_invert), so a test reaches the solver's own
   * inversion check (det F <= 0 in the mechanics assembly) in the middle of a run */
  const char *tie = getenv("BCS_TEST_INVERT_AT_H");
  H->test_invert_h = tie && *tie ? atof(tie) : -1.0;
  const char *cke = getenv("BCS_CHECKPOINT_EVERY"); /* fault-injection tests through the CLI */
  H->ck_steps = o->checkpoint_every;
  if (cke && atoi(cke) > 0) H->ck_steps = atoi(cke);
  return BCS_OK;
}

/* The parameters per region, the mechanics (with F-bar) and transport models and the Newton
 * options. */
static int create_models(hctx *H, bcs_err *e) {
  const char *dir = H->dir;
  const bcs_mesh *m = H->m;
  const bcs_patient *p = H->p;
  const bcs_solve_opts *o = H->o;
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
    if (rc) return rc;
    for (int r = 0; found && r < 3; r++) {
      H->par[r].k0 = k0[r];
      H->par[r].k1 = k1[r];
    }
  }

  rc = bcs_mech_create(&H->M, m, H->par, H->nthreads, e);
  if (rc) return rc;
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
    if (rc) return rc;
  }
  rc = bcs_transport_create(&H->T, m, &H->par[0], e);
  if (rc) return rc;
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
  {
    const char *all = getenv("BCS_LU_ALLPOINTS");
    H->lu_onepoint = H->nqp == 4 && H->m->npe == 4 && !(all && !strcmp(all, "1"));
  }
  if (H->nqp != bcs_transport_nqp(H->T))
    return bcs_fail(e, BCS_ESTATE, "mechanics (%d) and transport (%d) use different integration "
                    "points", H->nqp, bcs_transport_nqp(H->T));
  return BCS_OK;
}

/* The sizes and the fields of the run (zeroed). */
static int alloc_fields(hctx *H, bcs_err *e) {
  const bcs_mesh *m = H->m;
  H->N = m->nnodes;
  H->E = m->nelem;
  H->nq = H->E * H->nqp;
  H->qw = bcs_mech_qp_w(H->M);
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
  if (H->order == 2) {
    H->rho2 = xcalloc(N, sizeof(double), &bad);
    H->c2 = xcalloc(N, sizeof(double), &bad);
    H->rhos = xcalloc(N, sizeof(double), &bad);
    H->cs = xcalloc(N, sizeof(double), &bad);
    H->q2 = xcalloc(nq, sizeof(bcs_ipstate), &bad);
    H->qs = xcalloc(nq, sizeof(bcs_ipstate), &bad);
  }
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
  if (bad)
    return bcs_fail(e, BCS_ENOMEM, "out of memory for the fields of %lld nodes, %lld elements",
                    (long long)H->N, (long long)H->E);
  return BCS_OK;
}

/* The cavity nodes and wall elements, the centre's node and element, the initial volumes. */
static int setup_geometry(hctx *H, bcs_err *e) {
  const bcs_mesh *m = H->m;
  const bcs_patient *p = H->p;
  int rc = bcs_mesh_node_in_region(m, BCS_REGION_CAVITY, &H->cav_node, e);
  if (rc) return rc;
  for (int64_t k = 0; k < H->E; k++)
    if (m->region[k] == BCS_REGION_CAVITY) H->has_cavity = 1;
  {
    /* wall elements: three corner nodes on the cavity surface (a face on it) */
    unsigned char *on = calloc((size_t)H->N, 1);
    if (!on) return bcs_fail(e, BCS_ENOMEM, "out of memory for the cavity-wall flags");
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
  return BCS_OK;
}

/* Resume: the complete state from the checkpoint. */
static int resume_run(hctx *H, bcs_err *e) {
  const bcs_solve_opts *o = H->o;
  int rc = hl_checkpoint_io(H, 0, e);
  if (rc) return rc;
  H->t_session0 = H->t;
  if (o->progress || o->verbose)
    fprintf(stderr, "bcsplan solve: resuming from t = %.4g h (%.0f steps)\n", H->t, H->steps);
  return BCS_OK;
}

/* Start: the initial fields, the intact-breast and t = 0+ equilibria, the first curves row and
 * the fields at t = 0. */
static int start_run(hctx *H, bcs_err *e) {
  int rc;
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
      return rc;
    }
    rc = bcs_results_write_intact(H->R, H->ut, e);
    if (rc) return rc;
  }
  /* t = 0+: equilibrium with the initial fields (the pre-stress contraction) */
  rc = equilibrium(H, H->q, H->rho, H->c, H->u, &newton, e);
  if (rc) {
    bcs_err_context(e, "t = 0+ equilibrium");
    return rc;
  }
  if (!H->has_cavity) {
    rc = bcs_results_write_intact(H->R, H->u, e);
    if (rc) return rc;
  }
  H->newton += newton;
  H->t = 0;
  H->dt = H->tol.dt0_h;
  H->Vc = H->Vc1 = H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) / H->V0_cav : 0;
  memcpy(H->u1, H->u, (size_t)(3 * H->N) * sizeof(double));
  memcpy(H->rho1, H->rho, (size_t)H->N * sizeof(double));
  memcpy(H->c1, H->c, (size_t)H->N * sizeof(double));
  memcpy(H->q1, H->q, (size_t)H->nq * sizeof(bcs_ipstate));
  if (H->order == 2) {
    memcpy(H->rho2, H->rho, (size_t)H->N * sizeof(double));
    memcpy(H->c2, H->c, (size_t)H->N * sizeof(double));
    memcpy(H->q2, H->q, (size_t)H->nq * sizeof(bcs_ipstate));
    H->Vc2 = H->Vc;
  }
  hl_curves_start(H);
  if (hl_write_curve_row(H, 0.0, newton, 0))
    return bcs_fail(e, BCS_ENOMEM, "out of memory for curves");
  return hl_save_fields(H, e);
}

/* A cut step: counted, dt shrunk (x0.5, or less for the error estimate or a bound) and the
 * failed dt remembered (FAIL_MEMORY).  Returns BCS_OK to retry the step, else the error: dt
 * fell below dt_min and the run ends with status partial. */
static int cut_step(hctx *H, double dt, int reason, const step_info *si, bcs_err *e) {
  H->rejected += 1;
  H->cuts[reason] += 1;
  hl_report_cut(H, dt, reason, si->why);
  double fac = 0.5;
  if (reason == BCS_CUT_ERROR)
    fac = fmin(0.5, fmax(0.1, 0.9 / (si->err_order == 2 ? cbrt(si->err) : sqrt(si->err))));
  if (reason == BCS_CUT_BOUND) fac = fmin(0.5, fmax(0.1, 0.9 / si->bound));
  H->dt = dt * fac;
  H->after_cut = 1;
  /* remember the step that failed: the next steps stay below it (see FAIL_MEMORY) */
  if (reason == BCS_CUT_ERROR || reason == BCS_CUT_STAGGER || reason == BCS_CUT_BOUND) {
    H->dt_failed = dt;
    H->failed_left = FAIL_MEMORY;
  }
  if (H->dt < H->tol.dt_min_h)
    return bcs_fail(e, BCS_ENUM, "no convergence even at the smallest time step (%g h) at t = "
                    "%.6g h (last cut: %s: %s); the run stops here with status partial: the last "
                    "good state (t = %.6g h) is saved in fields.h5, curves.csv and checkpoint.h5 "
                    "and the report marks the run partial", H->tol.dt_min_h, H->t,
                    bcs_cut_reason_name(reason), si->why, H->t);
  return BCS_OK;
}

/* An accepted step: clamps the negatives, rotates the states (n1 <- n <- trial) and advances t
 * and the counters. */
static void accept_step(hctx *H, double dt, double tgt, int clipped, const step_info *si) {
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
  if (H->order == 2) {
    /* BDF2 keeps one more state: n2 <- n1 before the rotation below (n2's old buffer becomes
     * n1's, which the rotation then hands to the trial) */
    sw = H->rho2, H->rho2 = H->rho1, H->rho1 = sw;
    sw = H->c2, H->c2 = H->c1, H->c1 = sw;
    qs = H->q2, H->q2 = H->q1, H->q1 = qs;
    H->Vc2 = H->Vc1;
    H->dt_prev2 = H->dt_prev;
    H->have_prev2 = H->have_prev;
  }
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
  H->last_stagger = si->stagger;
  H->last_newton = si->newton;
  H->last_err = si->err;
  if (si->omega > 0) H->omega_last = si->omega;
  if (si->stalled > 0) {
    H->stalled_n += 1;
    H->stalled_max = fmax(H->stalled_max, si->stalled);
  }
}

/* The controller: the next dt after an accepted step of dt (dt_nat: the dt before it was
 * clipped to a target). */
static void set_next_dt(hctx *H, double dt, double dt_nat, int clipped, const step_info *si) {
  double fac = 2.0;
  if (si->err > 0) fac = fmin(fac, 0.9 / (si->err_order == 2 ? cbrt(si->err) : sqrt(si->err)));
  if (si->bound > 0) fac = fmin(fac, 0.9 / si->bound);
  if (si->stagger > H->tol.stagger_max / 2) fac = fmin(fac, 1.0);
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
}

/* After an accepted step: its curves row, the fields at save times, progress, the checkpoint
 * and the forced stop (at checkpoint boundaries only). */
static int step_outputs(hctx *H, double dt, const step_info *si, int stop_after,
                        int steps_session, bcs_err *e) {
  const bcs_solve_opts *o = H->o;
  if (hl_write_curve_row(H, dt, si->newton, si->stagger))
    return bcs_fail(e, BCS_ENOMEM, "out of memory for curves");
  if (H->o->verbose)
    fprintf(stderr, "%sbcsplan solve: t = %.6g h dt = %.4g h stagger %d newton %d err %.2f (%s) "
            "bound %.2f (%s) V/V0 %.4f  [factorisations %d; wall %.1f s: local %.1f transport "
            "%.1f mechanics %.1f (assembly %.1f, factor %.1f)]\n",
            H->progress_shown ? "\r\033[K" : "", H->t, dt,
            si->stagger, si->newton, si->err, si->err_field ? si->err_field : "-", si->bound,
            si->bound_field ? si->bound_field : "-", H->Vc, si->factorizations,
            bcs_wtime() - H->wall0, H->t_local, H->t_transport, H->t_mech, H->t_mass, H->t_mfac);
  if (is_save_time(H, H->t)) {
    int rc = hl_save_fields(H, e);
    if (rc) return rc;
  }
  hl_progress(H, 0);
  /* checkpoints (and forced stops) only at checkpoint boundaries, see reuse_factor */
  int boundary = ((long)H->steps % H->ck_every) == 0;
  int ck_due = boundary && ((H->ck_steps > 0 && H->steps - H->last_ckpt_step >= H->ck_steps) ||
                            (o->checkpoint_minutes > 0 &&
                             bcs_wtime() - H->last_ckpt_wall > 60.0 * o->checkpoint_minutes));
  int sig = (int)stop_signal;
  int stop_now = boundary && ((stop_after > 0 && steps_session >= stop_after) || sig);
  if (ck_due || stop_now) {
    int rc = hl_checkpoint_io(H, 1, e);
    if (rc) return rc;
    H->last_ckpt_wall = bcs_wtime();
    H->last_ckpt_step = H->steps;
  }
  if (stop_now && sig) {
    if (H->progress_shown) fputc('\n', stderr);
    return bcs_fail(e, BCS_ESTOPPED, "stopped by %s at t = %.6g h (step %.0f) after saving the "
                    "checkpoint; continue with `bcsplan solve --resume %s`",
                    sig == SIGINT ? "SIGINT" : sig == SIGTERM ? "SIGTERM" : "a signal", H->t,
                    H->steps, H->dir);
  }
  if (stop_now) {
    if (H->progress_shown) fputc('\n', stderr);
    return bcs_fail(e, BCS_ESTATE, "stopped after %d steps at t = %.6g h as requested "
                    "(BCS_STOP_AFTER_STEPS); continue with `bcsplan solve --resume %s`",
                    steps_session, H->t, H->dir);
  }
  return BCS_OK;
}

/* The time loop from H->t to H->until.  Returns BCS_OK at until; else the error, with
 * *partial = 1 if the run ends with status partial. */
static int step_loop(hctx *H, int stop_after, int *partial, bcs_err *e) {
  H->last_ckpt_wall = bcs_wtime();
  H->last_ckpt_step = H->steps;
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
    int reason = hl_try_step(H, dt, &si);
    H->newton += si.newton;
    H->stagger += si.stagger;
    H->factorizations += si.factorizations;
    H->tr_iters += si.transport_its;
    if (reason >= 0) {
      int rc = cut_step(H, dt, reason, &si, e);
      if (rc) {
        *partial = 1;
        return rc;
      }
      continue;
    }
    accept_step(H, dt, tgt, clipped, &si);
    steps_session++;
    set_next_dt(H, dt, dt_nat, clipped, &si);
    int rc = step_outputs(H, dt, &si, stop_after, steps_session, e);
    if (rc) return rc;
  }
  return BCS_OK;
}

/* The run reached until: the final checkpoint, curves.csv, the fields, solve.json. */
static int finish_complete(hctx *H, bcs_err *e) {
  hl_progress(H, 1);
  int rc = hl_checkpoint_io(H, 1, e); /* lets a later --resume --until extend the run */
  if (rc) return rc;
  rc = hl_write_curves(H, e);
  if (rc) return rc;
  rc = bcs_results_commit(H->R, e);
  if (rc) return rc;
  return hl_write_solve_json(H, "complete", e);
}

/* The run cannot go on: keep what was reached (status partial); the failure is reported by
 * the caller's error. */
static void finish_partial(hctx *H, const char *status) {
  bcs_err e2;
  bcs_err_clear(&e2);
  hl_progress(H, 1);
  /* the last good state: the accepted state at H->t joins the fields (unless t is a save
   * time, already written) and, after a numerical failure, the checkpoint (an interrupted
   * run has just written it) */
  int ok = is_save_time(H, H->t) || hl_save_fields(H, &e2) == BCS_OK;
  if (ok && strcmp(status, "partial") == 0) ok = hl_checkpoint_io(H, 1, &e2) == BCS_OK;
  if (ok && !hl_write_curves(H, &e2) && !bcs_results_commit(H->R, &e2))
    hl_write_solve_json(H, status, &e2);
  if (e2.msg[0])
    fprintf(stderr, "bcsplan: warning: saving the last good state at t = %g h failed: %s\n",
            H->t, e2.msg);
}

void hl_node_where(const hctx *H, int64_t a, char *buf, size_t n) {
  const bcs_mesh *m = H->m;
  int64_t npe = m->order == 2 ? 10 : 4, el = -1;
  for (int64_t k = 0; k < m->nelem && el < 0; k++)
    for (int64_t j = 0; j < npe; j++)
      if (m->cells[npe * k + j] == a) {
        el = k;
        break;
      }
  static const char *rn[4] = {"?", "breast", "cavity", "chest wall"};
  int r = el >= 0 ? m->region[el] : 0;
  snprintf(buf, n, "node %lld at (%.2f, %.2f, %.2f) mm, element %lld (region %s)",
           (long long)a, m->x[3 * a], m->x[3 * a + 1], m->x[3 * a + 2], (long long)el,
           rn[r >= 1 && r <= 3 ? r : 0]);
}

const char *hl_region_name(const hctx *H, int64_t el) {
  static const char *rn[4] = {"?", "breast", "cavity", "chest wall"};
  int r = el >= 0 && el < H->m->nelem ? H->m->region[el] : 0;
  return rn[r >= 1 && r <= 3 ? r : 0];
}

int bcs_healing_run(const char *dir, const bcs_mesh *m, const bcs_patient *p,
                    const bcs_solve_opts *o, bcs_err *e) {
  hctx HH;
  hctx *H = &HH;
  memset(H, 0, sizeof *H);
  H->dir = dir;
  H->m = m;
  H->p = p;
  H->o = o;
  int stop_after = 0, partial = 0;
  int rc = init_options(H, &stop_after, e);
  if (!rc) rc = create_models(H, e);
  if (!rc) rc = alloc_fields(H, e);
  if (!rc) rc = setup_geometry(H, e);
  if (!rc) rc = bcs_results_create(&H->R, dir, m, e);
  if (!rc) rc = o->resume ? resume_run(H, e) : start_run(H, e);
  if (!rc) {
    rc = step_loop(H, stop_after, &partial, e);
    if (!rc) rc = finish_complete(H, e);
    else if (partial) finish_partial(H, "partial");
    else if (rc == BCS_ESTOPPED) finish_partial(H, "interrupted");
  }
  hctx_free(H);
  return rc;
}
