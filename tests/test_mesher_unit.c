/* test_mesher_unit.c - mesher pieces that do not need gmsh: CGAL volume and distance against
 * exact polyhedra and analytic distances, element quality, region boundaries, tet10
 * straightening, XDMF sidecar. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Box [0,a]x[0,b]x[0,c] as 12 outward triangles. */
static void cube(double a, double b, double c, double x[24], long long t[36]) {
  for (int i = 0; i < 8; i++) {
    x[3 * i] = (i & 1) ? a : 0;
    x[3 * i + 1] = (i & 2) ? b : 0;
    x[3 * i + 2] = (i & 4) ? c : 0;
  }
  static const long long tt[36] = {0, 2, 3, 0, 3, 1,   /* z = 0, normal -z */
                                   4, 5, 7, 4, 7, 6,   /* z = c, +z */
                                   0, 1, 5, 0, 5, 4,   /* y = 0, -y */
                                   2, 6, 7, 2, 7, 3,   /* y = b, +y */
                                   0, 4, 6, 0, 6, 2,   /* x = 0, -x */
                                   1, 3, 7, 1, 7, 5};  /* x = a, +x */
  memcpy(t, tt, sizeof tt);
}

/* Exact closed polyhedra: CGAL's volume is a sum of tetra volumes, exact to rounding
 * (relative 1e-12 allows for ~10 operations per triangle at double precision). */
static void test_volume_cube(void **st) {
  (void)st;
  double x[24], v;
  long long t[36];
  int closed;
  bcs_err e;
  cube(2.0, 3.0, 5.0, x, t);
  assert_int_equal(bcs_surface_volume(x, 8, t, 12, &v, &closed, &e), BCS_OK);
  assert_int_equal(closed, 1);
  assert_true(fabs(v - 30.0) < 1e-12 * 30.0);
  /* reversed orientation: negative volume */
  for (int i = 0; i < 12; i++) {
    long long s = t[3 * i + 1];
    t[3 * i + 1] = t[3 * i + 2];
    t[3 * i + 2] = s;
  }
  assert_int_equal(bcs_surface_volume(x, 8, t, 12, &v, &closed, &e), BCS_OK);
  assert_int_equal(closed, 1);
  assert_true(fabs(v + 30.0) < 1e-12 * 30.0);
}

static void test_volume_open_or_inconsistent(void **st) {
  (void)st;
  double x[24], v;
  long long t[36];
  int closed;
  bcs_err e;
  cube(1, 1, 1, x, t);
  assert_int_equal(bcs_surface_volume(x, 8, t, 11, &v, &closed, &e), BCS_OK); /* one missing */
  assert_int_equal(closed, 0);
  long long s = t[1]; /* flip one triangle: edges no longer pair up */
  t[1] = t[2];
  t[2] = s;
  assert_int_equal(bcs_surface_volume(x, 8, t, 12, &v, &closed, &e), BCS_OK);
  assert_int_equal(closed, 0);
  t[0] = 99; /* bad index */
  assert_int_equal(bcs_surface_volume(x, 8, t, 12, &v, &closed, &e), BCS_EINPUT);
}

static void test_volume_octahedron(void **st) {
  (void)st;
  const double a = 1.7;
  double x[18] = {a, 0, 0, -a, 0, 0, 0, a, 0, 0, -a, 0, 0, 0, a, 0, 0, -a};
  /* vertices 0:+x 1:-x 2:+y 3:-y 4:+z 5:-z; outward faces (right hand) */
  long long t[24] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  double v;
  int closed;
  bcs_err e;
  assert_int_equal(bcs_surface_volume(x, 6, t, 8, &v, &closed, &e), BCS_OK);
  assert_int_equal(closed, 1);
  double exact = 4.0 / 3.0 * a * a * a;
  assert_true(fabs(v - exact) < 1e-12 * exact);
}

/* Square [0,L]^2 split in n x n cells of 2 triangles at height z. */
static void plane(int n, double L, double z, double *x, long long *t) {
  for (int j = 0; j <= n; j++)
    for (int i = 0; i <= n; i++) {
      double *p = x + 3 * (j * (n + 1) + i);
      p[0] = L * i / n, p[1] = L * j / n, p[2] = z;
    }
  int k = 0;
  for (int j = 0; j < n; j++)
    for (int i = 0; i < n; i++) {
      long long a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      t[k++] = a, t[k++] = b, t[k++] = d;
      t[k++] = a, t[k++] = d, t[k++] = c;
    }
}

/* Two parallel squares d apart with the same footprint: every point is exactly d from the
 * other surface, so Hausdorff = RMS = d (to rounding). */
static void test_distance_planes(void **st) {
  (void)st;
  enum { N = 10 };
  double xa[3 * (N + 1) * (N + 1)], xb[3 * (N + 1) * (N + 1)];
  long long ta[6 * N * N], tb[6 * N * N];
  plane(N, 50.0, 0.0, xa, ta);
  plane(7, 50.0, 2.5, xb, tb); /* different triangulation on purpose */
  double h, r;
  bcs_err e;
  assert_int_equal(bcs_surface_distance(xa, (N + 1) * (N + 1), ta, 2 * N * N, xb, 64, tb, 2 * 49,
                                        &h, &r, &e),
                   BCS_OK);
  assert_true(fabs(h - 2.5) < 1e-9);
  assert_true(fabs(r - 2.5) < 1e-9);
}

/* Geodesic sphere: icosahedron subdivided `level` times, vertices projected to radius r. */
typedef struct tsurf {
  double *x;
  long long nv, nt, *t;
} tsurf;

static long long mid_vertex(tsurf *s, long long a, long long b, long long *cache, int nmax) {
  /* cache: pairs (min,max)->vertex in a simple linear list (small meshes) */
  long long lo = a < b ? a : b, hi = a < b ? b : a;
  for (int i = 0; i < nmax && cache[3 * i] >= 0; i++)
    if (cache[3 * i] == lo && cache[3 * i + 1] == hi) return cache[3 * i + 2];
  int i = 0;
  while (cache[3 * i] >= 0) i++;
  long long v = s->nv++;
  for (int d = 0; d < 3; d++) s->x[3 * v + d] = 0.5 * (s->x[3 * a + d] + s->x[3 * b + d]);
  cache[3 * i] = lo, cache[3 * i + 1] = hi, cache[3 * i + 2] = v;
  return v;
}

static void icosphere(tsurf *s, int level, double r) {
  const double f = (1.0 + sqrt(5.0)) / 2.0;
  double v0[36] = {-1, f, 0, 1, f, 0, -1, -f, 0, 1, -f, 0, 0, -1, f, 0, 1, f,
                   0, -1, -f, 0, 1, -f, f, 0, -1, f, 0, 1, -f, 0, -1, -f, 0, 1};
  long long t0[60] = {0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4,
                      11, 10, 2, 10, 7, 6, 7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8,
                      3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1};
  long long nt = 20;
  for (int l = 0; l < level; l++) nt *= 4;
  long long nvmax = nt / 2 + 2;
  s->x = malloc(sizeof(double) * 3 * (size_t)nvmax);
  s->t = malloc(sizeof(long long) * 3 * (size_t)nt);
  memcpy(s->x, v0, sizeof v0);
  memcpy(s->t, t0, sizeof t0);
  s->nv = 12;
  s->nt = 20;
  for (int l = 0; l < level; l++) {
    int nmax = (int)(s->nt * 3);
    long long *cache = malloc(sizeof(long long) * 3 * (size_t)nmax);
    for (int i = 0; i < 3 * nmax; i++) cache[i] = -1;
    long long *nt2 = malloc(sizeof(long long) * 12 * (size_t)s->nt);
    for (long long k = 0; k < s->nt; k++) {
      long long a = s->t[3 * k], b = s->t[3 * k + 1], c = s->t[3 * k + 2];
      long long ab = mid_vertex(s, a, b, cache, nmax), bc = mid_vertex(s, b, c, cache, nmax),
                ca = mid_vertex(s, c, a, cache, nmax);
      long long q[12] = {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca};
      memcpy(nt2 + 12 * k, q, sizeof q);
    }
    memcpy(s->t, nt2, sizeof(long long) * 12 * (size_t)s->nt);
    s->nt *= 4;
    free(nt2);
    free(cache);
  }
  for (long long v = 0; v < s->nv; v++) {
    double *p = s->x + 3 * v, n = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    for (int d = 0; d < 3; d++) p[d] *= r / n;
  }
}

/* Largest sagitta of an inscribed triangulation: r - sqrt(r^2 - rho^2), rho = triangle
 * circumradius (the deepest point of the triangle below the sphere). */
static double max_sagitta(const tsurf *s, double r) {
  double m = 0;
  for (long long k = 0; k < s->nt; k++) {
    const double *a = s->x + 3 * s->t[3 * k], *b = s->x + 3 * s->t[3 * k + 1],
                 *c = s->x + 3 * s->t[3 * k + 2];
    double la = 0, lb = 0, lc = 0, u[3], w[3], n[3];
    for (int d = 0; d < 3; d++) {
      la += (b[d] - c[d]) * (b[d] - c[d]);
      lb += (a[d] - c[d]) * (a[d] - c[d]);
      lc += (a[d] - b[d]) * (a[d] - b[d]);
      u[d] = b[d] - a[d];
      w[d] = c[d] - a[d];
    }
    n[0] = u[1] * w[2] - u[2] * w[1], n[1] = u[2] * w[0] - u[0] * w[2],
    n[2] = u[0] * w[1] - u[1] * w[0];
    double area2 = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    double rho = sqrt(la * lb * lc) / (2.0 * area2);
    double sg = r - sqrt(r * r - rho * rho);
    if (sg > m) m = sg;
  }
  return m;
}

/* Concentric spheres r1 = 20, r2 = 23: analytic distance 3 mm; the triangulations deviate
 * from their spheres by at most their sagittas (inward), so the computed Hausdorff distance
 * lies within [3 - s2, 3 + s1] and the RMS within the same band. */
static void test_distance_spheres(void **st) {
  (void)st;
  tsurf a, b;
  icosphere(&a, 4, 20.0);
  icosphere(&b, 3, 23.0);
  double s1 = max_sagitta(&a, 20.0), s2 = max_sagitta(&b, 23.0), h, r;
  bcs_err e;
  assert_int_equal(bcs_surface_distance(a.x, a.nv, a.t, a.nt, b.x, b.nv, b.t, b.nt, &h, &r, &e),
                   BCS_OK);
  assert_true(h >= 3.0 - s2 - 1e-9 && h <= 3.0 + s1 + 1e-9);
  assert_true(r >= 3.0 - s2 - 1e-9 && r <= 3.0 + s1 + 1e-9);
  /* the distance must see the offset: with the triangulation error removed (s < 0.25 mm
   * here), the result is 3 mm within 0.3 mm */
  assert_true(s1 < 0.25 && s2 < 0.25);
  /* the closed-surface volume of the finer sphere: inscribed, so below 4/3 pi r^3 by at most
   * the sagitta shell (area x s1) */
  double v;
  int closed;
  assert_int_equal(bcs_surface_volume(a.x, a.nv, a.t, a.nt, &v, &closed, &e), BCS_OK);
  assert_int_equal(closed, 1);
  double ex = 4.0 / 3.0 * M_PI * 8000.0;
  assert_true(v < ex && v > ex - 4.0 * M_PI * 400.0 * s1);
  free(a.x), free(a.t), free(b.x), free(b.t);
}

/* gamma = 3 r_in / r_circ: 1 for the regular tet, sign flips with orientation, 0 when flat. */
static void test_gamma(void **st) {
  (void)st;
  double p0[3] = {1, 1, 1}, p1[3] = {1, -1, -1}, p2[3] = {-1, 1, -1}, p3[3] = {-1, -1, 1};
  double g = bcs_tet_gamma(p0, p1, p2, p3);
  double gr = bcs_tet_gamma(p0, p2, p1, p3);
  assert_true(fabs(fabs(g) - 1.0) < 1e-12);
  assert_true(fabs(g + gr) < 1e-12);
  double q0[3] = {0, 0, 0}, q1[3] = {1, 0, 0}, q2[3] = {0, 1, 0}, q3[3] = {0, 0, 1};
  /* right-corner tet: r_in = 1/(3+sqrt 3), R = sqrt(3)/2 -> gamma = 2 sqrt3/(3+sqrt3) */
  double gc = bcs_tet_gamma(q0, q1, q2, q3);
  assert_true(fabs(gc - 2.0 * sqrt(3.0) / (3.0 + sqrt(3.0))) < 1e-12);
  double f3[3] = {0.3, 0.3, 0};
  assert_true(fabs(bcs_tet_gamma(q0, q1, q2, f3)) < 1e-12);
}

/* Quality and region boundary of a structured box: volumes add up exactly, the boundary
 * of the whole box is closed with the box volume, an inverted element is rejected with its
 * element number and region in the message. */
static void test_box_quality_boundary(void **st) {
  (void)st;
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {0, 0, 0}, hi[3] = {2, 3, 4};
  int n[3] = {2, 3, 4};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 1, &e), BCS_OK);
  double qmin, qmean, rv[4];
  long long hist[10];
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_OK);
  assert_true(qmin > 0.3);
  long long hs = 0;
  for (int i = 0; i < 10; i++) hs += hist[i];
  assert_int_equal(hs, m.nelem);
  assert_true(fabs(rv[BCS_REGION_BREAST] - 24.0) < 1e-12 * 24.0);
  /* put half the box in the cavity region: the union boundary is still the box, the
   * cavity part's boundary encloses its own volume */
  for (int64_t k = 0; k < m.nelem; k++) {
    const int64_t *c = m.cells + 4 * k;
    double zc = 0;
    for (int a = 0; a < 4; a++) zc += m.x[3 * c[a] + 2] / 4;
    if (zc < 2.0) m.region[k] = BCS_REGION_CAVITY;
  }
  long long *t, nt;
  double v;
  int closed;
  assert_int_equal(bcs_mesh_region_boundary(&m, (1u << 1) | (1u << 2), &t, &nt, &e), BCS_OK);
  assert_int_equal(nt, 2 * (2 * 2 * 3 + 2 * 2 * 4 + 2 * 3 * 4)); /* 2 tris per boundary quad */
  assert_int_equal(bcs_surface_volume(m.x, m.nnodes, t, nt, &v, &closed, &e), BCS_OK);
  free(t);
  assert_int_equal(closed, 1);
  assert_true(fabs(v - 24.0) < 1e-10);
  assert_int_equal(bcs_mesh_region_boundary(&m, 1u << BCS_REGION_CAVITY, &t, &nt, &e), BCS_OK);
  assert_int_equal(bcs_surface_volume(m.x, m.nnodes, t, nt, &v, &closed, &e), BCS_OK);
  free(t);
  assert_int_equal(closed, 1);
  assert_true(fabs(v - 12.0) < 1e-10);
  /* invert element 5 */
  int64_t s = m.cells[4 * 5 + 1];
  m.cells[4 * 5 + 1] = m.cells[4 * 5 + 2];
  m.cells[4 * 5 + 2] = s;
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_EMESH);
  assert_non_null(strstr(e.msg, "element 5"));
  assert_non_null(strstr(e.msg, "inverted"));
  bcs_mesh_free(&m);
}

/* tet10: exact quadrature volume of straight elements; a folded edge node is detected and
 * straightening restores validity and the volume. */
static void test_tet10_fold_and_straighten(void **st) {
  (void)st;
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 2, &e), BCS_OK);
  assert_int_equal(m.npe, 10);
  double qmin, qmean, rv[4];
  long long hist[10], nfix;
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_OK);
  assert_true(fabs(rv[BCS_REGION_BREAST] - 1.0) < 1e-12);
  /* push the edge node 4 (edge 0-1) of element 0 far past corner 1: folds the element */
  int64_t en = m.cells[4];
  const double *a = m.x + 3 * m.cells[0], *b = m.x + 3 * m.cells[1];
  for (int d = 0; d < 3; d++) m.x[3 * en + d] = a[d] + 1.4 * (b[d] - a[d]);
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_EMESH);
  assert_int_equal(bcs_mesh_straighten_invalid(&m, &nfix, &e), BCS_OK);
  assert_true(nfix >= 1);
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_OK);
  assert_true(fabs(rv[BCS_REGION_BREAST] - 1.0) < 1e-12);
  bcs_mesh_free(&m);
}

static void test_xdmf(void **st) {
  (void)st;
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {1, 1, 1};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 2, &e), BCS_OK);
  char dir[] = "/tmp/bcs_test_xdmf_XXXXXX", path[256];
  assert_non_null(mkdtemp(dir));
  snprintf(path, sizeof path, "%s/mesh.xdmf", dir);
  assert_int_equal(bcs_mesh_write_xdmf(&m, "mesh.h5", path, &e), BCS_OK);
  char *txt;
  size_t len;
  assert_int_equal(bcs_read_text(path, &txt, &len, &e), BCS_OK);
  char want[128];
  snprintf(want, sizeof want, "TopologyType=\"Tetrahedron_10\" NumberOfElements=\"%lld\"",
           (long long)m.nelem);
  assert_non_null(strstr(txt, want));
  assert_non_null(strstr(txt, "TopologyType=\"Triangle_6\""));
  assert_non_null(strstr(txt, "mesh.h5:/region"));
  assert_non_null(strstr(txt, "mesh.h5:/tri_tag"));
  free(txt);
  remove(path);
  rmdir(dir);
  bcs_mesh_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_volume_cube),
      cmocka_unit_test(test_volume_open_or_inconsistent),
      cmocka_unit_test(test_volume_octahedron),
      cmocka_unit_test(test_distance_planes),
      cmocka_unit_test(test_distance_spheres),
      cmocka_unit_test(test_gamma),
      cmocka_unit_test(test_box_quality_boundary),
      cmocka_unit_test(test_tet10_fold_and_straighten),
      cmocka_unit_test(test_xdmf),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
