/* test_report_frame.c - the report's surface metrics on an imported breast do not depend on
 * the frame the file is given in (issue 13): the project's own coarse mesh, exported as
 * COMSOL text (`mesh --export-mphtxt`, read back bitwise), and the same mesh moved rigidly
 * (the chest wall tilted: rotated by the smallest rotation taking +z to n = (0, -0.5, 0.866)
 * (30 degrees about x), then translated by (120, -40, 300) mm), each through `plan --mesh
 * ... --until 24`.  The report expresses an imported breast in its chest-wall frame (found
 * from the skin's rim: report/bcs_report.h bcs_chest_frame), so every surface metric - nipple
 * displacement components, deepest dent and its clock position, quadrant and distances,
 * dented areas and volume, lower-contour shift, projected (frontal) areas, breast volume
 * change - and V/V0 must agree between the two runs.  The meshes are the same up to the
 * rounding of the moved coordinates (17 digits) and the solver's tolerances, so agreement is
 * required to 1e-6 relative (1e-6 mm, 1e-6 h absolute for values near zero); the projected
 * areas are rasterised on a 0.1 mm pixel lattice anchored at multiples of 0.1 mm, which the
 * frame's origin (a centroid, not a lattice point) shifts: their difference may move by about
 * one pixel row along the ~500 mm outline, 0.5 cm^2.  The report.json "chest_frame" of the
 * moved run is checked against the motion (origin = the translation to 1e-6 mm, normal = n
 * to 1e-9), and patient.json's cavity clock, distance, height and depth (also in that frame)
 * agree to 1e-6. */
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
#include "bcs_patient.h"
#include "test_run_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static int setup(void **st) {
  (void)st;
  return tmp_setup("bcs_report_frame");
}

static int teardown(void **st) {
  (void)st;
  return tmp_teardown();
}

/* Copy an .mphtxt with every vertex x moved to Q x + t (the block after "# Mesh vertex
 * coordinates", as many lines as "# number of mesh vertices"). */
static void move_mphtxt(const char *in, const char *out, const double Q[9], const double t[3]) {
  char *text = slurp(in);
  assert_non_null(text);
  FILE *f = fopen(out, "w");
  assert_non_null(f);
  long nv = -1, left = 0, moved = 0;
  for (char *line = text; *line;) {
    char *eol = strchr(line, '\n');
    size_t len = eol ? (size_t)(eol - line) : strlen(line);
    char buf[512];
    snprintf(buf, sizeof buf, "%.*s", (int)(len < sizeof buf ? len : sizeof buf - 1), line);
    if (left > 0) {
      double x[3];
      assert_int_equal(sscanf(buf, "%lf %lf %lf", &x[0], &x[1], &x[2]), 3);
      double y[3];
      for (int r = 0; r < 3; r++) y[r] = Q[3 * r] * x[0] + Q[3 * r + 1] * x[1] + Q[3 * r + 2] * x[2] + t[r];
      fprintf(f, "%.17g %.17g %.17g\n", y[0], y[1], y[2]);
      left--, moved++;
    } else {
      fprintf(f, "%s\n", buf);
      if (strstr(buf, "# number of mesh vertices") && nv < 0) nv = strtol(buf, NULL, 10);
      if (strstr(buf, "# Mesh vertex coordinates")) left = nv;
    }
    if (!eol) break;
    line = eol + 1;
  }
  fclose(f);
  free(text);
  assert_true(nv > 0);
  assert_int_equal(moved, nv);
}

/* value of key in metrics.csv text; NAN if absent or empty */
static double metric(const char *text, const char *key, int *found) {
  size_t kl = strlen(key);
  for (const char *l = text; l && *l;) {
    if (!strncmp(l, key, kl) && l[kl] == ',') {
      char *end;
      double v = strtod(l + kl + 1, &end);
      if (found) *found = end != l + kl + 1;
      return end != l + kl + 1 ? v : NAN;
    }
    l = strchr(l, '\n');
    if (l) l++;
  }
  if (found) *found = 0;
  return NAN;
}

static void test_rigid_motion(void **st) {
  (void)st;
  char gen[4200], base[4200], moved[4200], ra[4200], rb[4200], path[9000];
  snprintf(gen, sizeof gen, "%s/gen", TMP);
  snprintf(base, sizeof base, "%s/base.mphtxt", TMP);
  snprintf(moved, sizeof moved, "%s/moved.mphtxt", TMP);
  snprintf(ra, sizeof ra, "%s/run_base", TMP);
  snprintf(rb, sizeof rb, "%s/run_moved", TMP);
  const char *g[] = {"mesh", "--fidelity", "coarse", "--export-mphtxt", base, "--out", gen, NULL};
  if (run(g)) fail_msg("mesh: %s", ERR);
  /* the smallest rotation e_z -> n = (0, -sin 30, cos 30): 30 degrees about +x */
  const double c = cos(M_PI / 6), s = sin(M_PI / 6);
  const double Q[9] = {1, 0, 0, 0, c, -s, 0, s, c}, t[3] = {120, -40, 300};
  move_mphtxt(base, moved, Q, t);
  const char *a[] = {"plan", "--mesh", base, "--fidelity", "coarse", "--until", "24", "--out", ra, NULL};
  if (run(a)) fail_msg("plan (base): %s", ERR);
  const char *b[] = {"plan", "--mesh", moved, "--fidelity", "coarse", "--until", "24", "--out", rb, NULL};
  if (run(b)) fail_msg("plan (moved): %s", ERR);
  char *ma = slurp(bcs_path(path, sizeof path, ra, "metrics.csv"));
  char *mb = slurp(bcs_path(path, sizeof path, rb, "metrics.csv"));
  assert_non_null(ma);
  assert_non_null(mb);
  static const char *keys[] = {
      "cavity_volume_fraction_min", "nipple_displacement_x_last", "nipple_displacement_y_last",
      "nipple_displacement_z_last", "nipple_displacement_magnitude_last",
      "max_inward_displacement_last", "max_inward_clock_last",
      "max_inward_distance_from_nipple_last", "skin_area_inward_gt_1mm_last",
      "skin_area_inward_gt_2mm_last", "dent_volume_last", "breast_volume_change_last",
      "surface_rms_distance_last", "surface_hausdorff_distance_last",
      "frontal_nipple_shift_horizontal_last", "frontal_nipple_shift_vertical_last",
      "frontal_lower_contour_level_shift_last", "frontal_projected_area_difference_last"};
  int ncmp = 0;
  for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
    int fa = 0, fb = 0;
    double va = metric(ma, keys[i], &fa), vb = metric(mb, keys[i], &fb);
    if (!fa && !fb) {
      printf("%-40s (not in metrics.csv)\n", keys[i]);
      continue;
    }
    if (fa != fb) fail_msg("%s: in one run only", keys[i]);
    int area = strstr(keys[i], "projected_area") != NULL;
    /* (a projected-area difference is a difference of two rasterised areas: its tolerance is
     * 0.5 % of the frontal area, ~ one pixel row of 0.1 mm along a 500 mm outline) */
    double tol = area ? 0.1 * 500 / 100.0 : 1e-6 * fmax(fabs(va), 1.0); /* cm^2 */
    printf("%-40s base %.9g  moved %.9g\n", keys[i], va, vb);
    if (!(fabs(va - vb) <= tol)) fail_msg("%s: base %.12g, moved %.12g", keys[i], va, vb);
    ncmp++;
  }
  assert_true(ncmp >= 15);
  /* the frame found for the moved mesh: origin = t, normal = Q e_z */
  char *rj = slurp(bcs_path(path, sizeof path, rb, "report.json"));
  assert_non_null(rj);
  const char *fr = strstr(rj, "\"chest_frame\"");
  assert_non_null(fr);
  double o[3], n[3];
  const char *po = strstr(fr, "\"origin_mm\""), *pn = strstr(fr, "\"normal\"");
  assert_non_null(po);
  assert_non_null(pn);
  assert_int_equal(sscanf(strchr(po, '[') + 1, "%lf , %lf , %lf", &o[0], &o[1], &o[2]), 3);
  assert_int_equal(sscanf(strchr(pn, '[') + 1, "%lf , %lf , %lf", &n[0], &n[1], &n[2]), 3);
  printf("chest frame of the moved mesh: origin (%.9f, %.9f, %.9f), normal (%.12f, %.12f, %.12f)\n",
         o[0], o[1], o[2], n[0], n[1], n[2]);
  for (int r = 0; r < 3; r++) {
    assert_true(fabs(o[r] - t[r]) < 1e-6);
    assert_true(fabs(n[r] - Q[3 * r + 2]) < 1e-9);
  }
  free(rj);
  free(ma);
  free(mb);
  /* patient.json: the cavity's clock, distance from the nipple axis, height and depth are
   * given in the chest-wall frame too (centre_mm in the file's coordinates: moved) */
  bcs_patient pa, pb;
  bcs_err e;
  assert_int_equal(bcs_patient_read_json(&pa, bcs_path(path, sizeof path, ra, "patient.json"), &e), BCS_OK);
  assert_int_equal(bcs_patient_read_json(&pb, bcs_path(path, sizeof path, rb, "patient.json"), &e), BCS_OK);
  printf("patient.json: clock %.6f / %.6f h, distance %.6f / %.6f mm, height %.6f / %.6f mm\n",
         pa.clock_h, pb.clock_h, pa.distance_mm, pb.distance_mm, pa.height_mm, pb.height_mm);
  assert_true(fabs(pa.clock_h - pb.clock_h) < 1e-6);
  assert_true(fabs(pa.distance_mm - pb.distance_mm) < 1e-6);
  assert_true(fabs(pa.height_mm - pb.height_mm) < 1e-6);
  assert_true(fabs(pa.depth_mm - pb.depth_mm) < 1e-6);
  assert_true(fabs(pb.centre_mm[2] - pa.centre_mm[2]) > 100); /* really moved */
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_rigid_motion)};
  return cmocka_run_group_tests(tests, setup, teardown);
}
