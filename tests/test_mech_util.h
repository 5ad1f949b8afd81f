/* test_mech_util.h - small helpers shared by the mechanics tests (static, header only). */
#ifndef TEST_MECH_UTIL_H
#define TEST_MECH_UTIL_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_kernels.h"
#include "bcs_mech.h"
#include "bcs_mesh.h"
#include "test_params_util.h"

#define TM_CHECK(call)                                                  \
  do {                                                                  \
    int tm_s_ = (call);                                                 \
    if (tm_s_) fprintf(stderr, "%s failed: %s\n", #call, err.msg);      \
    assert_int_equal(tm_s_, 0);                                         \
  } while (0)

static inline void tm_params3(bcs_params p[3]) {
  for (int r = 0; r < 3; r++) test_params_cbm2023(&p[r]);
}

static inline bcs_ipstate *tm_states(const bcs_mesh *m, int nqp) {
  bcs_ipstate *q = malloc(sizeof *q * (size_t)(m->nelem * nqp));
  for (int64_t i = 0; i < m->nelem * nqp; i++) bcs_ipstate_healthy(&q[i]);
  return q;
}

static inline double *tm_const(int64_t n, double v) {
  double *a = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
  for (int64_t i = 0; i < n; i++) a[i] = v;
  return a;
}

/* 3x3 helpers (row-major) */
static inline void tm_matmul(const double A[9], const double B[9], double C[9]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double s = 0;
      for (int k = 0; k < 3; k++) s += A[3 * i + k] * B[3 * k + j];
      C[3 * i + j] = s;
    }
}

static inline void tm_matvec(const double A[9], const double x[3], double y[3]) {
  for (int i = 0; i < 3; i++) y[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}

/* rotation by angle t about unit axis n (Rodrigues) */
static inline void tm_rotation(const double axis[3], double t, double Q[9]) {
  double n[3], l = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  for (int i = 0; i < 3; i++) n[i] = axis[i] / l;
  double c = cos(t), s = sin(t);
  double K[9] = {0, -n[2], n[1], n[2], 0, -n[0], -n[1], n[0], 0};
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double kk = 0;
      for (int k = 0; k < 3; k++) kk += K[3 * i + k] * K[3 * k + j];
      Q[3 * i + j] = (i == j ? 1.0 : 0.0) + s * K[3 * i + j] + (1 - c) * kk;
    }
}

/* nodes on the boundary of the box [lo,hi] */
static inline int tm_on_box_boundary(const double *X, const double lo[3], const double hi[3]) {
  for (int i = 0; i < 3; i++)
    if (fabs(X[i] - lo[i]) < 1e-12 || fabs(X[i] - hi[i]) < 1e-12) return 1;
  return 0;
}

#endif
