/* test_report_metrics.c - report metrics on synthetic fields with known answers (issue 5):
 * exact triangle integrals, uniform shrink, Gaussian dent, rigid nipple shift, clock,
 * tet10 volumes, base64, interpolation. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "bcs_report.h"
#include "test_report_util.h"

/* ---- exact integrals on one triangle against closed forms ---- */
static void test_triangle_integrals(void **st) {
  (void)st;
  const double x[9] = {0, 0, 0, 2, 0, 0, 0, 2, 0}; /* area 2 */
  /* w = x (0 at the origin, 2 at (2,0)): area where x > t inside the triangle x,y >= 0,
   * x + y <= 2 is (2 - t)^2 / 2 */
  const double w[3] = {0, 2, 0};
  for (double t = -0.5; t <= 2.5; t += 0.25) {
    double exact = t <= 0 ? 2.0 : t >= 2 ? 0.0 : 0.5 * (2 - t) * (2 - t);
    assert_true(fabs(bcs_tri_area_above(x, w, t) - exact) < 1e-12);
  }
  /* integral of max(x - 1, 0) = int_1^2 (x - 1)(2 - x) dx = 1/6 */
  const double w2[3] = {-1, 1, -1};
  assert_true(fabs(bcs_tri_positive_integral(x, w2) - 1.0 / 6.0) < 1e-12);
  /* two corners positive: max(1 - x, 0) over the triangle = int_0^1 (1 - x)(2 - x) dx = 5/6 */
  const double w3[3] = {1, -1, 1};
  assert_true(fabs(bcs_tri_positive_integral(x, w3) - 5.0 / 6.0) < 1e-12);
  const double w4[3] = {1, 2, 3};
  assert_true(fabs(bcs_tri_positive_integral(x, w4) - 2.0 * 2.0) < 1e-12);
  const double w5[3] = {-1, -2, -3};
  assert_true(bcs_tri_positive_integral(x, w5) == 0.0);
}

static void test_clock_quadrant(void **st) {
  (void)st;
  /* MODEL.md section 2: the reference cavity (-17.5, 22.5) is at about 10:44 */
  double h = bcs_clock_hours(-17.5, 22.5);
  assert_true(fabs(h - (12 - atan2(17.5, 22.5) * 6 / M_PI)) < 1e-12);
  assert_true(fabs(h - (10 + 44.0 / 60)) < 0.01);
  assert_true(fabs(bcs_clock_hours(0, 1)) < 1e-12);
  assert_true(fabs(bcs_clock_hours(1, 0) - 3) < 1e-12);
  assert_true(fabs(bcs_clock_hours(0, -1) - 6) < 1e-12);
  assert_true(fabs(bcs_clock_hours(-1, 0) - 9) < 1e-12);
  assert_string_equal(bcs_quadrant_of(-17.5, 22.5, 0 /* right */), "UOQ");
  assert_string_equal(bcs_quadrant_of(-17.5, 22.5, 1 /* left */), "UIQ");
  assert_string_equal(bcs_quadrant_of(10, -5, 1), "LOQ");
  assert_string_equal(bcs_quadrant_of(10, -5, 0), "LIQ");
}

static void test_interp_base64(void **st) {
  (void)st;
  const double t[3] = {0, 10, 30}, v[3] = {1, 0, 2};
  double o;
  bcs_err e;
  assert_int_equal(bcs_interp_linear(t, v, 3, 5, &o, &e), 0);
  assert_true(fabs(o - 0.5) < 1e-15);
  assert_int_equal(bcs_interp_linear(t, v, 3, 20, &o, &e), 0);
  assert_true(fabs(o - 1.0) < 1e-15);
  assert_int_equal(bcs_interp_linear(t, v, 3, 30, &o, &e), 0);
  assert_true(fabs(o - 2.0) < 1e-15);
  assert_int_not_equal(bcs_interp_linear(t, v, 3, 31, &o, &e), 0);
  /* RFC 4648 test vectors */
  const char *in[7] = {"", "f", "fo", "foo", "foob", "fooba", "foobar"};
  const char *out[7] = {"", "Zg==", "Zm8=", "Zm9v", "Zm9vYg==", "Zm9vYmE=", "Zm9vYmFy"};
  for (int i = 0; i < 7; i++) {
    char *b = bcs_base64((const unsigned char *)in[i], strlen(in[i]));
    assert_string_equal(b, out[i]);
    free(b);
  }
}

/* tet10 volume through the 8 sub-tetrahedra is the straight volume for straight edges */
static void test_region_volume(void **st) {
  (void)st;
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {-1, -2, 0}, hi[3] = {3, 2, 5};
  int n[3] = {3, 2, 4};
  for (int order = 1; order <= 2; order++) {
    assert_int_equal(bcs_mesh_box(&m, lo, hi, n, order, &e), 0);
    double v = bcs_mesh_region_volume(&m, NULL, 1u << BCS_REGION_BREAST);
    assert_true(fabs(v - 80.0) < 1e-10);
    /* a uniform stretch by 1.1 scales the volume by 1.331 exactly */
    double *u = malloc(sizeof(double) * 3 * (size_t)m.nnodes);
    for (int64_t i = 0; i < 3 * m.nnodes; i++) u[i] = 0.1 * m.x[i];
    assert_true(fabs(bcs_mesh_region_volume(&m, u, 1u << BCS_REGION_BREAST) - 80.0 * 1.331) < 1e-9);
    assert_true(bcs_mesh_region_volume(&m, u, 1u << BCS_REGION_CAVITY) == 0.0);
    free(u);
    bcs_mesh_free(&m);
  }
}

/* ---- uniform shrink x = s x_intact on a hemisphere: volume change s^3 - 1 and nipple
 * displacement (s - 1) x_intact(nipple), both exact for a linear map ---- */
static void test_uniform_shrink(void **st) {
  (void)st;
  for (int order = 1; order <= 2; order++) {
    bcs_mesh m;
    const double c[3] = {-17.5, 22.5, 35.5};
    assert_int_equal(syn_hemisphere(&m, SYN_R, 8, order, c, 20.0), 0);
    bcs_skin sk;
    bcs_err e;
    assert_int_equal(bcs_skin_extract(&m, BCS_FACE_SKIN, &sk, &e), 0);
    assert_int_equal(sk.nt, order == 1 ? 2 * (8 * 8 + 4 * 8 * 4) : 8 * (8 * 8 + 4 * 8 * 4));
    double *ui = malloc(sizeof(double) * 3 * (size_t)m.nnodes), *u = malloc(sizeof(double) * 3 * (size_t)m.nnodes);
    const double s = 0.97;
    for (int64_t i = 0; i < m.nnodes; i++)
      for (int d = 0; d < 3; d++) {
        double X = m.x[3 * i + d], xi = 0.995 * X + (d == 0 ? 0.3 : 0); /* intact: shrink + shift */
        ui[3 * i + d] = xi - X;
        u[3 * i + d] = s * xi - X;
      }
    bcs_surface_metrics sm;
    assert_int_equal(bcs_surface_metrics_compute(&m, &sk, ui, u, SYN_R, 0, 0.1, &sm, &e), 0);
    assert_true(fabs(sm.breast_volume_change_pct - 100 * (s * s * s - 1)) < 1e-9);
    /* the nipple node is the hemisphere pole (0, 0, R) */
    assert_true(fabs(m.x[3 * sm.nipple_node + 2] - SYN_R) < 1e-12);
    const double xin[3] = {0.3, 0, 0.995 * SYN_R};
    for (int d = 0; d < 3; d++) assert_true(fabs(sm.nipple_disp_mm[d] - (s - 1) * xin[d]) < 1e-9);
    assert_true(fabs(sm.nipple_disp_mag_mm - (1 - s) * sqrt(xin[0] * xin[0] + xin[2] * xin[2])) < 1e-9);
    /* a shrink only moves the skin inward: the dent volume is the volume lost by the
     * breast to first order; with the exact integral of w over the intact surface the
     * difference is of second order in (1 - s) (relative 2 %) and from the polyhedral normals */
    double lost = sm.breast_volume_intact_cm3 - sm.breast_volume_cm3;
    assert_true(sm.dent_volume_cm3 > 0.9 * lost && sm.dent_volume_cm3 < 1.1 * lost);
    assert_true(fabs(sm.frontal_nipple_dx_mm - (s - 1) * 0.3) < 1e-12);
    free(ui), free(u);
    bcs_skin_free(&sk);
    bcs_mesh_free(&m);
  }
}

/* ---- Gaussian dent of depth D on a flat skin: w = D exp(-r^2 / (2 sig^2)) along -z ----
 * Box [-60,60]^2 x [0,20], top face skin, h = 2.5 mm.  Analytic (plane, untruncated since
 * the Gaussian at the box edge is exp(-18) D): area{w > t} = 2 pi sig^2 ln(D/t), volume =
 * 2 pi sig^2 D.  The piecewise-linear interpolant errs by at most h^2/8 max|w''| =
 * 0.78 mm^2 * D/sig^2 = 0.031 mm; at the t = 1 mm contour (r = 16.7 mm, |w'| = 0.166) this
 * moves the radius by <= 0.19 mm, i.e. area relative error <= 2.3 %; at t = 2 mm (r = 11.8,
 * |w'| = 0.235) <= 0.13 mm, 2.2 %.  Tolerance 3 %.  The volume error of the same
 * interpolant is O(h^2 |lap w|/12) averaged over the dent: < 0.5 %; tolerance 1 %. */
static void test_gaussian_dent(void **st) {
  (void)st;
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {-60, -60, 0}, hi[3] = {60, 60, 20};
  int n[3] = {48, 48, 2};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 1, &e), 0);
  bcs_skin sk;
  assert_int_equal(bcs_skin_extract(&m, BCS_FACE_SKIN, &sk, &e), 0);
  const double D = 4.0, sig = 10.0, cx = 5.0, cy = -7.5; /* (5, -7.5) is a node: 2.5 mm grid */
  double *u = calloc(3 * (size_t)m.nnodes, sizeof(double));
  for (int64_t i = 0; i < m.nnodes; i++) {
    const double *X = m.x + 3 * i;
    double r2 = (X[0] - cx) * (X[0] - cx) + (X[1] - cy) * (X[1] - cy);
    u[3 * i + 2] = -D * exp(-r2 / (2 * sig * sig)) * (X[2] / 20.0); /* 0 at the base */
  }
  bcs_surface_metrics sm;
  assert_int_equal(bcs_surface_metrics_compute(&m, &sk, NULL, u, 0, 0, 0.1, &sm, &e), 0);
  /* depth exact at the node under the centre */
  assert_true(fabs(sm.max_inward_mm - D) < 1e-12);
  assert_true(fabs(sm.max_inward_x_mm[0] - cx) < 1e-12 && fabs(sm.max_inward_x_mm[1] - cy) < 1e-12);
  double a1 = 2 * M_PI * sig * sig * log(D / 1.0) / 100, a2 = 2 * M_PI * sig * sig * log(D / 2.0) / 100;
  double vol = 2 * M_PI * sig * sig * D / 1000;
  print_message("dent: area>1 %.4f (analytic %.4f) area>2 %.4f (%.4f) volume %.5f (%.5f) cm^3/cm^2\n",
                sm.area_inward_gt_1mm_cm2, a1, sm.area_inward_gt_2mm_cm2, a2, sm.dent_volume_cm3, vol);
  assert_true(fabs(sm.area_inward_gt_1mm_cm2 - a1) < 0.03 * a1);
  assert_true(fabs(sm.area_inward_gt_2mm_cm2 - a2) < 0.03 * a2);
  assert_true(fabs(sm.dent_volume_cm3 - vol) < 0.01 * vol);
  /* pure normal displacement of a flat face: net volume = dent volume */
  assert_true(fabs(sm.net_inward_volume_cm3 - sm.dent_volume_cm3) < 1e-9);
  /* clock of (5, -7.5) from the axis */
  assert_true(fabs(sm.max_inward_clock_h - bcs_clock_hours(cx, cy)) < 1e-12);
  assert_true(fabs(sm.max_inward_dist_axis_mm - hypot(cx, cy)) < 1e-12);
  /* the nipple (highest node nearest the axis when R <= 0: first node of max z) moved
   * by the Gaussian at its position */
  free(u);
  bcs_skin_free(&sk);
  bcs_mesh_free(&m);
}

/* ---- rigid shift t of the whole breast: nipple displacement t, no volume change, lower
 * contour shift t_y, projected area unchanged (up to the raster: the shift is a whole
 * number of 0.1 mm pixels here, so exactly unchanged) ---- */
static void test_rigid_shift(void **st) {
  (void)st;
  bcs_mesh m;
  const double c[3] = {0, 0, 40};
  assert_int_equal(syn_hemisphere(&m, SYN_R, 8, 1, c, 0), 0);
  bcs_skin sk;
  bcs_err e;
  assert_int_equal(bcs_skin_extract(&m, BCS_FACE_SKIN, &sk, &e), 0);
  const double t[3] = {-3.2, 4.5, -1.5};
  double *ui = malloc(sizeof(double) * 3 * (size_t)m.nnodes), *u = malloc(sizeof(double) * 3 * (size_t)m.nnodes);
  for (int64_t i = 0; i < m.nnodes; i++)
    for (int d = 0; d < 3; d++) {
      ui[3 * i + d] = -0.001 * m.x[3 * i + d];
      u[3 * i + d] = ui[3 * i + d] + t[d];
    }
  bcs_surface_metrics sm;
  assert_int_equal(bcs_surface_metrics_compute(&m, &sk, ui, u, SYN_R, 0 /* right */, 0.1, &sm, &e), 0);
  for (int d = 0; d < 3; d++) assert_true(fabs(sm.nipple_disp_mm[d] - t[d]) < 1e-12);
  assert_true(fabs(sm.nipple_disp_mag_mm - sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])) < 1e-12);
  assert_true(fabs(sm.nipple_frontal_mag_mm - hypot(t[0], t[1])) < 1e-12);
  assert_true(fabs(sm.frontal_nipple_dx_mm - t[0]) < 1e-12 && fabs(sm.frontal_nipple_dy_mm - t[1]) < 1e-12);
  assert_true(fabs(sm.frontal_nipple_lateral_mm - 3.2) < 1e-12); /* right breast: -x is lateral */
  assert_true(fabs(sm.breast_volume_change_pct) < 1e-10);
  assert_true(fabs(sm.lower_contour_shift_mm - t[1]) < 1e-12);
  /* translation by whole pixels (32 and 45 pixels): the raster is shifted exactly */
  /* up to a few pixels that an edge passing exactly through a pixel centre can flip
   * (100 pixels = 0.01 cm^2, against 5400 boundary pixels) */
  assert_true(fabs(sm.projected_area_diff_cm2) < 0.01);
  /* projected area of the 8x8 polygonal hemisphere: between the inscribed polygon and the
   * disc (pi R^2 = 231.4 cm^2); the rim is a 32-gon inscribed in the circle (area of the
   * regular 32-gon 229.9 cm^2, the squircle-like node spacing makes it smaller) */
  assert_true(sm.projected_area_intact_cm2 < M_PI * SYN_R * SYN_R / 100 && sm.projected_area_intact_cm2 > 215);
  /* a left breast: lateral is +x */
  bcs_surface_metrics sl;
  assert_int_equal(bcs_surface_metrics_compute(&m, &sk, ui, u, SYN_R, 1 /* left */, 0.1, &sl, &e), 0);
  assert_true(fabs(sl.frontal_nipple_lateral_mm + 3.2) < 1e-12);
  /* the nipple moves by t, so the dent at the nipple is -t . n = -t_z = 1.5 mm */
  assert_true(sm.max_inward_mm >= 1.5 - 1e-9);
  free(ui), free(u);
  bcs_skin_free(&sk);
  bcs_mesh_free(&m);
}

/* projected area of a unit-free square by rasterisation: within one pixel row of the
 * exact area */
static void test_projected_area(void **st) {
  (void)st;
  const double p[12] = {0, 0, 0, 10, 0, 0, 10, 10, 0, 0, 10, 0};
  const int64_t tri[6] = {0, 1, 2, 0, 2, 3};
  double a;
  bcs_err e;
  assert_int_equal(bcs_projected_area(p, 4, tri, 2, 0.1, &a, &e), 0);
  assert_true(fabs(a - 100.0) < 4 * 10 * 0.1); /* perimeter x pixel */
  /* a circle of radius 20 as a 256-gon: area within 1 % */
  double q[3 * 257];
  int64_t t2[3 * 256];
  q[0] = q[1] = q[2] = 0;
  for (int i = 0; i < 256; i++) {
    q[3 * (i + 1)] = 20 * cos(2 * M_PI * i / 256), q[3 * (i + 1) + 1] = 20 * sin(2 * M_PI * i / 256), q[3 * (i + 1) + 2] = 0;
    t2[3 * i] = 0, t2[3 * i + 1] = i + 1, t2[3 * i + 2] = (i + 1) % 256 + 1;
  }
  assert_int_equal(bcs_projected_area(q, 257, t2, 256, 0.05, &a, &e), 0);
  assert_true(fabs(a - 400 * M_PI) < 0.01 * 400 * M_PI);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_triangle_integrals), cmocka_unit_test(test_clock_quadrant),
      cmocka_unit_test(test_interp_base64),      cmocka_unit_test(test_region_volume),
      cmocka_unit_test(test_uniform_shrink),     cmocka_unit_test(test_gaussian_dent),
      cmocka_unit_test(test_rigid_shift),        cmocka_unit_test(test_projected_area),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
