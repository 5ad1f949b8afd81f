/* Shape functions, quadrature exactness, box meshes, tet10 promotion and mesh.h5 round trip. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "bcs_fem.h"
#include "bcs_mesh.h"

static double fact(int n) { return n <= 1 ? 1.0 : n * fact(n - 1); }

/* integral over the reference tet of r^a s^b t^c = a! b! c! / (a+b+c+3)! */
static void test_quad_tet_exact(void **st) {
  (void)st;
  int degs[] = {1, 2, 3, 4, 5};
  for (int di = 0; di < 5; di++) {
    bcs_quad q;
    assert_int_equal(bcs_quad_tet(degs[di], &q), 0);
    assert_true(q.degree >= degs[di]);
    for (int a = 0; a <= q.degree; a++)
      for (int b = 0; a + b <= q.degree; b++)
        for (int c = 0; a + b + c <= q.degree; c++) {
          double s = 0;
          for (int g = 0; g < q.n; g++)
            s += q.w[g] * pow(q.xi[g][0], a) * pow(q.xi[g][1], b) * pow(q.xi[g][2], c);
          double ex = fact(a) * fact(b) * fact(c) / fact(a + b + c + 3);
          assert_true(fabs(s - ex) < 1e-14);
        }
  }
  /* the degree-2 rule is not exact for degree 3 (so the check above can fail) */
  bcs_quad q;
  bcs_quad_tet(2, &q);
  double s = 0;
  for (int g = 0; g < q.n; g++) s += q.w[g] * pow(q.xi[g][0], 3);
  assert_true(fabs(s - fact(3) / fact(6)) > 1e-6);
}

static void test_quad_tri_exact(void **st) {
  (void)st;
  for (int d = 1; d <= 6; d++) {
    bcs_quad q;
    assert_int_equal(bcs_quad_tri(d, &q), 0);
    for (int a = 0; a <= d; a++)
      for (int b = 0; a + b <= d; b++) {
        double s = 0;
        for (int g = 0; g < q.n; g++) s += q.w[g] * pow(q.xi[g][0], a) * pow(q.xi[g][1], b);
        assert_true(fabs(s - fact(a) * fact(b) / fact(a + b + 2)) < 1e-14);
      }
  }
}

/* Kronecker property at the nodes, partition of unity, gradients against finite differences. */
static void test_shapes(void **st) {
  (void)st;
  const double nodes[10][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {.5, 0, 0},
                               {.5, .5, 0}, {0, .5, 0}, {0, 0, .5}, {.5, 0, .5}, {0, .5, .5}};
  for (int npe = 4; npe <= 10; npe += 6) {
    for (int a = 0; a < npe; a++) {
      double N[10];
      bcs_shape_tet(npe, nodes[a], N, NULL);
      for (int b = 0; b < npe; b++) assert_true(fabs(N[b] - (a == b)) < 1e-14);
    }
    double xi[3] = {0.21, 0.17, 0.33}, N[10], dN[10][3];
    bcs_shape_tet(npe, xi, N, dN);
    double sum = 0;
    for (int a = 0; a < npe; a++) sum += N[a];
    assert_true(fabs(sum - 1) < 1e-14);
    for (int j = 0; j < 3; j++) {
      double xp[3] = {xi[0], xi[1], xi[2]}, xm[3] = {xi[0], xi[1], xi[2]}, Np[10], Nm[10];
      xp[j] += 1e-6;
      xm[j] -= 1e-6;
      bcs_shape_tet(npe, xp, Np, NULL);
      bcs_shape_tet(npe, xm, Nm, NULL);
      for (int a = 0; a < npe; a++) assert_true(fabs((Np[a] - Nm[a]) / 2e-6 - dN[a][j]) < 1e-8);
    }
  }
  /* tri6 */
  const double tn[6][2] = {{0, 0}, {1, 0}, {0, 1}, {.5, 0}, {.5, .5}, {0, .5}};
  for (int a = 0; a < 6; a++) {
    double N[6];
    bcs_shape_tri(6, tn[a], N, NULL);
    for (int b = 0; b < 6; b++) assert_true(fabs(N[b] - (a == b)) < 1e-14);
  }
}

/* Physical gradients reproduce a quadratic field exactly on a distorted tet10. */
static void test_grad_quadratic(void **st) {
  (void)st;
  double X[10][3] = {{0, 0, 0}, {2, 0.1, 0}, {0.2, 1.5, 0.1}, {0.1, 0.3, 1.2}};
  static const int ed[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  for (int k = 0; k < 6; k++)
    for (int i = 0; i < 3; i++) X[4 + k][i] = 0.5 * (X[ed[k][0]][i] + X[ed[k][1]][i]);
  double f[10];
  for (int a = 0; a < 10; a++) f[a] = 1 + X[a][0] * X[a][1] - 2 * X[a][2] * X[a][2] + 3 * X[a][0];
  double xi[3] = {0.1, 0.2, 0.3}, N[10], dN[10][3], dNdX[10][3];
  bcs_shape_tet(10, xi, N, dN);
  double det = bcs_grad_tet(10, (const double(*)[3])X, (const double(*)[3])dN, dNdX);
  assert_true(det > 0);
  double x[3] = {0}, g[3] = {0};
  for (int a = 0; a < 10; a++)
    for (int i = 0; i < 3; i++) {
      x[i] += N[a] * X[a][i];
      g[i] += dNdX[a][i] * f[a];
    }
  assert_true(fabs(g[0] - (x[1] + 3)) < 1e-12);
  assert_true(fabs(g[1] - x[0]) < 1e-12);
  assert_true(fabs(g[2] - (-4 * x[2])) < 1e-12);
}

static void test_box_mesh(void **st) {
  (void)st;
  bcs_err e;
  bcs_mesh m, m2, r;
  double lo[3] = {-1, 0, 2}, hi[3] = {3, 1, 4};
  int n[3] = {3, 2, 4};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 1, &e), 0);
  assert_int_equal(m.nelem, 6 * 24);
  double vol = 0;
  for (int64_t k = 0; k < m.nelem; k++) {
    double v = bcs_mesh_tet_volume(&m, k);
    assert_true(v > 0);
    vol += v;
  }
  assert_true(fabs(vol - 8.0) < 1e-12);
  /* closed outward boundary: divergence theorem, integral of x.n /3 = volume */
  double vb = 0, clamp_area = 0;
  for (int64_t t = 0; t < m.ntri; t++) {
    const double *a = m.x + 3 * m.tris[3 * t], *b = m.x + 3 * m.tris[3 * t + 1], *c = m.x + 3 * m.tris[3 * t + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double nn[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
    vb += (a[0] * nn[0] + a[1] * nn[1] + a[2] * nn[2]) / 6.0;
    if (m.tri_tag[t] == BCS_FACE_CLAMP) clamp_area += 0.5 * sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
  }
  assert_true(fabs(vb - 8.0) < 1e-12);
  assert_true(fabs(clamp_area - 4.0) < 1e-12);
  assert_int_equal(bcs_mesh_to_order2(&m, &m2, &e), 0);
  /* Euler: nodes + edges for a conforming mesh; every edge node is a midpoint */
  for (int64_t k = 0; k < m2.nelem; k++) {
    const int64_t *c = m2.cells + 10 * k;
    for (int i = 0; i < 3; i++)
      assert_true(fabs(m2.x[3 * c[4] + i] - 0.5 * (m2.x[3 * c[0] + i] + m2.x[3 * c[1] + i])) < 1e-14);
    for (int i = 0; i < 3; i++)
      assert_true(fabs(m2.x[3 * c[8] + i] - 0.5 * (m2.x[3 * c[1] + i] + m2.x[3 * c[3] + i])) < 1e-14);
  }
  assert_int_equal(bcs_mesh_write_h5(&m2, "test_fem_mesh.h5", &e), 0);
  assert_int_equal(bcs_mesh_read_h5(&r, "test_fem_mesh.h5", &e), 0);
  assert_int_equal(r.nnodes, m2.nnodes);
  assert_int_equal(r.order, 2);
  assert_memory_equal(r.x, m2.x, sizeof(double) * 3 * (size_t)r.nnodes);
  assert_memory_equal(r.cells, m2.cells, sizeof(int64_t) * 10 * (size_t)r.nelem);
  assert_memory_equal(r.tris, m2.tris, sizeof(int64_t) * 6 * (size_t)r.ntri);
  bcs_mesh_free(&r); /* bcs_mesh_read_h5 starts from an empty mesh */
  assert_int_not_equal(bcs_mesh_read_h5(&r, "no_such_mesh.h5", &e), 0);
  assert_non_null(strstr(e.msg, "no_such_mesh.h5"));
  bcs_mesh_free(&r);
  bcs_mesh_free(&m);
  bcs_mesh_free(&m2);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_quad_tet_exact), cmocka_unit_test(test_quad_tri_exact),
      cmocka_unit_test(test_shapes), cmocka_unit_test(test_grad_quadratic),
      cmocka_unit_test(test_box_mesh)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
