/* Transport: time order (pure cytokine decay), balance of cells and cytokine, non-negativity
 * on a cavity-like problem (and the one-point consistent-mass counterexample), Newton
 * failure reporting, Dirichlet defaults, and the qp <-> node projections. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "test_transport_util.h"
#include "test_params_util.h"

static void make_box(bcs_mesh *m, double half, int n, int order) {
  bcs_err e;
  bcs_err_clear(&e);
  memset(m, 0, sizeof *m);
  double lo[3] = {-half, -half, -half}, hi[3] = {half, half, half};
  int nn[3] = {n, n, n};
  assert_int_equal(bcs_mesh_box(m, lo, hi, nn, order, &e), 0);
}

static bcs_transport *make_T(const bcs_mesh *m, const bcs_params *p) {
  bcs_err e;
  bcs_err_clear(&e);
  bcs_transport *T = NULL;
  int s = bcs_transport_create(&T, m, p, &e);
  if (s) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(s, 0);
  return T;
}

/* ------------------------------------------------------------------ time order */

/* rho = 0 everywhere, c = c_max uniform, no Dirichlet: s_rho = 0 and s_c = -d_c c exactly,
 * so c(t) = c_max exp(-d_c t) and backward Euler gives c_max (1 + d_c dt)^-n at every node.
 * Asserts: (1) each run equals the BE value to the Newton tolerance (1e-10 relative: the
 * scaled residual bound), rho stays exactly 0 and c uniform; (2) the error at t = 100 h
 * against the exact exponential falls at order 1: observed orders in [0.9, 1.1] (BE's error
 * is (d_c^2 t dt / 2) e^{-d_c t} + O(dt^2); with d_c dt <= 0.1 the O(dt^2) part moves the
 * observed order by < 0.05). */
static void test_decay_order(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    bcs_mesh m;
    make_box(&m, 5.0, 2, order);
    bcs_params p;
    test_params_cbm2023(&p);
    bcs_transport *T = make_T(&m, &p);
    bcs_err e;
    assert_int_equal(bcs_transport_set_dirichlet(T, NULL, NULL, &e), 0);
    int64_t nn = m.nnodes;
    double *r0 = tt_alloc(nn), *c0 = tt_alloc(nn), *r1 = tt_alloc(nn), *c1 = tt_alloc(nn);
    const double tend = 100.0;
    const int nsteps[] = {10, 20, 40, 80, 160};
    double err[5];
    printf("tet%d cytokine decay to t = %g h (d_c = %g /h):\n    dt        c/c_max      "
           "error     order\n", order == 1 ? 4 : 10, tend, p.d_c);
    for (int r = 0; r < 5; r++) {
      double dt = tend / nsteps[r];
      for (int64_t a = 0; a < nn; a++) {
        r0[a] = 0.0;
        c0[a] = p.c_max;
      }
      for (int k = 0; k < nsteps[r]; k++) {
        memcpy(r1, r0, sizeof(double) * nn);
        memcpy(c1, c0, sizeof(double) * nn);
        bcs_transport_stats st;
        int s = bcs_transport_step(T, dt, r0, c0, NULL, NULL, NULL, r1, c1, &st, &e);
        if (s) fprintf(stderr, "%s\n", e.msg);
        assert_int_equal(s, 0);
        memcpy(r0, r1, sizeof(double) * nn);
        memcpy(c0, c1, sizeof(double) * nn);
      }
      double be = pow(1.0 + p.d_c * dt, -nsteps[r]);
      double cmin = INFINITY, cmax = -INFINITY;
      for (int64_t a = 0; a < nn; a++) {
        assert_true(r0[a] == 0.0);
        if (c0[a] < cmin) cmin = c0[a];
        if (c0[a] > cmax) cmax = c0[a];
      }
      assert_true((cmax - cmin) / p.c_max < 1e-12);
      assert_true(fabs(cmax / p.c_max - be) < 1e-10 * nsteps[r]);
      err[r] = fabs(cmax / p.c_max - exp(-p.d_c * tend));
      if (r == 0)
        printf("%7.3f  %.10f  %.3e     -\n", dt, cmax / p.c_max, err[r]);
      else
        printf("%7.3f  %.10f  %.3e   %.3f\n", dt, cmax / p.c_max, err[r],
               log(err[r - 1] / err[r]) / log(2.0));
    }
    for (int r = 1; r < 5; r++) {
      double q = log(err[r - 1] / err[r]) / log(2.0);
      assert_true(q >= 0.9 && q <= 1.1);
    }
    free(r0); free(c0); free(r1); free(c1);
    bcs_transport_destroy(T);
    bcs_mesh_free(&m);
  }
}

/* ------------------------------------------------------------------ cavity-like problem */

#define CAV_R 12.0

typedef struct cavity {
  bcs_mesh m;
  bcs_params p;
  bcs_transport *T;
  int64_t nn, nq;
  double *C, *phi, *Je, *rho, *c, *rho1, *c1;
} cavity;

/* Box [-20,20]^3 (n^3 cubes), ball of radius 12 at the centre: rho = 0, c = c_max, phi =
 * 0.01 inside, rho_phys, 0, 1 outside; C = diag(1 + 0.2 sin(x/8), 1 + 0.1 cos(y/8), 0.9)
 * (diagonal: on Kuhn meshes the stiffness stays an M-matrix), Je from 1 to 2.2 (H active). */
static void cavity_setup(cavity *cv, int n, int order) {
  memset(cv, 0, sizeof *cv);
  make_box(&cv->m, 20.0, n, order);
  test_params_cbm2023(&cv->p);
  cv->T = make_T(&cv->m, &cv->p);
  int nqp = bcs_transport_nqp(cv->T);
  cv->nn = cv->m.nnodes;
  cv->nq = cv->m.nelem * nqp;
  cv->C = tt_alloc(9 * cv->nq);
  cv->phi = tt_alloc(cv->nq);
  cv->Je = tt_alloc(cv->nn);
  cv->rho = tt_alloc(cv->nn);
  cv->c = tt_alloc(cv->nn);
  cv->rho1 = tt_alloc(cv->nn);
  cv->c1 = tt_alloc(cv->nn);
  double *X = tt_alloc(3 * cv->nq);
  tt_qp_positions(&cv->m, X);
  for (int64_t i = 0; i < cv->nq; i++) {
    const double *x = X + 3 * i;
    double r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    cv->phi[i] = r2 < CAV_R * CAV_R ? 0.01 : 1.0;
    cv->C[9 * i + 0] = 1.0 + 0.2 * sin(x[0] / 8.0);
    cv->C[9 * i + 4] = 1.0 + 0.1 * cos(x[1] / 8.0);
    cv->C[9 * i + 8] = 0.9;
  }
  free(X);
  for (int64_t a = 0; a < cv->nn; a++) {
    const double *x = cv->m.x + 3 * a;
    double r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    int in = r2 <= CAV_R * CAV_R;
    cv->rho[a] = in ? 0.0 : cv->p.rho_phys;
    cv->c[a] = in ? cv->p.c_max : 0.0;
    cv->Je[a] = 1.0 + 1.2 * exp(-r2 / 100.0);
  }
}

static void cavity_free(cavity *cv) {
  free(cv->C); free(cv->phi); free(cv->Je); free(cv->rho); free(cv->c); free(cv->rho1);
  free(cv->c1);
  bcs_transport_destroy(cv->T);
  bcs_mesh_free(&cv->m);
}

static int cavity_step(cavity *cv, double dt, bcs_transport_stats *st, bcs_err *e) {
  memcpy(cv->rho1, cv->rho, sizeof(double) * cv->nn);
  memcpy(cv->c1, cv->c, sizeof(double) * cv->nn);
  return bcs_transport_step(cv->T, dt, cv->rho, cv->c, cv->C, cv->phi, cv->Je, cv->rho1, cv->c1,
                            st, e);
}

static void cavity_accept(cavity *cv) {
  memcpy(cv->rho, cv->rho1, sizeof(double) * cv->nn);
  memcpy(cv->c, cv->c1, sizeof(double) * cv->nn);
}

/* Balance per step, d/dt int rho = int s_rho + inflow, computed independently:
 *   rate   from bcs_transport_integral of the new and old fields,
 *   source from bcs_transport_source_integral at the new state,
 *   inflow from the step's reaction at the Dirichlet nodes (stats) and, separately,
 *          bcs_transport_boundary_flux (same quantity recomputed from the fields).
 * Tolerance: Newton stops when every free row has |R_a| dt / m_a <= rtol max(1, |u|max),
 * so the sum of the free-row residuals, i.e. the balance defect, is at most
 * rtol max(1, |u|max) V / dt in scaled units; plus 1e-12 relative for rounding.
 * Run with the clamp Dirichlet (inflow != 0) and with zero flux everywhere (inflow == 0). */
static void balance_run(int order, int dirichlet) {
  cavity cv;
  cavity_setup(&cv, 4, order);
  bcs_err e;
  if (!dirichlet) assert_int_equal(bcs_transport_set_dirichlet(cv.T, NULL, NULL, &e), 0);
  const double sc[2] = {cv.p.rho_phys, cv.p.c_max};
  double V = 0.0;
  const double *ms = bcs_transport_lumped_mass(cv.T);
  for (int64_t a = 0; a < cv.nn; a++) V += ms[a];
  assert_true(fabs(V - 40.0 * 40.0 * 40.0) < 1e-9 * V); /* lumped masses sum to the volume */
  bcs_transport_opts o;
  bcs_transport_opts_default(&o);
  const double dts[] = {1.0, 6.0, 24.0, 48.0, 48.0};
  double worst[2] = {0, 0};
  for (int k = 0; k < 5; k++) {
    double dt = dts[k];
    bcs_transport_stats st;
    int s = cavity_step(&cv, dt, &st, &e);
    if (s) fprintf(stderr, "%s\n", e.msg);
    assert_int_equal(s, 0);
    double src[2], flux[2];
    bcs_transport_source_integral(cv.T, cv.rho1, cv.c1, cv.Je, src);
    assert_int_equal(bcs_transport_boundary_flux(cv.T, dt, cv.rho, cv.c, cv.C, cv.phi, cv.Je,
                                                 cv.rho1, cv.c1, flux, &e), 0);
    double rate[2] = {(bcs_transport_integral(cv.T, cv.rho1) - bcs_transport_integral(cv.T, cv.rho)) / dt,
                      (bcs_transport_integral(cv.T, cv.c1) - bcs_transport_integral(cv.T, cv.c)) / dt};
    double umax[2] = {1.0, 1.0};
    for (int64_t a = 0; a < cv.nn; a++) {
      umax[0] = fmax(umax[0], fabs(cv.rho1[a]) / sc[0]);
      umax[1] = fmax(umax[1], fabs(cv.c1[a]) / sc[1]);
    }
    for (int f = 0; f < 2; f++) {
      double defect = rate[f] - src[f] - st.inflow[f];
      double mag = fabs(rate[f]) + fabs(src[f]) + fabs(st.inflow[f]);
      double tol = o.rtol * umax[f] * V * sc[f] / dt + 1e-12 * mag;
      if (k == 0 || fabs(defect) / tol > worst[f]) worst[f] = fabs(defect) / tol;
      printf("tet%d %s dt %4.0f h %s: rate %+.6e source %+.6e inflow %+.6e defect %+.2e "
             "(tol %.1e) its %d facs %d\n", order == 1 ? 4 : 10,
             dirichlet ? "clamp" : "no-flux", dt, f ? "c  " : "rho", rate[f], src[f],
             st.inflow[f], defect, tol, st.iterations, st.factorizations);
      assert_true(fabs(defect) <= tol);
      assert_true(fabs(src[f] - st.source[f]) <= 1e-12 * (fabs(src[f]) + 1e-300) + 1e-300);
      assert_true(fabs(flux[f] - st.inflow[f]) <= 1e-9 * mag + 1e-300);
      if (!dirichlet) assert_true(st.inflow[f] == 0.0);
    }
    if (dirichlet) assert_true(fabs(st.inflow[0]) > 0.0);
    cavity_accept(&cv);
  }
  cavity_free(&cv);
}

static void test_balance(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    balance_run(order, 1);
    balance_run(order, 0);
  }
}

/* ------------------------------------------------------------------ non-negativity */

/* Dense Gaussian elimination with partial pivoting (test-only; n <= a few hundred). */
static int dense_solve(int n, double *A, double *b) {
  for (int c = 0; c < n; c++) {
    int piv = c;
    for (int r = c + 1; r < n; r++)
      if (fabs(A[r * n + c]) > fabs(A[piv * n + c])) piv = r;
    if (A[piv * n + c] == 0.0) return -1;
    if (piv != c) {
      for (int j = 0; j < n; j++) {
        double t = A[c * n + j]; A[c * n + j] = A[piv * n + j]; A[piv * n + j] = t;
      }
      double t = b[c]; b[c] = b[piv]; b[piv] = t;
    }
    for (int r = c + 1; r < n; r++) {
      double f = A[r * n + c] / A[c * n + c];
      if (f == 0.0) continue;
      for (int j = c; j < n; j++) A[r * n + j] -= f * A[c * n + j];
      b[r] -= f * b[c];
    }
  }
  for (int c = n - 1; c >= 0; c--) {
    for (int j = c + 1; j < n; j++) b[c] -= A[c * n + j] * b[j];
    b[c] /= A[c * n + c];
  }
  return 0;
}

/* One backward-Euler step of pure diffusion (D constant, C = I, no Dirichlet) assembled
 * densely here, independently of transport.c: mass 0 = lumped (V/4 per node), 1 = one-point
 * consistent mass (V/16 in every entry: the reference implementation's rank-one matrix),
 * 2 = exact consistent mass (V/20 (1 + delta_ij)).  Returns min of the result in u. */
static double dense_step(const bcs_mesh *m, double D, double dt, const double *u0, int mass,
                         double *u) {
  int n = (int)m->nnodes;
  double *A = calloc((size_t)n * n, sizeof *A);
  double *b = calloc((size_t)n, sizeof *b);
  assert_non_null(A);
  assert_non_null(b);
  static const double dL[4][3] = {{-1, -1, -1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int64_t k = 0; k < m->nelem; k++) {
    double X[4][3], G[4][3];
    const int64_t *cell = m->cells + 4 * k;
    for (int i = 0; i < 4; i++)
      for (int d = 0; d < 3; d++) X[i][d] = m->x[3 * cell[i] + d];
    double V = bcs_grad_tet(4, (const double(*)[3])X, dL, G) / 6.0;
    for (int i = 0; i < 4; i++)
      for (int j = 0; j < 4; j++) {
        double Mij = mass == 0 ? (i == j ? V / 4.0 : 0.0)
                   : mass == 1 ? V / 16.0
                               : V / 20.0 * (i == j ? 2.0 : 1.0);
        double Kij = D * V * (G[i][0] * G[j][0] + G[i][1] * G[j][1] + G[i][2] * G[j][2]);
        A[cell[i] * n + cell[j]] += Mij / dt + Kij;
        b[cell[i]] += Mij / dt * u0[cell[j]];
      }
  }
  assert_int_equal(dense_solve(n, A, b), 0);
  double mn = INFINITY;
  for (int a = 0; a < n; a++) {
    u[a] = b[a];
    if (b[a] < mn) mn = b[a];
  }
  free(A);
  free(b);
  return mn;
}

/* Cavity-like problem with the full reference sources, D_rho(phi), C != I, H(Je), clamp
 * Dirichlet, on a coarse box (4^3 cubes, 10 mm cells) over large steps (24 h, then 48 h to
 * 504 h): rho and c stay >= 0 at every step, for tet4 and tet10 (P1 sub-tets).  Bound
 * -1e-12 * scale: the exact discrete solution is >= 0 (M-matrix J, non-negative right-hand
 * side), the solver may add rounding of that order. */
static void test_nonnegative(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    cavity cv;
    cavity_setup(&cv, 4, order);
    bcs_err e;
    double t = 0.0, mr = INFINITY, mc = INFINITY;
    for (int k = 0; k < 11; k++) {
      double dt = k == 0 ? 24.0 : 48.0;
      bcs_transport_stats st;
      int s = cavity_step(&cv, dt, &st, &e);
      if (s) fprintf(stderr, "%s\n", e.msg);
      assert_int_equal(s, 0);
      t += dt;
      assert_true(st.min_rho >= -1e-12 * cv.p.rho_phys);
      assert_true(st.min_c >= -1e-12 * cv.p.c_max);
      mr = fmin(mr, st.min_rho);
      mc = fmin(mc, st.min_c);
      cavity_accept(&cv);
    }
    /* the centre node starts at rho = 0 and must have been invaded */
    double rc = 0.0;
    for (int64_t a = 0; a < cv.nn; a++) {
      const double *x = cv.m.x + 3 * a;
      if (fabs(x[0]) + fabs(x[1]) + fabs(x[2]) < 1e-9) rc = cv.rho[a];
    }
    printf("tet%d cavity, %g h in 24/48 h steps: min rho %.3e, min c %.3e over all steps; "
           "centre rho %.4g cells/mm^3\n", order == 1 ? 4 : 10, t, mr, mc, rc);
    assert_true(rc > 0.0);
    cavity_free(&cv);
  }

  /* Counterexample and cross-check on 3^3 cubes (64 nodes), pure diffusion with the peak
   * D_rho = 0.0212 mm^2/h, one 24 h step from the cavity profile:
   *   - the library (sources off, no Dirichlet) equals the independent dense lumped-mass
   *     solve to 1e-9 relative (Newton tolerance), and is >= 0;
   *   - the one-point consistent mass of the reference implementation gives rho < 0 (the
   *     trap of MODEL.md section 8; measured -0.12 rho_phys).  (The exactly integrated
   *     consistent mass stays positive for this large step, 1.2e-2, but has no guarantee:
   *     it undershoots for small dt.) */
  bcs_mesh m;
  make_box(&m, 20.0, 3, 1);
  bcs_params p;
  tt_params_pure_diffusion(&p, 0.0212, 0.01208);
  bcs_transport *T = make_T(&m, &p);
  bcs_err e;
  assert_int_equal(bcs_transport_set_dirichlet(T, NULL, NULL, &e), 0);
  int64_t nn = m.nnodes;
  double *u0 = tt_alloc(nn), *ul = tt_alloc(nn), *u1 = tt_alloc(nn), *uc = tt_alloc(nn);
  double *r = tt_alloc(nn), *c0 = tt_alloc(nn), *c = tt_alloc(nn);
  for (int64_t a = 0; a < nn; a++) {
    const double *x = m.x + 3 * a;
    u0[a] = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] <= CAV_R * CAV_R) ? 0.0 : 1.0;
    r[a] = u0[a] * p.rho_phys;
    c0[a] = c[a] = 0.0;
  }
  double ml = dense_step(&m, 0.0212, 24.0, u0, 0, ul);
  double m1 = dense_step(&m, 0.0212, 24.0, u0, 1, u1);
  double mcons = dense_step(&m, 0.0212, 24.0, u0, 2, uc);
  double *r0 = tt_alloc(nn);
  memcpy(r0, r, sizeof(double) * nn);
  bcs_transport_stats st;
  assert_int_equal(bcs_transport_step(T, 24.0, r0, c0, NULL, NULL, NULL, r, c, &st, &e), 0);
  double dmax = 0.0;
  for (int64_t a = 0; a < nn; a++) dmax = fmax(dmax, fabs(r[a] / p.rho_phys - ul[a]));
  printf("one 24 h diffusion step, 64 nodes: min rho/rho_phys lumped %.3e (library vs dense "
         "%.1e), one-point consistent %.3e, exact consistent %.3e\n", ml, dmax, m1, mcons);
  assert_true(dmax < 1e-9);
  assert_true(ml >= 0.0);
  assert_true(m1 < -1e-3); /* the reference implementation's scheme goes negative */
  free(u0); free(ul); free(u1); free(uc); free(r); free(c0); free(c); free(r0);
  bcs_transport_destroy(T);
  bcs_mesh_free(&m);
}

/* ------------------------------------------------------------------ failure, Dirichlet */

/* Newton limited to 1 iteration on the nonlinear cavity step must fail with BCS_ENUM and
 * converged = 0 (never silently accepted); with the defaults the same step converges, and
 * the clamp nodes (z = -20) carry rho = rho_phys, c = 0 exactly. */
static void test_failure_and_dirichlet(void **state) {
  (void)state;
  cavity cv;
  cavity_setup(&cv, 3, 1);
  bcs_err e;
  bcs_err_clear(&e);
  bcs_transport_opts o;
  bcs_transport_opts_default(&o);
  o.max_iter = 1;
  bcs_transport_set_opts(cv.T, &o);
  bcs_transport_stats st;
  int s = cavity_step(&cv, 48.0, &st, &e);
  printf("max_iter = 1: status %d, converged %d, res %.2e %.2e: %s\n", s, st.converged,
         st.res[0], st.res[1], e.msg);
  assert_int_equal(s, BCS_ENUM);
  assert_int_equal(st.converged, 0);
  assert_true(strstr(e.msg, "did not converge") != NULL);
  bcs_transport_opts_default(&o);
  bcs_transport_set_opts(cv.T, &o);
  s = cavity_step(&cv, 48.0, &st, &e);
  assert_int_equal(s, 0);
  assert_int_equal(st.converged, 1);
  assert_true(st.iterations >= 2);
  int nclamp = 0;
  for (int64_t a = 0; a < cv.nn; a++)
    if (fabs(cv.m.x[3 * a + 2] + 20.0) < 1e-12) {
      nclamp++;
      assert_true(cv.rho1[a] == cv.p.rho_phys);
      assert_true(cv.c1[a] == 0.0);
    }
  assert_true(nclamp == 16);
  /* bad input: dt <= 0 */
  assert_int_equal(cavity_step(&cv, 0.0, &st, &e), BCS_EINPUT);
  /* inverted C */
  cv.C[0] = -1.0;
  assert_int_equal(cavity_step(&cv, 1.0, &st, &e), BCS_ENUM);
  assert_true(strstr(e.msg, "element 0") != NULL);
  cavity_free(&cv);
}

/* opts.reuse_factor: repeated calls with the same dt (like the stagger iterations of one
 * step, with slightly changed C) reuse the factors (0 factorisations after the first call)
 * and give the same fields as fresh factorisations to the Newton tolerance: |diff| <=
 * 1e-8 relative (both runs are within rtol = 1e-10 scaled residual of the same solution;
 * the solution error is amplified at most by ||J^-1 M/dt|| ~ 1 and the nodal growth factor,
 * bounded here by 100). */
static void test_reuse_factor(void **state) {
  (void)state;
  cavity a, b;
  cavity_setup(&a, 4, 2);
  cavity_setup(&b, 4, 2);
  bcs_transport_opts o;
  bcs_transport_opts_default(&o);
  o.reuse_factor = 1;
  bcs_transport_set_opts(b.T, &o);
  bcs_err e;
  for (int k = 0; k < 4; k++) {
    for (int64_t i = 0; i < a.nq; i++) { /* C changes a little between calls */
      a.C[9 * i] *= 1.0 + 0.002 * k;
      b.C[9 * i] = a.C[9 * i];
    }
    bcs_transport_stats sa, sb;
    assert_int_equal(cavity_step(&a, 24.0, &sa, &e), 0);
    assert_int_equal(cavity_step(&b, 24.0, &sb, &e), 0);
    double d = 0.0;
    for (int64_t n = 0; n < a.nn; n++) {
      d = fmax(d, fabs(a.rho1[n] - b.rho1[n]) / a.p.rho_phys);
      d = fmax(d, fabs(a.c1[n] - b.c1[n]) / a.p.c_max);
    }
    printf("call %d: fresh %d its / %d facs, reuse %d its / %d facs, max scaled diff %.2e\n",
           k, sa.iterations, sa.factorizations, sb.iterations, sb.factorizations, d);
    assert_true(d < 1e-8);
    if (k > 0) assert_true(sb.factorizations <= sa.factorizations);
  }
  bcs_transport_drop_factor(b.T);
  bcs_transport_stats sb;
  assert_int_equal(cavity_step(&b, 24.0, &sb, &e), 0);
  assert_true(sb.factorizations >= 1);
  cavity_free(&a);
  cavity_free(&b);
}

/* ------------------------------------------------------------------ projections */

/* qp -> nodes with extrapolation is exact for fields linear in space on straight elements
 * (tet4 and tet10): 1e-12; the mean mode stays within the qp values' range; nodes -> qp of
 * a linear nodal field is exact. */
static void test_projections(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    bcs_mesh m;
    make_box(&m, 3.0, 2, order);
    bcs_params p;
    test_params_cbm2023(&p);
    bcs_transport *T = make_T(&m, &p);
    int nqp = bcs_transport_nqp(T);
    int64_t nq = m.nelem * nqp, nn = m.nnodes;
    double *X = tt_alloc(3 * nq), *q = tt_alloc(2 * nq), *nd = tt_alloc(2 * nn);
    double *qb = tt_alloc(nq), *f = tt_alloc(nn);
    tt_qp_positions(&m, X);
    double qmin = INFINITY, qmax = -INFINITY;
    for (int64_t i = 0; i < nq; i++) {
      const double *x = X + 3 * i;
      q[2 * i] = 1.0 + 2.0 * x[0] - x[1] + 0.5 * x[2];
      q[2 * i + 1] = -3.0 + x[2];
      qmin = fmin(qmin, q[2 * i]);
      qmax = fmax(qmax, q[2 * i]);
    }
    bcs_transport_qp_to_nodes(T, 2, q, 1, nd);
    for (int64_t a = 0; a < nn; a++) {
      const double *x = m.x + 3 * a;
      assert_true(fabs(nd[2 * a] - (1.0 + 2.0 * x[0] - x[1] + 0.5 * x[2])) < 1e-12);
      assert_true(fabs(nd[2 * a + 1] - (-3.0 + x[2])) < 1e-12);
      f[a] = 1.0 + 2.0 * x[0] - x[1] + 0.5 * x[2];
    }
    bcs_transport_qp_to_nodes(T, 2, q, 0, nd);
    for (int64_t a = 0; a < nn; a++)
      assert_true(nd[2 * a] >= qmin - 1e-12 && nd[2 * a] <= qmax + 1e-12);
    bcs_transport_nodes_to_qp(T, f, 0, qb);
    for (int64_t i = 0; i < nq; i++) assert_true(fabs(qb[i] - q[2 * i]) < 1e-12);
    /* integral of a linear field with lumped masses is exact (row-sum/HRZ are exact for
     * linear functions on straight elements): int over [-3,3]^3 of f = 1 * 216 */
    assert_true(fabs(bcs_transport_integral(T, f) - 216.0) < 1e-10);
    free(X); free(q); free(nd); free(qb); free(f);
    bcs_transport_destroy(T);
    bcs_mesh_free(&m);
  }
}


/* ------------------------------------------------------------------ discrete upwinding */

/* bcs_transport_dmp_fix on a 3x3 symmetric matrix with one positive off-diagonal pair: the
 * pair moves onto the two diagonals, row sums and symmetry are kept, the rest is untouched. */
static void test_dmp_fix_matrix(void **state) {
  (void)state;
  const int64_t rp[4] = {0, 3, 6, 9}, ci[9] = {0, 1, 2, 0, 1, 2, 0, 1, 2};
  double K[9] = {2.0, -3.0, 0.5, -3.0, 4.0, -1.0, 0.5, -1.0, 0.5};
  double K0[9];
  memcpy(K0, K, sizeof K);
  assert_int_equal(bcs_transport_dmp_fix(rp, ci, 3, K), 2);
  for (int a = 0; a < 3; a++) {
    double s = 0.0, s0 = 0.0;
    for (int b = 0; b < 3; b++) {
      s += K[3 * a + b];
      s0 += K0[3 * a + b];
      assert_true(K[3 * a + b] == K[3 * b + a]);
      if (a != b) assert_true(K[3 * a + b] <= 0.0);
    }
    assert_true(fabs(s - s0) <= 1e-15);
  }
  assert_true(K[0] == 2.5 && K[8] == 1.0 && K[2] == 0.0 && K[1] == -3.0 && K[4] == 4.0);
  /* already an M-matrix: nothing moves, same bits */
  memcpy(K0, K, sizeof K);
  assert_int_equal(bcs_transport_dmp_fix(rp, ci, 3, K), 0);
  assert_memory_equal(K, K0, sizeof K);
}

/* The cavity problem of test_nonnegative on a sheared box (x' = x + 0.9 y: the Kuhn tets
 * become obtuse, so the stiffness has positive off-diagonals, as on the Delaunay meshes of
 * the pipeline).  Without discrete upwinding (opts.dmp = 0) c undershoots ahead of its front
 * by more than 1e-5 c_max (this makes the test able to fail: the mesh does violate the
 * maximum principle); with it (the default) rho, c stay >= -1e-12 of their scales at every
 * step, and the balance d/dt int = source + inflow still holds (row sums unchanged), to the
 * Newton tolerance bound of balance_run. */
static void test_dmp_sheared(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    double worst[2] = {0.0, 0.0};
    for (int dmp = 0; dmp <= 1; dmp++) {
      cavity cv;
      cavity_setup(&cv, 5, order);
      for (int64_t a = 0; a < cv.nn; a++) cv.m.x[3 * a] += 0.9 * cv.m.x[3 * a + 1];
      bcs_transport_destroy(cv.T); /* masses and graph of the sheared mesh */
      cv.T = make_T(&cv.m, &cv.p);
      bcs_transport_opts o;
      bcs_transport_opts_default(&o);
      o.dmp = dmp ? 3 : 0; /* both fields */
      bcs_transport_set_opts(cv.T, &o);
      const double *mass = bcs_transport_lumped_mass(cv.T);
      double V = 0.0;
      for (int64_t a = 0; a < cv.nn; a++) V += mass[a];
      double mn = 0.0;
      for (int k = 0; k < 8; k++) {
        double dt = k < 2 ? 2.0 : 12.0;
        bcs_transport_stats st;
        bcs_err e;
        int s = cavity_step(&cv, dt, &st, &e);
        if (s) fprintf(stderr, "%s\n", e.msg);
        assert_int_equal(s, 0);
        mn = fmin(mn, fmin(st.min_rho / cv.p.rho_phys, st.min_c / cv.p.c_max));
        if (dmp) {
          for (int f = 0; f < 2; f++) {
            double sc = f ? cv.p.c_max : cv.p.rho_phys;
            double defect = fabs(st.rate[f] - st.source[f] - st.inflow[f]) / sc;
            double bound = 1e-10 * 2.0 * V / dt + 1e-12 * (fabs(st.rate[f]) + fabs(st.source[f]) +
                                                           fabs(st.inflow[f])) / sc;
            assert_true(defect <= bound);
          }
        }
        cavity_accept(&cv);
      }
      worst[dmp] = mn;
      cavity_free(&cv);
    }
    printf("tet%d sheared cavity: min(rho/rho_phys, c/c_max) over 8 steps %.3e without "
           "discrete upwinding, %.3e with\n", order == 1 ? 4 : 10, worst[0], worst[1]);
    assert_true(worst[0] < -1e-5);
    assert_true(worst[1] >= -1e-12);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_decay_order),
      cmocka_unit_test(test_balance),
      cmocka_unit_test(test_nonnegative),
      cmocka_unit_test(test_failure_and_dirichlet),
      cmocka_unit_test(test_reuse_factor),
      cmocka_unit_test(test_projections),
      cmocka_unit_test(test_dmp_fix_matrix),
      cmocka_unit_test(test_dmp_sheared),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
