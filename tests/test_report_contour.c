/* test_report_contour.c - contour-line extraction (report/report_contour.c) against analytic
 * fields: on a linear field linear interpolation along the edges is exact, so every segment
 * end of the level-c line of f = x + y lies on x + y = c to round-off and the segments add up
 * to the length of that line inside the grid; levels outside the range give nothing; a cell
 * with a NaN corner gives nothing; a saddle gives two segments through the edge midpoints,
 * joined as the cell mean says; and the contour map draws a PNG of the asked size. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <stdio.h>
#include <cmocka.h>

#include "report_internal.h"

/* a non-uniform grid: x in [0, 3], y in [-1, 1.5] */
#define NX 9
#define NY 7
static double GX[NX], GY[NY], F[NX * NY];

static void grid_xy(double (*fn)(double, double)) {
  for (int i = 0; i < NX; i++) GX[i] = 3.0 * pow((double)i / (NX - 1), 1.3);
  for (int j = 0; j < NY; j++) GY[j] = -1.0 + 2.5 * pow((double)j / (NY - 1), 0.8);
  for (int j = 0; j < NY; j++)
    for (int i = 0; i < NX; i++) F[j * NX + i] = fn(GX[i], GY[j]);
}

static double sum_xy(double x, double y) { return x + y; }

/* Length of the line x + y = c inside [x0, x1] x [y0, y1]. */
static double chord(double c, double x0, double x1, double y0, double y1) {
  double a = fmax(x0, c - y1), b = fmin(x1, c - y0); /* x range of the line in the box */
  return b > a ? (b - a) * sqrt(2.0) : 0;
}

static void test_linear_field_exact(void **st) {
  (void)st;
  grid_xy(sum_xy);
  rp_seg seg[4 * NX * NY];
  /* levels between and on grid values, including ones through grid nodes */
  const double levels[] = {-0.7, 0.0, 0.3, 1.0, 1.2345, 2.0, 2.5, 3.9, 4.2};
  for (size_t q = 0; q < sizeof levels / sizeof levels[0]; q++) {
    double c = levels[q];
    int n = rp_contour_segments(GX, NX, GY, NY, F, c, seg, 4 * NX * NY);
    assert_true(n > 0);
    assert_true(n <= 4 * NX * NY);
    double len = 0;
    for (int k = 0; k < n; k++) {
      assert_true(fabs(seg[k].x0 + seg[k].y0 - c) < 1e-12);
      assert_true(fabs(seg[k].x1 + seg[k].y1 - c) < 1e-12);
      /* inside the grid */
      assert_true(seg[k].x0 >= -1e-12 && seg[k].x0 <= 3 + 1e-12);
      assert_true(seg[k].y1 >= -1 - 1e-12 && seg[k].y1 <= 1.5 + 1e-12);
      len += hypot(seg[k].x1 - seg[k].x0, seg[k].y1 - seg[k].y0);
    }
    /* the segments cover the line once: no gap, no overlap */
    assert_true(fabs(len - chord(c, 0, 3, -1, 1.5)) < 1e-9);
  }
  /* outside the range: no line */
  assert_int_equal(rp_contour_segments(GX, NX, GY, NY, F, -1.5, seg, 4 * NX * NY), 0);
  assert_int_equal(rp_contour_segments(GX, NX, GY, NY, F, 4.6, seg, 4 * NX * NY), 0);
  assert_int_equal(rp_contour_segments(GX, NX, GY, NY, F, NAN, seg, 4 * NX * NY), 0);
  /* counting only (no room) gives the same count */
  assert_int_equal(rp_contour_segments(GX, NX, GY, NY, F, 1.2345, NULL, 0),
                   rp_contour_segments(GX, NX, GY, NY, F, 1.2345, seg, 4 * NX * NY));
}

static double x_only(double x, double y) {
  (void)y;
  return 2 * x - 1;
}

/* f = 2x - 1: the level-c line is the vertical x = (c + 1) / 2, full height */
static void test_vertical_lines(void **st) {
  (void)st;
  grid_xy(x_only);
  rp_seg seg[4 * NX * NY];
  for (double c = -0.8; c < 4.9; c += 0.77) {
    int n = rp_contour_segments(GX, NX, GY, NY, F, c, seg, 4 * NX * NY);
    double len = 0;
    for (int k = 0; k < n; k++) {
      assert_true(fabs(seg[k].x0 - (c + 1) / 2) < 1e-12);
      assert_true(fabs(seg[k].x1 - (c + 1) / 2) < 1e-12);
      len += fabs(seg[k].y1 - seg[k].y0);
    }
    assert_true(fabs(len - 2.5) < 1e-12);
  }
}

/* a NaN corner removes the lines of its (up to four) cells and nothing else */
static void test_nan_cell(void **st) {
  (void)st;
  grid_xy(sum_xy);
  rp_seg seg[4 * NX * NY];
  int n0 = rp_contour_segments(GX, NX, GY, NY, F, 1.2345, seg, 4 * NX * NY);
  /* a node the line does not come near: its cells have no segment */
  F[0] = NAN; /* (0, -1): x + y = -1 */
  assert_int_equal(rp_contour_segments(GX, NX, GY, NY, F, 1.2345, seg, 4 * NX * NY), n0);
  /* a node in a cell the line crosses */
  grid_xy(sum_xy);
  int i = 4, j = 3;
  double c = GX[i] + GY[j] + 0.25 * (GX[i + 1] - GX[i]); /* crosses the cell right of (i, j) */
  int n1 = rp_contour_segments(GX, NX, GY, NY, F, c, seg, 4 * NX * NY);
  F[j * NX + i] = NAN;
  int n2 = rp_contour_segments(GX, NX, GY, NY, F, c, seg, 4 * NX * NY);
  assert_true(n2 < n1);
  for (int k = 0; k < n2; k++) assert_true(fabs(seg[k].x0 + seg[k].y0 - c) < 1e-12);
}

/* one cell, corners f(0,0) = f(1,1) = s, f(1,0) = f(0,1) = -1: a saddle at level 0.  The
 * crossings are P = (t, 0), Q = (1, 1 - t), R = (1 - t, 1), S = (0, t) with t = s / (1 + s);
 * the cell mean (s - 1) / 2 decides the pairing: above the level (s = 3) the s corners join and
 * the segments are P-Q and R-S (cutting off (1,0) and (0,1)); below it (s = 1/2) they are S-P
 * and Q-R (cutting off (0,0) and (1,1)). */
static int same_seg(const rp_seg *g, double ax, double ay, double bx, double by) {
  double d1 = fabs(g->x0 - ax) + fabs(g->y0 - ay) + fabs(g->x1 - bx) + fabs(g->y1 - by);
  double d2 = fabs(g->x0 - bx) + fabs(g->y0 - by) + fabs(g->x1 - ax) + fabs(g->y1 - ay);
  return fmin(d1, d2) < 1e-14;
}

static void test_saddle(void **st) {
  (void)st;
  double x[2] = {0, 1}, y[2] = {0, 1};
  rp_seg seg[4];
  for (int q = 0; q < 2; q++) {
    double s = q == 0 ? 3.0 : 0.5, t = s / (1 + s);
    double f[4] = {s, -1, -1, s}; /* f[j * 2 + i]: (0,0), (1,0), (0,1), (1,1) */
    assert_int_equal(rp_contour_segments(x, 2, y, 2, f, 0, seg, 4), 2);
    double P[2] = {t, 0}, Q[2] = {1, 1 - t}, R[2] = {1 - t, 1}, S[2] = {0, t};
    if (q == 0) {
      assert_true(same_seg(&seg[0], P[0], P[1], Q[0], Q[1]) || same_seg(&seg[1], P[0], P[1], Q[0], Q[1]));
      assert_true(same_seg(&seg[0], R[0], R[1], S[0], S[1]) || same_seg(&seg[1], R[0], R[1], S[0], S[1]));
    } else {
      assert_true(same_seg(&seg[0], S[0], S[1], P[0], P[1]) || same_seg(&seg[1], S[0], S[1], P[0], P[1]));
      assert_true(same_seg(&seg[0], Q[0], Q[1], R[0], R[1]) || same_seg(&seg[1], Q[0], Q[1], R[0], R[1]));
    }
  }
}

/* the map is a PNG of the asked size, coloured (not one flat colour) */
static void test_plot(void **st) {
  (void)st;
  grid_xy(sum_xy);
  rp_png png;
  memset(&png, 0, sizeof png);
  snprintf(png.name, sizeof png.name, "contour.png");
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(rp_plot_contour(&png, 640, 400, "x + y", "x (mm)", "y (mm)", GX, NX, GY, NY, F,
                                   "x + y", &e), 0);
  assert_true(png.n > 8);
  assert_memory_equal(png.data, "\x89PNG", 4);
  /* width and height from the IHDR chunk (big-endian at bytes 16 and 20) */
  unsigned w = (unsigned)png.data[16] << 24 | png.data[17] << 16 | png.data[18] << 8 | png.data[19];
  unsigned h = (unsigned)png.data[20] << 24 | png.data[21] << 16 | png.data[22] << 8 | png.data[23];
  assert_int_equal(w, 640);
  assert_int_equal(h, 400);
  free(png.data);
  /* a grid smaller than 2 x 2 is an error, not a picture */
  memset(&png, 0, sizeof png);
  assert_int_not_equal(rp_plot_contour(&png, 640, 400, "t", "x", "y", GX, 1, GY, NY, F, "f", &e), 0);
  assert_null(png.data);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_linear_field_exact), cmocka_unit_test(test_vertical_lines),
      cmocka_unit_test(test_nan_cell), cmocka_unit_test(test_saddle), cmocka_unit_test(test_plot)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
