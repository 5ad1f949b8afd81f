/* material.c - tissue law of MODEL.md section 4: Fe Fp kinematics, passive + active stress,
 * analytic tangent, and the potential W whose 2 dW/dC is S.
 *
 * Closed form used throughout.  With the plastic frame (e_0, e_1, e_2) = (a0, s0, n0),
 *   Fp^-1 = sum_i e_i(x)e_i / lp_i,  B := Fp^-2 = sum_i e_i(x)e_i / lp_i^2,  A := a0(x)a0,
 *   Ce = Fp^-1 C Fp^-1,  I1e = B:C,  I4e = A:C / lp_a^2,  Je = sqrt(det C) / Jp,
 *   N := Fp^-1 (kappa I + (1-3 kappa) A) Fp^-1 = kappa B + (1-3 kappa) A / lp_a^2,
 *   Ef = N:C - 1.
 * Since Fp^-1 Ce^-1 Fp^-1 = C^-1, S_pas = 2 dW/dC = Jp Fp^-1 (2 dPsi/dCe) Fp^-1 becomes
 *   S_pas = Jp phi [ 2 k0 B + (k1 (Je^2 - Je) - 2 k0) C^-1 + 2 kf g(Ef) N ],
 *   g(E) = E exp(k2 E^2),
 * and with dC^-1_ij/dC_kl = -(Ci_ik Ci_jl + Ci_il Ci_jk)/2, dJe/dC = Je C^-1 / 2:
 *   dS_pas/dC = Jp phi [ (k1 (Je^2-Je) - 2 k0) dC^-1/dC + k1 (2 Je - 1) Je/2 C^-1 (x) C^-1
 *                        + 2 kf g'(Ef) N (x) N ],   g'(E) = exp(k2 E^2)(1 + 2 k2 E^2).
 * Active: S_act = 2 Jp T f(phi) A0 / trA, trA = A0:C, so dS_act/dC = -2 Jp T f A0 (x) A0 / trA^2.
 * Every term is major-symmetric: the law is hyperelastic at fixed state.
 */
#include <math.h>
#include <string.h>

#include "bcs_kernels.h"

static double det3(const double A[9]) {
  return A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6]) +
         A[2] * (A[3] * A[7] - A[4] * A[6]);
}

/* Inverse by cofactors; caller guarantees det != 0. */
static void inv3(const double A[9], double det, double Ai[9]) {
  double id = 1.0 / det;
  Ai[0] = (A[4] * A[8] - A[5] * A[7]) * id;
  Ai[1] = (A[2] * A[7] - A[1] * A[8]) * id;
  Ai[2] = (A[1] * A[5] - A[2] * A[4]) * id;
  Ai[3] = (A[5] * A[6] - A[3] * A[8]) * id;
  Ai[4] = (A[0] * A[8] - A[2] * A[6]) * id;
  Ai[5] = (A[2] * A[3] - A[0] * A[5]) * id;
  Ai[6] = (A[3] * A[7] - A[4] * A[6]) * id;
  Ai[7] = (A[1] * A[6] - A[0] * A[7]) * id;
  Ai[8] = (A[0] * A[4] - A[1] * A[3]) * id;
}

static double ddot9(const double A[9], const double B[9]) {
  double s = 0.0;
  for (int i = 0; i < 9; i++) s += A[i] * B[i];
  return s;
}

static const double *frame_vec(const bcs_ipstate *q, int i) {
  return i == 0 ? q->a0 : (i == 1 ? q->s0 : q->n0);
}

/* B = sum e_i(x)e_i * w_i */
static void frame_sum(const bcs_ipstate *q, const double w[3], double B[9]) {
  memset(B, 0, 9 * sizeof(double));
  for (int m = 0; m < 3; m++) {
    const double *e = frame_vec(q, m);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) B[i * 3 + j] += w[m] * e[i] * e[j];
  }
}

int bcs_kinematics(const bcs_ipstate *q, const double C[9], bcs_kin *k) {
  double detC = det3(C);
  if (!(detC > 0.0)) return BCS_ENUM;
  double w[3] = {1.0 / q->lp[0], 1.0 / q->lp[1], 1.0 / q->lp[2]};
  double Fi[9], T[9];
  frame_sum(q, w, Fi);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double s = 0.0;
      for (int m = 0; m < 3; m++) s += C[i * 3 + m] * Fi[m * 3 + j];
      T[i * 3 + j] = s;
    }
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double s = 0.0;
      for (int m = 0; m < 3; m++) s += Fi[i * 3 + m] * T[m * 3 + j];
      k->Ce[i * 3 + j] = s;
    }
  k->Jp = q->lp[0] * q->lp[1] * q->lp[2];
  k->J = sqrt(detC);
  k->Je = k->J / k->Jp;
  k->I1e = k->Ce[0] + k->Ce[4] + k->Ce[8];
  double s = 0.0;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) s += q->a0[i] * k->Ce[i * 3 + j] * q->a0[j];
  k->I4e = s;
  return BCS_OK;
}

/* Everything the stress and its derivatives share. */
typedef struct law {
  double Jp, J, Je, Ci[9], B[9], A[9], N[9], A0[9];
  double Ef, ex, gE, gp, trA, T, f, dTdrho, dTdc;
} law;

static int law_eval(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                    const double C[9], law *L) {
  double detC = det3(C);
  if (!(detC > 0.0) || !isfinite(detC)) return BCS_ENUM;
  inv3(C, detC, L->Ci);
  L->Jp = q->lp[0] * q->lp[1] * q->lp[2];
  L->J = sqrt(detC);
  L->Je = L->J / L->Jp;
  double w[3] = {1.0 / (q->lp[0] * q->lp[0]), 1.0 / (q->lp[1] * q->lp[1]),
                 1.0 / (q->lp[2] * q->lp[2])};
  frame_sum(q, w, L->B);
  const double *a = q->a0;
  double kap = q->kappa, la2 = q->lp[0] * q->lp[0];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double Aij = a[i] * a[j];
      L->A[i * 3 + j] = Aij;
      L->N[i * 3 + j] = kap * L->B[i * 3 + j] + (1.0 - 3.0 * kap) * Aij / la2;
      L->A0[i * 3 + j] = (i == j ? kap : 0.0) + (1.0 - 3.0 * kap) * Aij;
    }
  L->Ef = ddot9(L->N, C) - 1.0;
  L->ex = exp(p->k2 * L->Ef * L->Ef);
  if (!isfinite(L->ex)) return BCS_ENUM; /* fibre term overflow: absurd stretch */
  L->gE = L->Ef * L->ex;
  L->gp = L->ex * (1.0 + 2.0 * p->k2 * L->Ef * L->Ef);
  L->trA = ddot9(L->A0, C);
  if (!(L->trA > 0.0)) return BCS_ENUM;
  double hc = c / (p->K_t_c + c);
  L->T = rho * (p->t_rho + p->t_rho_c * hc);
  L->dTdrho = p->t_rho + p->t_rho_c * hc;
  L->dTdc = rho * p->t_rho_c * p->K_t_c / ((p->K_t_c + c) * (p->K_t_c + c));
  L->f = q->phi / (p->K_t * p->K_t + q->phi * q->phi);
  return BCS_OK;
}

int bcs_stress(const bcs_params *p, const bcs_ipstate *q, double rho, double c, const double C[9],
               double S[9], double dSdC[81], double dSdrho[9], double dSdc[9]) {
  law L;
  int st = law_eval(p, q, rho, c, C, &L);
  if (st) return st;
  double pre = L.Jp * q->phi;
  double cCi = p->k1 * (L.Je * L.Je - L.Je) - 2.0 * p->k0;
  double act = 2.0 * L.Jp * L.f / L.trA; /* S_act = act * T * A0 */
  for (int i = 0; i < 9; i++)
    S[i] = pre * (2.0 * p->k0 * L.B[i] + cCi * L.Ci[i] + 2.0 * p->kf * L.gE * L.N[i]) +
           act * L.T * L.A0[i];
  if (dSdrho)
    for (int i = 0; i < 9; i++) dSdrho[i] = act * L.dTdrho * L.A0[i];
  if (dSdc)
    for (int i = 0; i < 9; i++) dSdc[i] = act * L.dTdc * L.A0[i];
  if (dSdC) {
    double cJ = p->k1 * (2.0 * L.Je - 1.0) * L.Je * 0.5;
    double cN = 2.0 * p->kf * L.gp;
    double cA = -2.0 * L.Jp * L.T * L.f / (L.trA * L.trA);
    const double *Ci = L.Ci;
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++)
        for (int k = 0; k < 3; k++)
          for (int l = 0; l < 3; l++) {
            int ij = i * 3 + j, kl = k * 3 + l;
            double dCi = -0.5 * (Ci[i * 3 + k] * Ci[j * 3 + l] + Ci[i * 3 + l] * Ci[j * 3 + k]);
            dSdC[ij * 9 + kl] = pre * (cCi * dCi + cJ * Ci[ij] * Ci[kl] + cN * L.N[ij] * L.N[kl]) +
                                cA * L.A0[ij] * L.A0[kl];
          }
  }
  return BCS_OK;
}

double bcs_energy(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                  const double C[9]) {
  law L;
  if (law_eval(p, q, rho, c, C, &L)) return NAN;
  double I1e = ddot9(L.B, C);
  double lnJe = log(L.Je);
  double psi = p->k0 * (I1e - 3.0) - 2.0 * p->k0 * lnJe +
               0.5 * p->k1 * (L.Je - 1.0) * (L.Je - 1.0) + p->kf / (2.0 * p->k2) * L.ex;
  return L.Jp * q->phi * psi + L.Jp * L.T * L.f * log(L.trA);
}

/* dS/dq for q = (phi, kappa, lp_a, lp_s, lp_n, omega): see bcs_kernels.h.  For a frame rotation
 * omega (d e = W e, W = skew(omega)) every frame tensor X = sum w_m e_m(x)e_m changes by
 * dX = W X - X W; C, J, Je and Jp are unchanged. */
int bcs_stress_dq(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                  const double C[9], double dSdq[81]) {
  law L;
  int st = law_eval(p, q, rho, c, C, &L);
  if (st) return st;
  double phi = q->phi, kap = q->kappa, Jp = L.Jp, la = q->lp[0];
  double cCi = p->k1 * (L.Je * L.Je - L.Je) - 2.0 * p->k0;
  double X[9], Sact[9];
  for (int i = 0; i < 9; i++) {
    X[i] = 2.0 * p->k0 * L.B[i] + cCi * L.Ci[i] + 2.0 * p->kf * L.gE * L.N[i];
    Sact[i] = 2.0 * Jp * L.T * L.f * L.A0[i] / L.trA;
  }
  memset(dSdq, 0, 81 * sizeof(double));
  /* phi */
  double K2 = p->K_t * p->K_t;
  double fp = (K2 - phi * phi) / ((K2 + phi * phi) * (K2 + phi * phi));
  for (int i = 0; i < 9; i++)
    dSdq[BCS_Q_PHI * 9 + i] = Jp * X[i] + 2.0 * Jp * L.T * fp * L.A0[i] / L.trA;
  /* kappa */
  {
    double dN[9], dA0[9];
    for (int i = 0; i < 9; i++) {
      dN[i] = L.B[i] - 3.0 * L.A[i] / (la * la);
      dA0[i] = (i % 4 == 0 ? 1.0 : 0.0) - 3.0 * L.A[i];
    }
    double dEf = ddot9(dN, C), dtr = ddot9(dA0, C);
    for (int i = 0; i < 9; i++)
      dSdq[BCS_Q_KAPPA * 9 + i] =
          Jp * phi * 2.0 * p->kf * (L.gp * dEf * L.N[i] + L.gE * dN[i]) +
          2.0 * Jp * L.T * L.f * (dA0[i] / L.trA - L.A0[i] * dtr / (L.trA * L.trA));
  }
  /* plastic stretches */
  for (int m = 0; m < 3; m++) {
    double lm = q->lp[m];
    const double *e = frame_vec(q, m);
    double dB[9], dN[9];
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        dB[i * 3 + j] = -2.0 / (lm * lm * lm) * e[i] * e[j];
        dN[i * 3 + j] = kap * dB[i * 3 + j] +
                        (m == 0 ? (1.0 - 3.0 * kap) * L.A[i * 3 + j] * (-2.0 / (la * la * la)) : 0.0);
      }
    double dEf = ddot9(dN, C), dJp = Jp / lm, dJe = -L.Je / lm;
    for (int i = 0; i < 9; i++)
      dSdq[(BCS_Q_LP + m) * 9 + i] =
          dJp * phi * X[i] +
          Jp * phi * (2.0 * p->k0 * dB[i] + p->k1 * (2.0 * L.Je - 1.0) * dJe * L.Ci[i] +
                      2.0 * p->kf * (L.gp * dEf * L.N[i] + L.gE * dN[i])) +
          Sact[i] / lm;
  }
  /* frame rotation */
  for (int r = 0; r < 3; r++) {
    double w[3] = {0, 0, 0}, W[9];
    w[r] = 1.0;
    W[0] = 0; W[1] = -w[2]; W[2] = w[1];
    W[3] = w[2]; W[4] = 0; W[5] = -w[0];
    W[6] = -w[1]; W[7] = w[0]; W[8] = 0;
    double dB[9], dN[9], dA0[9];
    const double *src[3] = {L.B, L.N, L.A0};
    double *dst[3] = {dB, dN, dA0};
    for (int t = 0; t < 3; t++)
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
          double s = 0.0;
          for (int k = 0; k < 3; k++)
            s += W[i * 3 + k] * src[t][k * 3 + j] - src[t][i * 3 + k] * W[k * 3 + j];
          dst[t][i * 3 + j] = s;
        }
    double dEf = ddot9(dN, C), dtr = ddot9(dA0, C);
    for (int i = 0; i < 9; i++)
      dSdq[(BCS_Q_ROT + r) * 9 + i] =
          Jp * phi * (2.0 * p->k0 * dB[i] + 2.0 * p->kf * (L.gp * dEf * L.N[i] + L.gE * dN[i])) +
          2.0 * Jp * L.T * L.f * (dA0[i] / L.trA - L.A0[i] * dtr / (L.trA * L.trA));
  }
  return BCS_OK;
}
