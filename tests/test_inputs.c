/* test_inputs.c - patient inputs: parsing (good and every error path), clock/quadrant
 * mapping, CBVP -> volume -> radius, fit and largest CBVP, patient file, patient.json.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_pipeline.h"

static const double PI = 3.14159265358979323846;
static char TMP[4096];

/* Split a space-separated command line (after "bcsplan") and parse it. */
static int parse(const char *line, bcs_cli *cli, bcs_patient *p, bcs_err *e) {
  static char buf[8192];
  char *argv[64];
  int argc = 0;
  snprintf(buf, sizeof buf, "%s", line);
  argv[argc++] = "bcsplan";
  for (char *t = strtok(buf, " "); t && argc < 63; t = strtok(NULL, " ")) argv[argc++] = t;
  argv[argc] = NULL;
  bcs_err_clear(e);
  return bcs_inputs_parse(argc, argv, cli, p, e);
}

static bcs_patient must_parse(const char *fmt, ...) {
  char line[4096];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(line, sizeof line, fmt, ap);
  va_end(ap);
  bcs_cli cli;
  bcs_patient p;
  bcs_err e;
  int rc = parse(line, &cli, &p, &e);
  if (rc) fail_msg("'%s' failed: %s", line, e.msg);
  return p;
}

static int parse_fails(const char *line, bcs_err *e) {
  bcs_cli cli;
  bcs_patient p;
  return parse(line, &cli, &p, e);
}

static char *tmpfile_with(const char *name, const char *text) {
  static char path[4200];
  snprintf(path, sizeof path, "%s/%s", TMP, name);
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
  return path;
}

/* clock (hours in [0,12)) of a point in the chest-wall plane */
static double clock_of(const double c[3]) {
  double h = atan2(c[0], c[1]) * 6.0 / PI;
  return h < 0 ? h + 12.0 : h;
}

/* Field-by-field exact equality (struct padding may differ, so no memcmp). */
static void assert_patient_equal(const bcs_patient *a, const bcs_patient *b) {
  assert_true(a->cbvp_pct == b->cbvp_pct);
  assert_int_equal(a->side, b->side);
  assert_string_equal(a->location, b->location);
  assert_true(a->clock_h == b->clock_h);
  assert_true(a->distance_mm == b->distance_mm);
  assert_true(a->height_mm == b->height_mm);
  assert_true(a->depth_mm == b->depth_mm);
  assert_int_equal(a->birads, b->birads);
  assert_true(a->fibro_frac == b->fibro_frac);
  assert_true(a->breast_volume_mm3 == b->breast_volume_mm3);
  assert_int_equal(a->cavity_shape, b->cavity_shape);
  assert_string_equal(a->fidelity, b->fidelity);
  assert_true(a->breast_radius_mm == b->breast_radius_mm);
  assert_true(a->cavity_volume_mm3 == b->cavity_volume_mm3);
  for (int i = 0; i < 3; i++) {
    assert_true(a->axes_ratio[i] == b->axes_ratio[i]);
    assert_true(a->semi_axes_mm[i] == b->semi_axes_mm[i]);
    assert_true(a->centre_mm[i] == b->centre_mm[i]);
  }
  assert_true(a->E_MPa == b->E_MPa);
  assert_true(a->nu == b->nu);
  assert_true(a->k0_MPa == b->k0_MPa);
  assert_true(a->k1_MPa == b->k1_MPa);
  assert_true(a->until_h == b->until_h);
  assert_true(a->max_dt_h == b->max_dt_h);
  assert_int_equal(a->time_order, b->time_order);
  assert_int_equal(a->intact, b->intact);
  assert_string_equal(a->params_name, b->params_name);
  assert_true(a->params_hash == b->params_hash);
}

/* The reference patient as the parser resolves it: with the default parameter set. */
static void reference_with_default_set(bcs_patient *p) {
  static bcs_paramset ps;
  bcs_err e;
  bcs_patient_reference(p);
  if (bcs_paramset_resolve(NULL, NULL, 0, &ps, &e)) fail_msg("%s", e.msg);
  snprintf(p->params_name, sizeof p->params_name, "%s", ps.name);
  p->params_hash = ps.hash;
}

/* ---- reference patient ---- */

static void test_reference_default(void **state) {
  (void)state;
  bcs_patient ref, p = must_parse("plan --out d");
  reference_with_default_set(&ref);
  assert_patient_equal(&p, &ref);
  assert_string_equal(p.params_name, "harbin2023");
  /* MODEL.md section 2 values; tolerances 1e-9 mm / 1e-12 relative: the values are built
   * from the same literals, only rounding differs. */
  assert_string_equal(p.location, "reference");
  assert_int_equal(p.side, BCS_SIDE_RIGHT);
  assert_true(fabs(p.breast_radius_mm - 85.824) < 1e-12);
  assert_true(fabs(p.breast_volume_mm3 / 1000.0 - 1324.0) < 0.05); /* 1323.99 cm^3 */
  assert_true(fabs(p.semi_axes_mm[0] - 30.21096) < 1e-12);
  assert_true(fabs(p.cavity_volume_mm3 / 1000.0 - 115.5) < 0.001);
  assert_true(fabs(p.cbvp_pct - 8.7) < 0.05); /* 8.7236 %: quoted as 8.7 */
  assert_true(fabs(p.cavity_volume_mm3 - p.cbvp_pct / 100 * p.breast_volume_mm3) <
              1e-12 * p.cavity_volume_mm3);
  assert_true(p.centre_mm[0] == -17.5 && p.centre_mm[1] == 22.5 && p.centre_mm[2] == 35.5);
  /* the resolved clock/distance/height reproduce the centre */
  double dir[2];
  bcs_clock_direction(p.clock_h, dir);
  assert_true(fabs(p.distance_mm * dir[0] - -17.5) < 1e-9);
  assert_true(fabs(p.distance_mm * dir[1] - 22.5) < 1e-9);
  assert_true(fabs(p.height_mm - 35.5) < 1e-12);
  assert_true(fabs(p.clock_h - 10.7375) < 0.001); /* about 10:44 */
  double n = sqrt(17.5 * 17.5 + 22.5 * 22.5 + 35.5 * 35.5);
  assert_true(fabs(p.depth_mm - (85.824 - n)) < 1e-12);
  assert_int_equal(p.birads, 'B');
  assert_true(fabs(p.fibro_frac - 0.30) < 1e-15);
  assert_true(fabs(p.E_MPa - 0.019) < 1e-15);
  assert_true(fabs(p.nu - 0.49) < 1e-15);
  assert_true(fabs(p.k0_MPa - 0.019 / 2.98) < 1e-15);
  assert_true(fabs(p.k1_MPa - 0.019 / 0.06) < 1e-12);
  assert_true(fabs(p.k0_MPa - 0.006375) < 1e-5); /* MODEL.md section 5 quotes 0.006375 */
  assert_true(fabs(p.k1_MPa - 0.31666667) < 1e-7);
  assert_string_equal(p.fidelity, "standard");
  assert_true(p.until_h == 2688.0 && p.max_dt_h == 0.0 && p.intact == 0);
  assert_int_equal(p.time_order, 1);
  /* controls and an explicit right side do not move the reference geometry */
  bcs_patient q = must_parse("plan --side right --fidelity fine-p2 --until 100 --max-dt 2 "
                             "--out d");
  assert_true(q.centre_mm[0] == -17.5 && q.centre_mm[1] == 22.5 && q.centre_mm[2] == 35.5);
  assert_true(q.semi_axes_mm[0] == ref.semi_axes_mm[0]);
  assert_string_equal(q.fidelity, "fine-p2");
  assert_true(q.until_h == 100 && q.max_dt_h == 2);
  assert_int_equal(must_parse("plan --time-order 2 --out d").time_order, 2);
  assert_int_equal(must_parse("plan --time-order 1 --out d").time_order, 1);
  /* the reference cavity fits: 5.29 mm to the chest wall, 10.09 mm to the skin */
  double cl = bcs_cavity_clearance(p.breast_radius_mm, p.centre_mm, p.semi_axes_mm);
  assert_true(fabs(cl - (35.5 - 30.21096)) < 1e-12);
}

static void test_reference_left(void **state) {
  (void)state;
  bcs_patient p = must_parse("plan --side left --out d");
  assert_true(p.centre_mm[0] == 17.5 && p.centre_mm[1] == 22.5 && p.centre_mm[2] == 35.5);
  assert_int_equal(p.side, BCS_SIDE_LEFT);
  assert_true(fabs(p.clock_h - (12.0 - 10.7375)) < 0.001);
  double dir[2];
  bcs_clock_direction(p.clock_h, dir);
  assert_true(fabs(p.distance_mm * dir[0] - 17.5) < 1e-9);
  assert_true(fabs(p.distance_mm * dir[1] - 22.5) < 1e-9);
}

/* ---- clock and quadrants ---- */

static void test_quadrants(void **state) {
  (void)state;
  static const struct {
    const char *q;
    double right, left;
  } Q[] = {{"UOQ", 10.5, 1.5}, {"UIQ", 1.5, 10.5}, {"LOQ", 7.5, 4.5}, {"LIQ", 4.5, 7.5}};
  double dref = hypot(17.5, 22.5);
  for (int s = 0; s < 2; s++) {
    for (int i = 0; i < 4; i++) {
      double want = s ? Q[i].left : Q[i].right;
      assert_true(fabs(bcs_quadrant_clock(Q[i].q, s ? BCS_SIDE_LEFT : BCS_SIDE_RIGHT) - want) <
                  1e-15);
      bcs_patient p = must_parse("plan --location %s --side %s --out d", Q[i].q,
                                 s ? "left" : "right");
      assert_string_equal(p.location, Q[i].q);
      assert_true(fabs(clock_of(p.centre_mm) - want) < 1e-9);
      assert_true(fabs(p.clock_h - want) < 1e-15);
      assert_true(fabs(p.distance_mm - dref) < 1e-9);
      assert_true(fabs(p.centre_mm[2] - 35.5) < 1e-12);
      /* anatomy: upper = +y; outer = lateral = -x on a right breast, +x on a left one */
      int upper = Q[i].q[0] == 'U', outer = Q[i].q[1] == 'O';
      assert_true(upper ? p.centre_mm[1] > 0 : p.centre_mm[1] < 0);
      int lateral = s ? p.centre_mm[0] > 0 : p.centre_mm[0] < 0;
      assert_int_equal(lateral, outer);
    }
  }
  bcs_patient c = must_parse("plan --location central --out d");
  assert_true(c.centre_mm[0] == 0 && c.centre_mm[1] == 0 && c.centre_mm[2] == 35.5);
  assert_true(c.distance_mm == 0);
  assert_true(bcs_quadrant_clock("central", 0) < 0 && bcs_quadrant_clock("XYZ", 0) < 0);
  /* lower-case location names are accepted */
  bcs_patient u = must_parse("plan --location uoq --out d");
  assert_string_equal(u.location, "UOQ");
}

static void test_clock(void **state) {
  (void)state;
  double dref = hypot(17.5, 22.5);
  static const struct {
    const char *clock;
    double x, y;
  } C[] = {{"12:00", 0, 1}, {"3:00", 1, 0}, {"6:00", 0, -1}, {"9:00", -1, 0}, {"0:00", 0, 1}};
  for (int s = 0; s < 2; s++) {
    for (int i = 0; i < 5; i++) {
      bcs_patient p = must_parse("plan --clock %s --side %s --out d", C[i].clock,
                                 s ? "left" : "right");
      assert_string_equal(p.location, "clock");
      /* clocks are absolute: the same point on both sides */
      assert_true(fabs(p.centre_mm[0] - dref * C[i].x) < 1e-9);
      assert_true(fabs(p.centre_mm[1] - dref * C[i].y) < 1e-9);
      assert_true(fabs(p.centre_mm[2] - 35.5) < 1e-12);
    }
  }
  /* a clock position equal to a quadrant bisector gives the same centre */
  bcs_patient a = must_parse("plan --clock 10:30 --out d"), b = must_parse("plan --location UOQ "
                                                                           "--out d");
  for (int k = 0; k < 3; k++) assert_true(fabs(a.centre_mm[k] - b.centre_mm[k]) < 1e-12);
  double h;
  assert_int_equal(bcs_parse_clock("10:44", &h), BCS_OK);
  assert_true(fabs(h - (10 + 44 / 60.0)) < 1e-15);
  assert_int_equal(bcs_parse_clock("12:30", &h), BCS_OK);
  assert_true(fabs(h - 0.5) < 1e-15);
  assert_int_equal(bcs_parse_clock("4.25", &h), BCS_OK);
  assert_true(fabs(h - 4.25) < 1e-15);
  const char *bad[] = {"13:00", "10:60", "10:5", "ten", "", ":30", "10:300", "-1", "12.5", "1:3x"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
    assert_int_not_equal(bcs_parse_clock(bad[i], &h), BCS_OK);
}

/* ---- sizes and material ---- */

static void test_cbvp_volume_radius(void **state) {
  (void)state;
  bcs_patient p = must_parse("plan --cbvp 10 --breast-volume 1000 --out d");
  /* relative 1e-14: a handful of roundings in cbrt and products */
  assert_true(fabs(p.breast_volume_mm3 - 1e6) < 1e-14 * 1e6);
  assert_true(fabs(p.breast_radius_mm - cbrt(3e6 / (2 * PI))) < 1e-13);
  assert_true(fabs(p.cavity_volume_mm3 - 1e5) < 1e-9);
  double r = cbrt(3e5 / (4 * PI));
  for (int i = 0; i < 3; i++) assert_true(fabs(p.semi_axes_mm[i] - r) < 1e-12);
  assert_true(fabs(4.0 / 3.0 * PI * r * r * r - 1e5) < 1e-8);
  assert_true(p.cbvp_pct == 10);
  /* explicit 8.7 % of 1324 cm^3 is the formula, not the reference literal */
  bcs_patient q = must_parse("plan --cbvp 8.7 --breast-volume 1324 --out d");
  assert_true(fabs(q.semi_axes_mm[0] - cbrt(3 * 0.087 * 1324e3 / (4 * PI))) < 1e-12);
  assert_true(fabs(q.breast_radius_mm - 85.824) < 0.001);
  /* ellipsoid: semi-axes in ratio 15:15:6 with the same volume */
  bcs_patient e = must_parse("plan --cavity ellipsoid --axes 15:15:6 --cbvp 5 --out d");
  double V = 0.05 * e.breast_volume_mm3;
  assert_int_equal(e.cavity_shape, BCS_CAVITY_ELLIPSOID);
  assert_true(fabs(4.0 / 3.0 * PI * e.semi_axes_mm[0] * e.semi_axes_mm[1] * e.semi_axes_mm[2] -
                   V) < 1e-12 * V);
  assert_true(fabs(e.semi_axes_mm[0] / e.semi_axes_mm[2] - 2.5) < 1e-14);
  assert_true(fabs(e.semi_axes_mm[0] - e.semi_axes_mm[1]) < 1e-14);
  assert_true(e.axes_ratio[0] == 15 && e.axes_ratio[2] == 6);
  /* --cbvp 3 with the default volume keeps the reference breast */
  bcs_patient s = must_parse("plan --cbvp 3 --out d");
  assert_true(s.breast_radius_mm == 85.824);
  assert_true(fabs(s.cavity_volume_mm3 - 0.03 * s.breast_volume_mm3) < 1e-9);
}

static void test_density(void **state) {
  (void)state;
  static const struct {
    const char *arg;
    double f;
    char band;
  } D[] = {{"--density A", 0.125, 'A'}, {"--density B", 0.375, 'B'}, {"--density c", 0.63, 'C'},
           {"--density D", 0.875, 'D'}, {"--fibroglandular 15", 0.15, 'A'},
           {"--fibroglandular 24.9", 0.249, 'A'}, {"--fibroglandular 25", 0.25, 'B'},
           {"--fibroglandular 50", 0.50, 'B'}, {"--fibroglandular 51", 0.51, 'C'},
           {"--fibroglandular 75", 0.75, 'C'}, {"--fibroglandular 85", 0.85, 'D'},
           {"--fibroglandular 0", 0.0, 'A'}, {"--fibroglandular 100", 1.0, 'D'}};
  for (size_t i = 0; i < sizeof D / sizeof D[0]; i++) {
    bcs_patient p = must_parse("plan %s --out d", D[i].arg);
    assert_true(fabs(p.fibro_frac - D[i].f) < 1e-15);
    assert_int_equal(p.birads, D[i].band);
    assert_true(fabs(p.E_MPa - ((1 - D[i].f) * 0.010 + D[i].f * 0.040)) < 1e-15);
    assert_true(fabs(p.k0_MPa - p.E_MPa / 2.98) < 1e-15);
    assert_true(fabs(p.k1_MPa - p.E_MPa / 0.06) < 1e-13);
  }
  /* MODEL.md section 5 examples: f = 0.15 -> 14.5 kPa, 0.50 -> 25, 0.85 -> 35.5 */
  assert_true(fabs(must_parse("plan --fibroglandular 15 --out d").E_MPa - 0.0145) < 1e-15);
  assert_true(fabs(must_parse("plan --fibroglandular 50 --out d").E_MPa - 0.025) < 1e-15);
  assert_true(fabs(must_parse("plan --fibroglandular 85 --out d").E_MPa - 0.0355) < 1e-15);
}

/* ---- fit geometry ---- */

/* Brute force: largest |c + D u| over a dense (theta, phi) grid of unit vectors. */
static double brute_max_distance(const double c[3], const double s[3]) {
  double best = 0;
  const int NT = 600, NP = 1200;
  for (int i = 0; i <= NT; i++) {
    double th = PI * i / NT;
    for (int j = 0; j < NP; j++) {
      double ph = 2 * PI * j / NP;
      double u[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)}, r2 = 0;
      for (int k = 0; k < 3; k++) r2 += (c[k] + s[k] * u[k]) * (c[k] + s[k] * u[k]);
      if (r2 > best) best = r2;
    }
  }
  return sqrt(best);
}

static void test_ellipsoid_max_distance(void **state) {
  (void)state;
  static const double cases[][6] = {
      {-17.5, 22.5, 35.5, 30, 20, 10}, {5, -3, 40, 15, 15, 6}, {0, 0, 30, 20, 5, 3},
      {0, 0, 30, 3, 5, 20},            {10, 0, 0, 2, 2, 2},     {1e-3, 0, 10, 20, 5, 3},
      {-30, 10, 20, 8, 25, 12},        {0, 0, 0, 4, 9, 7}};
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    const double *c = cases[i], *s = cases[i] + 3;
    double exact = bcs_ellipsoid_max_distance(c, s), bf = brute_max_distance(c, s);
    /* the grid can only find values <= the true maximum (1e-9 for rounding); its spacing
     * 0.3 degree misses the peak by at most ~ max(s) (1 - cos(0.3 deg)) ~ 3e-4 mm */
    assert_true(bf <= exact + 1e-9);
    assert_true(exact - bf < 1e-3);
  }
  /* hard case analytically: c = (0, 0, h), s = (a, b, cz) with a^2 > cz^2 + cz h:
   * u_z = cz h / (a^2 - cz^2), max^2 = a^2 (1 - u_z^2) + (h + cz u_z)^2 */
  double c[3] = {0, 0, 10}, s[3] = {20, 5, 3};
  double uz = 3.0 * 10 / (400 - 9), want = sqrt(400 * (1 - uz * uz) + pow(10 + 3 * uz, 2));
  assert_true(fabs(bcs_ellipsoid_max_distance(c, s) - want) < 1e-9);
  /* chest-wall clearance of an ellipsoid is its centre height minus its z semi-axis */
  double ce[3] = {0, 0, 10}, se[3] = {20, 20, 5};
  assert_true(fabs(bcs_cavity_clearance(85.824, ce, se) - 5.0) < 1e-14);
  /* sphere: |c| + r */
  double cs[3] = {3, 4, 12}, ss[3] = {2, 2, 2};
  assert_true(fabs(bcs_ellipsoid_max_distance(cs, ss) - 15.0) < 1e-14);
}

/* Independent largest CBVP for a sphere on the search segment: dense scan of t. */
static double scan_largest_sphere_cbvp(double R, const double P0[3]) {
  double best = 0;
  for (int i = 0; i <= 200000; i++) {
    double t = i / 200000.0, P[3];
    for (int k = 0; k < 3; k++) P[k] = P0[k] + t * ((k == 2 ? R / 2 : 0) - P0[k]);
    double r = fmin(R - sqrt(P[0] * P[0] + P[1] * P[1] + P[2] * P[2]) - 3, P[2] - 3);
    if (r > best) best = r;
  }
  return 200.0 * best * best * best / (R * R * R);
}

static void test_fit_search(void **state) {
  (void)state;
  /* At the reference point a sphere fits up to r = 32.5 mm (35.5 - 3 to the chest wall),
   * CBVP 10.86 %; 12 % must slide along the segment towards (0, 0, R/2). */
  bcs_patient p = must_parse("plan --cbvp 12 --out d");
  double R = p.breast_radius_mm, r = p.semi_axes_mm[0];
  const double P0[3] = {-17.5, 22.5, 35.5}, P1[3] = {0, 0, R / 2};
  double t = (p.centre_mm[2] - P0[2]) / (P1[2] - P0[2]);
  assert_true(t > 0 && t < 1);
  for (int k = 0; k < 3; k++) /* on the segment */
    assert_true(fabs(p.centre_mm[k] - (P0[k] + t * (P1[k] - P0[k]))) < 1e-9);
  /* nearest fitting point: margin exactly 3 mm there (1e-9 mm: bisection to round-off),
   * and a point 1e-6 of the segment closer to P0 does not fit */
  double cl = bcs_cavity_clearance(R, p.centre_mm, p.semi_axes_mm);
  assert_true(cl >= BCS_TISSUE_MARGIN_MM - 1e-12 && cl - BCS_TISSUE_MARGIN_MM < 1e-9);
  assert_true(fabs(p.centre_mm[2] - r - 3) < 1e-9); /* the chest wall is the active side */
  double Q[3];
  for (int k = 0; k < 3; k++) Q[k] = P0[k] + (t - 1e-6) * (P1[k] - P0[k]);
  assert_true(bcs_cavity_clearance(R, Q, p.semi_axes_mm) < BCS_TISSUE_MARGIN_MM);
  /* small cavities stay at the reference point */
  bcs_patient s = must_parse("plan --cbvp 10.8 --out d");
  assert_true(s.centre_mm[0] == -17.5 && s.centre_mm[2] == 35.5);
  /* left side UOQ searches in its own (mirrored) direction */
  bcs_patient l = must_parse("plan --cbvp 12 --location UOQ --side left --out d");
  assert_true(l.centre_mm[0] > 0 && l.centre_mm[1] > 0);
  assert_true(fabs(clock_of(l.centre_mm) - 1.5) < 1e-9);
}

static double printed_largest(const char *msg) {
  const char *k = strstr(msg, "with a 3 mm tissue margin to the skin and chest wall is ");
  if (!k) return -1;
  return atof(k + strlen("with a 3 mm tissue margin to the skin and chest wall is "));
}

static void test_no_fit_largest(void **state) {
  (void)state;
  bcs_err e;
  assert_int_equal(parse_fails("plan --cbvp 45 --location UOQ --out d", &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "--cbvp 45"));
  assert_non_null(strstr(e.msg, "largest CBVP that fits at UOQ"));
  bcs_patient_input in;
  bcs_patient_input_init(&in);
  in.set = BCS_IN_LOCATION;
  snprintf(in.location, sizeof in.location, "UOQ");
  double L;
  assert_int_equal(bcs_inputs_largest_cbvp(&in, &L, &e), BCS_OK);
  /* the printed value is L rounded down to 0.01 % */
  double shown = printed_largest(e.msg);
  assert_true(shown <= L && shown > L - 0.0100001);
  /* consistent with the resolver: fits just below, not just above (relative 1e-6 is far
   * above the bisection precision, ~1e-15) */
  bcs_patient p = must_parse("plan --cbvp %.17g --location UOQ --out d", L * (1 - 1e-6));
  assert_true(bcs_cavity_clearance(p.breast_radius_mm, p.centre_mm, p.semi_axes_mm) >=
              BCS_TISSUE_MARGIN_MM);
  char line[256];
  snprintf(line, sizeof line, "plan --cbvp %.17g --location UOQ --out d", L * (1 + 1e-6));
  assert_int_equal(parse_fails(line, &e), BCS_EINPUT);
  must_parse("plan --cbvp %.2f --location UOQ --out d", shown); /* the stated value fits */
  /* independent scan of the segment (2e5 points: relative error ~1e-4 on the CBVP) */
  double P0[3] = {hypot(17.5, 22.5) * sin(2 * PI * 10.5 / 12),
                  hypot(17.5, 22.5) * cos(2 * PI * 10.5 / 12), 35.5};
  double Ls = scan_largest_sphere_cbvp(85.824, P0);
  assert_true(fabs(Ls - L) < 1e-4 * L);
  /* fixed centre by depth: r <= depth - 3, CBVP = 200 r^3 / R^3 exactly */
  bcs_patient_input d;
  bcs_patient_input_init(&d);
  d.set = BCS_IN_DEPTH;
  d.depth_mm = 10;
  assert_int_equal(bcs_inputs_largest_cbvp(&d, &L, &e), BCS_OK);
  assert_true(fabs(L - 200.0 * 343.0 / pow(85.824, 3)) < 1e-9 * L);
  assert_int_equal(parse_fails("plan --depth 10 --out d", &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "default --cbvp"));
  assert_non_null(strstr(e.msg, "largest CBVP"));
  /* nothing fits within 3 mm of the skin */
  assert_int_equal(parse_fails("plan --depth 2 --cbvp 1 --out d", &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "--cbvp 1"));
  assert_non_null(strstr(e.msg, "largest CBVP that fits: 0"));
  /* ellipsoid: same consistency */
  bcs_patient_input el;
  bcs_patient_input_init(&el);
  el.set = BCS_IN_CAVITY | BCS_IN_AXES | BCS_IN_CLOCK | BCS_IN_BREAST_VOLUME;
  el.cavity_shape = BCS_CAVITY_ELLIPSOID;
  el.axes[0] = 3, el.axes[1] = 2, el.axes[2] = 1;
  el.clock_h = 2;
  el.breast_volume_cm3 = 500;
  assert_int_equal(bcs_inputs_largest_cbvp(&el, &L, &e), BCS_OK);
  assert_true(L > 1 && L < 50);
  must_parse("plan --cavity ellipsoid --axes 3:2:1 --clock 2:00 --breast-volume 500 --cbvp "
             "%.17g --out d", L * (1 - 1e-6));
  snprintf(line, sizeof line, "plan --cavity ellipsoid --axes 3:2:1 --clock 2:00 "
           "--breast-volume 500 --cbvp %.17g --out d", L * (1 + 1e-6));
  assert_int_equal(parse_fails(line, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "largest CBVP that fits at 2:00 o'clock"));
}

static void test_distance_depth(void **state) {
  (void)state;
  double R = 85.824;
  bcs_patient a = must_parse("plan --location UIQ --distance 20 --out d");
  assert_true(fabs(a.distance_mm - 20) < 1e-12 && a.centre_mm[2] == 35.5);
  assert_true(fabs(clock_of(a.centre_mm) - 1.5) < 1e-9);
  bcs_patient b = must_parse("plan --clock 2:00 --distance 20 --depth 30 --cbvp 2 --out d");
  assert_true(fabs(b.distance_mm - 20) < 1e-12);
  assert_true(fabs(b.depth_mm - 30) < 1e-12);
  assert_true(fabs(b.centre_mm[2] - sqrt(pow(R - 30, 2) - 400)) < 1e-12);
  bcs_patient c = must_parse("plan --depth 30 --cbvp 2 --out d");
  assert_true(fabs(c.depth_mm - 30) < 1e-12);
  /* on the reference ray */
  double n = sqrt(17.5 * 17.5 + 22.5 * 22.5 + 35.5 * 35.5);
  assert_true(fabs(c.centre_mm[0] - (R - 30) * -17.5 / n) < 1e-12);
  assert_true(fabs(c.centre_mm[2] - (R - 30) * 35.5 / n) < 1e-12);
  bcs_patient z = must_parse("plan --location central --depth 40 --distance 0 --out d");
  assert_true(z.centre_mm[0] == 0 && z.centre_mm[1] == 0);
  assert_true(fabs(z.centre_mm[2] - (R - 40)) < 1e-12);
}

/* ---- every error path of the command line ---- */

static void test_bad_inputs(void **state) {
  (void)state;
  static const struct {
    const char *line;
    const char *want[2]; /* substrings the message must contain (field names) */
  } B[] = {
      {"", {"no command", NULL}},
      {"frobnicate --out d", {"frobnicate", NULL}},
      {"plan", {"--out", NULL}},
      {"plan --out", {"--out", NULL}},
      {"plan --out d --out e", {"--out", NULL}},
      {"plan --out d --cbvp", {"--cbvp", "missing value"}},
      {"plan --out d --cbvp --side left", {"--cbvp", "missing value"}},
      {"plan --out d --cbvp abc", {"--cbvp", "not a number"}},
      {"plan --out d --cbvp 5x", {"--cbvp", "not a number"}},
      {"plan --out d --cbvp nan", {"--cbvp", "not a number"}},
      {"plan --out d --cbvp 0", {"--cbvp", "0.1 <= CBVP < 100"}},
      {"plan --out d --cbvp -1", {"--cbvp", "0.1 <= CBVP < 100"}},
      {"plan --out d --cbvp 100", {"--cbvp", "0.1 <= CBVP < 100"}},
      {"plan --out d --cbvp 1e-300", {"--cbvp", "0.1 <= CBVP < 100"}},
      {"plan --out d --cbvp 0.05", {"--cbvp", "0.1 <= CBVP < 100"}},
      {"plan --out d --cavity ellipsoid --axes 10:10:1 --cbvp 0.2 --breast-volume 100",
       {"--cbvp", "semi-axis"}},
      {"plan --out d --cavity ellipsoid --axes 1e-300:1:1", {"--axes", "10:1"}},
      {"plan --out d --cavity ellipsoid --axes 1:1:1e300", {"--axes", "10:1"}},
      {"plan --out d --cavity ellipsoid --axes 20:2:1", {"--axes", "10:1"}},
      {"plan --out d --cbvp 45", {"--cbvp", "largest CBVP"}},
      {"plan --out d --cbvp 5 --cbvp 6", {"--cbvp", "more than once"}},
      {"plan --out d --location XYZ", {"--location", "UOQ"}},
      {"plan --out d --clock 13:00", {"--clock", "H:MM"}},
      {"plan --out d --clock 10:60", {"--clock", "H:MM"}},
      {"plan --out d --clock ten", {"--clock", "H:MM"}},
      {"plan --out d --location UOQ --clock 10:30", {"--location", "--clock"}},
      {"plan --out d --side middle", {"--side", "left or right"}},
      {"plan --out d --distance -1", {"--distance", ">= 0"}},
      {"plan --out d --distance x", {"--distance", "not a number"}},
      {"plan --out d --depth -2", {"--depth", ">= 0"}},
      {"plan --out d --depth x", {"--depth", "not a number"}},
      {"plan --out= --cbvp 5", {"--out", "empty path"}},
      {"plan --out d --max-dt x", {"--max-dt", "not a number"}},
      {"plan --out d --depth 200", {"--depth", "inside the breast"}},
      {"plan --out d --distance 80 --depth 20", {"--distance", "--depth"}},
      {"plan --out d --location central --distance 10", {"--distance", "central"}},
      {"plan --out d --distance 80", {"--cbvp", "largest CBVP"}},
      {"plan --out d --density E", {"--density", "BI-RADS"}},
      {"plan --out d --density AB", {"--density", "BI-RADS"}},
      {"plan --out d --density A --fibroglandular 20", {"--density", "--fibroglandular"}},
      {"plan --out d --fibroglandular 120", {"--fibroglandular", "0-100"}},
      {"plan --out d --fibroglandular -1", {"--fibroglandular", "0-100"}},
      {"plan --out d --fibroglandular lots", {"--fibroglandular", "not a number"}},
      {"plan --out d --breast-volume 50", {"--breast-volume", "100-3000"}},
      {"plan --out d --breast-volume 4000", {"--breast-volume", "clinical range"}},
      {"plan --out d --breast-volume big", {"--breast-volume", "not a number"}},
      {"plan --out d --cavity cube", {"--cavity", "sphere or ellipsoid"}},
      {"plan --out d --cavity ellipsoid", {"--cavity", "--axes"}},
      {"plan --out d --axes 1:2:3", {"--axes", "ellipsoid"}},
      {"plan --out d --cavity ellipsoid --axes 1:2", {"--axes", "A:B:C"}},
      {"plan --out d --cavity ellipsoid --axes 1:2:3:4", {"--axes", "A:B:C"}},
      {"plan --out d --cavity ellipsoid --axes 1:0:1", {"--axes", "positive"}},
      {"plan --out d --cavity ellipsoid --axes 1:-2:1", {"--axes", "positive"}},
      {"plan --out d --fidelity ultra", {"--fidelity", "coarse, standard or fine"}},
      {"plan --out d --fidelity fine-p3", {"--fidelity", "-p2"}},
      {"plan --out d --until 0", {"--until", "2688"}},
      {"plan --out d --until 6000", {"--until", "5376"}},
      {"plan --out d --until soon", {"--until", "not a number"}},
      {"plan --out d --max-dt 0", {"--max-dt", ">= 0.01"}},
      {"plan --out d --time-order 3", {"--time-order", "accepted 1"}},
      {"plan --out d --time-order 1.5", {"--time-order", "accepted 1"}},
      {"plan --out d --time-order two", {"--time-order", "accepted 1"}},
      {"plan --out d --max-dt -1", {"--max-dt", ">= 0.01"}},
      {"plan --out d --max-dt 1e-300", {"--max-dt", ">= 0.01"}},
      {"plan --out d --until 1e-300", {"--until", "1 <= until"}},
      {"plan --out d --until 0.5", {"--until", "1 <= until"}},
      /* model parameters (bcs_paramset.h): the message names the parameter and the range */
      {"plan --out d --set p_rh=1", {"p_rh", "did you mean p_rho"}},
      {"plan --out d --set t_rho", {"--set", "NAME=VALUE"}},
      {"plan --out d --set =1", {"--set", "NAME=VALUE"}},
      {"plan --out d --set", {"--set", "missing value"}},
      {"plan --out d --set t_rho=abc", {"t_rho", "not a number"}},
      {"plan --out d --set t_rho=nan", {"t_rho", "not a number"}},
      {"plan --out d --set t_rho=1e999", {"t_rho", "finite"}},
      {"plan --out d --set p_rho=-1", {"p_rho", ">= 0"}},
      {"plan --out d --set D_c=-0.1", {"D_c", "cannot be negative"}},
      {"plan --out d --set d_phi=-1e-4", {"d_phi", "cannot be negative"}},
      {"plan --out d --set K_t=0", {"K_t", "> 0"}},
      {"plan --out d --set K_rho_rho=-5", {"K_rho_rho", "> 0"}},
      {"plan --out d --set tau_lp=0", {"tau_lp", "> 0"}},
      {"plan --out d --set tau_omega=-1", {"tau_omega", "> 0"}},
      {"plan --out d --set lp_lo=1", {"lp_lo", "0 < lp_lo < 1"}},
      {"plan --out d --set lp_hi=0.99", {"lp_hi", "lp_hi > 1"}},
      {"plan --out d --set nu=0.5", {"nu", "0 < nu < 0.5"}},
      {"plan --out d --set rho_phys=0", {"rho_phys", "> 0"}},
      {"plan --out d --set c_max=-1", {"c_max", "> 0"}},
      {"plan --out d --set phi_wound=0", {"phi_wound", "> 0"}},
      {"plan --out d --set Delta=0.5", {"Delta", "not implemented"}},
      {"plan --out d --set D_rho_chemo=1e-3", {"D_rho_chemo", "not implemented"}},
      {"plan --out d --set k0=0.01", {"k0", "rule of mixtures"}},
      {"plan --out d --set d_phi=1", {"K_phi_rho", "derived"}},
      {"plan --out d --set p_phi=0", {"K_phi_rho", "> 0"}},
      {"plan --out d --params harbin2024", {"--params", "harbin2023"}},
      {"plan --out d --params ../x", {"--params", "does not exist"}},
      {"plan --out d --params bad/name!", {"--params", NULL}},
      {"plan --out d --params harbin2023 --params cbm2023-code", {"--params", "more than once"}},
      {"mesh --out d --params cbm2023-code --set k0=-1", {"k0", "> 0"}},
      {"solve d --params cbm2023-code", {"--params", "fixed"}},
      {"solve d --set t_rho=3e-7", {"--set", "fixed"}},
      {"plan --out d --intact=yes", {"--intact", "no value"}},
      {"plan --out d --frobnicate 3", {"--frobnicate", "unknown option"}},
      {"plan a.json b.json --out d", {"b.json", "patient file"}},
      {"plan /nonexistent/p.json --out d", {"patient file", "p.json"}},
      {"mesh --out d --cbvp 0", {"--cbvp", NULL}},
      {"mesh --cbvp 5", {"--out", NULL}},
      {"solve", {"run folder", NULL}},
      {"solve d e", {"e", "run folder"}},
      {"solve d --cbvp 5", {"--cbvp", "unknown option"}},
      {"solve d --until 0", {"--until", "2688"}},
      {"solve d --max-dt x", {"--max-dt", "not a number"}},
      {"solve d --fidelity best", {"--fidelity", NULL}},
      {"solve d --resume=1", {"--resume", "no value"}},
      {"report", {"run folder", NULL}},
      {"report d --resume", {"--resume", "unknown option"}},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    bcs_err e;
    int rc = parse_fails(B[i].line, &e);
    if (rc != BCS_EINPUT) fail_msg("'%s' returned %d (msg '%s'), expected BCS_EINPUT", B[i].line,
                                   rc, e.msg);
    for (int k = 0; k < 2; k++)
      if (B[i].want[k] && !strstr(e.msg, B[i].want[k]))
        fail_msg("'%s': message '%s' does not name '%s'", B[i].line, e.msg, B[i].want[k]);
  }
}

/* Callers filling bcs_patient_input directly get the same validation as the parsers. */
static void test_resolve_validates(void **state) {
  (void)state;
  bcs_patient_input in;
  bcs_patient p;
  bcs_err e;
  double L;
  bcs_patient_input_init(&in);
  in.set = BCS_IN_CBVP;
  in.cbvp_pct = -3;
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "--cbvp"));
  assert_int_equal(bcs_inputs_largest_cbvp(&in, &L, &e), BCS_EINPUT);
  bcs_patient_input_init(&in);
  in.set = BCS_IN_LOCATION;
  snprintf(in.location, sizeof in.location, "top");
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "--location"));
  bcs_patient_input_init(&in);
  in.set = BCS_IN_DENSITY | BCS_IN_FIBRO;
  in.density = 'B';
  in.fibro_pct = 30;
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "--density"));
  bcs_patient_input_init(&in);
  in.set = BCS_IN_FIBRO | BCS_IN_CLOCK;
  in.fibro_pct = 60;
  in.clock_h = 3;
  in.from_file = BCS_IN_FIBRO;
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_OK);
  assert_true(p.birads == 'C' && fabs(p.centre_mm[0] - hypot(17.5, 22.5)) < 1e-9);
  in.fibro_pct = 160;
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "\"fibroglandular\" (patient file)"));
}

static void test_commands(void **state) {
  (void)state;
  bcs_cli cli;
  bcs_patient p;
  bcs_err e;
  assert_int_equal(parse("--help", &cli, &p, &e), BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_HELP);
  assert_int_equal(parse("plan --cbvp 5 --help", &cli, &p, &e), BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_HELP);
  assert_int_equal(parse("--version", &cli, &p, &e), BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_VERSION);
  assert_int_equal(parse("solve run1 --until 100 --max-dt 0.5 --fidelity coarse", &cli, &p, &e),
                   BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_SOLVE);
  assert_string_equal(cli.dir, "run1");
  assert_true(cli.has_until && cli.until_h == 100 && cli.has_max_dt && cli.max_dt_h == 0.5);
  assert_true(cli.has_fidelity && !strcmp(cli.fidelity, "coarse") && !cli.resume);
  assert_false(cli.has_time_order);
  assert_int_equal(parse("solve run1 --time-order 2", &cli, &p, &e), BCS_OK);
  assert_true(cli.has_time_order && cli.time_order == 2);
  assert_int_equal(parse("solve --resume run2", &cli, &p, &e), BCS_OK);
  assert_true(cli.resume && !strcmp(cli.dir, "run2") && !cli.has_until);
  assert_int_equal(parse("report run3", &cli, &p, &e), BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_REPORT);
  assert_string_equal(cli.dir, "run3");
  assert_int_equal(parse("mesh --out=run4 --cbvp=5 -v --intact", &cli, &p, &e), BCS_OK);
  assert_int_equal(cli.command, BCS_CMD_MESH);
  assert_string_equal(cli.dir, "run4");
  assert_true(cli.verbose && p.intact && p.cbvp_pct == 5);
  assert_non_null(strstr(bcs_usage(), "--breast-volume"));
}

/* ---- patient file ---- */

static void test_patient_file(void **state) {
  (void)state;
  const char *good = tmpfile_with("good.json",
      "{ \"cbvp\": 4, \"location\": \"UIQ\", \"side\": \"left\", \"fibroglandular\": 50,\n"
      "  \"breast_volume\": 900, \"fidelity\": \"coarse\", \"until\": 100, \"max_dt\": 2,\n"
      "  \"intact\": false, \"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1] }\n");
  bcs_patient p = must_parse("plan %s --out d", good);
  assert_true(p.cbvp_pct == 4 && p.side == BCS_SIDE_LEFT);
  assert_string_equal(p.location, "UIQ");
  assert_true(fabs(clock_of(p.centre_mm) - 10.5) < 1e-9); /* left UIQ = 10:30 */
  assert_true(p.fibro_frac == 0.5 && p.birads == 'B');
  assert_true(fabs(p.breast_volume_mm3 - 900e3) < 1e-6);
  assert_string_equal(p.fidelity, "coarse");
  assert_true(p.until_h == 100 && p.max_dt_h == 2 && !p.intact);
  assert_int_equal(p.cavity_shape, BCS_CAVITY_ELLIPSOID);
  assert_true(fabs(p.semi_axes_mm[0] / p.semi_axes_mm[1] - 2) < 1e-14);
  /* command-line values override the file; exclusive pairs override as a pair */
  bcs_patient q = must_parse("plan %s --cbvp 3 --clock 3:00 --density C --cavity sphere "
                             "--out d", good);
  assert_true(q.cbvp_pct == 3);
  assert_string_equal(q.location, "clock");
  assert_true(fabs(clock_of(q.centre_mm) - 3) < 1e-9);
  assert_true(q.fibro_frac == 0.63 && q.birads == 'C');
  assert_int_equal(q.cavity_shape, BCS_CAVITY_SPHERE);
  assert_true(q.side == BCS_SIDE_LEFT && q.until_h == 100); /* kept from the file */
  /* clock as a string or a number, axes as a string */
  const char *f2 = tmpfile_with("clock.json", "{\"clock\": \"2:30\", \"cavity\": \"ellipsoid\", "
                                              "\"axes\": \"3:2:1\", \"intact\": true}");
  bcs_patient r = must_parse("plan %s --out d", f2);
  assert_true(fabs(r.clock_h - 2.5) < 1e-15 && r.intact && r.axes_ratio[0] == 3);
  const char *f3 = tmpfile_with("clocknum.json", "{\"clock\": 2.5}");
  assert_true(fabs(must_parse("plan %s --out d", f3).clock_h - 2.5) < 1e-15);
  /* an empty object is the reference patient */
  const char *f4 = tmpfile_with("empty.json", "{}");
  bcs_patient s = must_parse("plan %s --out d", f4), ref;
  reference_with_default_set(&ref);
  assert_patient_equal(&s, &ref);
}

static void test_patient_file_bad(void **state) {
  (void)state;
  static const struct {
    const char *name, *text;
    const char *want[2];
  } B[] = {
      {"unknown.json", "{\"cbvp\": 5, \"colour\": \"blue\"}", {"unknown key \"colour\"", NULL}},
      {"syntax.json", "{\n  \"cbvp\": 12,\n  \"side\": }\n", {"syntax.json:3:", "malformed JSON"}},
      {"trunc.json", "{\n  \"cbvp\": 12,\n", {"trunc.json:3:", "end of input"}},
      {"trailing.json", "{\"cbvp\": 12} x", {"trailing.json:1:", "malformed JSON"}},
      {"array.json", "[1, 2]", {"object", NULL}},
      {"type.json", "{\"cbvp\": \"12\"}", {"\"cbvp\"", "must be a number"}},
      {"type2.json", "{\"side\": 1}", {"\"side\"", "must be a string"}},
      {"type3.json", "{\"intact\": 1}", {"\"intact\"", "true or false"}},
      {"type4.json", "{\"cavity\": \"ellipsoid\", \"axes\": [1, 2]}", {"\"axes\"", "3 numbers"}},
      {"type5.json", "{\"cavity\": \"ellipsoid\", \"axes\": [1, \"a\", 2]}", {"\"axes\"", NULL}},
      {"type6.json", "{\"clock\": true}", {"\"clock\"", NULL}},
      {"type7.json", "{\"cavity\": \"ellipsoid\", \"axes\": 5}", {"\"axes\"", "3 numbers"}},
      {"resolved.json", "{\"cbvp_pct\": 8.7, \"input_hash\": \"00\"}",
       {"unknown key \"cbvp_pct\"", "resolved patient.json"}},
      {"range.json", "{\"fibroglandular\": 120}", {"\"fibroglandular\"", "0-100"}},
      {"range2.json", "{\"breast_volume\": 20}", {"\"breast_volume\"", "100-3000"}},
      {"range3.json", "{\"until\": -5}", {"\"until\"", NULL}},
      {"pair.json", "{\"location\": \"UOQ\", \"clock\": \"10:30\"}", {"\"location\"", "\"clock\""}},
      {"pair2.json", "{\"density\": \"B\", \"fibroglandular\": 30}", {"\"density\"", NULL}},
      {"axes.json", "{\"axes\": \"1:2:3\"}", {"\"axes\" (patient file)", "ellipsoid"}},
      {"nofit.json", "{\"cbvp\": 40}", {"\"cbvp\" (patient file) 40", "largest CBVP"}},
      {"loc.json", "{\"location\": \"top\"}", {"\"location\"", "UOQ"}},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    char line[4400];
    snprintf(line, sizeof line, "plan %s --out d", tmpfile_with(B[i].name, B[i].text));
    bcs_err e;
    int rc = parse_fails(line, &e);
    if (rc != BCS_EINPUT) fail_msg("%s returned %d (msg '%s'), expected BCS_EINPUT", B[i].name,
                                   rc, e.msg);
    for (int k = 0; k < 2; k++)
      if (B[i].want[k] && !strstr(e.msg, B[i].want[k]))
        fail_msg("%s: message '%s' does not name '%s'", B[i].name, e.msg, B[i].want[k]);
  }
}

/* ---- parameter set: --params/--set and the patient file's "params"/"set" ---- */

static void test_params_inputs(void **state) {
  (void)state;
  static bcs_cli cli; /* holds the resolved set */
  bcs_patient p, q;
  bcs_err e;
  /* default */
  assert_int_equal(parse("plan --out d", &cli, &p, &e), 0);
  assert_string_equal(cli.params.name, "harbin2023");
  assert_string_equal(p.params_name, "harbin2023");
  assert_true(p.params_hash == cli.params.hash);
  unsigned long long h0 = cli.params.hash, in0 = bcs_patient_input_hash(&p);
  unsigned long long g0 = bcs_patient_geometry_hash(&p);
  /* an override: input hash changes, geometry hash (mesh cache key) does not */
  assert_int_equal(parse("plan --out d --set t_rho=3e-7 --set d_c=0.006 --set t_rho=4e-7", &cli, &q, &e), 0);
  assert_true(q.params_hash != h0);
  assert_true(bcs_patient_input_hash(&q) != in0);
  assert_true(bcs_patient_geometry_hash(&q) == g0);
  assert_true(bcs_paramset_get(&cli.params, "t_rho") == 4e-7); /* later wins */
  assert_int_equal(cli.params.noverrides, 2);
  /* the patient file's keys; the command line overrides them */
  const char *f = tmpfile_with("pset.json", "{\"cbvp\": 5, \"params\": \"harbin2025\", "
                                            "\"set\": {\"t_rho\": 3e-7, \"d_c\": 0.006}}");
  char line[4400];
  snprintf(line, sizeof line, "plan %s --out d", f);
  assert_int_equal(parse(line, &cli, &p, &e), 0);
  assert_string_equal(cli.params.name, "harbin2025");
  const bcs_ps_value *v = bcs_paramset_find(&cli.params, "t_rho");
  assert_true(v && v->value == 3e-7);
  assert_string_equal(v->origin, "patient file");
  snprintf(line, sizeof line, "plan %s --out d --params cbm2023-code --set t_rho=5e-7", f);
  assert_int_equal(parse(line, &cli, &p, &e), 0);
  assert_string_equal(cli.params.name, "cbm2023-code");
  v = bcs_paramset_find(&cli.params, "t_rho");
  assert_true(v && v->value == 5e-7);
  assert_string_equal(v->origin, "--set");
  v = bcs_paramset_find(&cli.params, "d_c");
  assert_true(v && v->value == 0.006);
  assert_string_equal(v->origin, "patient file");
  /* the set's stiffness rule gives the patient's material */
  assert_true(p.k0_MPa == 0.006375 && p.k1_MPa == 0.31666667);
  assert_true(fabs(p.E_MPa - 0.019) < 1e-5);
  assert_int_equal(parse("plan --out d --fibroglandular 85 --set E_fibro=0.05", &cli, &p, &e), 0);
  assert_true(fabs(p.E_MPa - (0.15 * 0.010 + 0.85 * 0.05)) < 1e-15);
  /* a user's file */
  const char *u = tmpfile_with("my_set.json", "{\"extends\": \"harbin2023\", \"parameters\": "
                                              "{\"tau_lp\": 0.1}}");
  snprintf(line, sizeof line, "mesh --out d --params %s", u);
  assert_int_equal(parse(line, &cli, &p, &e), 0);
  assert_string_equal(p.params_name, "my_set.json");
  assert_string_equal(cli.params.base, "harbin2023");
  /* a relative parameter-file path in a patient file is relative to the patient file's folder,
   * wherever bcsplan runs from (the test's working folder has no rel_set.json) */
  char sub[4200];
  snprintf(sub, sizeof sub, "%s/sub", TMP);
  assert_int_equal(bcs_mkdirs(sub, &e), 0);
  snprintf(line, sizeof line, "%s/sub/rel_set.json", TMP);
  FILE *rf = fopen(line, "w");
  assert_non_null(rf);
  fputs("{\"extends\": \"harbin2023\", \"parameters\": {\"tau_lp\": 0.07}}", rf);
  fclose(rf);
  snprintf(line, sizeof line, "%s/sub/rel_patient.json", TMP);
  rf = fopen(line, "w");
  assert_non_null(rf);
  fputs("{\"cbvp\": 5, \"params\": \"rel_set.json\"}", rf);
  fclose(rf);
  char line2[4500];
  snprintf(line2, sizeof line2, "plan %s --out d", line);
  assert_int_equal(parse(line2, &cli, &p, &e), 0);
  assert_true(bcs_paramset_get(&cli.params, "tau_lp") == 0.07);
  assert_string_equal(p.params_name, "rel_set.json");
  /* bad patient-file values */
  struct {
    const char *name, *text, *want[2];
  } B[] = {
      {"ps1.json", "{\"params\": 5}", {"\"params\"", "parameter-set name"}},
      {"ps2.json", "{\"set\": [1]}", {"\"set\"", "object"}},
      {"ps3.json", "{\"set\": {\"t_rho\": \"x\"}}", {"\"set\".t_rho", "not a number"}},
      {"ps4.json", "{\"set\": {\"p_rh\": 1}}", {"p_rh", "did you mean p_rho"}},
      {"ps5.json", "{\"set\": {\"p_rho\": -1}}", {"p_rho", "patient file"}},
      {"ps6.json", "{\"params\": \"nosuchset\"}", {"\"params\" (patient file)", "nosuchset"}},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    const char *g = tmpfile_with(B[i].name, B[i].text);
    snprintf(line, sizeof line, "plan %s --out d", g);
    int rc = parse(line, &cli, &p, &e);
    if (rc != BCS_EINPUT) fail_msg("%s: status %d (%s)", B[i].name, rc, e.msg);
    for (int k = 0; k < 2; k++)
      if (B[i].want[k] && !strstr(e.msg, B[i].want[k]))
        fail_msg("%s: message '%s' does not name '%s'", B[i].name, e.msg, B[i].want[k]);
  }
}

/* ---- patient.json ---- */

/* --time-order 2 is written to patient.json as "time_order": 2 and read back; the default
 * (1) writes no key, so run folders of backward-Euler runs keep their input hash. */
static void test_patient_json_time_order(void **state) {
  (void)state;
  char path[4200];
  snprintf(path, sizeof path, "%s/patient_to.json", TMP);
  for (int order = 1; order <= 2; order++) {
    bcs_patient p = must_parse("plan --out d --time-order %d", order), q;
    bcs_err e;
    bcs_err_clear(&e);
    assert_int_equal(bcs_patient_write_json(&p, path, &e), BCS_OK);
    if (bcs_patient_read_json(&q, path, &e)) fail_msg("read back: %s", e.msg);
    assert_patient_equal(&p, &q);
    assert_int_equal(q.time_order, order);
    char *txt = NULL;
    assert_int_equal(bcs_read_text(path, &txt, NULL, &e), BCS_OK);
    if (order == 2) assert_non_null(strstr(txt, "\"time_order\": 2"));
    else assert_null(strstr(txt, "time_order"));
    free(txt);
  }
  bcs_patient d = must_parse("plan --out d"), d1 = must_parse("plan --out d --time-order 1");
  assert_true(bcs_patient_input_hash(&d) == bcs_patient_input_hash(&d1));
}

static void test_patient_json_roundtrip(void **state) {
  (void)state;
  const char *lines[] = {
      "plan --out d",
      "plan --out d --side left --cavity ellipsoid --axes 15:15:6 --cbvp 3.3 --clock 4:10 "
      "--fibroglandular 61 --breast-volume 777 --fidelity fine-p2 --until 1000 --max-dt 0.7 "
      "--intact",
      "plan --out d --location central --cbvp 12",
      "plan --out d --cbvp 15 --location LOQ --density D"};
  char path[4200];
  snprintf(path, sizeof path, "%s/patient.json", TMP);
  for (size_t i = 0; i < sizeof lines / sizeof lines[0]; i++) {
    bcs_patient p = must_parse("%s", lines[i]), q;
    bcs_err e;
    bcs_err_clear(&e);
    assert_int_equal(bcs_patient_write_json(&p, path, &e), BCS_OK);
    if (bcs_patient_read_json(&q, path, &e)) fail_msg("read back: %s", e.msg);
    assert_patient_equal(&p, &q); /* %.17g: exact round trip */
    assert_true(bcs_patient_geometry_hash(&p) == bcs_patient_geometry_hash(&q));
    /* keys are exactly the bcs_patient field names plus version and hash */
    void *vo;
    assert_int_equal(bcs_json_read_file(path, BCS_EIO, &vo, &e), BCS_OK);
    json_object *o = vo;
    static const char *keys[] = {
        "cbvp_pct", "side", "location", "clock_h", "distance_mm", "height_mm", "depth_mm",
        "birads", "fibro_frac", "breast_volume_mm3", "cavity_shape", "axes_ratio", "fidelity",
        "breast_radius_mm", "cavity_volume_mm3", "semi_axes_mm", "centre_mm", "E_MPa", "nu",
        "k0_MPa", "k1_MPa", "until_h", "max_dt_h", "intact", "params", "params_hash",
        "bcsplan_version", "input_hash"};
    assert_int_equal(json_object_object_length(o), (int)(sizeof keys / sizeof keys[0]));
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) {
      json_object *v;
      if (!json_object_object_get_ex(o, keys[k], &v)) fail_msg("key %s missing", keys[k]);
    }
    json_object *v;
    json_object_object_get_ex(o, "side", &v);
    assert_string_equal(json_object_get_string(v), p.side ? "left" : "right");
    json_object_object_get_ex(o, "input_hash", &v);
    assert_int_equal(strlen(json_object_get_string(v)), 16);
    json_object_put(o);
  }
}

static void test_patient_json_hash_and_validation(void **state) {
  (void)state;
  char path[4200], path2[4200];
  snprintf(path, sizeof path, "%s/p1.json", TMP);
  snprintf(path2, sizeof path2, "%s/p2.json", TMP);
  bcs_patient p, q;
  bcs_err e;
  bcs_patient_reference(&p);
  assert_int_equal(bcs_patient_write_json(&p, path, &e), BCS_OK);
  assert_int_equal(bcs_patient_write_json(&p, path2, &e), BCS_OK);
  char *a, *b;
  size_t na, nb;
  assert_int_equal(bcs_read_text(path, &a, &na, &e), BCS_OK);
  assert_int_equal(bcs_read_text(path2, &b, &nb, &e), BCS_OK);
  assert_true(na == nb && memcmp(a, b, na) == 0); /* deterministic bytes */
  char tmpp[4300];
  snprintf(tmpp, sizeof tmpp, "%s.tmp", path);
  assert_false(bcs_exists(tmpp)); /* the temporary was renamed into place */
  /* a different input gives a different input_hash */
  q = p;
  q.cbvp_pct = 9;
  assert_int_equal(bcs_patient_write_json(&q, path2, &e), BCS_OK);
  free(b);
  assert_int_equal(bcs_read_text(path2, &b, &nb, &e), BCS_OK);
  assert_string_not_equal(strstr(a, "input_hash"), strstr(b, "input_hash"));
  free(b);
  /* geometry hash: controls do not change it, geometry and fidelity do */
  unsigned long long h0 = bcs_patient_geometry_hash(&p);
  q = p;
  q.until_h = 10;
  q.max_dt_h = 1;
  q.fibro_frac = 0.9;
  assert_true(bcs_patient_geometry_hash(&q) == h0);
  q = p;
  q.centre_mm[2] += 1e-12;
  assert_true(bcs_patient_geometry_hash(&q) != h0);
  q = p;
  snprintf(q.fidelity, sizeof q.fidelity, "coarse");
  assert_true(bcs_patient_geometry_hash(&q) != h0);
  q = p;
  q.intact = 1;
  assert_true(bcs_patient_geometry_hash(&q) != h0);
  /* tampering: change one digit of cbvp_pct -> hash mismatch */
  char *t = strdup(a);
  char *k = strstr(t, "\"cbvp_pct\": 8.");
  assert_non_null(k);
  k[strlen("\"cbvp_pct\": 8.")] = k[strlen("\"cbvp_pct\": 8.")] == '9' ? '8' : '9';
  assert_int_equal(bcs_write_text(path2, t, &e), BCS_OK);
  assert_int_equal(bcs_patient_read_json(&q, path2, &e), BCS_ESTATE);
  assert_non_null(strstr(e.msg, "input_hash"));
  /* without the hash a deliberate edit is accepted */
  char *h = strstr(t, ",\n  \"input_hash\"");
  assert_non_null(h);
  strcpy(h, "\n}\n");
  assert_int_equal(bcs_write_text(path2, t, &e), BCS_OK);
  if (bcs_patient_read_json(&q, path2, &e)) fail_msg("edited file rejected: %s", e.msg);
  assert_true(q.cbvp_pct != p.cbvp_pct && fabs(q.cbvp_pct - p.cbvp_pct) < 0.2);
  free(t);
  /* validation on read: missing key, unknown key, bad value, malformed */
  static const struct {
    const char *from, *to, *want;
  } M[] = {
      {"  \"nu\": 0.48999999999999999,\n", "", "\"nu\" is missing"},
      {"  \"nu\": 0.48999999999999999,\n", "  \"nu\": 0.49,\n  \"colour\": 1,\n",
       "unknown key \"colour\""},
      {"\"side\": \"right\"", "\"side\": \"up\"", "\"side\""},
      {"\"fidelity\": \"standard\"", "\"fidelity\": \"x\"", "\"fidelity\""},
      {"\"birads\": \"B\"", "\"birads\": \"D\"", "\"birads\""},
      {"\"fibro_frac\": 0.29999999999999999", "\"fibro_frac\": 1.5", "\"fibro_frac\""},
      {"\"until_h\": 2688", "\"until_h\": -1", "\"until_h\""},
      {"\"intact\": false", "\"intact\": 0", "\"intact\""},
      {"\"centre_mm\": [", "\"centre_mm\": [1, ", "\"centre_mm\""},
      {"\"breast_radius_mm\": 85.823999999999998", "\"breast_radius_mm\": 80",
       "breast_radius_mm"},
      {"\"cavity_volume_mm3\": ", "\"cavity_volume_mm3\": 1", "cavity_volume_mm3"},
      {"\"cbvp_pct\": ", "\"cbvp_pct\" ", "malformed JSON"},
  };
  for (size_t i = 0; i < sizeof M / sizeof M[0]; i++) {
    const char *at = strstr(a, M[i].from);
    if (!at) fail_msg("fixture text '%s' not in patient.json:\n%s", M[i].from, a);
    char *bad = malloc(na + 256);
    size_t pre = (size_t)(at - a);
    memcpy(bad, a, pre);
    strcpy(bad + pre, M[i].to);
    strcat(bad, at + strlen(M[i].from));
    char *hh = strstr(bad, ",\n  \"input_hash\""); /* hash off: test the value checks */
    if (hh) strcpy(hh, "\n}\n");
    assert_int_equal(bcs_write_text(path2, bad, &e), BCS_OK);
    int rc = bcs_patient_read_json(&q, path2, &e);
    if (rc != BCS_ESTATE) fail_msg("case %zu: rc %d, msg %s", i, rc, e.msg);
    if (!strstr(e.msg, M[i].want)) fail_msg("case %zu: '%s' does not name '%s'", i, e.msg, M[i].want);
    free(bad);
  }
  free(a);
  assert_int_not_equal(bcs_patient_read_json(&q, "/nonexistent/patient.json", &e), BCS_OK);
  /* writing checks the same invariants: an inconsistent patient is refused, no file left */
  char path3[4200];
  snprintf(path3, sizeof path3, "%s/p3.json", TMP);
  remove(path3);
  q = p;
  q.fibro_frac = 0.9; /* birads still B */
  assert_int_equal(bcs_patient_write_json(&q, path3, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "birads"));
  q = p;
  q.semi_axes_mm[1] *= 1.01; /* volume no longer matches */
  assert_int_equal(bcs_patient_write_json(&q, path3, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "cavity_volume_mm3"));
  q = p;
  q.until_h = 0;
  assert_int_equal(bcs_patient_write_json(&q, path3, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "until_h"));
  assert_false(bcs_exists(path3));
}

int main(void) {
  const char *bin = getenv("BCS_BINARY_DIR");
  snprintf(TMP, sizeof TMP, "%s/test_inputs_tmp", bin ? bin : ".");
  bcs_err e;
  if (bcs_mkdirs(TMP, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_reference_default),
      cmocka_unit_test(test_reference_left),
      cmocka_unit_test(test_quadrants),
      cmocka_unit_test(test_clock),
      cmocka_unit_test(test_cbvp_volume_radius),
      cmocka_unit_test(test_density),
      cmocka_unit_test(test_ellipsoid_max_distance),
      cmocka_unit_test(test_fit_search),
      cmocka_unit_test(test_no_fit_largest),
      cmocka_unit_test(test_distance_depth),
      cmocka_unit_test(test_bad_inputs),
      cmocka_unit_test(test_resolve_validates),
      cmocka_unit_test(test_commands),
      cmocka_unit_test(test_patient_file),
      cmocka_unit_test(test_patient_file_bad),
      cmocka_unit_test(test_params_inputs),
      cmocka_unit_test(test_patient_json_roundtrip),
      cmocka_unit_test(test_patient_json_time_order),
      cmocka_unit_test(test_patient_json_hash_and_validation),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
