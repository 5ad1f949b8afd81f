/* test_material.c - tissue law kernels (solver/material.c, params.c) against finite
 * differences, invariance and the stress-free plastic state.
 * Print: every FD test prints its worst relative error (run the executable directly).
 * Relative error = max_ij |FD - analytic| / max_ij |analytic| over the tensor. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "bcs_kernels.h"

#define TKU_SEED 0x9E3779B97F4A7C15ull
#include "test_kernel_util.h"
#include "test_params_util.h"
static void transpose(const double A[9], double B[9]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) B[j * 3 + i] = A[i * 3 + j];
}
/* uniform random rotation from a unit quaternion */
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
/* F = R1 diag(stretches in [1/1.5, 1.5]) R2 */
static void rand_F(double F[9]) {
  double R1[9], R2[9], D[9] = {0}, T[9];
  rand_rot(R1);
  rand_rot(R2);
  for (int i = 0; i < 3; i++) D[i * 4] = exp(uni(log(1 / 1.5), log(1.5)));
  matmul(R1, D, T);
  matmul(T, R2, F);
}
static void C_of_F(const double F[9], double C[9]) {
  double Ft[9];
  transpose(F, Ft);
  matmul(Ft, F, C);
  for (int i = 0; i < 3; i++) /* exact symmetry */
    for (int j = 0; j < i; j++) C[i * 3 + j] = C[j * 3 + i];
}
static void rand_state(bcs_ipstate *q, double *rho, double *c) {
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
  *rho = exp(uni(log(1e4), log(4e5)));
  *c = uni(0.0, 1e-4);
}
static double maxabs(const double *a, int n) {
  double m = 0;
  for (int i = 0; i < n; i++) m = fmax(m, fabs(a[i]));
  return m;
}
/* symmetric unit perturbation of C_kl */
static void perturb(const double C[9], int k, int l, double h, double Cp[9]) {
  memcpy(Cp, C, 9 * sizeof(double));
  if (k == l) Cp[k * 3 + k] += h;
  else {
    Cp[k * 3 + l] += 0.5 * h;
    Cp[l * 3 + k] += 0.5 * h;
  }
}

#define NSTATES 200

/* dSdC against central differences.  h = 1e-5 on C ~ O(1): truncation ~ h^2 |S'''| ~ 1e-10
 * and cancellation ~ 1e-16 |S|/h ~ 1e-11, both far below the 1e-6 tolerance. */
static void test_dSdC_fd(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0, h = 1e-5;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], S[9], D[81];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    assert_int_equal(bcs_stress(&p, &q, rho, c, C, S, D, NULL, NULL), BCS_OK);
    double fd[81];
    for (int k = 0; k < 3; k++)
      for (int l = 0; l < 3; l++) {
        double Cp[9], Cm[9], Sp[9], Sm[9];
        perturb(C, k, l, h, Cp);
        perturb(C, k, l, -h, Cm);
        assert_int_equal(bcs_stress(&p, &q, rho, c, Cp, Sp, NULL, NULL, NULL), BCS_OK);
        assert_int_equal(bcs_stress(&p, &q, rho, c, Cm, Sm, NULL, NULL, NULL), BCS_OK);
        for (int ij = 0; ij < 9; ij++) fd[ij * 9 + k * 3 + l] = (Sp[ij] - Sm[ij]) / (2 * h);
      }
    double err[81];
    for (int i = 0; i < 81; i++) err[i] = fd[i] - D[i];
    double rel = maxabs(err, 81) / maxabs(D, 81);
    worst = fmax(worst, rel);
  }
  printf("dSdC vs central FD (h=%g), %d states: max rel error %.3e\n", h, NSTATES, worst);
  assert_true(worst < 1e-6);
}

/* Major symmetry of dSdC (hyperelastic at fixed state): to round-off. */
static void test_dSdC_major_symmetry(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], S[9], D[81];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    assert_int_equal(bcs_stress(&p, &q, rho, c, C, S, D, NULL, NULL), BCS_OK);
    double m = maxabs(D, 81);
    for (int a = 0; a < 9; a++)
      for (int b = 0; b < 9; b++) {
        worst = fmax(worst, fabs(D[a * 9 + b] - D[b * 9 + a]) / m);
        /* minor symmetries */
        int i = a / 3, j = a % 3, k = b / 3, l = b % 3;
        worst = fmax(worst, fabs(D[a * 9 + b] - D[(j * 3 + i) * 9 + b]) / m);
        worst = fmax(worst, fabs(D[a * 9 + b] - D[a * 9 + l * 3 + k]) / m);
      }
  }
  printf("dSdC major/minor symmetry: max rel asymmetry %.3e\n", worst);
  assert_true(worst < 1e-13);
}

/* S = 2 dW/dC by central differences of bcs_energy; h = 1e-5, |W| ~ 1e-2: cancellation
 * ~ 1e-16 |W| / h ~ 1e-13 absolute against |S| >~ 1e-4. */
static void test_energy_gradient(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0, h = 1e-5;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], S[9], fd[9];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    assert_int_equal(bcs_stress(&p, &q, rho, c, C, S, NULL, NULL, NULL), BCS_OK);
    for (int k = 0; k < 3; k++)
      for (int l = 0; l < 3; l++) {
        double Cp[9], Cm[9];
        perturb(C, k, l, h, Cp);
        perturb(C, k, l, -h, Cm);
        fd[k * 3 + l] = 2.0 * (bcs_energy(&p, &q, rho, c, Cp) - bcs_energy(&p, &q, rho, c, Cm)) /
                        (2 * h);
      }
    double err[9];
    for (int i = 0; i < 9; i++) err[i] = fd[i] - S[i];
    worst = fmax(worst, maxabs(err, 9) / maxabs(S, 9));
  }
  printf("S vs 2 dW/dC (central FD of energy, h=%g): max rel error %.3e\n", h, worst);
  assert_true(worst < 1e-6);
}

/* dS/drho, dS/dc by central differences: relative steps 1e-5 of rho and of (K_t_c + c). */
static void test_dS_drho_dc(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst_r = 0, worst_c = 0;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], S[9], dr[9], dc[9], Sp[9], Sm[9], err[9];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    assert_int_equal(bcs_stress(&p, &q, rho, c, C, S, NULL, dr, dc), BCS_OK);
    double hr = 1e-5 * rho;
    bcs_stress(&p, &q, rho + hr, c, C, Sp, NULL, NULL, NULL);
    bcs_stress(&p, &q, rho - hr, c, C, Sm, NULL, NULL, NULL);
    for (int i = 0; i < 9; i++) err[i] = (Sp[i] - Sm[i]) / (2 * hr) - dr[i];
    worst_r = fmax(worst_r, maxabs(err, 9) / maxabs(dr, 9));
    double hc = 1e-5 * (p.K_t_c + c);
    bcs_stress(&p, &q, rho, c + hc, C, Sp, NULL, NULL, NULL);
    bcs_stress(&p, &q, rho, c - hc, C, Sm, NULL, NULL, NULL);
    for (int i = 0; i < 9; i++) err[i] = (Sp[i] - Sm[i]) / (2 * hc) - dc[i];
    worst_c = fmax(worst_c, maxabs(err, 9) / maxabs(dc, 9));
  }
  printf("dS/drho vs FD: %.3e   dS/dc vs FD: %.3e\n", worst_r, worst_c);
  assert_true(worst_r < 1e-6);
  assert_true(worst_c < 1e-6);
}

/* rotate the frame of q by the exact rotation exp(h W), W = skew(unit e_r) */
static void rotate_frame(const bcs_ipstate *q, int r, double h, bcs_ipstate *o) {
  double w[3] = {0, 0, 0};
  w[r] = 1;
  double c = cos(h), s = sin(h);
  *o = *q;
  const double *src[3] = {q->a0, q->s0, q->n0};
  double *dst[3] = {o->a0, o->s0, o->n0};
  for (int m = 0; m < 3; m++) {
    const double *v = src[m];
    double wv[3] = {w[1] * v[2] - w[2] * v[1], w[2] * v[0] - w[0] * v[2], w[0] * v[1] - w[1] * v[0]};
    double wd = w[0] * v[0] + w[1] * v[1] + w[2] * v[2];
    for (int i = 0; i < 3; i++) dst[m][i] = v[i] * c + wv[i] * s + w[i] * wd * (1 - c);
  }
}

/* dS/dq (phi, kappa, lp, frame rotation) against central differences, h = 1e-6 relative. */
static void test_dS_dq(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst[9] = {0};
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], Dq[81];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    assert_int_equal(bcs_stress_dq(&p, &q, rho, c, C, Dq), BCS_OK);
    for (int r = 0; r < 8; r++) {
      bcs_ipstate qp = q, qm = q;
      double h;
      if (r == BCS_Q_PHI) { h = 1e-6 * q.phi; qp.phi += h; qm.phi -= h; }
      else if (r == BCS_Q_KAPPA) { h = 1e-6; qp.kappa += h; qm.kappa -= h; }
      else if (r < BCS_Q_ROT) { h = 1e-6 * q.lp[r - 2]; qp.lp[r - 2] += h; qm.lp[r - 2] -= h; }
      else { h = 1e-6; rotate_frame(&q, r - 5, h, &qp); rotate_frame(&q, r - 5, -h, &qm); }
      double Sp[9], Sm[9], err[9];
      bcs_stress(&p, &qp, rho, c, C, Sp, NULL, NULL, NULL);
      bcs_stress(&p, &qm, rho, c, C, Sm, NULL, NULL, NULL);
      for (int i = 0; i < 9; i++) err[i] = (Sp[i] - Sm[i]) / (2 * h) - Dq[r * 9 + i];
      double m = maxabs(Dq + r * 9, 9);
      worst[r] = fmax(worst[r], maxabs(err, 9) / (m > 0 ? m : 1));
    }
    for (int i = 72; i < 81; i++) assert_true(Dq[i] == 0.0);
  }
  printf("dS/dq vs FD, max rel error: phi %.2e kappa %.2e lp %.2e %.2e %.2e rot %.2e %.2e %.2e\n",
         worst[0], worst[1], worst[2], worst[3], worst[4], worst[5], worst[6], worst[7]);
  for (int r = 0; r < 8; r++) assert_true(worst[r] < 1e-6);
}

/* Objectivity: S(F^T F) = S((QF)^T (QF)); material symmetry: rotating the frame with R and
 * F -> F R^T gives S -> R S R^T.  Both to round-off (1e-12 relative). */
static void test_objectivity(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double w1 = 0, w2 = 0;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, F[9], C[9], S[9], Q[9], QF[9], C2[9], S2[9], err[9];
    rand_state(&q, &rho, &c);
    rand_F(F);
    C_of_F(F, C);
    rand_rot(Q);
    matmul(Q, F, QF);
    C_of_F(QF, C2);
    bcs_stress(&p, &q, rho, c, C, S, NULL, NULL, NULL);
    bcs_stress(&p, &q, rho, c, C2, S2, NULL, NULL, NULL);
    for (int i = 0; i < 9; i++) err[i] = S2[i] - S[i];
    w1 = fmax(w1, maxabs(err, 9) / maxabs(S, 9));
    /* material symmetry */
    double R[9], Rt[9], FRt[9], C3[9], S3[9], T[9], RSRt[9];
    rand_rot(R);
    transpose(R, Rt);
    matmul(F, Rt, FRt);
    C_of_F(FRt, C3);
    bcs_ipstate qr = q;
    for (int i = 0; i < 3; i++) {
      qr.a0[i] = qr.s0[i] = qr.n0[i] = 0;
      for (int k = 0; k < 3; k++) {
        qr.a0[i] += R[i * 3 + k] * q.a0[k];
        qr.s0[i] += R[i * 3 + k] * q.s0[k];
        qr.n0[i] += R[i * 3 + k] * q.n0[k];
      }
    }
    bcs_stress(&p, &qr, rho, c, C3, S3, NULL, NULL, NULL);
    matmul(R, S, T);
    matmul(T, Rt, RSRt);
    for (int i = 0; i < 9; i++) err[i] = S3[i] - RSRt[i];
    w2 = fmax(w2, maxabs(err, 9) / maxabs(S, 9));
  }
  printf("objectivity: max rel |S(QF) - S(F)| %.3e; material symmetry %.3e\n", w1, w2);
  assert_true(w1 < 1e-12);
  assert_true(w2 < 1e-12);
}

/* Stress-free plastic state: C = Fp^2 (Ce = I, Je = 1, Ef = 0) without active stress
 * (rho = 0) gives S = 0: the -2 k0 ln Je term balances k0 (I1e - 3).  Tolerance 1e-14 k0. */
static void test_stress_free_plastic(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  double worst = 0;
  for (int n = 0; n < NSTATES; n++) {
    bcs_ipstate q;
    double rho, c, C[9] = {0}, S[9];
    rand_state(&q, &rho, &c);
    const double *e[3] = {q.a0, q.s0, q.n0};
    for (int m = 0; m < 3; m++)
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) C[i * 3 + j] += q.lp[m] * q.lp[m] * e[m][i] * e[m][j];
    bcs_kin k;
    assert_int_equal(bcs_kinematics(&q, C, &k), BCS_OK);
    assert_true(fabs(k.Je - 1) < 1e-13 && fabs(k.I1e - 3) < 1e-13 && fabs(k.I4e - 1) < 1e-13);
    assert_true(fabs(k.J - k.Je * k.Jp) < 1e-13);
    assert_int_equal(bcs_stress(&p, &q, 0.0, c, C, S, NULL, NULL, NULL), BCS_OK);
    worst = fmax(worst, maxabs(S, 9) / p.k0);
    /* with cells the active stress is exactly 2 Jp T f A0/trA */
    double S2[9], T = rho * (p.t_rho + p.t_rho_c * c / (p.K_t_c + c));
    double f = q.phi / (p.K_t * p.K_t + q.phi * q.phi);
    bcs_stress(&p, &q, rho, c, C, S2, NULL, NULL, NULL);
    double trA = 0, A0[9];
    for (int i = 0; i < 9; i++) {
      A0[i] = (i % 4 == 0 ? q.kappa : 0) + (1 - 3 * q.kappa) * q.a0[i / 3] * q.a0[i % 3];
      trA += A0[i] * C[i];
    }
    for (int i = 0; i < 9; i++)
      assert_true(fabs(S2[i] - 2 * k.Jp * T * f * A0[i] / trA) <= 1e-13 * p.k0);
  }
  printf("stress-free at C = Fp^2: max |S|/k0 = %.3e\n", worst);
  assert_true(worst < 1e-12);
}

/* Inverted or singular C is refused. */
static void test_inverted(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  bcs_ipstate q;
  bcs_ipstate_healthy(&q);
  double C1[9] = {1, 0, 0, 0, 1, 0, 0, 0, -1}, C0[9] = {0}, S[9];
  double Cn[9] = {NAN, 0, 0, 0, 1, 0, 0, 0, 1};
  bcs_kin k;
  assert_int_equal(bcs_stress(&p, &q, 1e4, 0, C1, S, NULL, NULL, NULL), BCS_ENUM);
  assert_int_equal(bcs_stress(&p, &q, 1e4, 0, C0, S, NULL, NULL, NULL), BCS_ENUM);
  assert_int_equal(bcs_stress(&p, &q, 1e4, 0, Cn, S, NULL, NULL, NULL), BCS_ENUM);
  assert_int_equal(bcs_kinematics(&q, C1, &k), BCS_ENUM);
  double Dq[81];
  assert_int_equal(bcs_stress_dq(&p, &q, 1e4, 0, C1, Dq), BCS_ENUM);
  assert_true(isnan(bcs_energy(&p, &q, 1e4, 0, C1)));
  double Cbig[9] = {1e4, 0, 0, 0, 1, 0, 0, 0, 1}; /* Ef ~ 3e3: exp(k2 Ef^2) overflows */
  assert_int_equal(bcs_stress(&p, &q, 1e4, 0, Cbig, S, NULL, NULL, NULL), BCS_ENUM);
}

/* Reference parameters: k0, k1 from E = 19 kPa, nu = 0.49 reproduce MODEL.md's printed
 * digits (k0 = 0.006375 is 0.0063758 truncated, so 1e-6 absolute; k1 to its 8 digits), and
 * the derived remodelling constants. */
static void test_params(void **st) {
  (void)st;
  bcs_params p;
  test_params_cbm2023(&p);
  printf("k0 = %.10f  k1 = %.10f  K_phi_rho = %.8f  tau_omega = %.8f  tau_kappa = %.8f\n", p.k0,
         p.k1, p.K_phi_rho, p.tau_omega, p.tau_kappa);
  assert_true(fabs(p.k0 - 0.006375) < 1e-6);
  assert_true(fabs(p.k1 - 0.31666667) < 5e-9);
  assert_true(fabs(p.K_phi_rho - 1.061856) < 2e-6);
  assert_true(fabs(p.tau_omega - 4.85) < 1e-5);
  assert_true(fabs(p.tau_kappa - 0.485) < 1e-6);
  assert_true(fabs(p.d_rho - 8.10608e-4) < 1e-9);
  assert_true(fabs(p.K_rho_rho - 10 * p.rho_phys) < 1e-6);
  bcs_params_set_stiffness(&p, 25e-3, 0.49);
  assert_true(fabs(p.k0 - 25e-3 / 2.98) < 1e-15 && fabs(p.k1 - 25e-3 / 0.06) < 1e-15);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_params),
      cmocka_unit_test(test_dSdC_fd),
      cmocka_unit_test(test_dSdC_major_symmetry),
      cmocka_unit_test(test_energy_gradient),
      cmocka_unit_test(test_dS_drho_dc),
      cmocka_unit_test(test_dS_dq),
      cmocka_unit_test(test_objectivity),
      cmocka_unit_test(test_stress_free_plastic),
      cmocka_unit_test(test_inverted),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
