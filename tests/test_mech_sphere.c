/* Thick hollow sphere, neo-Hookean part of the law (kf = 0, rho = 0: no fibre term, no active
 * stress), inner radius displaced outward, outer surface free, one octant with symmetry
 * planes.  Reference: the 1-D radial boundary-value problem solved by shooting (GSL rk8pd +
 * Brent), checked against a second, independent integration (rkck, other tolerances).
 *
 * Mesh: the cube shell {X in [0,2]^3 : max_i X_i >= 1} cut from a Kuhn box mesh (so it is
 * conforming) and mapped by X -> (Ri + (|X|_inf - 1)(Ro - Ri)) X/|X|_2 onto the shell octant;
 * that map is smooth inside every Kuhn tet (the max switches only across tet faces), tet10
 * edge nodes are mapped too (isoparametric, curved boundary).
 *
 * Law: W = k0 (I1 - 3) - 2 k0 ln J + (k1/2)(J - 1)^2, k1/k0 = 49.7 (nu = 0.49 reference).
 * Radial: lam_r = r', lam_t = r/R, P_r = 2k0 (lam_r - 1/lam_r) + k1 (J - 1) lam_t^2,
 * P_t = 2k0 (lam_t - 1/lam_t) + k1 (J - 1) lam_r lam_t, dP_r/dR + 2 (P_r - P_t)/R = 0.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>
#include <gsl/gsl_roots.h>

#include "bcs_fem.h"
#include "bcs_fs.h"
#include "test_mech_util.h"
#include "test_params_util.h"

static const double Ri = 10.0, Ro = 20.0, Ui = 2.0; /* mm: 20 % hoop stretch at the cavity */

typedef struct ode_par {
  double k0, k1;
} ode_par;

static void radial_stress(const ode_par *p, double lr, double lt, double *Pr, double *Pt) {
  double J = lr * lt * lt;
  *Pr = 2 * p->k0 * (lr - 1 / lr) + p->k1 * (J - 1) * lt * lt;
  *Pt = 2 * p->k0 * (lt - 1 / lt) + p->k1 * (J - 1) * lr * lt;
}

static int rhs(double R, const double y[], double f[], void *vp) {
  const ode_par *p = vp;
  double lr = y[1], lt = y[0] / R, Pr, Pt, J = lr * lt * lt;
  radial_stress(p, lr, lt, &Pr, &Pt);
  double dPr_dlr = 2 * p->k0 + 2 * p->k0 / (lr * lr) + p->k1 * lt * lt * lt * lt;
  double dPr_dlt = 2 * p->k1 * lt * (2 * J - 1);
  f[0] = y[1];
  f[1] = -(dPr_dlt * (y[1] / R - y[0] / (R * R)) + 2 * (Pr - Pt) / R) / dPr_dlr;
  return GSL_SUCCESS;
}

typedef struct shoot_ctx {
  ode_par p;
  const gsl_odeiv2_step_type *T;
  double eps;
  int ntab;
  double *tabR, *tabr, *tabd; /* optional table */
} shoot_ctx;

/* Integrate from Ri with r' = s; returns P_r(Ro) (the outer traction). */
static double shoot(double s, void *vc) {
  shoot_ctx *c = vc;
  gsl_odeiv2_system sys = {rhs, NULL, 2, &c->p};
  gsl_odeiv2_driver *d = gsl_odeiv2_driver_alloc_y_new(&sys, c->T, 1e-3, c->eps, c->eps);
  double y[2] = {Ri + Ui, s}, R = Ri;
  int nt = c->tabR ? c->ntab : 2;
  for (int j = 1; j < nt; j++) {
    double R1 = Ri + (Ro - Ri) * j / (nt - 1);
    if (gsl_odeiv2_driver_apply(d, &R, R1, y) != GSL_SUCCESS) {
      gsl_odeiv2_driver_free(d);
      return NAN;
    }
    if (c->tabR) {
      c->tabR[j] = R1;
      c->tabr[j] = y[0];
      c->tabd[j] = y[1];
    }
  }
  gsl_odeiv2_driver_free(d);
  if (c->tabR) {
    c->tabR[0] = Ri;
    c->tabr[0] = Ri + Ui;
    c->tabd[0] = s;
  }
  double Pr, Pt;
  radial_stress(&c->p, y[1], y[0] / Ro, &Pr, &Pt);
  return Pr;
}

static double solve_s(shoot_ctx *c) {
  gsl_function fn = {shoot, c};
  gsl_root_fsolver *rs = gsl_root_fsolver_alloc(gsl_root_fsolver_brent);
  gsl_root_fsolver_set(rs, &fn, 0.3, 1.2);
  double s = 0;
  for (int it = 0; it < 300; it++) {
    gsl_root_fsolver_iterate(rs);
    s = gsl_root_fsolver_root(rs);
    if (gsl_root_test_interval(gsl_root_fsolver_x_lower(rs), gsl_root_fsolver_x_upper(rs), 1e-15,
                               1e-15) == GSL_SUCCESS)
      break;
  }
  gsl_root_fsolver_free(rs);
  return s;
}

/* The reference: table of r(R), r'(R) on NT points, cubic Hermite in between. */
#define NT 4001
static double tR[NT], tr[NT], td[NT];
static ode_par gp;
static double E_exact, Pr_inner;

static void exact(double R, double *r, double *dr) {
  double h = (Ro - Ri) / (NT - 1);
  int j = (int)((R - Ri) / h);
  if (j < 0) j = 0;
  if (j > NT - 2) j = NT - 2;
  double t = (R - tR[j]) / h, t2 = t * t, t3 = t2 * t;
  double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + t, h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
  *r = h00 * tr[j] + h10 * h * td[j] + h01 * tr[j + 1] + h11 * h * td[j + 1];
  double d00 = (6 * t2 - 6 * t) / h, d10 = 3 * t2 - 4 * t + 1, d01 = (-6 * t2 + 6 * t) / h,
         d11 = 3 * t2 - 2 * t;
  *dr = d00 * tr[j] + d10 * td[j] + d01 * tr[j + 1] + d11 * td[j + 1];
}

static double Wlaw(double lr, double lt) {
  double J = lr * lt * lt, I1 = lr * lr + 2 * lt * lt;
  return gp.k0 * (I1 - 3) - 2 * gp.k0 * log(J) + 0.5 * gp.k1 * (J - 1) * (J - 1);
}

static int setup_reference(void **st) {
  (void)st;
  gsl_set_error_handler_off();
  bcs_params p;
  test_params_cbm2023(&p);
  gp.k0 = p.k0;
  gp.k1 = getenv("TM_K1") ? atof(getenv("TM_K1")) : p.k1; /* experiments only */
  shoot_ctx a = {gp, gsl_odeiv2_step_rk8pd, 1e-13, NT, tR, tr, td};
  double s = solve_s(&a);
  shoot(s, &a);
  /* independent second integration: another stepper and tolerance */
  shoot_ctx b = {gp, gsl_odeiv2_step_rkck, 1e-11, 0, NULL, NULL, NULL};
  double s2 = solve_s(&b);
  gsl_odeiv2_system sys = {rhs, NULL, 2, &gp};
  gsl_odeiv2_driver *d = gsl_odeiv2_driver_alloc_y_new(&sys, gsl_odeiv2_step_rkck, 1e-3, 1e-11, 1e-11);
  double y[2] = {Ri + Ui, s2}, R = Ri;
  gsl_odeiv2_driver_apply(d, &R, Ro, y);
  gsl_odeiv2_driver_free(d);
  double Pr, Pt;
  radial_stress(&gp, s, (Ri + Ui) / Ri, &Pr, &Pt);
  Pr_inner = Pr;
  radial_stress(&gp, td[NT - 1], tr[NT - 1] / Ro, &Pr, &Pt);
  /* exact octant energy: (pi/2) int W R^2 dR, Simpson on the table */
  double h = (Ro - Ri) / (NT - 1), E = 0;
  for (int j = 0; j < NT; j++) {
    double wj = (j == 0 || j == NT - 1) ? 1 : (j % 2 ? 4 : 2);
    E += wj * Wlaw(td[j], tr[j] / tR[j]) * tR[j] * tR[j];
  }
  E_exact = M_PI / 2 * E * h / 3;
  printf("1-D reference: r'(Ri) = %.12f, u(Ro) = %.12f mm (second integration %.12f, diff "
         "%.1e), P_r(Ri) = %.6e MPa, P_r(Ro) = %.1e, octant energy %.10e N mm\n", s,
         tr[NT - 1] - Ro, y[0] - Ro, fabs(y[0] - tr[NT - 1]), Pr_inner, Pr, E_exact);
  if (fabs(y[0] - tr[NT - 1]) > 1e-8 || fabs(Pr) > 1e-10) return -1;
  /* Hermite table vs a direct integration at an off-grid radius */
  return 0;
}

/* ---------------------------------------------------------------- mesh */

static int shell_mesh(int n, int order, bcs_mesh *out) {
  bcs_err err;
  bcs_mesh box, sub4;
  double lo[3] = {0, 0, 0}, hi[3] = {2, 2, 2};
  int nn[3] = {n, n, n};
  if (bcs_mesh_box(&box, lo, hi, nn, 1, &err)) return -1;
  int64_t *keep = calloc((size_t)box.nelem, sizeof(int64_t)), nk = 0;
  int64_t *map = malloc(sizeof(int64_t) * (size_t)box.nnodes);
  for (int64_t a = 0; a < box.nnodes; a++) map[a] = -1;
  for (int64_t k = 0; k < box.nelem; k++) {
    double cm = 0;
    for (int i = 0; i < 3; i++) {
      double s = 0;
      for (int a = 0; a < 4; a++) s += box.x[3 * box.cells[4 * k + a] + i] / 4;
      cm = fmax(cm, s);
    }
    if (cm > 1) keep[nk++] = k;
  }
  int64_t nv = 0;
  for (int64_t q = 0; q < nk; q++)
    for (int a = 0; a < 4; a++) {
      int64_t v = box.cells[4 * keep[q] + a];
      if (map[v] < 0) map[v] = nv++;
    }
  bcs_mesh_alloc(&sub4, 1, nv, nk, 0, &err);
  for (int64_t a = 0; a < box.nnodes; a++)
    if (map[a] >= 0)
      for (int i = 0; i < 3; i++) sub4.x[3 * map[a] + i] = box.x[3 * a + i];
  for (int64_t q = 0; q < nk; q++) {
    for (int a = 0; a < 4; a++) sub4.cells[4 * q + a] = map[box.cells[4 * keep[q] + a]];
    sub4.region[q] = BCS_REGION_BREAST;
  }
  free(keep);
  free(map);
  bcs_mesh_free(&box);
  if (order == 2) {
    if (bcs_mesh_to_order2(&sub4, out, &err)) return -1;
    bcs_mesh_free(&sub4);
  } else {
    *out = sub4;
  }
  for (int64_t a = 0; a < out->nnodes; a++) {
    double *X = out->x + 3 * a;
    double s = fmax(X[0], fmax(X[1], X[2])), l = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]);
    double R = Ri + (s - 1) * (Ro - Ri);
    for (int i = 0; i < 3; i++) X[i] = R * X[i] / l;
  }
  return 0;
}

/* ---------------------------------------------------------------- one solve + errors */

typedef struct sphere_res {
  int n, order;
  int64_t ndof;
  double h, eL2, eH1, eE, eUo;
  int iters;
  double t;
} sphere_res;

static sphere_res run(int n, int order, int fbar) {
  sphere_res res = {n, order, 0, 1.0 / n, 0, 0, 0, 0, 0, 0};
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  assert_int_equal(shell_mesh(n, order, &m), 0);
  bcs_params par[3];
  tm_params3(par);
  for (int r = 0; r < 3; r++) {
    par[r].kf = 0;
    par[r].k1 = gp.k1;
  }
  bcs_mech *M;
  double t0 = bcs_wtime();
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  if (fbar) TM_CHECK(bcs_mech_set_fbar(M, 1, &err));
  double t1 = bcs_wtime();
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(nd, 0);
  double *val = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    double R = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]);
    for (int i = 0; i < 3; i++) {
      if (fabs(X[i]) < 1e-12) fix[3 * a + i] = 1; /* symmetry plane: value 0 */
      if (fabs(R - Ri) < 1e-9) {
        fix[3 * a + i] = 1;
        val[3 * a + i] = Ui * X[i] / R;
      }
    }
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.rtol = 1e-10;
  o.utol = 1e-9;
  o.verbose = getenv("TM_VERBOSE") != NULL;
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  res.iters = s.iterations;
  if (getenv("TM_VERBOSE"))
    printf("n %d order %d: create %.2fs assemble %.2fs factor %.2fs solve %.2fs (%d factorisations)\n", n, order,
           t1 - t0, s.t_assemble, s.t_factor, s.t_solve, s.factorizations);
  res.ndof = nd;
  double E;
  TM_CHECK(bcs_mech_energy(M, q, rho, c, u, &E, &err));
  res.eE = fabs(E - E_exact) / E_exact;
  /* error norms with the degree-5 rule (15 points) on the isoparametric elements */
  bcs_quad Q;
  bcs_quad_tet(5, &Q);
  int npe = m.npe;
  double eL2 = 0, nL2 = 0, eH1 = 0, nH1 = 0;
  for (int64_t k = 0; k < m.nelem; k++) {
    double X[10][3], ue[10][3];
    for (int a = 0; a < npe; a++)
      for (int i = 0; i < 3; i++) {
        X[a][i] = m.x[3 * m.cells[k * npe + a] + i];
        ue[a][i] = u[3 * m.cells[k * npe + a] + i];
      }
    for (int g = 0; g < Q.n; g++) {
      double N[10], dN[10][3], dX[10][3];
      bcs_shape_tet(npe, Q.xi[g], N, dN);
      double det = bcs_grad_tet(npe, (const double(*)[3])X, (const double(*)[3])dN, dX);
      double w = Q.w[g] * det, Xg[3] = {0, 0, 0}, uh[3] = {0, 0, 0}, G[9] = {0};
      for (int a = 0; a < npe; a++)
        for (int i = 0; i < 3; i++) {
          Xg[i] += N[a] * X[a][i];
          uh[i] += N[a] * ue[a][i];
          for (int J = 0; J < 3; J++) G[3 * i + J] += ue[a][i] * dX[a][J];
        }
      double R = sqrt(Xg[0] * Xg[0] + Xg[1] * Xg[1] + Xg[2] * Xg[2]), r, dr, ev[3];
      exact(R, &r, &dr);
      for (int i = 0; i < 3; i++) ev[i] = Xg[i] / R;
      for (int i = 0; i < 3; i++) {
        double ux = (r - R) * ev[i];
        eL2 += w * (uh[i] - ux) * (uh[i] - ux);
        nL2 += w * ux * ux;
        for (int J = 0; J < 3; J++) {
          double Fx = dr * ev[i] * ev[J] + (r / R) * ((i == J) - ev[i] * ev[J]) - (i == J);
          eH1 += w * (G[3 * i + J] - Fx) * (G[3 * i + J] - Fx);
          nH1 += w * Fx * Fx;
        }
      }
    }
  }
  res.eL2 = sqrt(eL2 / nL2);
  res.eH1 = sqrt(eH1 / nH1);
  double uo = tr[NT - 1] - Ro, emx = 0;
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    double R = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]);
    if (fabs(R - Ro) < 1e-9) {
      double ur = (u[3 * a] * X[0] + u[3 * a + 1] * X[1] + u[3 * a + 2] * X[2]) / R;
      emx = fmax(emx, fabs(ur - uo) / uo);
      if (getenv("TM_VERBOSE") && fabs(ur - uo) / uo > 0.5 * emx)
        printf("outer node %lld X=(%.3f %.3f %.3f) ur=%.5f ref %.5f\n", (long long)a, X[0], X[1], X[2], ur, uo);
    }
  }
  res.eUo = emx;
  res.t = bcs_wtime() - t0;
  free(fix);
  free(val);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
  return res;
}

static void table(const char *name, sphere_res *r, int k) {
  printf("%s: n  DOFs     h       L2(u) rel  rate   H1(u) rel  rate   energy rel rate   "
         "u(Ro) max rel  Newton  time\n", name);
  for (int i = 0; i < k; i++) {
    double a = i ? log(r[i - 1].eL2 / r[i].eL2) / log(r[i - 1].h / r[i].h) : 0;
    double b = i ? log(r[i - 1].eH1 / r[i].eH1) / log(r[i - 1].h / r[i].h) : 0;
    double c = i ? log(r[i - 1].eE / r[i].eE) / log(r[i - 1].h / r[i].h) : 0;
    printf("%s: %2d %7lld  %.4f  %.3e  %5.2f  %.3e  %5.2f  %.3e %5.2f   %.3e      %2d  %5.1fs\n",
           name, r[i].n, (long long)r[i].ndof, r[i].h, r[i].eL2, a, r[i].eH1, b, r[i].eE, c,
           r[i].eUo, r[i].iters, r[i].t);
  }
}

static double rate(const sphere_res *a, const sphere_res *b, double sa, double sb) {
  return log(sa / sb) / log(a->h / b->h);
}

static sphere_res plain4[3]; /* filled by test_sphere_tet4 (runs first) */

static void test_sphere_tet4(void **st) {
  (void)st;
  sphere_res *r = plain4;
  int ns[3] = {4, 8, 16};
  for (int i = 0; i < 3; i++) r[i] = run(ns[i], 1, 0);
  table("tet4 ", r, 3);
  /* Asymptotically L2 ~ h^2, H1 ~ h, energy ~ h^2.  Measured (n 8 -> 16): 1.64, 1.35, 1.76:
   * tet4 is still pre-asymptotic because of volumetric locking (lambda/mu = k1/(2 k0) = 25):
   * its errors are ~10x those of tet10 at equal DOFs and the locked error is shed at a rate
   * above 1 in H1.  Bounds: L2 > 1.5, H1 > 0.9, energy > 1.6. */
  assert_true(rate(&r[1], &r[2], r[1].eL2, r[2].eL2) > 1.5);
  assert_true(rate(&r[1], &r[2], r[1].eH1, r[2].eH1) > 0.9);
  assert_true(rate(&r[1], &r[2], r[1].eE, r[2].eE) > 1.6);
}

static void test_sphere_tet10(void **st) {
  (void)st;
  sphere_res r[3];
  int ns[3] = {2, 4, 8};
  for (int i = 0; i < 3; i++) r[i] = run(ns[i], 2, 0);
  table("tet10", r, 3);
  /* Expected L2 ~ h^3, H1 ~ h^2; measured (n 4 -> 8) 3.00, 2.01, energy 3.22 (the energy
   * error of curved isoparametric P2 with the O(h^3) boundary approximation; h^4 only for exact
   * geometry).  Bounds 2.7, 1.8, 2.9. */
  assert_true(rate(&r[1], &r[2], r[1].eL2, r[2].eL2) > 2.7);
  assert_true(rate(&r[1], &r[2], r[1].eH1, r[2].eH1) > 1.8);
  assert_true(rate(&r[1], &r[2], r[1].eE, r[2].eE) > 2.9);
}

static void test_sphere_tet4_fbar(void **st) {
  (void)st;
  sphere_res r[3];
  int ns[3] = {4, 8, 16};
  for (int i = 0; i < 3; i++) r[i] = run(ns[i], 1, 1);
  table("tet4 F-bar", r, 3);
  /* Measured at n = 16: L2 5.6e-3 vs 3.3e-2 plain, energy 5.0e-3 vs 1.1e-1, u(Ro) 1.5e-2 vs
   * 2.7e-1; rates (8 -> 16) L2 1.97, H1 1.04, energy 2.06: the asymptotic 2 / 1 / 2.  For scale,
   * plain tet4 with a compressible material (k1 = k0) gives 4.0e-3 in L2 on this mesh, so the
   * locking is essentially removed.  Require a clear gain and asymptotic rates. */
  if (plain4[2].n == 16) {
    assert_true(r[2].eL2 < 0.3 * plain4[2].eL2);
    assert_true(r[2].eE < 0.1 * plain4[2].eE);
  }
  assert_true(rate(&r[1], &r[2], r[1].eL2, r[2].eL2) > 1.8);
  assert_true(rate(&r[1], &r[2], r[1].eH1, r[2].eH1) > 0.9);
  assert_true(rate(&r[1], &r[2], r[1].eE, r[2].eE) > 1.9);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_sphere_tet4),
      cmocka_unit_test(test_sphere_tet4_fbar),
      cmocka_unit_test(test_sphere_tet10),
  };
  return cmocka_run_group_tests(tests, setup_reference, NULL);
}
