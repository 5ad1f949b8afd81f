/* Mechanics core (issue 3): assembled tangent vs finite differences, patch test, objectivity,
 * plastic stress-free state, active contraction of a block, failure reporting, thread-count
 * independence of the assembly. */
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
#include <gsl/gsl_roots.h>

#include "test_mech_util.h"

/* ---------------------------------------------------------------- private neo-Hookean law
 * S = mu (I - C^-1) + lam ln J C^-1 : an independent law with a hand-derived tangent, so the
 * assembly check does not depend on the kernels under test elsewhere. */
static void inv3(const double A[9], double B[9], double *det) {
  double d = A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6]) +
             A[2] * (A[3] * A[7] - A[4] * A[6]);
  B[0] = (A[4] * A[8] - A[5] * A[7]) / d;
  B[1] = (A[2] * A[7] - A[1] * A[8]) / d;
  B[2] = (A[1] * A[5] - A[2] * A[4]) / d;
  B[3] = (A[5] * A[6] - A[3] * A[8]) / d;
  B[4] = (A[0] * A[8] - A[2] * A[6]) / d;
  B[5] = (A[2] * A[3] - A[0] * A[5]) / d;
  B[6] = (A[3] * A[7] - A[4] * A[6]) / d;
  B[7] = (A[1] * A[6] - A[0] * A[7]) / d;
  B[8] = (A[0] * A[4] - A[1] * A[3]) / d;
  *det = d;
}

static int nh_stress(void *ctx, const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                     const double C[9], double S[9], double dSdC[81]) {
  (void)ctx;
  (void)rho;
  (void)c;
  double mu = 2 * p->k0 * q->phi, lam = p->k1 * q->phi, Ci[9], detC;
  inv3(C, Ci, &detC);
  if (!(detC > 0)) return BCS_ENUM;
  double lnJ = 0.5 * log(detC);
  for (int i = 0; i < 9; i++) S[i] = mu * ((i % 4 == 0) - Ci[i]) + lam * lnJ * Ci[i];
  if (dSdC)
    for (int I = 0; I < 3; I++)
      for (int J = 0; J < 3; J++)
        for (int K = 0; K < 3; K++)
          for (int L = 0; L < 3; L++) {
            double dCi = -0.5 * (Ci[3 * I + K] * Ci[3 * J + L] + Ci[3 * I + L] * Ci[3 * J + K]);
            dSdC[((I * 3 + J) * 3 + K) * 3 + L] =
                -mu * dCi + lam * (0.5 * Ci[3 * I + J] * Ci[3 * K + L] + lnJ * dCi);
          }
  return 0;
}

/* deterministic pseudo-random numbers in [-1, 1] */
static double prand(unsigned *s) {
  *s = *s * 1103515245u + 12345u;
  return ((*s >> 8) & 0xffff) / 32767.5 - 1.0;
}

/* Heterogeneous state: plastic stretches, rotated frames, kappa < 1/3, varying phi, rho, c. */
static void rough_state(const bcs_mesh *m, bcs_ipstate *q, double *rho, double *c, double *u,
                        const bcs_params *p, double rho_scale) {
  unsigned s = 12345;
  for (int64_t i = 0; i < m->nelem * 4; i++) {
    bcs_ipstate_healthy(&q[i]);
    q[i].phi = 0.6 + 0.3 * prand(&s);
    q[i].kappa = 0.2 + 0.05 * prand(&s);
    for (int k = 0; k < 3; k++) q[i].lp[k] = 1.0 + 0.08 * prand(&s);
    double ax[3] = {prand(&s), prand(&s), 1.0}, Q[9];
    tm_rotation(ax, 0.7 * prand(&s), Q);
    for (int k = 0; k < 3; k++) {
      q[i].a0[k] = Q[3 * k];
      q[i].s0[k] = Q[3 * k + 1];
      q[i].n0[k] = Q[3 * k + 2];
    }
  }
  for (int64_t a = 0; a < m->nnodes; a++) {
    const double *X = m->x + 3 * a;
    rho[a] = rho_scale * p->rho_phys * (0.8 + 0.3 * sin(X[0] + 2 * X[1]));
    c[a] = p->c_max * (0.5 + 0.4 * cos(3 * X[2] - X[0]));
    u[3 * a + 0] = 0.08 * sin(X[1] + X[2]) + 0.01 * prand(&s);
    u[3 * a + 1] = 0.06 * X[0] * X[2] + 0.01 * prand(&s);
    u[3 * a + 2] = -0.05 * X[2] * X[2] + 0.03 * X[0] + 0.01 * prand(&s);
  }
}

/* Assembled tangent vs central differences of the assembled internal force, every column.
 * Step h = 1e-6 mm on a unit box: truncation ~ h^2 f''' ~ 1e-12 relative, round-off
 * ~ eps |f| / h ~ 1e-10 relative; 1e-6 leaves margin yet catches any missing term (dropping
 * the geometric stiffness alone gives ~1e-2 here). */
static double tangent_fd_error(int order, int real_law, int fbar) {
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, order, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  if (!real_law) bcs_mech_set_stress(M, nh_stress, NULL);
  if (fbar) TM_CHECK(bcs_mech_set_fbar(M, 1, &err));
  bcs_ipstate *q = tm_states(&m, 4);
  int nd = 3 * (int)m.nnodes;
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(nd, 0);
  rough_state(&m, q, rho, c, u, &par[0], 1.0);
  double *f = tm_const(nd, 0), *fp = tm_const(nd, 0), *fm = tm_const(nd, 0);
  TM_CHECK(bcs_mech_assemble(M, q, rho, c, u, f, 1, &err));
  int nn;
  const int *Ap, *Ai;
  const double *Ax;
  bcs_mech_matrix(M, &nn, &Ap, &Ai, &Ax);
  assert_int_equal(nn, nd);
  double kmax = 0, emax = 0, asym = 0;
  for (int p = 0; p < Ap[nd]; p++) kmax = fmax(kmax, fabs(Ax[p]));
  const double h = 1e-6;
  double *col = tm_const(nd, 0);
  for (int j = 0; j < nd; j++) {
    double u0 = u[j];
    u[j] = u0 + h;
    TM_CHECK(bcs_mech_assemble(M, q, rho, c, u, fp, 0, &err));
    u[j] = u0 - h;
    TM_CHECK(bcs_mech_assemble(M, q, rho, c, u, fm, 0, &err));
    u[j] = u0;
    for (int i = 0; i < nd; i++) col[i] = (fp[i] - fm[i]) / (2 * h);
    for (int p = Ap[j]; p < Ap[j + 1]; p++) {
      emax = fmax(emax, fabs(col[Ai[p]] - Ax[p]));
      col[Ai[p]] = 0;
    }
    for (int i = 0; i < nd; i++) emax = fmax(emax, fabs(col[i])); /* outside the pattern */
  }
  /* symmetry of the assembled tangent (hyperelastic at fixed state) */
  for (int j = 0; j < nd; j++)
    for (int p = Ap[j]; p < Ap[j + 1]; p++) {
      int i = Ai[p];
      for (int r = Ap[i]; r < Ap[i + 1]; r++)
        if (Ai[r] == j) asym = fmax(asym, fabs(Ax[r] - Ax[p]));
    }
  printf("tangent FD order %d%s (%s law): max|K - K_fd| / max|K| = %.2e, asymmetry %.2e\n", order,
         fbar ? " F-bar" : "", real_law ? "bcs_stress" : "private neo-Hookean", emax / kmax,
         asym / kmax);
  assert_true(asym / kmax < 1e-10);
  free(col);
  free(f);
  free(fp);
  free(fm);
  free(q);
  free(rho);
  free(c);
  free(u);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
  return emax / kmax;
}

static void test_tangent_fd(void **st) {
  (void)st;
  assert_true(tangent_fd_error(1, 0, 0) < 1e-6);
  assert_true(tangent_fd_error(2, 0, 0) < 1e-6);
  assert_true(tangent_fd_error(1, 1, 0) < 1e-6);
  assert_true(tangent_fd_error(2, 1, 0) < 1e-6);
  assert_true(tangent_fd_error(1, 0, 1) < 1e-6);
  assert_true(tangent_fd_error(1, 1, 1) < 1e-6);
}

static bcs_newton_opts tight_opts(void) {
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.rtol = 1e-12;
  o.atol = 1e-14;
  o.utol = 1e-12;
  o.max_iter = 30;
  return o;
}

/* Patch test: u = (F0 - I) X on every boundary node of a box with a homogeneous but
 * anisotropic, plastically deformed, actively contracting material; the interior must follow to
 * round-off (1e-10 mm on a unit box; Newton is run to 1e-12). */
static void patch(int order, int fbar) {
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {3, 3, 3};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, order, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  if (fbar) TM_CHECK(bcs_mech_set_fbar(M, 1, &err));
  bcs_ipstate *q = tm_states(&m, 4);
  double Qf[9], ax[3] = {1, 2, 3};
  tm_rotation(ax, 0.4, Qf);
  for (int64_t i = 0; i < m.nelem * 4; i++) {
    q[i].kappa = 0.22;
    q[i].lp[0] = 1.05;
    q[i].lp[1] = 0.97;
    q[i].lp[2] = 0.99;
    for (int k = 0; k < 3; k++) {
      q[i].a0[k] = Qf[3 * k];
      q[i].s0[k] = Qf[3 * k + 1];
      q[i].n0[k] = Qf[3 * k + 2];
    }
  }
  int nd = 3 * (int)m.nnodes;
  double *rho = tm_const(m.nnodes, par[0].rho_phys), *c = tm_const(m.nnodes, 0.3 * par[0].c_max);
  double *u = tm_const(nd, 0), *val = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  const double F0[9] = {1.10, 0.05, 0.02, -0.03, 0.95, 0.04, 0.01, 0.02, 1.05};
  int nint = 0;
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    int b = tm_on_box_boundary(X, lo, hi);
    nint += !b;
    double x[3];
    tm_matvec(F0, X, x);
    for (int i = 0; i < 3; i++) {
      fix[3 * a + i] = (unsigned char)b;
      val[3 * a + i] = x[i] - X[i];
    }
  }
  assert_true(nint >= 8);
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o = tight_opts();
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  double emax = 0;
  for (int i = 0; i < nd; i++) emax = fmax(emax, fabs(u[i] - val[i]));
  printf("patch test order %d%s: %d interior nodes, %d Newton iterations, max |u - (F0-I)X| = %.2e "
         "mm\n", order, fbar ? " F-bar" : "", nint, s.iterations, emax);
  assert_true(s.converged);
  assert_true(emax < 1e-10);
  free(fix);
  free(val);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

static void test_patch_tet4(void **st) {
  (void)st;
  patch(1, 0);
  patch(1, 1);
}
static void test_patch_tet10(void **st) {
  (void)st;
  patch(2, 0);
}

/* Objectivity: solve a non-homogeneous problem (bottom clamped, top sheared and compressed,
 * sides free) with heterogeneous state; then prescribe the rotated boundary positions
 * Q (X + u1) and solve again from the rigidly rotated reference.  Expect x2 = Q x1, the same S
 * at every point and reactions rotated by Q (relative 1e-9: both solves converge to 1e-12). */
static void test_objectivity(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, 2, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u1 = tm_const(nd, 0);
  rough_state(&m, q, rho, c, u1, &par[0], 0.3);
  memset(u1, 0, sizeof(double) * (size_t)nd);
  double *val = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    if (X[2] < 1e-12 || X[2] > 1 - 1e-12)
      for (int i = 0; i < 3; i++) fix[3 * a + i] = 1;
    if (X[2] > 1 - 1e-12) {
      val[3 * a + 0] = 0.15 * X[1];
      val[3 * a + 1] = 0.05 * X[0] * X[0];
      val[3 * a + 2] = -0.1;
    }
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o = tight_opts();
  bcs_newton_stats s1, s2;
  o.verbose = getenv("TM_VERBOSE") != NULL;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u1, &o, &s1, &err));
  double *S1 = tm_const(9 * m.nelem * 4, 0), *S2 = tm_const(9 * m.nelem * 4, 0);
  double *f1 = tm_const(nd, 0), *f2 = tm_const(nd, 0), *u2 = tm_const(nd, 0);
  TM_CHECK(bcs_mech_qp_S(M, q, rho, c, u1, S1, &err));
  TM_CHECK(bcs_mech_assemble(M, q, rho, c, u1, f1, 0, &err));
  double Q[9], ax[3] = {0.3, -1, 0.5};
  tm_rotation(ax, 0.9, Q); /* about 52 degrees */
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    double x1[3] = {X[0] + u1[3 * a], X[1] + u1[3 * a + 1], X[2] + u1[3 * a + 2]}, x2[3], QX[3];
    tm_matvec(Q, x1, x2);
    tm_matvec(Q, X, QX);
    for (int i = 0; i < 3; i++) {
      val[3 * a + i] = fix[3 * a + i] ? x2[i] - X[i] : 0.0;
      u2[3 * a + i] = QX[i] - X[i];
    }
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u2, &o, &s2, &err));
  TM_CHECK(bcs_mech_qp_S(M, q, rho, c, u2, S2, &err));
  TM_CHECK(bcs_mech_assemble(M, q, rho, c, u2, f2, 0, &err));
  double ex = 0, eS = 0, Smax = 0, ef = 0, fmx = 0;
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    double x1[3] = {X[0] + u1[3 * a], X[1] + u1[3 * a + 1], X[2] + u1[3 * a + 2]}, Qx1[3], Qf1[3];
    tm_matvec(Q, x1, Qx1);
    tm_matvec(Q, f1 + 3 * a, Qf1);
    for (int i = 0; i < 3; i++) {
      ex = fmax(ex, fabs(X[i] + u2[3 * a + i] - Qx1[i]));
      if (fix[3 * a + i]) {
        ef = fmax(ef, fabs(f2[3 * a + i] - Qf1[i]));
        fmx = fmax(fmx, fabs(f1[3 * a + i]));
      }
    }
  }
  for (int64_t i = 0; i < 9 * m.nelem * 4; i++) {
    eS = fmax(eS, fabs(S1[i] - S2[i]));
    Smax = fmax(Smax, fabs(S1[i]));
  }
  printf("objectivity: Newton %d / %d iterations; max|x2 - Q x1| = %.2e mm, max|S2 - S1|/max|S| = "
         "%.2e, max|f2 - Q f1|/max|f| = %.2e\n", s1.iterations, s2.iterations, ex, eS / Smax,
         ef / fmx);
  assert_true(ex < 1e-9);
  assert_true(eS / Smax < 1e-9);
  assert_true(ef / fmx < 1e-9);
  free(S1);
  free(S2);
  free(f1);
  free(f2);
  free(u1);
  free(u2);
  free(val);
  free(fix);
  free(q);
  free(rho);
  free(c);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

/* Uniform prescribed Fp (rotated frame), rho = 0, only the six rigid-body DOFs fixed: the
 * solution is stress free, C = Fp^T Fp everywhere and x = R Fp X + t (checked as
 * x_a - x_0 = F (X_a - X_0) with F from one point).  Tolerances 1e-10 (Newton to 1e-12). */
static void plastic(int order, int fbar) {
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, order, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  if (fbar) TM_CHECK(bcs_mech_set_fbar(M, 1, &err));
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double Qf[9], ax[3] = {1, -1, 2};
  tm_rotation(ax, 0.6, Qf);
  const double lp[3] = {1.08, 0.93, 0.97};
  double Fp[9] = {0};
  for (int64_t i = 0; i < m.nelem * 4; i++) {
    q[i].kappa = 0.25;
    for (int k = 0; k < 3; k++) {
      q[i].lp[k] = lp[k];
      q[i].a0[k] = Qf[3 * k];
      q[i].s0[k] = Qf[3 * k + 1];
      q[i].n0[k] = Qf[3 * k + 2];
    }
  }
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      for (int k = 0; k < 3; k++) Fp[3 * i + j] += lp[k] * Qf[3 * i + k] * Qf[3 * j + k];
  double Cp[9];
  tm_matmul(Fp, Fp, Cp); /* Fp symmetric */
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  int64_t a0 = -1;
  for (int64_t a = 0; a < m.nnodes; a++) {
    const double *X = m.x + 3 * a;
    if (X[0] == 0 && X[1] == 0 && X[2] == 0) {
      fix[3 * a] = fix[3 * a + 1] = fix[3 * a + 2] = 1;
      a0 = a;
    }
    if (X[0] == 1 && X[1] == 0 && X[2] == 0) fix[3 * a + 1] = fix[3 * a + 2] = 1;
    if (X[0] == 0 && X[1] == 1 && X[2] == 0) fix[3 * a + 2] = 1;
  }
  assert_true(a0 >= 0);
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, NULL, &err));
  bcs_newton_opts o = tight_opts();
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  double *C = tm_const(9 * m.nelem * 4, 0), *S = tm_const(9 * m.nelem * 4, 0);
  TM_CHECK(bcs_mech_qp_C(M, u, C, &err));
  TM_CHECK(bcs_mech_qp_S(M, q, rho, c, u, S, &err));
  double eC = 0, eS = 0;
  for (int64_t p = 0; p < m.nelem * 4; p++)
    for (int i = 0; i < 9; i++) {
      eC = fmax(eC, fabs(C[9 * p + i] - Cp[i]));
      eS = fmax(eS, fabs(S[9 * p + i]));
    }
  /* F at the first point from the nodal positions of element 0 via two of its edges is not
   * enough for tet10; use least squares over the whole mesh instead: with C exact and the
   * mesh connected, F is uniform, so differences reproduce it; take the corner nodes. */
  double F[9];
  {
    int64_t ax_[3] = {-1, -1, -1};
    for (int64_t a = 0; a < m.nnodes; a++) {
      const double *X = m.x + 3 * a;
      for (int d = 0; d < 3; d++)
        if (X[d] == 1 && X[(d + 1) % 3] == 0 && X[(d + 2) % 3] == 0) ax_[d] = a;
    }
    for (int d = 0; d < 3; d++)
      for (int i = 0; i < 3; i++)
        F[3 * i + d] = m.x[3 * ax_[d] + i] + u[3 * ax_[d] + i] - (m.x[3 * a0 + i] + u[3 * a0 + i]);
  }
  double ex = 0;
  for (int64_t a = 0; a < m.nnodes; a++) {
    double dX[3], Fd[3];
    for (int i = 0; i < 3; i++) dX[i] = m.x[3 * a + i] - m.x[3 * a0 + i];
    tm_matvec(F, dX, Fd);
    for (int i = 0; i < 3; i++)
      ex = fmax(ex, fabs(m.x[3 * a + i] + u[3 * a + i] - m.x[3 * a0 + i] - u[3 * a0 + i] - Fd[i]));
  }
  printf("plastic stress-free, order %d%s: %d iterations, max|C - Fp^T Fp| = %.2e, max|S| = %.2e "
         "MPa, max|x - x0 - F (X - X0)| = %.2e mm\n", order, fbar ? " F-bar" : "", s.iterations,
         eC, eS, ex);
  assert_true(eC < 1e-10);
  assert_true(eS < 1e-12);
  assert_true(ex < 1e-10);
  free(C);
  free(S);
  free(fix);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

static void test_plastic_tet4(void **st) {
  (void)st;
  plastic(1, 0);
  plastic(1, 1);
}
static void test_plastic_tet10(void **st) {
  (void)st;
  plastic(2, 0);
}

/* ---------------------------------------------------------------- active contraction */

typedef struct block_ref {
  const bcs_params *p;
  double T, fphi;
} block_ref;

/* S/I at C = lam^2 I, kappa = 1/3, phi = 1, lp = 1, from MODEL.md section 4 written out:
 * 2k0 (1 - lam^-2) + k1 (J - 1) J lam^-2 + (2/3) kf Ef exp(k2 Ef^2) + 2 T f(phi) / (3 lam^2),
 * J = lam^3, Ef = lam^2 - 1. */
static double block_S(double lam, void *vp) {
  const block_ref *b = vp;
  const bcs_params *p = b->p;
  double J = lam * lam * lam, Ef = lam * lam - 1;
  return 2 * p->k0 * (1 - 1 / (lam * lam)) + p->k1 * (J - 1) * J / (lam * lam) +
         (2.0 / 3.0) * p->kf * Ef * exp(p->k2 * Ef * Ef) + 2 * b->T * b->fphi / (3 * lam * lam);
}

static void block(int order) {
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {2, 2, 2};
  int n[3] = {2, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, order, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double cval = par[0].c_max;
  double *rho = tm_const(m.nnodes, par[0].rho_phys), *c = tm_const(m.nnodes, cval);
  double *u = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  for (int64_t a = 0; a < m.nnodes; a++)
    for (int i = 0; i < 3; i++) fix[3 * a + i] = m.x[3 * a + i] == 0.0;
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, NULL, &err));
  bcs_newton_opts o = tight_opts();
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  /* reference by Brent on [0.5, 1] */
  block_ref b = {&par[0], par[0].rho_phys * (par[0].t_rho + par[0].t_rho_c * cval /
                                                                 (par[0].K_t_c + cval)),
                 1.0 / (par[0].K_t * par[0].K_t + 1.0)};
  gsl_set_error_handler_off();
  gsl_function fn = {block_S, &b};
  gsl_root_fsolver *rs = gsl_root_fsolver_alloc(gsl_root_fsolver_brent);
  assert_int_equal(gsl_root_fsolver_set(rs, &fn, 0.5, 1.0), GSL_SUCCESS);
  double lam = 0;
  for (int it = 0; it < 200; it++) {
    gsl_root_fsolver_iterate(rs);
    lam = gsl_root_fsolver_root(rs);
    if (gsl_root_test_interval(gsl_root_fsolver_x_lower(rs), gsl_root_fsolver_x_upper(rs), 1e-15,
                               1e-15) == GSL_SUCCESS)
      break;
  }
  gsl_root_fsolver_free(rs);
  double e = 0;
  for (int64_t a = 0; a < m.nnodes; a++)
    for (int i = 0; i < 3; i++) e = fmax(e, fabs(u[3 * a + i] - (lam - 1) * m.x[3 * a + i]));
  double V = bcs_mech_volume(M, u, 0), V0 = bcs_mech_ref_volume(M, 0);
  printf("active block order %d: lambda_ref = %.12f, max|u - (lambda-1)X| = %.2e mm, V/V0 = %.9f "
         "(lambda^3 = %.9f), %d iterations\n", order, lam, e, V / V0, lam * lam * lam,
         s.iterations);
  assert_true(lam < 0.999); /* a real contraction, not a trivial solution */
  assert_true(e < 1e-10);
  assert_true(fabs(V / V0 - lam * lam * lam) < 1e-10);
  free(fix);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

static void test_active_block_tet4(void **st) {
  (void)st;
  block(1);
}
static void test_active_block_tet10(void **st) {
  (void)st;
  block(2);
}

/* ---------------------------------------------------------------- failures */

static void test_failures(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, 1, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, par[0].rho_phys), *c = tm_const(m.nnodes, 0);
  double *u = tm_const(nd, 0), *f = tm_const(nd, 0);
  /* push the centre node through the bottom: inverted elements must be named */
  int64_t mid = -1;
  for (int64_t a = 0; a < m.nnodes; a++)
    if (fabs(m.x[3 * a] - .5) + fabs(m.x[3 * a + 1] - .5) + fabs(m.x[3 * a + 2] - .5) < 1e-12) mid = a;
  assert_true(mid >= 0);
  u[3 * mid + 2] = -0.9;
  bcs_err_clear(&err);
  int s = bcs_mech_assemble(M, q, rho, c, u, f, 0, &err);
  printf("inverted: %s\n", err.msg);
  assert_int_equal(s, BCS_ENUM);
  assert_non_null(strstr(err.msg, "element"));
  assert_non_null(strstr(err.msg, "region 1"));
  assert_non_null(strstr(err.msg, "det F"));
  /* an iteration limit of 1 on a nonlinear problem: reported, not accepted */
  memset(u, 0, sizeof(double) * (size_t)nd);
  unsigned char *fix = calloc((size_t)nd, 1);
  double *val = tm_const(nd, 0);
  for (int64_t a = 0; a < m.nnodes; a++) {
    double z = m.x[3 * a + 2];
    if (z == 0 || z == 1)
      for (int i = 0; i < 3; i++) fix[3 * a + i] = 1;
    if (z == 1) val[3 * a + 2] = -0.3;
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.max_iter = 1;
  bcs_newton_stats ns;
  bcs_err_clear(&err);
  s = bcs_mech_solve(M, q, rho, c, u, &o, &ns, &err);
  printf("unconverged: %s\n", err.msg);
  assert_int_equal(s, BCS_ENUM);
  assert_false(ns.converged);
  assert_non_null(strstr(err.msg, "did not converge"));
  /* the same problem with the default limit converges */
  bcs_newton_opts_default(&o);
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &ns, &err));
  assert_true(ns.converged);
  /* a compression through the bottom cannot be reached without inversion */
  for (int64_t a = 0; a < m.nnodes; a++)
    if (m.x[3 * a + 2] == 1) val[3 * a + 2] = -1.5;
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  memset(u, 0, sizeof(double) * (size_t)nd);
  bcs_err_clear(&err);
  s = bcs_mech_solve(M, q, rho, c, u, &o, &ns, &err);
  printf("impossible compression: %s\n", err.msg);
  assert_int_equal(s, BCS_ENUM);
  assert_false(ns.converged);
  free(fix);
  free(val);
  free(u);
  free(f);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

/* Assembly and solves with 1 and 2 threads must agree bitwise (colour-ordered sums). */
static void test_threads_bitwise(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {6, 6, 6};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, 2, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M1, *M2;
  TM_CHECK(bcs_mech_create(&M1, &m, par, 1, &err));
  TM_CHECK(bcs_mech_create(&M2, &m, par, 2, &err));
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(nd, 0);
  rough_state(&m, q, rho, c, u, &par[0], 1.0);
  double *f1 = tm_const(nd, 0), *f2 = tm_const(nd, 0);
  TM_CHECK(bcs_mech_assemble(M1, q, rho, c, u, f1, 1, &err));
  TM_CHECK(bcs_mech_assemble(M2, q, rho, c, u, f2, 1, &err));
  const double *A1, *A2;
  const int *Ap;
  bcs_mech_matrix(M1, NULL, &Ap, NULL, &A1);
  bcs_mech_matrix(M2, NULL, NULL, NULL, &A2);
  printf("threads: %d colours for %lld tet10\n", bcs_mech_ncolors(M1), (long long)m.nelem);
  assert_memory_equal(f1, f2, sizeof(double) * (size_t)nd);
  assert_memory_equal(A1, A2, sizeof(double) * (size_t)Ap[nd]);
  /* whole solves (pre-stressed, clamped at z = 0) agree bitwise as well */
  for (int64_t i = 0; i < m.nelem * 4; i++) bcs_ipstate_healthy(&q[i]);
  memset(f1, 0, sizeof(double) * (size_t)nd);
  memset(f2, 0, sizeof(double) * (size_t)nd);
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  bcs_newton_stats s1, s2;
  TM_CHECK(bcs_mech_solve(M1, q, rho, c, f1, &o, &s1, &err));
  TM_CHECK(bcs_mech_solve(M2, q, rho, c, f2, &o, &s2, &err));
  assert_int_equal(s1.iterations, s2.iterations);
  assert_memory_equal(f1, f2, sizeof(double) * (size_t)nd);
  free(f1);
  free(f2);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M1);
  bcs_mech_destroy(M2);
  bcs_mesh_free(&m);
}


/* Modified Newton: with factor reuse the converged answer equals the full-Newton one (both to
 * 1e-12 relative residual: agreement 1e-9 mm), uses fewer factorisations, and a second call
 * after a small change of the fields (a "next time step") reuses the kept factor. */
static void test_factor_reuse(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {3, 3, 3};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, 1, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err)); /* default Dirichlet: clamp face z = 0 */
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, par[0].rho_phys), *c = tm_const(m.nnodes, 0);
  for (int64_t a = 0; a < m.nnodes; a++) c[a] = par[0].c_max * m.x[3 * a];
  double *u1 = tm_const(nd, 0), *u2 = tm_const(nd, 0);
  bcs_newton_opts o = tight_opts();
  bcs_newton_stats s1, s2, s3;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u1, &o, &s1, &err));
  o.reuse_factor = 1;
  bcs_mech_forget_factor(M);
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u2, &o, &s2, &err));
  double d = 0;
  for (int i = 0; i < nd; i++) d = fmax(d, fabs(u1[i] - u2[i]));
  for (int64_t a = 0; a < m.nnodes; a++) rho[a] *= 1.02;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u2, &o, &s3, &err));
  printf("factor reuse: full Newton %d it / %d factorisations; modified %d it / %d; next step %d "
         "it / %d factorisations; max|u_full - u_mod| = %.2e mm\n", s1.iterations,
         s1.factorizations, s2.iterations, s2.factorizations, s3.iterations, s3.factorizations, d);
  assert_true(s1.converged && s2.converged && s3.converged);
  assert_true(d < 1e-9);
  assert_true(s2.factorizations < s1.factorizations);
  assert_true(s3.factorizations <= 1);
  free(u1);
  free(u2);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}


/* A law with a negative-definite tangent (minus the private neo-Hookean): CHOLMOD must report
 * "not positive definite" and UMFPACK take over; Newton still finds the (stationary) patch-test
 * solution. */
static int neg_stress(void *ctx, const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                      const double C[9], double S[9], double dSdC[81]) {
  int s = nh_stress(ctx, p, q, rho, c, C, S, dSdC);
  for (int i = 0; i < 9; i++) S[i] = -S[i];
  if (dSdC)
    for (int i = 0; i < 81; i++) dSdC[i] = -dSdC[i];
  return s;
}

static void test_lu_fallback(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {3, 3, 3};
  TM_CHECK(bcs_mesh_box(&m, lo, hi, n, 1, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 2, &err));
  bcs_mech_set_stress(M, neg_stress, NULL);
  int nd = 3 * (int)m.nnodes;
  bcs_ipstate *q = tm_states(&m, 4);
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(nd, 0);
  double *val = tm_const(nd, 0);
  unsigned char *fix = calloc((size_t)nd, 1);
  const double F0[9] = {1.05, 0.02, 0, 0, 0.97, 0.03, 0.01, 0, 1.02};
  for (int64_t a = 0; a < m.nnodes; a++) {
    double x[3];
    tm_matvec(F0, m.x + 3 * a, x);
    for (int i = 0; i < 3; i++) {
      fix[3 * a + i] = (unsigned char)tm_on_box_boundary(m.x + 3 * a, lo, hi);
      val[3 * a + i] = x[i] - m.x[3 * a + i];
    }
  }
  TM_CHECK(bcs_mech_set_dirichlet(M, fix, val, &err));
  bcs_newton_opts o = tight_opts();
  o.line_search = 0; /* a maximum, not a minimum: no descent in |R| is guaranteed */
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  double e = 0;
  for (int i = 0; i < nd; i++) e = fmax(e, fabs(u[i] - val[i]));
  printf("LU fallback: %d iterations, lu_fallback = %d, max|u - (F0-I)X| = %.2e\n", s.iterations,
         s.lu_fallback, e);
  assert_true(s.converged);
  assert_int_equal(s.lu_fallback, 1);
  assert_true(e < 1e-10);
  free(fix);
  free(val);
  free(u);
  free(rho);
  free(c);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_tangent_fd),        cmocka_unit_test(test_patch_tet4),
      cmocka_unit_test(test_patch_tet10),       cmocka_unit_test(test_objectivity),
      cmocka_unit_test(test_plastic_tet4),      cmocka_unit_test(test_plastic_tet10),
      cmocka_unit_test(test_active_block_tet4), cmocka_unit_test(test_active_block_tet10),
      cmocka_unit_test(test_failures),          cmocka_unit_test(test_threads_bitwise),
      cmocka_unit_test(test_factor_reuse),      cmocka_unit_test(test_lu_fallback),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
