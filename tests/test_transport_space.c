/* Transport: spatial convergence against analytic diffusion modes (tet4, tet10) and the
 * C^-1 scaling of the effective diffusivity under a uniform stretch.
 *
 * Problem (sources off, constant D): long box [0,L]x[0,W]x[0,W], L = 8, W = 1 mm.
 *   rho/rho_phys = sin(pi x / (2L)) exp(-k_r t): Dirichlet 0 on x = 0, zero flux elsewhere,
 *                  k_r = D_rho (pi/(2L))^2 / lx^2;
 *   c/c_max      = 1 + 0.5 cos(pi x / L) exp(-k_c t): zero flux everywhere,
 *                  k_c = D_c (pi/L)^2 / lx^2;
 * with C = diag(lx^2, ly^2, lz^2) (identity when lx = ly = lz = 1): in reference coordinates
 * the flux is -D C^-1 Grad u, so a mode along x decays with D/lx^2.
 * Both modes are eigenfunctions of the continuous operator, so backward Euler in time with
 * EXACT space gives the amplitude (1 + k dt)^-n: comparing the FE solution with that
 * time-discrete exact solution isolates the spatial error (no tiny dt needed; the time
 * order is tested separately in test_transport_time).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "test_transport_util.h"

#define LBOX 8.0
#define WBOX 1.0

typedef struct mode_ctx {
  int field;      /* 0 rho (sin), 1 c (cos) */
  double amp;     /* current amplitude factor */
} mode_ctx;

static double mode_exact(const double *x, void *vctx) {
  const mode_ctx *m = vctx;
  if (m->field == 0) return m->amp * sin(M_PI * x[0] / (2.0 * LBOX));
  return 1.0 + 0.5 * m->amp * cos(M_PI * x[0] / LBOX);
}

typedef struct run_out {
  double err[2];   /* RMS error vs time-discrete exact, scaled */
  double Dratio[2];/* effective diffusivity (from the mode amplitude) * lx^2 / D */
  double h;
  int64_t nnodes;
  int iters;
} run_out;

/* Run nsteps of dt on an N x N/8 x N/8 box of order `order` with C = diag(l^2). */
static void run_modes(int N, int order, int p2, const double l[3], int nsteps, double dt,
                      run_out *o) {
  bcs_err e;
  bcs_err_clear(&e);
  bcs_mesh m;
  memset(&m, 0, sizeof m);
  double lo[3] = {0, 0, 0}, hi[3] = {LBOX, WBOX, WBOX};
  int n[3] = {N, N / 8 > 0 ? N / 8 : 1, N / 8 > 0 ? N / 8 : 1};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, order, &e), 0);
  const double D[2] = {0.5, 0.2};
  bcs_params p;
  tt_params_pure_diffusion(&p, D[0], D[1]);
  bcs_transport *T = NULL;
  int s = bcs_transport_create(&T, &m, &p, &e);
  if (s) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(s, 0);
  bcs_transport_opts to;
  bcs_transport_opts_default(&to);
  to.tet10_p2 = p2;
  bcs_transport_set_opts(T, &to);
  int64_t nn = m.nnodes;
  /* Dirichlet rho = 0 on x = 0 only */
  unsigned char *fix = calloc(2 * nn, 1);
  double *val = tt_alloc(2 * nn);
  for (int64_t a = 0; a < nn; a++)
    if (fabs(m.x[3 * a]) < 1e-12) fix[2 * a] = 1;
  assert_int_equal(bcs_transport_set_dirichlet(T, fix, val, &e), 0);
  int nqp = bcs_transport_nqp(T);
  double *C = tt_alloc(9 * (size_t)(m.nelem * nqp));
  for (int64_t i = 0; i < m.nelem * nqp; i++) {
    C[9 * i + 0] = l[0] * l[0];
    C[9 * i + 4] = l[1] * l[1];
    C[9 * i + 8] = l[2] * l[2];
  }
  double *rho = tt_alloc(nn), *c = tt_alloc(nn), *rho1 = tt_alloc(nn), *c1 = tt_alloc(nn);
  for (int64_t a = 0; a < nn; a++) {
    double x = m.x[3 * a];
    rho[a] = p.rho_phys * sin(M_PI * x / (2.0 * LBOX));
    c[a] = p.c_max * (1.0 + 0.5 * cos(M_PI * x / LBOX));
  }
  double k[2] = {D[0] * pow(M_PI / (2.0 * LBOX), 2) / (l[0] * l[0]),
                 D[1] * pow(M_PI / LBOX, 2) / (l[0] * l[0])};
  o->iters = 0;
  for (int st = 0; st < nsteps; st++) {
    memcpy(rho1, rho, sizeof(double) * nn);
    memcpy(c1, c, sizeof(double) * nn);
    bcs_transport_stats ts;
    s = bcs_transport_step(T, dt, rho, c, C, NULL, NULL, rho1, c1, &ts, &e);
    if (s) fprintf(stderr, "%s\n", e.msg);
    assert_int_equal(s, 0);
    o->iters += ts.iterations;
    memcpy(rho, rho1, sizeof(double) * nn);
    memcpy(c, c1, sizeof(double) * nn);
  }
  for (int f = 0; f < 2; f++) {
    mode_ctx mc = {f, pow(1.0 + k[f] * dt, -nsteps)};
    o->err[f] = tt_l2_error(&m, f ? c : rho, f ? p.c_max : p.rho_phys, mode_exact, &mc);
    /* amplitude by lumped projection on the mode shape -> effective k -> D ratio */
    const double *ms = bcs_transport_lumped_mass(T);
    double num = 0.0, den = 0.0;
    for (int64_t a = 0; a < nn; a++) {
      double x = m.x[3 * a];
      double sh = f ? cos(M_PI * x / LBOX) : sin(M_PI * x / (2.0 * LBOX));
      double v = f ? (c[a] / p.c_max - 1.0) / 0.5 : rho[a] / p.rho_phys;
      num += ms[a] * v * sh;
      den += ms[a] * sh * sh;
    }
    double amp = num / den;
    double keff = (pow(amp, -1.0 / nsteps) - 1.0) / dt;
    double kwave = f ? M_PI / LBOX : M_PI / (2.0 * LBOX);
    o->Dratio[f] = keff / (kwave * kwave) * l[0] * l[0] / D[f];
  }
  o->h = LBOX / N;
  o->nnodes = nn;
  free(fix); free(val); free(C); free(rho); free(c); free(rho1); free(c1);
  bcs_transport_destroy(T);
  bcs_mesh_free(&m);
}

static void convergence(int order, int p2, const int *Ns, int nN, double rate_lo,
                        double rate_hi, run_out *o) {
  const double l[3] = {1, 1, 1};
  printf("tet%d%s spatial convergence (10 steps of 4 h, error vs time-discrete exact):\n",
         order == 1 ? 4 : 10, order == 1 ? "" : (p2 ? " P2 Galerkin" : " P1 sub-tets"));
  printf("   N   nodes        h    err_rho    rate     err_c    rate   Dratio_rho Dratio_c\n");
  for (int i = 0; i < nN; i++) {
    run_modes(Ns[i], order, p2, l, 10, 4.0, &o[i]);
    if (i == 0)
      printf("%4d %7lld %8.4f  %.3e     -   %.3e     -    %.6f  %.6f\n", Ns[i],
             (long long)o[i].nnodes, o[i].h, o[i].err[0], o[i].err[1], o[i].Dratio[0],
             o[i].Dratio[1]);
    else
      printf("%4d %7lld %8.4f  %.3e  %5.2f  %.3e  %5.2f   %.6f  %.6f\n", Ns[i],
             (long long)o[i].nnodes, o[i].h, o[i].err[0],
             tt_rate(o[i - 1].err[0], o[i].err[0], o[i - 1].h, o[i].h), o[i].err[1],
             tt_rate(o[i - 1].err[1], o[i].err[1], o[i - 1].h, o[i].h), o[i].Dratio[0],
             o[i].Dratio[1]);
  }
  /* assert the rate of the finest pair for both fields */
  for (int f = 0; f < 2; f++) {
    double r = tt_rate(o[nN - 2].err[f], o[nN - 1].err[f], o[nN - 2].h, o[nN - 1].h);
    assert_true(r >= rate_lo && r <= rate_hi);
    assert_true(o[nN - 1].err[f] < o[0].err[f]);
  }
}

static run_out g_tet4[4]; /* kept for the tet10 comparison */

/* tet4 with lumped mass: the L2 error of P1 is O(h^2) (lumping and nodal quadrature keep
 * second order).  Bounds [1.8, 2.3]: asymptotic 2, the finest pair is in the asymptotic
 * range (h/L <= 1/16) and the Kuhn mesh refines self-similarly (measured 1.98, 1.98). */
static void test_space_tet4(void **state) {
  (void)state;
  const int Ns[] = {8, 16, 32, 64};
  convergence(1, 0, Ns, 4, 1.8, 2.3, g_tet4);
}

/* tet10, default P1 on the 8 sub-tets: a P1 method on the tet10 nodes (spacing h/2), so
 * O(h^2) like tet4; same bounds [1.8, 2.3] (measured 1.99, 2.00).  Its error on N must be
 * within 3x of tet4 on 2N (same nodes; measured 1.4x and 2.1x): a wrong sub-tet split or
 * coefficient assignment shows up as a larger constant or a lower rate. */
static void test_space_tet10_subtet(void **state) {
  (void)state;
  const int Ns[] = {8, 16, 32};
  run_out o[3];
  convergence(2, 0, Ns, 3, 1.8, 2.3, o);
  if (g_tet4[3].h > 0.0)
    for (int f = 0; f < 2; f++) assert_true(o[2].err[f] < 3.0 * g_tet4[3].err[f]);
}

/* tet10 P2 Galerkin (opts.tet10_p2) with HRZ lumping: HRZ is exact only for linear functions
 * (corner V/32, edge 7V/48; it integrates L_i^2 as 0.14 V instead of 0.1 V), so the mass
 * term has an O(h^2) consistency error and the L2 error is O(h^2), not the O(h^3) of
 * consistent-mass P2 (measured 2.03, 2.04).  Bounds [1.8, 2.3]. */
static void test_space_tet10_p2(void **state) {
  (void)state;
  const int Ns[] = {8, 16, 32};
  run_out o[3];
  convergence(2, 1, Ns, 3, 1.8, 2.3, o);
}

/* C = diag(lx^2, ly^2, lz^2): the x-modes must decay with D / lx^2.  The effective
 * diffusivity from the mode amplitude matches D / lx^2 within 1 % on N = 32 (the spatial
 * error there is ~1e-3, see the convergence tables) while ignoring C would give a ratio of
 * lx^2 = 2.25: the check discriminates by a factor > 100. */
static void test_stretch(void **state) {
  (void)state;
  const double l[3] = {1.5, 0.8, 1.1};
  for (int order = 1; order <= 2; order++) {
    run_out o, oi;
    run_modes(32, order, 0, l, 10, 4.0, &o);
    const double one[3] = {1, 1, 1};
    run_modes(32, order, 0, one, 10, 4.0, &oi);
    printf("tet%d stretch lx=1.5: Dratio rho %.6f c %.6f (identity C: %.6f %.6f); "
           "err rho %.3e c %.3e (identity %.3e %.3e)\n", order == 1 ? 4 : 10, o.Dratio[0],
           o.Dratio[1], oi.Dratio[0], oi.Dratio[1], o.err[0], o.err[1], oi.err[0], oi.err[1]);
    for (int f = 0; f < 2; f++) {
      assert_true(fabs(o.Dratio[f] - 1.0) < 0.01);
      /* stretched along x the mesh is effectively coarser by lx in the scaled problem:
       * error at most lx^2 = 2.25 x (plus margin) the identity-C error */
      assert_true(o.err[f] < 3.0 * oi.err[f] + 1e-6);
    }
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_space_tet4),
      cmocka_unit_test(test_space_tet10_subtet),
      cmocka_unit_test(test_space_tet10_p2),
      cmocka_unit_test(test_stretch),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
