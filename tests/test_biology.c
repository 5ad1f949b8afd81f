/* test_biology.c - kinetics and the implicit local update (solver/biology.c).
 * Run the executable directly to see the measured figures. */
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "bcs_kernels.h"

#define TKU_SEED 0x243F6A8885A308D3ull
#include "test_kernel_util.h"
#include "test_params_util.h"
static void rand_rot(double R[9]) {
  double q[4], n = 0;
  do {
    n = 0;
    for (int i = 0; i < 4; i++) {
      q[i] = uni(-1, 1);
      n += q[i] * q[i];
    }
  } while (n > 1.0 || n < 1e-4);
  n = sqrt(n);
  double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
  double M[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)};
  memcpy(R, M, sizeof M);
}
/* C = R diag(l^2) R^T, stretches l in [1/smax, smax] */
static void rand_C(double C[9], double smax) {
  double R[9], D[9] = {0}, T[9], Rt[9];
  rand_rot(R);
  for (int i = 0; i < 3; i++) D[i * 4] = exp(2 * uni(-log(smax), log(smax)));
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) Rt[j * 3 + i] = R[i * 3 + j];
  matmul(R, D, T);
  matmul(T, Rt, C);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < i; j++) C[i * 3 + j] = C[j * 3 + i];
}
static void rand_q(bcs_ipstate *q) {
  double R[9];
  rand_rot(R);
  for (int i = 0; i < 3; i++) {
    q->a0[i] = R[i * 3 + 0];
    q->s0[i] = R[i * 3 + 1];
    q->n0[i] = R[i * 3 + 2];
  }
  for (int i = 0; i < 3; i++) q->lp[i] = uni(0.7, 1.2);
  q->kappa = uni(0.005, 1.0 / 3.0 - 0.005);
  q->phi = exp(uni(log(0.01), log(2.0)));
}
static double orth_err(const bcs_ipstate *q) {
  const double *e[3] = {q->a0, q->s0, q->n0};
  double w = 0;
  for (int a = 0; a < 3; a++)
    for (int b = 0; b < 3; b++) {
      double d = e[a][0] * e[b][0] + e[a][1] * e[b][1] + e[a][2] * e[b][2];
      w = fmax(w, fabs(d - (a == b)));
    }
  /* right-handed */
  double cr[3] = {e[0][1] * e[1][2] - e[0][2] * e[1][1], e[0][2] * e[1][0] - e[0][0] * e[1][2],
                  e[0][0] * e[1][1] - e[0][1] * e[1][0]};
  for (int i = 0; i < 3; i++) w = fmax(w, fabs(cr[i] - e[2][i]));
  return w;
}

/* ------------------------------------------------------------------ kinetics */

/* D_rho peaks at phi = 0.186 with 0.0212 mm^2/h (MODEL.md; the polynomial gives 0.021244,
 * so 1e-4 absolute); switched off above phi = 1; dD/dphi vs central FD; no overflow. */
static void test_D_rho(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double best = 0, arg = 0;
  for (int i = 0; i <= 100000; i++) {
    double phi = i * 1e-5, D = bcs_D_rho(&p, phi, 0.0, NULL, NULL);
    if (D > best) { best = D; arg = phi; }
  }
  printf("D_rho peak %.6f mm^2/h at phi = %.5f\n", best, arg);
  assert_true(fabs(arg - 0.186) < 1e-3);
  assert_true(fabs(best - 0.0212) < 1e-4);
  assert_true(fabs(bcs_D_rho(&p, 0.0, 0.0, NULL, NULL) - p.d_rho_0) < 1e-18);
  assert_true(fabs(bcs_D_rho(&p, 1.2, 0.0, NULL, NULL) - p.d_rho_0) < 1e-12);
  double d;
  assert_true(isfinite(bcs_D_rho(&p, 50.0, 0.0, &d, NULL)) && isfinite(d));
  assert_true(isfinite(bcs_D_rho(&p, -50.0, 0.0, &d, NULL)) && isfinite(d));
  double worst = 0;
  for (int i = 0; i < 200; i++) {
    double phi = uni(0.0, 1.1), h = 1e-6;
    double dd, D0 = bcs_D_rho(&p, phi, 0.0, &dd, NULL);
    (void)D0;
    double fd = (bcs_D_rho(&p, phi + h, 0.0, NULL, NULL) - bcs_D_rho(&p, phi - h, 0.0, NULL, NULL)) / (2 * h);
    worst = fmax(worst, fabs(fd - dd) / fmax(fabs(dd), 1e-3));
  }
  printf("dD_rho/dphi vs FD: max rel error %.3e\n", worst);
  assert_true(worst < 1e-6);
}

static void test_H(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double dH;
  assert_true(fabs(bcs_H(&p, p.theta_e, &dH) - 0.5) < 1e-15);
  assert_true(fabs(dH - p.gamma_c / 4) < 1e-15);
  assert_true(bcs_H(&p, 1e6, &dH) == 1.0 && dH == 0.0);
  assert_true(bcs_H(&p, -1e6, &dH) == 0.0 && dH == 0.0);
  double worst = 0;
  for (int i = 0; i < 100; i++) {
    double J = uni(0.2, 4.0), h = 1e-6;
    bcs_H(&p, J, &dH);
    double fd = (bcs_H(&p, J + h, NULL) - bcs_H(&p, J - h, NULL)) / (2 * h);
    worst = fmax(worst, fabs(fd - dH) / fmax(dH, 1e-8));
  }
  printf("dH/dJe vs FD: %.3e\n", worst);
  assert_true(worst < 1e-6);
}

/* Source Jacobian vs central FD (relative steps 1e-6 of rho and of K + c). */
static void test_sources_jacobian(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0;
  int wi = -1;
  for (int n = 0; n < 300; n++) {
    double rho = exp(uni(log(1e2), log(6e5))), c = uni(0, 1e-4), H = uni(0, 1);
    double s[2], ds[4], sp[2], sm[2], dH[2];
    bcs_sources(&p, rho, c, H, s, ds);
    bcs_sources_dH(&p, rho, c, H, dH);
    double hr = 1e-6 * rho, hc = 1e-6 * (p.K_rho_c + c), hh = 1e-6;
    double fd[6];
    bcs_sources(&p, rho + hr, c, H, sp, NULL);
    bcs_sources(&p, rho - hr, c, H, sm, NULL);
    fd[0] = (sp[0] - sm[0]) / (2 * hr);
    fd[2] = (sp[1] - sm[1]) / (2 * hr);
    bcs_sources(&p, rho, c + hc, H, sp, NULL);
    bcs_sources(&p, rho, c - hc, H, sm, NULL);
    fd[1] = (sp[0] - sm[0]) / (2 * hc);
    fd[3] = (sp[1] - sm[1]) / (2 * hc);
    bcs_sources(&p, rho, c, H + hh, sp, NULL);
    bcs_sources(&p, rho, c, H - hh, sm, NULL);
    fd[4] = (sp[0] - sm[0]) / (2 * hh);
    fd[5] = (sp[1] - sm[1]) / (2 * hh);
    /* ds_c/drho and ds_c/dH: s_c is dominated by -d_c c, which depends on neither, so the
     * FD of s_c - (-d_c c) is taken to avoid cancellation */
    {
      bcs_params p0 = p;
      p0.d_c = 0.0;
      bcs_sources(&p0, rho + hr, c, H, sp, NULL);
      bcs_sources(&p0, rho - hr, c, H, sm, NULL);
      fd[2] = (sp[1] - sm[1]) / (2 * hr);
      bcs_sources(&p0, rho, c, H + hh, sp, NULL);
      bcs_sources(&p0, rho, c, H - hh, sm, NULL);
      fd[5] = (sp[1] - sm[1]) / (2 * hh);
    }
    double an[6] = {ds[0], ds[1], ds[2], ds[3], dH[0], dH[1]};
    for (int i = 0; i < 6; i++) {
      double er = fabs(fd[i] - an[i]) / fmax(fabs(an[i]), 1e-300);
      if (er > worst) wi = i;
      worst = fmax(worst, er);
    }
  }
  printf("sources Jacobian vs FD: max rel error %.3e (entry %d)\n", worst, wi);
  assert_true(worst < 1e-6);
}

/* Healthy tissue (rho_phys, c = 0, phi = 1): with K_phi_rho = rho_phys p_phi/d_phi - 1 the
 * collagen rate is exactly d_phi H (zero at H = 0); with K_rho_rho = 10 rho_phys and
 * d_rho = 0.9 p_rho, s_rho = 0.9 p_rho_e H rho_phys; s_c = p_c_e H rho_phys / K_c_c.
 * At Je = 1, H = 1/(1+e^5) = 6.7e-3, so healthy tissue drifts slightly: asserted exactly. */
static void test_healthy_steady_state(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double rho = p.rho_phys;
  for (int k = 0; k < 2; k++) {
    double H = k == 0 ? 0.0 : bcs_H(&p, 1.0, NULL);
    double phidot = bcs_phi_dot_plus(&p, rho, 0.0, H, 1.0) - p.d_phi * 1.0;
    double s[2];
    bcs_sources(&p, rho, 0.0, H, s, NULL);
    printf("H = %.6e: phi_dot = %.6e /h, s_rho = %.6e, s_c = %.6e\n", H, phidot, s[0], s[1]);
    assert_true(fabs(phidot - p.d_phi * H) <= 1e-15);
    assert_true(fabs(s[0] - 0.9 * p.p_rho_e * H * rho) <= 1e-12 * p.p_rho * rho);
    assert_true(fabs(s[1] - p.p_c_e * H * rho / p.K_c_c) <= 1e-30);
  }
  bcs_ipstate q;
  bcs_ipstate_healthy(&q);
  assert_true(q.phi == 1.0 && q.kappa == 1.0 / 3.0 && q.lp[0] == 1.0 && q.a0[0] == 1.0 &&
              q.s0[1] == 1.0 && q.n0[2] == 1.0);
  bcs_ipstate_cavity(&p, &q);
  assert_true(q.phi == 0.01 && q.kappa == 1.0 / 3.0 && q.lp[2] == 1.0);
}

/* Symmetric eigen-solver: residual |A v - l v|, orthonormality, ordering, sign convention,
 * on random matrices (also with repeated eigenvalues) to 1e-14 relative. */
static void test_eig_sym3(void **st) {
  (void)st;
  double worst = 0;
  for (int n = 0; n < 500; n++) {
    double R[9], D[9] = {0}, T[9], A[9], Rt[9], lam[3], V[9];
    rand_rot(R);
    for (int i = 0; i < 3; i++) D[i * 4] = uni(-2, 3);
    if (n % 5 == 0) D[4] = D[0];             /* double eigenvalue */
    if (n % 25 == 0) D[4] = D[8] = D[0];     /* multiple of I */
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) Rt[j * 3 + i] = R[i * 3 + j];
    matmul(R, D, T);
    matmul(T, Rt, A);
    assert_int_equal(bcs_eig_sym3(A, lam, V), BCS_OK);
    assert_true(lam[0] >= lam[1] && lam[1] >= lam[2]);
    double sc = fmax(fabs(lam[0]), fabs(lam[2]));
    for (int k = 0; k < 3; k++) {
      for (int i = 0; i < 3; i++) {
        double s = 0;
        for (int j = 0; j < 3; j++) s += A[i * 3 + j] * V[k * 3 + j];
        worst = fmax(worst, fabs(s - lam[k] * V[k * 3 + i]) / sc);
      }
      for (int l = 0; l < 3; l++) {
        double d = V[k * 3] * V[l * 3] + V[k * 3 + 1] * V[l * 3 + 1] + V[k * 3 + 2] * V[l * 3 + 2];
        worst = fmax(worst, fabs(d - (k == l)));
      }
      int big = 0;
      for (int i = 1; i < 3; i++)
        if (fabs(V[k * 3 + i]) > fabs(V[k * 3 + big]) * (1 + 1e-12)) big = i;
      assert_true(V[k * 3 + big] > 0);
    }
  }
  printf("eig_sym3: max residual/orthonormality error %.2e\n", worst);
  assert_true(worst < 1e-14);
  /* warm start (bcs_eig_sym3_from) from the eigenvectors of a perturbed matrix and from an
   * unrelated rotation: same eigenvalues as the cold solve to 1e-14 (relative), and, where
   * the eigenvalue is simple (gap > 1e-3), the same signed eigenvector to 1e-10 */
  double wl = 0, wv = 0;
  for (int n = 0; n < 500; n++) {
    double R[9], D[9] = {0}, T[9], A[9], Rt[9], lam0[3], V0[9], lam1[3], V1[9], S[9], VS[9];
    rand_rot(R);
    for (int i = 0; i < 3; i++) D[i * 4] = uni(-2, 3);
    if (n % 5 == 0) D[4] = D[0] + 1e-9;
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) Rt[j * 3 + i] = R[i * 3 + j];
    matmul(R, D, T);
    matmul(T, Rt, A);
    assert_int_equal(bcs_eig_sym3(A, lam0, V0), BCS_OK);
    if (n % 2) {
      for (int i = 0; i < 9; i++) S[i] = A[i] + uni(-1e-3, 1e-3);
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < i; j++) S[i * 3 + j] = S[j * 3 + i];
      double ls[3];
      assert_int_equal(bcs_eig_sym3(S, ls, VS), BCS_OK);
    } else {
      rand_rot(VS);
    }
    assert_int_equal(bcs_eig_sym3_from(A, VS, lam1, V1), BCS_OK);
    double sc = fmax(fabs(lam0[0]), fabs(lam0[2]));
    for (int k = 0; k < 3; k++) {
      wl = fmax(wl, fabs(lam1[k] - lam0[k]) / sc);
      double gap = fmin(k > 0 ? lam0[k - 1] - lam0[k] : INFINITY,
                        k < 2 ? lam0[k] - lam0[k + 1] : INFINITY);
      if (gap > 1e-3 * sc)
        for (int i = 0; i < 3; i++) wv = fmax(wv, fabs(V1[k * 3 + i] - V0[k * 3 + i]));
    }
  }
  printf("eig_sym3_from: eigenvalues %.2e, simple eigenvectors %.2e from the cold solve\n", wl,
         wv);
  assert_true(wl < 1e-14);
  assert_true(wv < 1e-10);
  double Bad[9] = {NAN, 0, 0, 0, 1, 0, 0, 0, 1}, lam[3], V[9];
  assert_int_equal(bcs_eig_sym3(Bad, lam, V), BCS_ENUM);
}

/* ------------------------------------------------------------------ local update */

/* random "active wound" conditions: high cells and cytokine so that every rate is on */
static void rand_wound(double *rho, double *c) {
  *rho = exp(uni(log(5e4), log(4e5)));
  *c = uni(0, 1e-4);
}

/* frame rotation between two frames: omega = 1/2 sum e_i x e_i' (first order) */
static void frame_delta(const bcs_ipstate *a, const bcs_ipstate *b, double w[3]) {
  const double *ea[3] = {a->a0, a->s0, a->n0}, *eb[3] = {b->a0, b->s0, b->n0};
  w[0] = w[1] = w[2] = 0;
  for (int m = 0; m < 3; m++) {
    const double *x = ea[m], *y = eb[m];
    w[0] += 0.5 * (x[1] * y[2] - x[2] * y[1]);
    w[1] += 0.5 * (x[2] * y[0] - x[0] * y[2]);
    w[2] += 0.5 * (x[0] * y[1] - x[1] * y[0]);
  }
}
static void qvec(const bcs_ipstate *q, double v[5]) {
  v[0] = q->phi;
  v[1] = q->kappa;
  v[2] = q->lp[0];
  v[3] = q->lp[1];
  v[4] = q->lp[2];
}
static double le_kink_dist(const bcs_ipstate *q, const double C[9]) {
  const double *e[3] = {q->a0, q->s0, q->n0};
  double d = 1;
  for (int m = 0; m < 3; m++) {
    double s = 0;
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) s += e[m][i] * C[i * 3 + j] * e[m][j];
    double le = sqrt(s) / q->lp[m];
    d = fmin(d, fmin(fabs(le - 0.95), fabs(le - 1.05)));
  }
  return d;
}

/* dq_dC against central FD of the converged update.  h = 1e-6 on C ~ 1: truncation ~1e-12,
 * local-solve noise ~1e-15/h = 1e-9, so 1e-6 is a safe bound.  States within 1e-3 of a
 * dead-zone kink (le = 0.95 or 1.05) after the step are skipped (one-sided there). */
static void test_local_update_tangent(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst[8] = {0}, h = 1e-6;
  int tested = 0, skipped = 0, jumps = 0;
  for (int n = 0; n < 200 && tested < 100; n++) {
    bcs_ipstate q0, q1;
    double rho, c, C[9], D[81];
    rand_q(&q0);
    rand_wound(&rho, &c);
    rand_C(C, 1.4);
    /* every third state at the extreme: dt = 48 h with tau_lp at its lower bound */
    double dt = n % 3 == 2 ? 48.0 : (n % 3 ? 2.0 : 12.0);
    p.tau_lp = n % 3 == 2 ? 0.00485 : 0.05;
    bcs_err e;
    int rc = bcs_local_update(&p, dt, rho, c, C, &q0, &q1, D, &e);
    if (rc) {
      printf("state %d: %s\n", n, e.msg);
      printf("dt %.17g rho %.17g c %.17g\nC", dt, rho, c);
      for (int i = 0; i < 9; i++) printf(" %.17g", C[i]);
      printf("\nq phi %.17g kappa %.17g lp %.17g %.17g %.17g\nframe", q0.phi, q0.kappa, q0.lp[0], q0.lp[1], q0.lp[2]);
      for (int i = 0; i < 3; i++) printf(" %.17g", q0.a0[i]);
      for (int i = 0; i < 3; i++) printf(" %.17g", q0.s0[i]);
      for (int i = 0; i < 3; i++) printf(" %.17g", q0.n0[i]);
      printf("\n");
    }
    assert_int_equal(rc, BCS_OK);
    if (le_kink_dist(&q1, C) < 1e-3 || le_kink_dist(&q0, C) < 1e-3) {
      skipped++;
      continue;
    }
    tested++;
    double fd[8][9];
    int jump = 0;
    for (int k = 0; k < 3; k++)
      for (int l = 0; l < 3; l++) {
        double Cp[9], Cm[9];
        memcpy(Cp, C, sizeof Cp);
        memcpy(Cm, C, sizeof Cm);
        if (k == l) { Cp[k * 4] += h; Cm[k * 4] -= h; }
        else {
          Cp[k * 3 + l] += h / 2; Cp[l * 3 + k] += h / 2;
          Cm[k * 3 + l] -= h / 2; Cm[l * 3 + k] -= h / 2;
        }
        bcs_ipstate qp, qm;
        assert_int_equal(bcs_local_update(&p, dt, rho, c, Cp, &q0, &qp, NULL, &e), BCS_OK);
        assert_int_equal(bcs_local_update(&p, dt, rho, c, Cm, &q0, &qm, NULL, &e), BCS_OK);
        double vp[5], vm[5], v0[5], w[3], wp[3], wm[3];
        qvec(&qp, vp);
        qvec(&qm, vm);
        qvec(&q1, v0);
        for (int r = 0; r < 5; r++) {
          fd[r][k * 3 + l] = (vp[r] - vm[r]) / (2 * h);
          /* one-sided differences must agree, else the perturbation crossed a kink or the
           * solution branch changed (then the point is not differentiable: skip it) */
          if (fabs((vp[r] - v0[r]) - (v0[r] - vm[r])) > 1e-3 * fabs(vp[r] - vm[r]) + 1e-12)
            jump = 1;
        }
        frame_delta(&qm, &qp, w);
        frame_delta(&q1, &qp, wp);
        frame_delta(&qm, &q1, wm);
        for (int r = 0; r < 3; r++) {
          fd[5 + r][k * 3 + l] = w[r] / (2 * h);
          if (fabs(wp[r] - wm[r]) > 1e-3 * fabs(w[r]) + 1e-12) jump = 1;
        }
      }
    if (jump) {
      if (getenv("BCS_DEBUG")) {
        printf("jump state %d dt %.17g rho %.17g c %.17g\nC", n, dt, rho, c);
        for (int i = 0; i < 9; i++) printf(" %.17g", C[i]);
        printf("\nq %.17g %.17g %.17g %.17g %.17g\nframe", q0.phi, q0.kappa, q0.lp[0], q0.lp[1], q0.lp[2]);
        for (int i = 0; i < 3; i++) printf(" %.17g", q0.a0[i]);
        for (int i = 0; i < 3; i++) printf(" %.17g", q0.s0[i]);
        for (int i = 0; i < 3; i++) printf(" %.17g", q0.n0[i]);
        printf("\n");
      }
      jumps++;
      tested--;
      continue;
    }
    for (int r = 0; r < 8; r++) {
      double m = 0, err = 0;
      for (int j = 0; j < 9; j++) {
        m = fmax(m, fabs(D[r * 9 + j]));
        err = fmax(err, fabs(D[r * 9 + j] - fd[r][j]));
      }
      /* rows that are (near) zero are compared in absolute terms against 1e-9 */
      worst[r] = fmax(worst[r], err / fmax(m, 1e-3));
      if (getenv("BCS_DEBUG") && err / fmax(m, 1e-3) > 1e-6)
        printf("  state %d dt %g row %d err %.3e max %.3e\n", n, dt, r, err, m);
    }
    for (int j = 72; j < 81; j++) assert_true(D[j] == 0.0);
  }
  printf("dq_dC vs FD (%d states, %d skipped near kinks, %d with one-sided FD mismatch), max rel "
         "error: phi %.2e kappa %.2e lp %.2e %.2e %.2e rot %.2e %.2e %.2e\n",
         tested, skipped, jumps, worst[0], worst[1], worst[2], worst[3], worst[4], worst[5], worst[6],
         worst[7]);
  assert_true(tested >= 50);
  assert_true(jumps <= tested / 20); /* non-differentiable points must stay rare */
  for (int r = 0; r < 8; r++) assert_true(worst[r] < 1e-6);
}

/* rates of MODEL.md section 4 at state q (the rotation with the documented regularisation
 * w(gap) f(cos theta) of biology.c: eps = 1e-3, ec = 0.1) */
static void model_rates(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                        const double C[9], double rate[5], double adot[3]) {
  bcs_kin k;
  bcs_kinematics(q, C, &k);
  double H = bcs_H(p, k.Je, NULL);
  double r = bcs_phi_dot_plus(p, rho, c, H, q->phi);
  rate[0] = r - (p->d_phi + c * rho * p->d_phi_c) * q->phi;
  double lam[3], V[9];
  bcs_eig_sym3(k.Ce, lam, V);
  rate[1] = r / p->tau_kappa * (pow(lam[1] / lam[0], p->gamma_kappa) / 3.0 - q->kappa);
  const double *e[3] = {q->a0, q->s0, q->n0};
  for (int m = 0; m < 3; m++) {
    double le = sqrt(k.Ce[0] * 0 + 0.0), s = 0;
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) s += e[m][i] * C[i * 3 + j] * e[m][j];
    le = sqrt(s) / q->lp[m];
    double g = le > 1.05 ? le - 1.05 : (le < 0.95 ? le - 0.95 : 0.0);
    rate[2 + m] = r / p->tau_lp * g;
  }
  double *em = V, ca = em[0] * q->a0[0] + em[1] * q->a0[1] + em[2] * q->a0[2];
  if (ca < 0) {
    for (int i = 0; i < 3; i++) em[i] = -em[i];
    ca = -ca;
  }
  double gap = (lam[0] - lam[1]) / lam[0];
  double w = gap * gap / (gap * gap + 1e-6);
  double f = ca * sqrt(1.0 + 0.01) / sqrt(ca * ca + 0.01);
  double kk = 2 * M_PI * r * lam[0] / p->tau_omega * w * f;
  for (int i = 0; i < 3; i++) adot[i] = kk * (em[i] - ca * q->a0[i]);
}

/* Backward-Euler consistency: (q(dt) - q_n)/dt -> the model rates as dt -> 0.  dt = 1e-6 h:
 * O(dt) bias ~1e-6 relative, cancellation ~1e-16/1e-6 = 1e-10: tolerance 1e-4 of the largest
 * rate of each kind. */
static void test_local_update_rates(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0;
  for (int n = 0; n < 100; n++) {
    bcs_ipstate q0, q1;
    double rho, c, C[9];
    rand_q(&q0);
    rand_wound(&rho, &c);
    rand_C(C, 1.4);
    double dt = 1e-6, rate[5], adot[3];
    bcs_err e;
    assert_int_equal(bcs_local_update(&p, dt, rho, c, C, &q0, &q1, NULL, &e), BCS_OK);
    model_rates(&p, &q0, rho, c, C, rate, adot);
    double v0[5], v1[5];
    qvec(&q0, v0);
    qvec(&q1, v1);
    double sc_lp = fmax(fabs(rate[2]), fmax(fabs(rate[3]), fabs(rate[4])));
    for (int r = 0; r < 5; r++) {
      double sc = r < 2 ? fabs(rate[r]) : sc_lp;
      double err = fabs((v1[r] - v0[r]) / dt - rate[r]) / fmax(sc, 1e-12);
      worst = fmax(worst, err);
    }
    double sa = fmax(sqrt(adot[0] * adot[0] + adot[1] * adot[1] + adot[2] * adot[2]), 1e-12);
    for (int i = 0; i < 3; i++)
      worst = fmax(worst, fabs((q1.a0[i] - q0.a0[i]) / dt - adot[i]) / sa);
  }
  printf("local update (q(dt)-q_n)/dt vs model rates at dt = 1e-6 h: max rel error %.3e\n", worst);
  assert_true(worst < 1e-4);
}

static double state_dist(const bcs_ipstate *a, const bcs_ipstate *b) {
  double d = fabs(a->phi - b->phi) + fabs(a->kappa - b->kappa);
  for (int i = 0; i < 3; i++)
    d += fabs(a->lp[i] - b->lp[i]) + fabs(a->a0[i] - b->a0[i]) + fabs(a->s0[i] - b->s0[i]);
  return d;
}

/* Convergence: N backward-Euler local updates over T = 24 h at fixed (C, rho, c) against a
 * Richardson-extrapolated reference (2 q(8192) - q(4096), error O(h^2)): the error must fall at
 * order 1: observed order within [0.9, 1.1] from N = 8 on (> 0.8 for 4 -> 8). */
static void test_local_update_order(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  bcs_ipstate q0;
  rng_s = 12345;
  rand_q(&q0);
  q0.lp[0] = 1.0;
  q0.lp[1] = 0.95;
  q0.lp[2] = 1.1;
  q0.phi = 0.2;
  double C[9], rho = 2e5, c = 5e-5, T = 24.0;
  rand_C(C, 1.25);
  bcs_err e;
  bcs_ipstate qf[2];
  int Nref[2] = {4096, 8192};
  for (int k = 0; k < 2; k++) {
    bcs_ipstate q = q0, qn;
    for (int i = 0; i < Nref[k]; i++) {
      int rc = bcs_local_update(&p, T / Nref[k], rho, c, C, &q, &qn, NULL, &e);
      if (rc) {
        printf("N = %d step %d: %s\n", Nref[k], i, e.msg);
        printf("dt %.17g rho %.17g c %.17g\nC", T / Nref[k], rho, c);
        for (int j = 0; j < 9; j++) printf(" %.17g", C[j]);
        printf("\nq %.17g %.17g %.17g %.17g %.17g\nframe", q.phi, q.kappa, q.lp[0], q.lp[1], q.lp[2]);
        for (int j = 0; j < 3; j++) printf(" %.17g", q.a0[j]);
        for (int j = 0; j < 3; j++) printf(" %.17g", q.s0[j]);
        for (int j = 0; j < 3; j++) printf(" %.17g", q.n0[j]);
        printf("\n");
      }
      assert_int_equal(rc, BCS_OK);
      q = qn;
    }
    qf[k] = q;
  }
  bcs_ipstate ref = qf[1];
  ref.phi = 2 * qf[1].phi - qf[0].phi;
  ref.kappa = 2 * qf[1].kappa - qf[0].kappa;
  for (int i = 0; i < 3; i++) {
    ref.lp[i] = 2 * qf[1].lp[i] - qf[0].lp[i];
    ref.a0[i] = 2 * qf[1].a0[i] - qf[0].a0[i];
    ref.s0[i] = 2 * qf[1].s0[i] - qf[0].s0[i];
  }
  double err[6];
  int Ns[6] = {4, 8, 16, 32, 64, 128};
  for (int k = 0; k < 6; k++) {
    bcs_ipstate q = q0, qn;
    for (int i = 0; i < Ns[k]; i++) {
      int rc = bcs_local_update(&p, T / Ns[k], rho, c, C, &q, &qn, NULL, &e);
      if (rc) printf("N = %d step %d: %s\n", Ns[k], i, e.msg);
      assert_int_equal(rc, BCS_OK);
      q = qn;
    }
    err[k] = state_dist(&q, &ref);
  }
  printf("local update over 24 h: N, error, observed order\n");
  for (int k = 0; k < 6; k++)
    printf("  %4d  %.4e  %s%.3f\n", Ns[k], err[k], k ? "" : "-", k ? log2(err[k - 1] / err[k]) : 0.0);
  printf("  change over the step: %.3e (so the dynamics is not trivial)\n", state_dist(&q0, &ref));
  for (int k = 1; k < 6; k++) { /* pre-asymptotic at N = 4..8, then within 10 % of 1 */
    double ord = log2(err[k - 1] / err[k]);
    assert_true(ord > (k < 2 ? 0.8 : 0.9) && ord < 1.1);
  }
}

/* Robustness: dt = 48 h with tau_lp at the low end 0.00485 on random wound states (strong
 * plastic flow, large rotations) and on the section-6 cavity state: every update converges,
 * no NaN, phi >= 0, kappa in [0, 1/3], lp > 0, frame orthonormal to 1e-12. */
static void test_local_update_large_dt(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  p.tau_lp = 0.00485;
  int fails = 0, n_all = 400;
  double worst_orth = 0, maxrot = 0;
  for (int n = 0; n < n_all; n++) {
    bcs_ipstate q0, q1;
    double rho, c, C[9], D[81];
    if (n % 4 == 0) {
      bcs_ipstate_cavity(&p, &q0);
      rho = uni(0, 4e5);
      c = p.c_max;
    } else {
      rand_q(&q0);
      rand_wound(&rho, &c);
    }
    rand_C(C, 1.4);
    bcs_err e;
    int rc = bcs_local_update(&p, 48.0, rho, c, C, &q0, &q1, D, &e);
    if (!rc) { /* bitwise reproducible */
      bcs_ipstate q2;
      double D2[81];
      assert_int_equal(bcs_local_update(&p, 48.0, rho, c, C, &q0, &q2, D2, &e), BCS_OK);
      assert_memory_equal(&q1, &q2, sizeof q1);
      assert_memory_equal(D, D2, sizeof D);
    }
    if (rc) {
      fails++;
      printf("  state %d: %s\n", n, e.msg);
      continue;
    }
    assert_true(q1.phi >= 0.0 && isfinite(q1.phi));
    assert_true(q1.kappa >= 0.0 && q1.kappa <= 1.0 / 3.0 + 1e-15);
    for (int i = 0; i < 3; i++) assert_true(q1.lp[i] > 0.0 && isfinite(q1.lp[i]));
    for (int i = 0; i < 81; i++) assert_true(isfinite(D[i]));
    worst_orth = fmax(worst_orth, orth_err(&q1));
    maxrot = fmax(maxrot, acos(fmin(1.0, fabs(q1.a0[0] * q0.a0[0] + q1.a0[1] * q0.a0[1] +
                                                q1.a0[2] * q0.a0[2]))));
  }
  printf("dt = 48 h, tau_lp = 0.00485: %d/%d converged, frame orthonormality error %.2e, largest "
         "fibre rotation %.1f deg\n",
         n_all - fails, n_all, worst_orth, maxrot * 180 / M_PI);
  assert_int_equal(fails, 0);
  assert_true(worst_orth < 1e-12);
}

/* Robustness on states like those of a healing cavity: plastic stretches anisotropic by up to
 * 30 % (lp in [0.7, 1.3]), elastic Ce within 10 % of I (so lmax and lmed often nearly
 * coincide and the largest eigenvector swaps as the frame turns: the hard case for the frame
 * equation), wound cell and cytokine levels, dt = 2, 12, 48 h.  All must converge (measured
 * while developing: 1 failure in 9000 only at 50 % anisotropy and dt = 48 h). */
static void test_local_update_cavity_like(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  rng_s = 777;
  int fails = 0, n_all = 1500;
  const double dts[3] = {2.0, 12.0, 48.0};
  for (int n = 0; n < n_all; n++) {
    bcs_ipstate q0, q1;
    rand_q(&q0);
    for (int i = 0; i < 3; i++) q0.lp[i] = uni(0.7, 1.3);
    double Q[9], D[9] = {0}, T[9], Ce[9], Qt[9], Fp[9] = {0}, C[9];
    rand_rot(Q);
    for (int i = 0; i < 3; i++) D[i * 4] = uni(0.9, 1.1);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) Qt[j * 3 + i] = Q[i * 3 + j];
    matmul(Q, D, T);
    matmul(T, Qt, Ce);
    const double *e[3] = {q0.a0, q0.s0, q0.n0};
    for (int m = 0; m < 3; m++)
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Fp[i * 3 + j] += q0.lp[m] * e[m][i] * e[m][j];
    matmul(Fp, Ce, T);
    matmul(T, Fp, C);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < i; j++) C[i * 3 + j] = C[j * 3 + i];
    double rho = uni(1e5, 4e5), c = uni(0, 1e-4);
    bcs_err err;
    int rc = bcs_local_update(&p, dts[n % 3], rho, c, C, &q0, &q1, NULL, &err);
    if (rc) {
      fails++;
      printf("  state %d: %s\n", n, err.msg);
      continue;
    }
    assert_true(q1.phi >= 0 && q1.kappa >= 0 && q1.kappa <= 1.0 / 3.0 + 1e-15);
    assert_true(orth_err(&q1) < 1e-12);
  }
  printf("cavity-like states: %d/%d converged\n", n_all - fails, n_all);
  assert_int_equal(fails, 0);
}

/* Warm start: bcs_local_update_guess(NULL) is bcs_local_update bit for bit; a guess at the
 * solution returns that solution (to the 1e-13 solve tolerance); and along a path of C
 * (10 steps of 1e-4 in a random direction, cavity-like states, dt = 12 h) passing the previous
 * result as the guess keeps the root continuous: measured while developing 0.5 % of paths
 * jump with the guess against 4 % without; asserted: at most 1.5 % with, and fewer than
 * without. */
static void test_local_update_guess(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  rng_s = 4242;
  int jg = 0, jn = 0, npath = 300;
  for (int n = 0; n < npath; n++) {
    bcs_ipstate q0;
    rand_q(&q0);
    for (int i = 0; i < 3; i++) q0.lp[i] = uni(0.7, 1.3);
    double Q[9], D[9] = {0}, T[9], Ce[9], Qt[9], Fp[9] = {0}, C[9];
    rand_rot(Q);
    for (int i = 0; i < 3; i++) D[i * 4] = uni(0.9, 1.1);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) Qt[j * 3 + i] = Q[i * 3 + j];
    matmul(Q, D, T);
    matmul(T, Qt, Ce);
    const double *e[3] = {q0.a0, q0.s0, q0.n0};
    for (int m = 0; m < 3; m++)
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Fp[i * 3 + j] += q0.lp[m] * e[m][i] * e[m][j];
    matmul(Fp, Ce, T);
    matmul(T, Fp, C);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < i; j++) C[i * 3 + j] = C[j * 3 + i];
    double dir[6];
    for (int k = 0; k < 6; k++) dir[k] = uni(-1, 1);
    double rho = uni(1e5, 4e5), c = uni(0, 1e-4), dt = 12.0, h = 1e-4;
    bcs_err err;
    bcs_ipstate qg, qn, pg, pn;
    int jumpg = 0, jumpn = 0;
    static const int id[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};
    for (int s = 0; s < 10; s++) {
      double Cs[9];
      memcpy(Cs, C, sizeof Cs);
      for (int k = 0; k < 6; k++) {
        Cs[id[k][0] * 3 + id[k][1]] += s * h * dir[k];
        if (k >= 3) Cs[id[k][1] * 3 + id[k][0]] += s * h * dir[k];
      }
      assert_int_equal(bcs_local_update_guess(&p, dt, rho, c, Cs, &q0, s ? &pg : NULL, &qg, NULL, &err), BCS_OK);
      assert_int_equal(bcs_local_update(&p, dt, rho, c, Cs, &q0, &qn, NULL, &err), BCS_OK);
      if (s == 0) {
        bcs_ipstate q2;
        assert_memory_equal(&qg, &qn, sizeof qg); /* NULL guess = plain update */
        assert_int_equal(bcs_local_update_guess(&p, dt, rho, c, Cs, &q0, &qn, &q2, NULL, &err), BCS_OK);
        assert_true(state_dist(&q2, &qn) < 1e-11); /* guess at the root: same root */
      } else {
        double dg = 0, dn = 0;
        for (int i = 0; i < 3; i++) {
          dg += fabs(qg.a0[i] - pg.a0[i]);
          dn += fabs(qn.a0[i] - pn.a0[i]);
        }
        /* linear response to a 1e-4 step is far below 3e-2 */
        if (dg > 3e-2) jumpg = 1;
        if (dn > 3e-2) jumpn = 1;
      }
      pg = qg;
      pn = qn;
    }
    jg += jumpg;
    jn += jumpn;
  }
  printf("root continuity along C paths: %d/%d paths jump with the guess, %d without\n", jg,
         npath, jn);
  assert_true(jg <= npath * 15 / 1000);
  assert_true(jg <= jn);
}

/* Determinism where e_max is undefined: Ce = I (C = Fp^2) gives lmax = lmed = lmin; the
 * update must not rotate the frame (w = 0), must set the kappa target to 1/3 and be
 * bit-identical when repeated; a 1e-10 perturbation of C changes the frame by < 1e-6. */
static void test_local_update_isotropic(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  for (int n = 0; n < 50; n++) {
    bcs_ipstate q0, q1, q2, q3;
    rand_q(&q0);
    double C[9] = {0}, D[81];
    const double *e[3] = {q0.a0, q0.s0, q0.n0};
    for (int m = 0; m < 3; m++)
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) C[i * 3 + j] += q0.lp[m] * q0.lp[m] * e[m][i] * e[m][j];
    bcs_err err;
    assert_int_equal(bcs_local_update(&p, 48.0, 3e5, 5e-5, C, &q0, &q1, D, &err), BCS_OK);
    assert_int_equal(bcs_local_update(&p, 48.0, 3e5, 5e-5, C, &q0, &q2, D, &err), BCS_OK);
    assert_memory_equal(&q1, &q2, sizeof q1);
    for (int i = 0; i < 3; i++) {
      assert_true(fabs(q1.a0[i] - q0.a0[i]) < 1e-14 && fabs(q1.s0[i] - q0.s0[i]) < 1e-14);
      assert_true(q1.lp[i] == q0.lp[i]); /* le = 1: dead zone */
    }
    assert_true(q1.kappa > q0.kappa - 1e-15 && q1.kappa <= 1.0 / 3.0);
    for (int i = 0; i < 81; i++) assert_true(isfinite(D[i]));
    double Cp[9];
    memcpy(Cp, C, sizeof Cp);
    Cp[1] += 1e-10;
    Cp[3] += 1e-10;
    Cp[8] += 1e-10;
    assert_int_equal(bcs_local_update(&p, 48.0, 3e5, 5e-5, Cp, &q0, &q3, NULL, &err), BCS_OK);
    assert_true(state_dist(&q3, &q1) < 1e-6);
  }
}

/* Healthy tissue at rest (C = I, rho_phys, c = 0) over 168 h in 7 steps: lp, frame unchanged,
 * kappa stays 1/3 and phi drifts only by the H(1) production: phi_dot = d_phi H(1) at phi = 1,
 * i.e. < 1.1e-3 over a week. */
static void test_local_update_healthy(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  bcs_ipstate q, qn;
  bcs_ipstate_healthy(&q);
  double C[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  bcs_err e;
  for (int k = 0; k < 7; k++) {
    assert_int_equal(bcs_local_update(&p, 24.0, p.rho_phys, 0.0, C, &q, &qn, NULL, &e), BCS_OK);
    q = qn;
  }
  double drift = p.d_phi * bcs_H(&p, 1.0, NULL) * 168.0;
  printf("healthy 168 h: phi - 1 = %.4e (linearised estimate %.4e)\n", q.phi - 1, drift);
  assert_true(q.phi > 1.0 && q.phi - 1.0 < 1.1 * drift);
  assert_true(q.kappa == 1.0 / 3.0 && q.lp[0] == 1.0 && q.lp[1] == 1.0 && q.lp[2] == 1.0);
  assert_true(q.a0[0] == 1.0 && q.s0[1] == 1.0 && q.n0[2] == 1.0);
}

/* Cost per call (printed, CPU time): a healthy point (isotropic Fp) and an active cavity point
 * with anisotropic Fp, without and with dq_dC.  Asserts only that every call converges. */
static double cpu_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}
static void test_local_update_cost(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double C[9] = {1.05, 0.02, 0.01, 0.02, 0.97, 0.0, 0.01, 0.0, 1.0}, D[81];
  const char *name[2] = {"healthy (lp = 1)", "cavity, lp_a = 0.93"};
  for (int k = 0; k < 2; k++) {
    bcs_ipstate q, qn;
    if (k == 0) bcs_ipstate_healthy(&q);
    else {
      bcs_ipstate_cavity(&p, &q);
      q.lp[0] = 0.93;
    }
    double rho = k ? 3e5 : p.rho_phys, c = k ? 5e-5 : 0.0;
    for (int withD = 0; withD < 2; withD++) {
      int n = 4000;
      bcs_err e;
      double t0 = cpu_us();
      for (int i = 0; i < n; i++) {
        double Ci[9];
        memcpy(Ci, C, sizeof Ci);
        Ci[0] += 1e-6 * (i % 100);
        assert_int_equal(bcs_local_update(&p, 2.0, rho, c, Ci, &q, &qn, withD ? D : NULL, &e), BCS_OK);
      }
      printf("local update cost, %s%s: %.2f us/call\n", name[k], withD ? ", with dq_dC" : "",
             (cpu_us() - t0) / n);
    }
  }
}

/* Failures are reported, the output state is untouched. */
static void test_local_update_errors(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  bcs_ipstate q, qn;
  bcs_ipstate_healthy(&q);
  memset(&qn, 0x5A, sizeof qn);
  bcs_ipstate keep = qn;
  double C[9] = {1, 0, 0, 0, 1, 0, 0, 0, -1};
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_local_update(&p, 1.0, 1e4, 0.0, C, &q, &qn, NULL, &e), BCS_ENUM);
  assert_non_null(strstr(e.msg, "det C"));
  assert_memory_equal(&qn, &keep, sizeof qn);
  double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  assert_int_equal(bcs_local_update(&p, -1.0, 1e4, 0.0, I, &q, &qn, NULL, &e), BCS_ENUM);
  assert_memory_equal(&qn, &keep, sizeof qn);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_D_rho),
      cmocka_unit_test(test_H),
      cmocka_unit_test(test_sources_jacobian),
      cmocka_unit_test(test_healthy_steady_state),
      cmocka_unit_test(test_eig_sym3),
      cmocka_unit_test(test_local_update_tangent),
      cmocka_unit_test(test_local_update_rates),
      cmocka_unit_test(test_local_update_order),
      cmocka_unit_test(test_local_update_large_dt),
      cmocka_unit_test(test_local_update_cavity_like),
      cmocka_unit_test(test_local_update_guess),
      cmocka_unit_test(test_local_update_isotropic),
      cmocka_unit_test(test_local_update_healthy),
      cmocka_unit_test(test_local_update_errors),
      cmocka_unit_test(test_local_update_cost),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
