/* 100x stiffness contrast (cavity phi = 0.01 against healthy phi = 1) at near-
 * incompressibility (k1/k0 ~ 50): a bilayer bar in uniaxial strain.
 *
 * Box [0,L]x[0,1]x[0,1]; the half x > L/2 has phi = 0.01 (region cavity), the other half
 * phi = 1.  Lateral displacements are held at zero everywhere and u_x = 0 at x = 0,
 * u_x = delta at x = L, so each layer deforms homogeneously with F = diag(lambda_i, 1, 1).
 * Equilibrium: the nominal stress P11 = lambda S11(lambda) is equal in both layers and
 * lambda_1 L/2 + lambda_2 L/2 = L + delta.  The reference solves these two scalar equations
 * with the real kernel (bcs_stress) by nested bisection to 1e-14; the interface is a mesh
 * plane, so tet4 and tet10 must reproduce the piecewise-linear answer to solver tolerance.
 * Tension and compression, plain tet4, F-bar tet4 and tet10. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "test_mech_util.h"

#define L_BAR 4.0

static double P11(const bcs_params *p, double phi, double lam) {
  bcs_ipstate q;
  bcs_ipstate_healthy(&q);
  q.phi = phi;
  double C[9] = {lam * lam, 0, 0, 0, 1, 0, 0, 0, 1}, S[9];
  if (bcs_stress(p, &q, 0.0, 0.0, C, S, NULL, NULL, NULL)) return NAN;
  return lam * S[0];
}

/* stretch of the soft layer carrying nominal stress P (P11 is increasing in lambda) */
static double soft_stretch(const bcs_params *p, double P) {
  double a = 0.05, b = 5.0;
  for (int it = 0; it < 200; it++) {
    double m = 0.5 * (a + b);
    if (P11(p, 0.01, m) < P) a = m;
    else b = m;
  }
  return 0.5 * (a + b);
}

static void reference(const bcs_params *p, double delta, double *l1, double *l2) {
  double a = 0.3, b = 3.0; /* stiff-layer stretch */
  for (int it = 0; it < 200; it++) {
    double m = 0.5 * (a + b);
    double len = 0.5 * L_BAR * (m + soft_stretch(p, P11(p, 1.0, m)));
    if (len < L_BAR + delta) a = m;
    else b = m;
  }
  *l1 = 0.5 * (a + b);
  *l2 = soft_stretch(p, P11(p, 1.0, *l1));
}

static void bilayer(int order, int fbar, double delta) {
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {L_BAR, 1, 1};
  int n[3] = {8, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, order, &err));
  for (int64_t k = 0; k < m.nelem; k++) {
    double xc = 0;
    for (int j = 0; j < 4; j++) xc += 0.25 * m.x[3 * m.cells[(size_t)m.npe * k + j]];
    m.region[k] = xc > 0.5 * L_BAR ? BCS_REGION_CAVITY : BCS_REGION_BREAST;
  }
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  if (fbar) TM_CHECK(bcs_mech_set_fbar(M, 1, &err));
  int nqp = bcs_mech_nqp(M);
  bcs_ipstate *q = tm_states(&m, nqp);
  for (int64_t k = 0; k < m.nelem; k++)
    if (m.region[k] == BCS_REGION_CAVITY)
      for (int g = 0; g < nqp; g++) q[k * nqp + g].phi = 0.01;
  int nd = 3 * (int)m.nnodes;
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0);
  double *u = tm_const(nd, 0), *val = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  for (int64_t a = 0; a < m.nnodes; a++) {
    double X = m.x[3 * a];
    fix[3 * a + 1] = fix[3 * a + 2] = 1;
    if (X < 1e-12) fix[3 * a] = 1;
    if (X > L_BAR - 1e-12) {
      fix[3 * a] = 1;
      val[3 * a] = delta;
    }
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.rtol = 1e-12;
  o.atol = 1e-14;
  o.utol = 1e-12;
  o.max_iter = 60;
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  double l1, l2;
  reference(&par[0], delta, &l1, &l2);
  double emax = 0;
  for (int64_t a = 0; a < m.nnodes; a++) {
    double X = m.x[3 * a];
    double ux = X <= 0.5 * L_BAR ? (l1 - 1) * X : (l1 - 1) * 0.5 * L_BAR + (l2 - 1) * (X - 0.5 * L_BAR);
    emax = fmax(emax, fabs(u[3 * a] - ux));
  }
  printf("bilayer tet%d%s delta %+.2f: stretches %.6f (phi 1) %.6f (phi 0.01), P11 %.3e MPa, "
         "%d Newton its, max |u - u_ref| = %.2e mm\n", order == 1 ? 4 : 10, fbar ? " F-bar" : "",
         delta, l1, l2, P11(&par[0], 1.0, l1), s.iterations, emax);
  assert_true(s.converged);
  /* the soft layer takes nearly all of the stretch: the contrast is real */
  assert_true(fabs(l2 - 1) > 20 * fabs(l1 - 1));
  /* tolerance: Newton stops at |du| <= 1e-12 mm; 1e-9 mm leaves room for conditioning
   * (contrast 100, k1/k0 50 -> condition ~ 1e4 larger than a homogeneous bar) */
  assert_true(emax < 1e-9);
  free(fix);
  free(val);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

static void test_contrast_tet4(void **st) {
  (void)st;
  bilayer(1, 0, 0.4);
  bilayer(1, 0, -0.4);
}
static void test_contrast_tet4_fbar(void **st) {
  (void)st;
  bilayer(1, 1, 0.4);
  bilayer(1, 1, -0.4);
}
static void test_contrast_tet10(void **st) {
  (void)st;
  bilayer(2, 0, 0.4);
  bilayer(2, 0, -0.4);
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_contrast_tet4),
                                     cmocka_unit_test(test_contrast_tet4_fbar),
                                     cmocka_unit_test(test_contrast_tet10)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
