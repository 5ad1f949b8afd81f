/* fem.c - reference-element shape functions and quadrature rules for tet4/tet10, tri3/tri6. */
#include <math.h>
#include <string.h>

#include "bcs_fem.h"

/* Gauss-Legendre nodes and weights on [0,1] for n = 1..5. */
static void gauss01(int n, double *x, double *w) {
  static const double g[6][5] = {
      {0}, {0.0}, {-0.5773502691896257645}, {-0.7745966692414833770, 0.0},
      {-0.8611363115940525752, -0.3399810435848562648},
      {-0.9061798459386639928, -0.5384693101056830910, 0.0}};
  static const double gw[6][5] = {
      {0}, {2.0}, {1.0}, {0.5555555555555555556, 0.8888888888888888889},
      {0.3478548451374538574, 0.6521451548625461426},
      {0.2369268850561890875, 0.4786286704993664680, 0.5688888888888888889}};
  int h = (n + 1) / 2;
  for (int i = 0; i < h; i++) {
    double xi = g[n][i], wi = gw[n][i];
    x[i] = 0.5 * (1.0 + xi);
    w[i] = 0.5 * wi;
    x[n - 1 - i] = 0.5 * (1.0 - xi);
    w[n - 1 - i] = 0.5 * wi;
  }
}

int bcs_quad_tet(int degree, bcs_quad *q) {
  memset(q, 0, sizeof *q);
  if (degree <= 1) {
    q->n = 1;
    q->xi[0][0] = q->xi[0][1] = q->xi[0][2] = 0.25;
    q->w[0] = 1.0 / 6.0;
    q->degree = 1;
    return 0;
  }
  if (degree == 2) {
    const double a = 0.5854101966249685, b = 0.1381966011250105;
    double L[4][4] = {{a, b, b, b}, {b, a, b, b}, {b, b, a, b}, {b, b, b, a}};
    q->n = 4;
    for (int i = 0; i < 4; i++) {
      q->xi[i][0] = L[i][1];
      q->xi[i][1] = L[i][2];
      q->xi[i][2] = L[i][3];
      q->w[i] = 1.0 / 24.0;
    }
    q->degree = 2;
    return 0;
  }
  if (degree == 3) {
    q->n = 5;
    q->xi[0][0] = q->xi[0][1] = q->xi[0][2] = 0.25;
    q->w[0] = -2.0 / 15.0;
    double L[4][4] = {{0.5, 1. / 6, 1. / 6, 1. / 6}, {1. / 6, 0.5, 1. / 6, 1. / 6},
                      {1. / 6, 1. / 6, 0.5, 1. / 6}, {1. / 6, 1. / 6, 1. / 6, 0.5}};
    for (int i = 0; i < 4; i++) {
      q->xi[i + 1][0] = L[i][1];
      q->xi[i + 1][1] = L[i][2];
      q->xi[i + 1][2] = L[i][3];
      q->w[i + 1] = 3.0 / 40.0;
    }
    q->degree = 3;
    return 0;
  }
  if (degree > 5) return -1;
  /* collapsed product: r = u, s = v (1-u), t = w (1-u)(1-v), J = (1-u)^2 (1-v) */
  int n = (degree + 4) / 2;
  double x[5], w[5];
  gauss01(n, x, w);
  int k = 0;
  for (int i = 0; i < n; i++)
    for (int j = 0; j < n; j++)
      for (int l = 0; l < n; l++) {
        double u = x[i], v = x[j], t = x[l];
        q->xi[k][0] = u;
        q->xi[k][1] = v * (1 - u);
        q->xi[k][2] = t * (1 - u) * (1 - v);
        q->w[k] = w[i] * w[j] * w[l] * (1 - u) * (1 - u) * (1 - v);
        k++;
      }
  q->n = k;
  q->degree = 2 * n - 3;
  return 0;
}

int bcs_quad_tri(int degree, bcs_quad *q) {
  memset(q, 0, sizeof *q);
  if (degree <= 1) {
    q->n = 1;
    q->xi[0][0] = q->xi[0][1] = 1.0 / 3.0;
    q->w[0] = 0.5;
    q->degree = 1;
    return 0;
  }
  if (degree == 2) {
    double p[3][2] = {{1. / 6, 1. / 6}, {2. / 3, 1. / 6}, {1. / 6, 2. / 3}};
    q->n = 3;
    for (int i = 0; i < 3; i++) {
      q->xi[i][0] = p[i][0];
      q->xi[i][1] = p[i][1];
      q->w[i] = 1.0 / 6.0;
    }
    q->degree = 2;
    return 0;
  }
  if (degree > 7) return -1;
  int n = (degree + 3) / 2;
  double x[5], w[5];
  gauss01(n, x, w);
  int k = 0;
  for (int i = 0; i < n; i++)
    for (int j = 0; j < n; j++) {
      q->xi[k][0] = x[i];
      q->xi[k][1] = x[j] * (1 - x[i]);
      q->w[k] = w[i] * w[j] * (1 - x[i]);
      k++;
    }
  q->n = k;
  q->degree = 2 * n - 2;
  return 0;
}

void bcs_shape_tet(int npe, const double xi[3], double *N, double (*dN)[3]) {
  const double L[4] = {1.0 - xi[0] - xi[1] - xi[2], xi[0], xi[1], xi[2]};
  static const double dL[4][3] = {{-1, -1, -1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  if (npe == 4) {
    for (int a = 0; a < 4; a++) {
      if (N) N[a] = L[a];
      if (dN)
        for (int j = 0; j < 3; j++) dN[a][j] = dL[a][j];
    }
    return;
  }
  static const int ed[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  for (int a = 0; a < 4; a++) {
    if (N) N[a] = L[a] * (2.0 * L[a] - 1.0);
    if (dN)
      for (int j = 0; j < 3; j++) dN[a][j] = (4.0 * L[a] - 1.0) * dL[a][j];
  }
  for (int k = 0; k < 6; k++) {
    int p = ed[k][0], r = ed[k][1];
    if (N) N[4 + k] = 4.0 * L[p] * L[r];
    if (dN)
      for (int j = 0; j < 3; j++) dN[4 + k][j] = 4.0 * (dL[p][j] * L[r] + L[p] * dL[r][j]);
  }
}

double bcs_grad_tet(int npe, const double (*X)[3], const double (*dN)[3], double (*dNdX)[3]) {
  double J[3][3] = {{0}};
  for (int a = 0; a < npe; a++)
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) J[i][j] += X[a][i] * dN[a][j];
  double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
               J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
               J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
  if (det == 0.0) return 0.0;
  double inv[3][3];
  inv[0][0] = (J[1][1] * J[2][2] - J[1][2] * J[2][1]) / det;
  inv[0][1] = (J[0][2] * J[2][1] - J[0][1] * J[2][2]) / det;
  inv[0][2] = (J[0][1] * J[1][2] - J[0][2] * J[1][1]) / det;
  inv[1][0] = (J[1][2] * J[2][0] - J[1][0] * J[2][2]) / det;
  inv[1][1] = (J[0][0] * J[2][2] - J[0][2] * J[2][0]) / det;
  inv[1][2] = (J[0][2] * J[1][0] - J[0][0] * J[1][2]) / det;
  inv[2][0] = (J[1][0] * J[2][1] - J[1][1] * J[2][0]) / det;
  inv[2][1] = (J[0][1] * J[2][0] - J[0][0] * J[2][1]) / det;
  inv[2][2] = (J[0][0] * J[1][1] - J[0][1] * J[1][0]) / det;
  /* dN/dX_i = sum_j dN/dxi_j (J^-1)_{j i} */
  for (int a = 0; a < npe; a++)
    for (int i = 0; i < 3; i++)
      dNdX[a][i] = dN[a][0] * inv[0][i] + dN[a][1] * inv[1][i] + dN[a][2] * inv[2][i];
  return det;
}

void bcs_shape_tri(int npe, const double xi[2], double *N, double (*dN)[2]) {
  const double L[3] = {1.0 - xi[0] - xi[1], xi[0], xi[1]};
  static const double dL[3][2] = {{-1, -1}, {1, 0}, {0, 1}};
  if (npe == 3) {
    for (int a = 0; a < 3; a++) {
      if (N) N[a] = L[a];
      if (dN) dN[a][0] = dL[a][0], dN[a][1] = dL[a][1];
    }
    return;
  }
  static const int ed[3][2] = {{0, 1}, {1, 2}, {2, 0}};
  for (int a = 0; a < 3; a++) {
    if (N) N[a] = L[a] * (2.0 * L[a] - 1.0);
    if (dN)
      for (int j = 0; j < 2; j++) dN[a][j] = (4.0 * L[a] - 1.0) * dL[a][j];
  }
  for (int k = 0; k < 3; k++) {
    int p = ed[k][0], r = ed[k][1];
    if (N) N[3 + k] = 4.0 * L[p] * L[r];
    if (dN)
      for (int j = 0; j < 2; j++) dN[3 + k][j] = 4.0 * (dL[p][j] * L[r] + L[p] * dL[r][j]);
  }
}
