/* biology.c - cell, cytokine and collagen kinetics of MODEL.md section 4, initial states of
 * section 6, and the implicit local update of the microstructure.
 *
 * Local update (bcs_local_update): backward Euler over dt at fixed total C, rho, c (t_{n+1}).
 * Unknowns at t_{n+1}: phi, kappa, lp (3) and the frame (a0, s0, n0).  Equations:
 *   phi  = phi_n + dt (r - (d_phi + c rho d_phi_c) phi),   r = P(rho, c, H(Je))/(K_phi_rho + phi),
 *          Je = sqrt(det C)/Jp,  Jp = lp_a lp_s lp_n          (all at n+1: fully implicit)
 *   lp_i = lp_i,n + dt r/tau_lp g(le_i),  le_i = sqrt(e_i.C e_i)/lp_i (e_i of the new frame),
 *          g = dead zone (le - lp_lo below lp_lo, le - lp_hi above lp_hi, else 0; 0.95, 1.05)
 *   kappa = kappa_n + dt r/tau_kappa ((lmed/lmax)^gamma_kappa/3 - kappa), eigenvalues of Ce(n+1)
 *   frame: the reference law a0_dot = k (I - a0 a0) e_max, k = 2 pi r lmax w/tau_omega, keeps
 *          a0 in the plane (a0, e_max) and gives d theta/dt = -k sin(theta) for the angle theta
 *          between a0 and e_max.  Backward Euler on that angle with e_max and k at n+1:
 *          theta_{n+1} + dt k sin(theta_{n+1}) = theta_n,  theta_n = angle(a0_n, e_max(n+1)),
 *          and the new frame is the old frame turned by the minimal rotation (axis a0_n x e_max)
 *          through theta_n - theta_{n+1}: the same rotation carries s0, n0, so the frame stays
 *          orthonormal to round-off.  e_max is signed so that e_max . a0_n >= 0 (fibres are
 *          unoriented), so theta_n is in [0, pi/2] and the angle equation has one root.
 *   Coincident eigenvalues (choice documented here): the rotation rate carries the weight
 *          w = g^2/(g^2 + eps^2), g = (lmax - lmed)/lmax, eps = BCS_ROT_EPS = 1e-3.  w -> 0 where
 *          e_max is undefined, so the update is deterministic and continuous there (and exactly
 *          no rotation at g = 0); for gaps above ~1e-2 the reference rate is kept within 1 %.
 *   Fibre perpendicular to e_max (second choice): the reference law is discontinuous at
 *          theta = 90 deg (the sign of e_max picks the sense of rotation).  When Fp is
 *          anisotropic e_max depends on the frame itself, and the backward-Euler equations then
 *          have NO solution near theta_n = 90 deg (the fibre would be sent to the other side
 *          and back).  The rate therefore also carries f(cos theta_n) = cos theta_n
 *          sqrt(1 + ec^2)/sqrt(cos^2 theta_n + ec^2), ec = BCS_ROT_ECOS = 0.1: f = 1 at
 *          alignment, f >= 0.985 for theta_n <= 60 deg, f -> 0 at 90 deg.  The map is then
 *          continuous, maps the hemisphere around a0_n into itself, and has a fixed point.
 * Solution: given the frame, the (phi, lp) subsystem couples only through the scalar Jp: for
 *   given r each lp_i is the root of a strictly increasing piecewise function, computed in closed
 *   form per branch (the branch is fixed by le at lp_n, so the dead-zone kinks need no Newton);
 *   phi given P is the positive root of a quadratic.  Jp then solves the scalar equation
 *   Jp = prod lp_i(r(Jp)), bracketed by the lp at H = 0 and H = 1 and solved by Illinois
 *   regula falsi.  kappa is then explicit.  The frame is found by a fixed-point iteration on a0
 *   (the map is a contraction for dt small enough: its sensitivity is O(dt r)); relaxation is
 *   reduced when it stalls, and non-convergence returns BCS_ENUM so the caller cuts dt.
 *   The converged state is checked against the residuals of all equations above.
 * Linearisation dq_dC: implicit-function theorem on the 8 residuals R(y, C) = 0 with
 *   y = (phi, kappa, lp_a, lp_s, lp_n, omega) (omega the frame rotation, see bcs_kernels.h):
 *   dy/dC = -R_y^-1 R_C.  R_y, R_C are exact: the residuals are coded once in forward-mode dual
 *   numbers, with the eigenvalue/eigenvector derivatives dl_i = v_i.dCe v_i,
 *   de_max = sum_j v_j (v_j.dCe v_max)/(lmax - l_j).  Exact where the state is away from the
 *   dead-zone kinks and eigenvalue crossings (one-sided there).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "bcs_kernels.h"

#define BCS_ROT_EPS 1e-3
#define BCS_ROT_ECOS 0.1
#define BCS_PI 3.14159265358979323846

/* ------------------------------------------------------------------ scalar kinetics */

/* 1/(1+exp(-x)) without overflow */
static double logistic(double x) {
  if (x >= 0.0) return 1.0 / (1.0 + exp(-x));
  double ex = exp(x);
  return ex / (1.0 + ex);
}

double bcs_D_rho(const bcs_params *p, double phi, double c, double *dD_dphi, double *dD_dc) {
  const double *a = p->v_poly; /* v = a0 phi + a1 phi^2 + ... + a4 phi^5 (um/h) */
  double v = ((((a[4] * phi + a[3]) * phi + a[2]) * phi + a[1]) * phi + a[0]) * phi;
  double dv = (((5.0 * a[4] * phi + 4.0 * a[3]) * phi + 3.0 * a[2]) * phi + 2.0 * a[1]) * phi +
              a[0];
  /* switch 1 - 1/(1+exp(-k(phi-phi_s))) = logistic(-k(phi-phi_s)) */
  double x = -p->D_sw_k * (phi - p->D_sw_phi);
  double sw = logistic(x);
  double dsw = -p->D_sw_k * sw * (1.0 - sw);
  double u = 0.001 * v; /* um/h -> mm/h */
  double poly = p->d_rho_phi * u * u / 6.0;
  if (dD_dphi) *dD_dphi = p->d_rho_phi * 2.0 * u * 0.001 * dv / 6.0 * sw + poly * dsw;
  double cyt = 0.0;
  if (p->d_rho_cyt != 0.0) {
    double cc = c > 0.0 ? c : 0.0, den = p->K_rho_cyt + cc;
    cyt = p->d_rho_cyt * cc / den;
    if (dD_dc) *dD_dc = c >= 0.0 ? p->d_rho_cyt * p->K_rho_cyt / (den * den) : 0.0; /* right derivative at 0 */
  } else if (dD_dc) {
    *dD_dc = 0.0;
  }
  return poly * sw + p->d_rho_0 + cyt;
}

double bcs_H(const bcs_params *p, double Je, double *dH_dJe) {
  double H = logistic(p->gamma_c * (Je - p->theta_e));
  if (dH_dJe) *dH_dJe = p->gamma_c * H * (1.0 - H);
  return H;
}

void bcs_sources(const bcs_params *p, double rho, double c, double H, double s[2], double ds[4]) {
  double hc = c / (p->K_rho_c + c);
  double A = p->p_rho + p->p_rho_c * hc + p->p_rho_e * H;
  double lg = 1.0 - rho / p->K_rho_rho;
  s[0] = A * lg * rho - p->d_rho * rho;
  double num = p->p_c_rho * c + p->p_c_e * H, den = p->K_c_c + c;
  s[1] = num * rho / den - p->d_c * c;
  if (ds) {
    ds[0] = A * (1.0 - 2.0 * rho / p->K_rho_rho) - p->d_rho;
    ds[1] = p->p_rho_c * p->K_rho_c / ((p->K_rho_c + c) * (p->K_rho_c + c)) * lg * rho;
    ds[2] = num / den;
    ds[3] = (p->p_c_rho * p->K_c_c - p->p_c_e * H) * rho / (den * den) - p->d_c;
  }
}

void bcs_sources_dH(const bcs_params *p, double rho, double c, double H, double ds_dH[2]) {
  (void)H;
  ds_dH[0] = p->p_rho_e * (1.0 - rho / p->K_rho_rho) * rho;
  ds_dH[1] = p->p_c_e * rho / (p->K_c_c + c);
}

static double prod_P(const bcs_params *p, double rho, double c, double H) {
  return (p->p_phi + p->p_phi_c * c / (p->K_phi_c + c) + p->p_phi_e * H) * rho;
}

double bcs_phi_dot_plus(const bcs_params *p, double rho, double c, double H, double phi) {
  return prod_P(p, rho, c, H) / (p->K_phi_rho + phi);
}

/* Positive root x of (a2) x^2 + (a2 Kp - phin) x - (phin Kp + dtP) = 0, i.e. of
 * x = phin + dtP/(Kp + x) - (a2 - 1) x: the backward-Euler collagen update (MODEL.md section 4)
 * with a2 = 1 + dt (d_phi + c rho d_phi_c) and dtP = dt P(rho, c, H).  Written in the form
 * that does not cancel for either sign of b. */
static double phi_be_root(double a2, double Kp, double phin, double dtP) {
  double b = a2 * Kp - phin, cc = phin * Kp + dtP;
  if (cc < 0.0) cc = 0.0;
  double disc = sqrt(b * b + 4.0 * a2 * cc);
  return b >= 0.0 ? 2.0 * cc / (b + disc) : (disc - b) / (2.0 * a2);
}

double bcs_phi_step(const bcs_params *p, double dt, double rho, double c, double H,
                    double phi_n) {
  if (rho < 0.0) rho = 0.0;
  if (c < 0.0) c = 0.0;
  double a2 = 1.0 + dt * (p->d_phi + c * rho * p->d_phi_c);
  return phi_be_root(a2, p->K_phi_rho, phi_n, dt * prod_P(p, rho, c, H));
}

void bcs_ipstate_healthy(bcs_ipstate *q) {
  memset(q, 0, sizeof *q);
  q->phi = 1.0;
  q->kappa = 1.0 / 3.0;
  q->lp[0] = q->lp[1] = q->lp[2] = 1.0;
  q->a0[0] = 1.0;
  q->s0[1] = 1.0;
  q->n0[2] = 1.0;
}

void bcs_ipstate_cavity(const bcs_params *p, bcs_ipstate *q) {
  bcs_ipstate_healthy(q);
  q->phi = p->phi_wound;
}

/* ------------------------------------------------------------------ eigen solver */

/* Cyclic Jacobi on the symmetric a, rotations accumulated into v (columns); a rotation is
 * skipped when |a_pq| <= 1e-17 (|a_pp| + |a_qq|) (below the round-off of the diagonal), and
 * the iteration ends after a sweep without rotations. */
static void jacobi3(double a[3][3], double v[3][3]) {
  static const int P[3][3] = {{0, 1, 2}, {0, 2, 1}, {1, 2, 0}}; /* p, q, remaining index r */
  for (int sweep = 0; sweep < 30; sweep++) {
    int rotated = 0;
    for (int t = 0; t < 3; t++) {
      int pp = P[t][0], qq = P[t][1], rr = P[t][2];
      double apq = a[pp][qq];
      if (fabs(apq) <= 1e-17 * (fabs(a[pp][pp]) + fabs(a[qq][qq])) || apq == 0.0) continue;
      rotated = 1;
      double th = (a[qq][qq] - a[pp][pp]) / (2.0 * apq);
      double tn = fabs(th) > 1e150 ? 0.5 / th
                                   : (th >= 0 ? 1.0 : -1.0) / (fabs(th) + sqrt(th * th + 1.0));
      double cs = 1.0 / sqrt(tn * tn + 1.0), sn = tn * cs;
      /* a <- G^T a G in the (pp, qq) plane (standard update with t = tan) */
      double app = a[pp][pp], aqq = a[qq][qq], arp = a[rr][pp], arq = a[rr][qq];
      a[pp][pp] = app - tn * apq;
      a[qq][qq] = aqq + tn * apq;
      a[pp][qq] = a[qq][pp] = 0.0;
      a[rr][pp] = a[pp][rr] = cs * arp - sn * arq;
      a[rr][qq] = a[qq][rr] = sn * arp + cs * arq;
      for (int k = 0; k < 3; k++) {
        double vkp = v[k][pp], vkq = v[k][qq];
        v[k][pp] = cs * vkp - sn * vkq;
        v[k][qq] = sn * vkp + cs * vkq;
      }
    }
    if (!rotated) break;
  }
}

/* Eigenpairs from the diagonalised a and the rotation v: descending order, unit rows of V,
 * each signed so that its largest component is positive. */
static void eig_finish(double a[3][3], double v[3][3], double lam[3], double V[9]) {
  int idx[3] = {0, 1, 2};
  for (int i = 0; i < 3; i++)
    for (int j = i + 1; j < 3; j++)
      if (a[idx[j]][idx[j]] > a[idx[i]][idx[i]]) {
        int t = idx[i];
        idx[i] = idx[j];
        idx[j] = t;
      }
  for (int i = 0; i < 3; i++) {
    lam[i] = a[idx[i]][idx[i]];
    double e[3] = {v[0][idx[i]], v[1][idx[i]], v[2][idx[i]]};
    double n = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    int big = 0;
    for (int k = 1; k < 3; k++)
      if (fabs(e[k]) > fabs(e[big]) * (1.0 + 1e-12)) big = k;
    double sg = e[big] < 0 ? -1.0 : 1.0;
    for (int k = 0; k < 3; k++) V[i * 3 + k] = sg * e[k] / n;
  }
}

static int sym_finite(const double A[9], double a[3][3]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      a[i][j] = 0.5 * (A[i * 3 + j] + A[j * 3 + i]);
      if (!isfinite(a[i][j])) return 0;
    }
  return 1;
}

int bcs_eig_sym3(const double A[9], double lam[3], double V[9]) {
  double a[3][3], v[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  if (!sym_finite(A, a)) return BCS_ENUM;
  jacobi3(a, v);
  eig_finish(a, v, lam, V);
  return BCS_OK;
}

int bcs_eig_sym3_from(const double A[9], const double V0[9], double lam[3], double V[9]) {
  double a[3][3], s[3][3], b[3][3], v[3][3];
  if (!sym_finite(A, s)) return BCS_ENUM;
  /* b = V0 s V0^T (V0's rows: the start vectors), v = V0^T; then s = v b v^T throughout */
  double t[3][3];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      t[i][j] = s[j][0] * V0[i * 3] + s[j][1] * V0[i * 3 + 1] + s[j][2] * V0[i * 3 + 2];
  for (int i = 0; i < 3; i++)
    for (int j = i; j < 3; j++)
      b[i][j] = b[j][i] = V0[j * 3] * t[i][0] + V0[j * 3 + 1] * t[i][1] + V0[j * 3 + 2] * t[i][2];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      v[i][j] = V0[j * 3 + i];
      a[i][j] = b[i][j];
    }
  jacobi3(a, v);
  eig_finish(a, v, lam, V);
  return BCS_OK;
}

/* ------------------------------------------------------------------ dual numbers */

typedef struct dl {
  double v, d;
} dl;

static dl K(double v) { return (dl){v, 0.0}; }
static dl add(dl a, dl b) { return (dl){a.v + b.v, a.d + b.d}; }
static dl sub(dl a, dl b) { return (dl){a.v - b.v, a.d - b.d}; }
static dl mul(dl a, dl b) { return (dl){a.v * b.v, a.d * b.v + a.v * b.d}; }
static dl scl(dl a, double s) { return (dl){a.v * s, a.d * s}; }
static dl dvd(dl a, dl b) { return (dl){a.v / b.v, (a.d * b.v - a.v * b.d) / (b.v * b.v)}; }
static dl dsq(dl a) {
  double s = sqrt(a.v);
  return (dl){s, a.d / (2.0 * s)};
}
static dl dpw(dl a, double e) {
  double s = pow(a.v, e);
  return (dl){s, a.v > 0 ? e * s / a.v * a.d : 0.0};
}
static dl dsin(dl a) { return (dl){sin(a.v), cos(a.v) * a.d}; }
static dl dcos(dl a) { return (dl){cos(a.v), -sin(a.v) * a.d}; }
static dl datan2(dl y, dl x) {
  double r2 = x.v * x.v + y.v * y.v;
  return (dl){atan2(y.v, x.v), (x.v * y.d - y.v * x.d) / r2};
}
static dl dot3(const dl a[3], const dl b[3]) {
  return add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]));
}
static void cross3(const dl a[3], const dl b[3], dl c[3]) {
  c[0] = sub(mul(a[1], b[2]), mul(a[2], b[1]));
  c[1] = sub(mul(a[2], b[0]), mul(a[0], b[2]));
  c[2] = sub(mul(a[0], b[1]), mul(a[1], b[0]));
}
static dl qform(const dl C[9], const dl e[3]) { /* e.C e */
  dl s = K(0.0);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) s = add(s, mul(mul(e[i], C[i * 3 + j]), e[j]));
  return s;
}
static dl det3d(const dl A[9]) {
  dl t0 = sub(mul(A[4], A[8]), mul(A[5], A[7]));
  dl t1 = sub(mul(A[3], A[8]), mul(A[5], A[6]));
  dl t2 = sub(mul(A[3], A[7]), mul(A[4], A[6]));
  return add(sub(mul(A[0], t0), mul(A[1], t1)), mul(A[2], t2));
}

/* ------------------------------------------------------------------ local update pieces */

static const double *frame_vec_old(const bcs_ipstate *q, int i) {
  return i == 0 ? q->a0 : (i == 1 ? q->s0 : q->n0);
}

/* last eigen-decomposition (the Jacobian columns all share the same value of Ce) */
typedef struct eig_cache {
  int valid;
  double A[9], lam[3], V[9];
} eig_cache;

typedef struct ctx {
  const bcs_params *p;
  double dt, rho, c;
  const bcs_ipstate *qn;
  eig_cache *ec;
  double dtf; /* the frame equation's step (dt, except for BDF2: see bcs_local_update_bdf) */
} ctx;

static int eig_cached(eig_cache *ec, const double A[9], double lam[3], double V[9]) {
  if (ec && ec->valid && memcmp(ec->A, A, sizeof ec->A) == 0) {
    memcpy(lam, ec->lam, 3 * sizeof(double));
    memcpy(V, ec->V, 9 * sizeof(double));
    return BCS_OK;
  }
  /* warm start from the last decomposition of this point (the frame iterations move Ce by
   * little): the rotated matrix is nearly diagonal, so Jacobi needs one sweep, not three */
  int st = ec && ec->valid ? bcs_eig_sym3_from(A, ec->V, lam, V) : bcs_eig_sym3(A, lam, V);
  if (ec && st == BCS_OK) {
    ec->valid = 1;
    memcpy(ec->A, A, sizeof ec->A);
    memcpy(ec->lam, lam, sizeof ec->lam);
    memcpy(ec->V, V, sizeof ec->V);
  }
  return st;
}

static dl dead_zone(const bcs_params *p, dl le) {
  if (le.v > p->lp_hi) return sub(le, K(p->lp_hi));
  if (le.v < p->lp_lo) return sub(le, K(p->lp_lo));
  return K(0.0);
}

/* r = phi_dot_plus at (Jp, phi) for total C (dual). */
static dl rate_r(const ctx *X, dl J, dl Jp, dl phi) {
  const bcs_params *p = X->p;
  dl Je = dvd(J, Jp);
  double Hv = logistic(p->gamma_c * (Je.v - p->theta_e));
  dl H = {Hv, p->gamma_c * Hv * (1.0 - Hv) * Je.d};
  dl P = scl(add(K(p->p_phi + p->p_phi_c * X->c / (p->K_phi_c + X->c)), scl(H, p->p_phi_e)),
             X->rho);
  return dvd(P, add(phi, K(p->K_phi_rho)));
}

/* Frame map: from the iterate frame e[3][3] (rows a0, s0, n0), lp, r and C to the new frame
 * enew (old frame turned by the backward-Euler rotation) and ratio = lmed/lmax of Ce.
 * Returns BCS_ENUM on a failed eigen solve. */
static int frame_map(const ctx *X, dl e[3][3], const dl lp[3], dl r, const dl C[9],
                     dl enew[3][3], dl *ratio) {
  const bcs_params *p = X->p;
  const bcs_ipstate *qn = X->qn;
  dl Fi[9], T[9], Ce[9];
  int need_d = r.d != 0.0;
  for (int m = 0; m < 3 && !need_d; m++)
    need_d = lp[m].d != 0.0 || e[m][0].d != 0.0 || e[m][1].d != 0.0 || e[m][2].d != 0.0;
  for (int i = 0; i < 9 && !need_d; i++) need_d = C[i].d != 0.0;
  if (!need_d) { /* values only: plain arithmetic, same operation order as below */
    double Fv[9] = {0}, Tv[9];
    for (int m = 0; m < 3; m++) {
      double w = 1.0 / lp[m].v;
      for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Fv[i * 3 + j] += w * (e[m][i].v * e[m][j].v);
    }
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        double sum = 0.0;
        for (int k = 0; k < 3; k++) sum += C[i * 3 + k].v * Fv[k * 3 + j];
        Tv[i * 3 + j] = sum;
      }
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        double sum = 0.0;
        for (int k = 0; k < 3; k++) sum += Fv[i * 3 + k] * Tv[k * 3 + j];
        Ce[i * 3 + j] = K(sum);
      }
  } else {
  for (int i = 0; i < 9; i++) Fi[i] = K(0.0);
  for (int m = 0; m < 3; m++) {
    dl w = dvd(K(1.0), lp[m]);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) Fi[i * 3 + j] = add(Fi[i * 3 + j], mul(w, mul(e[m][i], e[m][j])));
  }
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      dl s = K(0.0);
      for (int m = 0; m < 3; m++) s = add(s, mul(C[i * 3 + m], Fi[m * 3 + j]));
      T[i * 3 + j] = s;
    }
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      dl s = K(0.0);
      for (int m = 0; m < 3; m++) s = add(s, mul(Fi[i * 3 + m], T[m * 3 + j]));
      Ce[i * 3 + j] = s;
    }
  }
  double Cv[9], dC[9], lamv[3], V[9];
  for (int i = 0; i < 9; i++) {
    Cv[i] = Ce[i].v;
    dC[i] = 0.5 * (Ce[i].d + Ce[(i % 3) * 3 + i / 3].d);
  }
  if (eig_cached(X->ec, Cv, lamv, V)) return BCS_ENUM;
  /* sign of e_max: towards the old fibre */
  const double *an = qn->a0;
  if (V[0] * an[0] + V[1] * an[1] + V[2] * an[2] < 0.0)
    for (int k = 0; k < 3; k++) V[k] = -V[k];
  dl lam[3];
  double dCv[3][3]; /* dCe v_j */
  for (int j = 0; j < 3; j++)
    for (int i = 0; i < 3; i++)
      dCv[j][i] = dC[i * 3 + 0] * V[j * 3 + 0] + dC[i * 3 + 1] * V[j * 3 + 1] +
                  dC[i * 3 + 2] * V[j * 3 + 2];
  for (int j = 0; j < 3; j++)
    lam[j] = (dl){lamv[j], V[j * 3] * dCv[j][0] + V[j * 3 + 1] * dCv[j][1] + V[j * 3 + 2] * dCv[j][2]};
  *ratio = dvd(lam[1], lam[0]);
  dl g = dvd(sub(lam[0], lam[1]), lam[0]);
  for (int m = 0; m < 3; m++)
    for (int i = 0; i < 3; i++) enew[m][i] = K(frame_vec_old(qn, m)[i]);
  if (!(g.v > 1e-150)) return BCS_OK; /* coincident: w = 0 and dw = 0, no rotation */
  dl emax[3];
  for (int i = 0; i < 3; i++) {
    double d = 0.0;
    for (int j = 1; j < 3; j++) {
      double gap = lamv[0] - lamv[j];
      if (gap > 1e-300) {
        double c1 = (V[j * 3] * dCv[0][0] + V[j * 3 + 1] * dCv[0][1] + V[j * 3 + 2] * dCv[0][2]) / gap;
        d += V[j * 3 + i] * c1;
      }
    }
    emax[i] = (dl){V[i], d};
  }
  dl g2 = mul(g, g);
  dl w = dvd(g2, add(g2, K(BCS_ROT_EPS * BCS_ROT_EPS)));
  dl a_n[3] = {K(an[0]), K(an[1]), K(an[2])};
  dl m3[3];
  cross3(a_n, emax, m3);
  dl ct = dot3(a_n, emax);
  /* sign-free switch f(cos theta_n): 1 at alignment, 0 at theta_n = 90 deg (see top) */
  dl ct2 = mul(ct, ct);
  dl fsw = scl(dvd(ct, dsq(add(ct2, K(BCS_ROT_ECOS * BCS_ROT_ECOS)))),
               sqrt(1.0 + BCS_ROT_ECOS * BCS_ROT_ECOS));
  dl beta = scl(mul(mul(mul(r, lam[0]), w), fsw), X->dtf * 2.0 * BCS_PI / p->tau_omega);
  dl mm = dot3(m3, m3);
  dl rho1, rho2;
  if (mm.v > 1e-14) {
    dl st = dsq(mm);
    dl thn = datan2(st, ct);
    /* theta + beta sin(theta) = theta_n on [0, theta_n]: f increasing and concave, so Newton
     * from theta_n lands left of the root and then converges monotonically from the left;
     * the bracket guards against round-off. */
    double lo = 0.0, hi = thn.v;
    double th = thn.v - beta.v * sin(thn.v) / (1.0 + beta.v * cos(thn.v));
    if (!(th > lo)) th = 0.5 * hi;
    for (int it = 0; it < 60; it++) {
      double f = th + beta.v * sin(th) - thn.v;
      if (f == 0.0) break;
      if (f > 0) hi = th; else lo = th;
      double thn1 = th - f / (1.0 + beta.v * cos(th));
      if (!(thn1 >= lo && thn1 <= hi)) thn1 = 0.5 * (lo + hi);
      double d = fabs(thn1 - th);
      th = thn1;
      if (d <= 2e-16 * thn.v) break;
    }
    dl thd = {th, (thn.d - sin(th) * beta.d) / (1.0 + beta.v * cos(th))};
    dl del = sub(thn, thd);
    rho1 = dvd(dsin(del), st);
    rho2 = dvd(sub(K(1.0), dcos(del)), mm);
  } else { /* a0_n (anti)aligned with e_max to 1e-7: small-angle limit, error O(theta^3) */
    rho1 = dvd(beta, add(K(1.0), beta));
    rho2 = scl(mul(rho1, rho1), 0.5);
  }
  for (int m = 0; m < 3; m++) {
    dl v[3], mv[3];
    for (int i = 0; i < 3; i++) v[i] = K(frame_vec_old(qn, m)[i]);
    cross3(m3, v, mv);
    dl mdv = dot3(m3, v);
    dl cfac = sub(K(1.0), mul(rho2, mm));
    for (int i = 0; i < 3; i++)
      enew[m][i] = add(add(mul(v[i], cfac), mul(rho1, mv[i])), mul(mul(rho2, m3[i]), mdv));
  }
  return BCS_OK;
}

/* Residuals R[8] of the backward-Euler equations at y = (phi, kappa, lp[3], omega[3]), the
 * frame being exp(omega x) fstar to first order (omega.v = 0). */
static int residual(const ctx *X, const double fstar[3][3], const dl y[8], const dl C[9],
                    dl R[8]) {
  const bcs_params *p = X->p;
  const bcs_ipstate *qn = X->qn;
  dl e[3][3];
  for (int m = 0; m < 3; m++) {
    dl f[3] = {K(fstar[m][0]), K(fstar[m][1]), K(fstar[m][2])}, wf[3];
    cross3(y + 5, f, wf);
    for (int i = 0; i < 3; i++) e[m][i] = add(f[i], wf[i]);
  }
  dl phi = y[0], kap = y[1];
  const dl *lp = y + 2;
  dl J = dsq(det3d(C));
  dl Jp = mul(mul(lp[0], lp[1]), lp[2]);
  dl r = rate_r(X, J, Jp, phi);
  double dtot = p->d_phi + X->c * X->rho * p->d_phi_c;
  R[0] = sub(sub(phi, K(qn->phi)), scl(sub(r, scl(phi, dtot)), X->dt));
  for (int i = 0; i < 3; i++) {
    dl le = dvd(dsq(qform(C, e[i])), lp[i]);
    R[2 + i] = sub(sub(lp[i], K(qn->lp[i])), scl(mul(r, dead_zone(p, le)), X->dt / p->tau_lp));
  }
  dl enew[3][3], ratio;
  if (frame_map(X, e, lp, r, C, enew, &ratio)) return BCS_ENUM;
  dl target = scl(dpw(ratio, p->gamma_kappa), 1.0 / 3.0);
  R[1] = sub(sub(kap, K(qn->kappa)), scl(mul(r, sub(target, kap)), X->dt / p->tau_kappa));
  dl om[3] = {K(0), K(0), K(0)};
  for (int m = 0; m < 3; m++) {
    dl dlt[3], cr[3];
    for (int i = 0; i < 3; i++) dlt[i] = sub(enew[m][i], e[m][i]);
    cross3(e[m], dlt, cr);
    for (int i = 0; i < 3; i++) om[i] = add(om[i], scl(cr[i], 0.5));
  }
  for (int i = 0; i < 3; i++) R[5 + i] = om[i];
  return BCS_OK;
}

/* ---- inner solve at a given frame: phi, lp, r from the scalar Jp equation ---- */

typedef struct inner {
  double sig[3]; /* sqrt(e_i.C e_i) */
  double J, dtot, P0, Pe; /* P = P0 + Pe H */
} inner;

/* phi_{n+1} and r for production P (positive root of the backward-Euler quadratic, shared
 * with bcs_phi_step) */
static double phi_of_P(const ctx *X, const inner *I, double P, double *r) {
  const bcs_params *p = X->p;
  double phi = phi_be_root(1.0 + X->dt * I->dtot, p->K_phi_rho, X->qn->phi, X->dt * P);
  *r = P / (p->K_phi_rho + phi);
  return phi;
}

/* lp_i at rate r: root of x = lp_n + beta g(sig/x), branch fixed by le at lp_n */
static double lp_of_r(const ctx *X, const inner *I, int i, double r) {
  double lpn = X->qn->lp[i], beta = X->dt * r / X->p->tau_lp, sig = I->sig[i];
  double le0 = sig / lpn, t;
  if (le0 > X->p->lp_hi) t = X->p->lp_hi;
  else if (le0 < X->p->lp_lo) t = X->p->lp_lo;
  else return lpn;
  if (!(beta > 0.0)) return lpn;
  double b = lpn - t * beta;
  double disc = sqrt(b * b + 4.0 * beta * sig);
  return b >= 0.0 ? 0.5 * (b + disc) : 2.0 * beta * sig / (disc - b);
}

static double jp_residual(const ctx *X, const inner *I, double Jp, double out[5]) {
  double H = logistic(X->p->gamma_c * (I->J / Jp - X->p->theta_e));
  double r, phi = phi_of_P(X, I, I->P0 + I->Pe * H, &r);
  double pr = 1.0;
  for (int i = 0; i < 3; i++) {
    out[2 + i] = lp_of_r(X, I, i, r);
    pr *= out[2 + i];
  }
  out[0] = phi;
  out[1] = r;
  return Jp - pr;
}

/* Solve the (phi, lp) subsystem at frame e; out = (phi, r, lp[3]). */
static int inner_solve(const ctx *X, const double e[3][3], const double C[9], double out[5]) {
  const bcs_params *p = X->p;
  inner I;
  for (int i = 0; i < 3; i++) {
    double s = 0.0;
    for (int k = 0; k < 3; k++)
      for (int l = 0; l < 3; l++) s += e[i][k] * C[k * 3 + l] * e[i][l];
    I.sig[i] = sqrt(s);
  }
  double detC = C[0] * (C[4] * C[8] - C[5] * C[7]) - C[1] * (C[3] * C[8] - C[5] * C[6]) +
                C[2] * (C[3] * C[7] - C[4] * C[6]);
  I.J = sqrt(detC);
  I.dtot = p->d_phi + X->c * X->rho * p->d_phi_c;
  I.P0 = (p->p_phi + p->p_phi_c * X->c / (p->K_phi_c + X->c)) * X->rho;
  I.Pe = p->p_phi_e * X->rho;
  /* bracket: each lp_i is monotone in r, r is monotone in H in [0, 1] */
  double r0, r1;
  phi_of_P(X, &I, I.P0, &r0);
  phi_of_P(X, &I, I.P0 + I.Pe, &r1);
  double lo = 1.0, hi = 1.0;
  for (int i = 0; i < 3; i++) {
    double x0 = lp_of_r(X, &I, i, r0), x1 = lp_of_r(X, &I, i, r1);
    lo *= fmin(x0, x1);
    hi *= fmax(x0, x1);
  }
  double tmp[5];
  double flo = jp_residual(X, &I, lo, tmp), fhi = jp_residual(X, &I, hi, tmp);
  double Jp = lo;
  if (flo >= 0.0) Jp = lo;
  else if (fhi <= 0.0) Jp = hi;
  else {
    int side = 0;
    for (int it = 0; it < 200; it++) {
      double x = hi - fhi * (hi - lo) / (fhi - flo);
      if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
      double fx = jp_residual(X, &I, x, tmp);
      Jp = x;
      if (fx == 0.0 || hi - lo <= 1e-15 * hi) break;
      if (fx < 0.0) {
        lo = x;
        flo = fx;
        if (side == -1) fhi *= 0.5;
        side = -1;
      } else {
        hi = x;
        fhi = fx;
        if (side == 1) flo *= 0.5;
        side = 1;
      }
      if (fabs(fx) <= 1e-16 * x) break;
    }
  }
  jp_residual(X, &I, Jp, out);
  return BCS_OK;
}

/* minimal rotation taking a0_n to a (|a| = 1, a.a0_n > -1) applied to the old frame */
static void frame_from_a(const bcs_ipstate *qn, const double a[3], double e[3][3]) {
  const double *an = qn->a0;
  double m[3] = {an[1] * a[2] - an[2] * a[1], an[2] * a[0] - an[0] * a[2],
                 an[0] * a[1] - an[1] * a[0]};
  double c = an[0] * a[0] + an[1] * a[1] + an[2] * a[2];
  for (int k = 0; k < 3; k++) {
    const double *v = frame_vec_old(qn, k);
    double mv[3] = {m[1] * v[2] - m[2] * v[1], m[2] * v[0] - m[0] * v[2],
                    m[0] * v[1] - m[1] * v[0]};
    double md = m[0] * v[0] + m[1] * v[1] + m[2] * v[2];
    for (int i = 0; i < 3; i++) e[k][i] = v[i] * c + mv[i] + m[i] * md / (1.0 + c);
  }
  if (c > 1.0 - 1e-300 && m[0] == 0.0 && m[1] == 0.0 && m[2] == 0.0)
    for (int k = 0; k < 3; k++) memcpy(e[k], frame_vec_old(qn, k), 3 * sizeof(double));
}

/* Gaussian elimination with partial pivoting: A (n x n) x = B (n x m), B overwritten. */
static int solve_small(int n, int m, double *A, double *B) {
  for (int k = 0; k < n; k++) {
    int piv = k;
    for (int i = k + 1; i < n; i++)
      if (fabs(A[i * n + k]) > fabs(A[piv * n + k])) piv = i;
    if (!(fabs(A[piv * n + k]) > 1e-300)) return BCS_ENUM;
    if (piv != k) {
      for (int j = 0; j < n; j++) {
        double t = A[k * n + j]; A[k * n + j] = A[piv * n + j]; A[piv * n + j] = t;
      }
      for (int j = 0; j < m; j++) {
        double t = B[k * m + j]; B[k * m + j] = B[piv * m + j]; B[piv * m + j] = t;
      }
    }
    for (int i = k + 1; i < n; i++) {
      double f = A[i * n + k] / A[k * n + k];
      if (f == 0.0) continue;
      for (int j = k; j < n; j++) A[i * n + j] -= f * A[k * n + j];
      for (int j = 0; j < m; j++) B[i * m + j] -= f * B[k * m + j];
    }
  }
  for (int k = n - 1; k >= 0; k--)
    for (int j = 0; j < m; j++) {
      double s = B[k * m + j];
      for (int i = k + 1; i < n; i++) s -= A[k * n + i] * B[i * m + j];
      B[k * m + j] = s / A[k * n + k];
    }
  return BCS_OK;
}

/* v rotated by the rotation vector lam*w (Rodrigues), renormalised */
static void rotate_vec(const double v[3], const double w[3], double lam, double o[3]) {
  double th = lam * sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  if (th == 0.0) {
    memcpy(o, v, 3 * sizeof(double));
    return;
  }
  double u[3] = {lam * w[0] / th, lam * w[1] / th, lam * w[2] / th};
  double c = cos(th), s = sin(th), ud = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
  double uv[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
  double n = 0.0;
  for (int i = 0; i < 3; i++) {
    o[i] = v[i] * c + uv[i] * s + u[i] * ud * (1.0 - c);
    n += o[i] * o[i];
  }
  n = sqrt(n);
  for (int i = 0; i < 3; i++) o[i] /= n;
}

/* At fibre direction a: frame fr, exact (phi, r, lp) = out, kappa, the frame residual norm
 * m = |R_omega| and the fixed-point image anew of a. */
static int eval_at_a(const ctx *X, const double C[9], const double a[3], double fr[3][3],
                     double out[5], double *kap, double *m, double anew[3]) {
  frame_from_a(X->qn, a, fr);
  inner_solve(X, (const double(*)[3])fr, C, out);
  dl ed[3][3], enew[3][3], ratio, lpd[3], Cd[9];
  for (int i = 0; i < 9; i++) Cd[i] = K(C[i]);
  for (int k = 0; k < 3; k++)
    for (int i = 0; i < 3; i++) ed[k][i] = K(fr[k][i]);
  for (int i = 0; i < 3; i++) lpd[i] = K(out[2 + i]);
  if (frame_map(X, ed, lpd, K(out[1]), Cd, enew, &ratio)) return BCS_ENUM;
  double rk = X->dt * out[1] / X->p->tau_kappa;
  *kap = (X->qn->kappa + rk * pow(ratio.v, X->p->gamma_kappa) / 3.0) / (1.0 + rk);
  double om[3] = {0, 0, 0};
  for (int k = 0; k < 3; k++) {
    double d[3], *f = fr[k];
    for (int i = 0; i < 3; i++) d[i] = enew[k][i].v - f[i];
    om[0] += 0.5 * (f[1] * d[2] - f[2] * d[1]);
    om[1] += 0.5 * (f[2] * d[0] - f[0] * d[2]);
    om[2] += 0.5 * (f[0] * d[1] - f[1] * d[0]);
  }
  *m = sqrt(om[0] * om[0] + om[1] * om[1] + om[2] * om[2]);
  for (int i = 0; i < 3; i++) anew[i] = enew[0][i].v;
  return BCS_OK;
}

/* Newton on the fibre direction a (frame = minimal rotation of the old frame to a), with
 * the (phi, lp, kappa) subsystem solved exactly at every iterate; the step comes from the
 * exact 8x8 Jacobian (Schur complement of the inner block), with backtracking on |R_omega|;
 * a plain fixed-point step is the fallback when the Newton direction does not descend.
 * a: in = start, out = solution.  Returns 1 when converged. */
static int solve_frame(const ctx *X, const double C[9], double a[3], double fr[3][3],
                       double out[5], double *kap, double *mres, int *iters) {
  double m, anew[3], a_start[3] = {a[0], a[1], a[2]};
  dl Cd[9], R[8];
  for (int i = 0; i < 9; i++) Cd[i] = K(C[i]);
  int conv = 0, it;
  if (eval_at_a(X, C, a, fr, out, kap, &m, anew)) return 0;
  /* fast path: fixed-point iteration with Anderson(2) acceleration on a (the map is locally
   * a 2-D contraction on the sphere, so two secant directions capture it), while it
   * contracts well (isotropic Fp: exact at once); Newton below otherwise */
  double fh[2][3] = {{0}}, ah[2][3] = {{0}}; /* previous residuals f = M(a) - a and iterates */
  int nh = 0;
  for (int pk = 0; pk < 12; pk++) {
    double f[3] = {anew[0] - a[0], anew[1] - a[1], anew[2] - a[2]};
    double da = fabs(f[0]) + fabs(f[1]) + fabs(f[2]);
    if (m <= 1e-13 || da <= 1e-14) {
      *mres = m;
      *iters += pk;
      return 1;
    }
    double at[3], frt[3][3], outt[5], kapt, mt, anewt[3];
    memcpy(at, anew, sizeof at);
    if (nh > 0) {
      /* minimise |f - dF g| over g (dF columns f - f_prev, f_prev - f_prev2) */
      double dF[2][3], dX[2][3], g[2] = {0, 0};
      for (int i = 0; i < 3; i++) {
        dF[0][i] = f[i] - fh[0][i];
        dX[0][i] = a[i] - ah[0][i];
        dF[1][i] = fh[0][i] - fh[1][i];
        dX[1][i] = ah[0][i] - ah[1][i];
      }
      double A00 = 0, A01 = 0, A11 = 0, b0 = 0, b1 = 0;
      for (int i = 0; i < 3; i++) {
        A00 += dF[0][i] * dF[0][i];
        A01 += dF[0][i] * dF[1][i];
        A11 += dF[1][i] * dF[1][i];
        b0 += dF[0][i] * f[i];
        b1 += dF[1][i] * f[i];
      }
      double det = A00 * A11 - A01 * A01;
      if (nh >= 2 && det > 1e-10 * A00 * A11) {
        g[0] = (b0 * A11 - b1 * A01) / det;
        g[1] = (A00 * b1 - A01 * b0) / det;
      } else if (A00 > 0.0) {
        g[0] = b0 / A00;
      }
      double n = 0.0;
      for (int i = 0; i < 3; i++) {
        at[i] = a[i] + f[i] - g[0] * (dX[0][i] + dF[0][i]) - g[1] * (dX[1][i] + dF[1][i]);
        n += at[i] * at[i];
      }
      n = sqrt(n);
      for (int i = 0; i < 3; i++) at[i] /= n;
    }
    if (eval_at_a(X, C, at, frt, outt, &kapt, &mt, anewt)) break;
    if (!(mt < 0.3 * m)) break; /* slow or diverging: Newton from the better point */
    memcpy(ah[1], ah[0], sizeof ah[0]);
    memcpy(fh[1], fh[0], sizeof fh[0]);
    memcpy(ah[0], a, sizeof ah[0]);
    memcpy(fh[0], f, sizeof fh[0]);
    nh = nh < 2 ? nh + 1 : 2;
    memcpy(a, at, 3 * sizeof(double));
    memcpy(fr, frt, 9 * sizeof(double));
    memcpy(out, outt, 5 * sizeof(double));
    memcpy(anew, anewt, sizeof anew);
    *kap = kapt;
    m = mt;
  }
  for (it = 0; it < 40; it++) {
    double da = fabs(anew[0] - a[0]) + fabs(anew[1] - a[1]) + fabs(anew[2] - a[2]);
    if (m <= 1e-13 || da <= 1e-14) {
      conv = 1;
      break;
    }
    dl y[8] = {K(out[0]), K(*kap), K(out[2]), K(out[3]), K(out[4]), K(0), K(0), K(0)};
    double Ry[64], rhs[8];
    for (int j = 0; j < 8; j++) {
      dl yy[8];
      for (int i = 0; i < 8; i++) yy[i] = (dl){y[i].v, i == j ? 1.0 : 0.0};
      if (residual(X, (const double(*)[3])fr, yy, Cd, R)) return 0;
      for (int i = 0; i < 8; i++) Ry[i * 8 + j] = R[i].d;
      rhs[j] = -R[j].v;
    }
    int have_newton = solve_small(8, 1, Ry, rhs) == BCS_OK;
    double lam = 1.0, at[3], frt[3][3], outt[5], kapt, mt, anewt[3];
    int accepted = 0;
    while (have_newton && lam >= 1.0 / 64) {
      rotate_vec(a, rhs + 5, lam, at);
      if (eval_at_a(X, C, at, frt, outt, &kapt, &mt, anewt) == BCS_OK &&
          mt < (1.0 - 1e-4 * lam) * m) {
        accepted = 1;
        break;
      }
      lam *= 0.5;
    }
    if (!accepted) { /* fixed-point step */
      memcpy(at, anew, sizeof at);
      if (eval_at_a(X, C, at, frt, outt, &kapt, &mt, anewt) || !(mt < m)) {
        conv = m <= 1e-12; /* stagnation at the round-off floor of the map */
        break;
      }
    }
    memcpy(a, at, 3 * sizeof(double));
    memcpy(fr, frt, 9 * sizeof(double));
    memcpy(out, outt, 5 * sizeof(double));
    memcpy(anew, anewt, sizeof anew);
    *kap = kapt;
    m = mt;
  }
  *iters += it;
  /* Newton stalled (steep landscape where lmax ~ lmed, or the largest eigenvector of Ce
   * swapping as the frame turns): damped fixed-point (Krasnoselskii-Mann) iteration
   * a <- normalise(a + alpha (M(a) - a)) from the start point, alpha = 1, 1/2, 1/4, without
   * requiring a monotone residual; accepted only when it converges.  alpha = 1/2 cures the
   * oscillating case (map Jacobian eigenvalue below -1). */
  for (double alpha = 1.0; !conv && alpha > 0.2; alpha *= 0.5) {
    double a0s[3] = {a_start[0], a_start[1], a_start[2]};
    double frs[3][3], outs[5], kaps, ms, anews[3];
    if (eval_at_a(X, C, a0s, frs, outs, &kaps, &ms, anews)) break;
    for (int pk = 0; pk < (alpha == 1.0 ? 300 : 1500); pk++) {
      double da = fabs(anews[0] - a0s[0]) + fabs(anews[1] - a0s[1]) + fabs(anews[2] - a0s[2]);
      if (ms <= 1e-13 || (alpha == 1.0 && da <= 1e-14)) {
        conv = 1;
        break;
      }
      if (!(ms < 1e3)) break;
      double n = 0.0;
      for (int i = 0; i < 3; i++) {
        a0s[i] += alpha * (anews[i] - a0s[i]);
        n += a0s[i] * a0s[i];
      }
      n = sqrt(n);
      for (int i = 0; i < 3; i++) a0s[i] /= n;
      if (eval_at_a(X, C, a0s, frs, outs, &kaps, &ms, anews)) break;
      (*iters)++;
    }
    if (conv) {
      memcpy(a, a0s, 3 * sizeof(double));
      memcpy(fr, frs, 9 * sizeof(double));
      memcpy(out, outs, 5 * sizeof(double));
      *kap = kaps;
      m = ms;
    }
  }
  *mres = m;
  return conv;
}

int bcs_local_update(const bcs_params *p, double dt, double rho, double c, const double C[9],
                     const bcs_ipstate *qold, bcs_ipstate *qnew, double *dq_dC, bcs_err *e) {
  return bcs_local_update_guess(p, dt, rho, c, C, qold, NULL, qnew, dq_dC, e);
}

int bcs_local_update_guess(const bcs_params *p, double dt, double rho, double c,
                           const double C[9], const bcs_ipstate *qold, const bcs_ipstate *qguess,
                           bcs_ipstate *qnew, double *dq_dC, bcs_err *e) {
  return bcs_local_update_bdf(p, dt, dt, rho, c, C, qold, qguess, qnew, dq_dC, e);
}

int bcs_local_update_bdf(const bcs_params *p, double dt, double dtf, double rho, double c,
                         const double C[9], const bcs_ipstate *qold, const bcs_ipstate *qguess,
                         bcs_ipstate *qnew, double *dq_dC, bcs_err *e) {
  double a_guess[3] = {0, 0, 0};
  int use_guess = 0;
  if (qguess) {
    double n = sqrt(qguess->a0[0] * qguess->a0[0] + qguess->a0[1] * qguess->a0[1] +
                    qguess->a0[2] * qguess->a0[2]);
    if (n > 0.0 && isfinite(n)) {
      for (int i = 0; i < 3; i++) a_guess[i] = qguess->a0[i] / n;
      use_guess = 1;
    }
  }
  /* orthonormalise the incoming frame (Gram-Schmidt, n0 = a0 x s0): the rotation formulas
   * preserve norms only for unit input, and without this round-off would grow step by step */
  bcs_ipstate qo = *qold;
  {
    double n = sqrt(qo.a0[0] * qo.a0[0] + qo.a0[1] * qo.a0[1] + qo.a0[2] * qo.a0[2]);
    if (!(n > 0.0) || !isfinite(n))
      return bcs_fail(e, BCS_ENUM, "local update: fibre direction a0 is zero or not finite");
    for (int i = 0; i < 3; i++) qo.a0[i] /= n;
    double d = qo.s0[0] * qo.a0[0] + qo.s0[1] * qo.a0[1] + qo.s0[2] * qo.a0[2];
    for (int i = 0; i < 3; i++) qo.s0[i] -= d * qo.a0[i];
    n = sqrt(qo.s0[0] * qo.s0[0] + qo.s0[1] * qo.s0[1] + qo.s0[2] * qo.s0[2]);
    if (!(n > 1e-8) || !isfinite(n))
      return bcs_fail(e, BCS_ENUM, "local update: frame s0 is parallel to a0 or not finite");
    for (int i = 0; i < 3; i++) qo.s0[i] /= n;
    qo.n0[0] = qo.a0[1] * qo.s0[2] - qo.a0[2] * qo.s0[1];
    qo.n0[1] = qo.a0[2] * qo.s0[0] - qo.a0[0] * qo.s0[2];
    qo.n0[2] = qo.a0[0] * qo.s0[1] - qo.a0[1] * qo.s0[0];
  }
  qold = &qo;
  eig_cache ec = {0};
  ctx X = {p, dt, rho > 0.0 ? rho : 0.0, c > 0.0 ? c : 0.0, qold, &ec, dtf};
  double detC = C[0] * (C[4] * C[8] - C[5] * C[7]) - C[1] * (C[3] * C[8] - C[5] * C[6]) +
                C[2] * (C[3] * C[7] - C[4] * C[6]);
  if (!(detC > 0.0) || !isfinite(detC))
    return bcs_fail(e, BCS_ENUM,
                    "local update: det C = %g <= 0 (inverted element); cut the time step", detC);
  if (!(dt >= 0.0) || !(dtf >= 0.0))
    return bcs_fail(e, BCS_ENUM, "local update: negative time step %g (frame %g)", dt, dtf);
  /* Solve; if Newton fails, continue in the step size (homotopy s dt, s = 1/K .. 1, each
   * solved from the previous solution: the final equations are those of the full dt, this
   * is not sub-cycling in time). */
  double a[3], fr[3][3], out[5] = {0}, kap = qold->kappa, m = INFINITY;
  int conv = 0, iters = 0, K_used = 0;
  dl Cd[9], R[8];
  for (int i = 0; i < 9; i++) Cd[i] = K(C[i]);
  /* first attempt from the guess (if any, and in the hemisphere around a0_n, where the
   * frame map lives) */
  if (use_guess) {
    double d = a_guess[0] * qold->a0[0] + a_guess[1] * qold->a0[1] + a_guess[2] * qold->a0[2];
    if (d > 0.0) {
      memcpy(a, a_guess, sizeof a);
      conv = solve_frame(&X, C, a, fr, out, &kap, &m, &iters);
    }
  }
  for (int Kh = 1; Kh <= 64 && !conv; Kh *= 4) {
    K_used = Kh;
    memcpy(a, qold->a0, sizeof a);
    conv = 1;
    for (int k = 1; k <= Kh && conv; k++) {
      ctx Xs = X;
      Xs.dt = dt * (double)k / (double)Kh;
      Xs.dtf = dtf * (double)k / (double)Kh;
      conv = solve_frame(&Xs, C, a, fr, out, &kap, &m, &iters);
    }
  }
  if (!conv)
    return bcs_fail(e, BCS_ENUM,
                    "local update: fibre-frame equation did not converge (%d Newton iterations, "
                    "homotopy up to %d stages; dt = %g h, phi_dot_plus = %g /h, residual %g); "
                    "cut the time step",
                    iters, K_used, dt, out[1], m);
  bcs_ipstate q = *qold;
  q.phi = out[0];
  q.lp[0] = out[2];
  q.lp[1] = out[3];
  q.lp[2] = out[4];
  q.kappa = kap;
  double ff[3][3];
  memcpy(ff, fr, sizeof ff);
  memcpy(q.a0, ff[0], sizeof q.a0);
  memcpy(q.s0, ff[1], sizeof q.s0);
  memcpy(q.n0, ff[2], sizeof q.n0);
  dl y[8] = {K(q.phi), K(q.kappa), K(q.lp[0]), K(q.lp[1]), K(q.lp[2]), K(0), K(0), K(0)};
  /* residual check of every equation */
  if (residual(&X, (const double(*)[3])ff, y, Cd, R))
    return bcs_fail(e, BCS_ENUM, "local update: residual evaluation failed");
  double scale[8] = {fmax(q.phi, 1e-3), 1.0, q.lp[0], q.lp[1], q.lp[2], 1, 1, 1};
  for (int i = 0; i < 8; i++)
    if (!(fabs(R[i].v) <= 1e-11 * scale[i]))
      return bcs_fail(e, BCS_ENUM,
                      "local update: residual %d = %g after convergence (dt = %g h); cut the "
                      "time step",
                      i, R[i].v, dt);
  if (!(q.phi >= 0.0) || !isfinite(q.lp[0] * q.lp[1] * q.lp[2]) || !(q.lp[0] > 0) ||
      !(q.lp[1] > 0) || !(q.lp[2] > 0))
    return bcs_fail(e, BCS_ENUM, "local update: non-physical state (phi %g, lp %g %g %g)", q.phi,
                    q.lp[0], q.lp[1], q.lp[2]);
  if (dq_dC) {
    double Ry[64], RC[8 * 9];
    for (int j = 0; j < 8; j++) {
      dl yy[8];
      for (int i = 0; i < 8; i++) yy[i] = (dl){y[i].v, i == j ? 1.0 : 0.0};
      residual(&X, (const double(*)[3])ff, yy, Cd, R);
      for (int i = 0; i < 8; i++) Ry[i * 8 + j] = R[i].d;
    }
    for (int k = 0; k < 3; k++)
      for (int l = 0; l < 3; l++) {
        int kl = k * 3 + l;
        if (l < k) {
          for (int i = 0; i < 8; i++) RC[i * 9 + kl] = RC[i * 9 + l * 3 + k];
          continue;
        }
        dl Cp[9];
        for (int i = 0; i < 9; i++) Cp[i] = K(C[i]);
        Cp[kl].d = 1.0;
        Cp[l * 3 + k].d = 1.0;
        double h = (k == l) ? 1.0 : 0.5; /* symmetrised: dq = D : dC, D_kl = D_lk */
        residual(&X, (const double(*)[3])ff, y, Cp, R);
        for (int i = 0; i < 8; i++) RC[i * 9 + kl] = -h * R[i].d;
      }
    if (solve_small(8, 9, Ry, RC))
      return bcs_fail(e, BCS_ENUM, "local update: singular local Jacobian (dt = %g h)", dt);
    memcpy(dq_dC, RC, 72 * sizeof(double));
    for (int i = 72; i < 81; i++) dq_dC[i] = 0.0;
  }
  *qnew = q;
  return BCS_OK;
}
