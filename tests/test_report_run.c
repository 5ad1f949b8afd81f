/* test_report_run.c - the report stage on synthetic run folders (issue 5): a complete run
 * (report.json parses, its numbers match curves.csv, outputs are deterministic and
 * self-contained), and incomplete folders (missing files, truncated curves, partial solver
 * status, corrupt HDF5), which give a clear error or a report marked partial - never a
 * crash.  The complete folder is left in BCS_BINARY_DIR/tests/report_synth_run for the
 * headless-Chromium check (report_html_check.sh). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <json-c/json.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_report.h"
#include "test_report_util.h"

static char g_root[1024];

static void path_in(char *out, size_t n, const char *dir, const char *name) {
  if (snprintf(out, n, "%s/%s", dir, name) >= (int)n) fail_msg("path too long: %s/%s", dir, name);
}

static json_object *load_json(const char *dir, const char *name) {
  char p[4096];
  path_in(p, sizeof p, dir, name);
  json_object *o = json_object_from_file(p);
  assert_non_null(o);
  return o;
}

static json_object *get(json_object *o, const char *path) {
  /* dotted path "a.b.c" */
  char buf[256];
  snprintf(buf, sizeof buf, "%s", path);
  for (char *k = strtok(buf, "."); k; k = strtok(NULL, ".")) {
    json_object *v;
    if (!o || !json_object_object_get_ex(o, k, &v)) return NULL;
    o = v;
  }
  return o;
}

static double getd(json_object *o, const char *path) {
  json_object *v = get(o, path);
  assert_non_null(v);
  return json_object_get_double(v);
}

static char *slurp(const char *dir, const char *name, size_t *len) {
  char p[4096];
  path_in(p, sizeof p, dir, name);
  char *t = NULL;
  bcs_err e;
  if (bcs_read_text(p, &t, len, &e)) return NULL;
  return t;
}

/* the curves.csv values recomputed by the test (independent of the report's reader) */
static int read_curve(const char *dir, double *t, double *vf, double *rho, int max) {
  char p[4096];
  path_in(p, sizeof p, dir, "curves.csv");
  FILE *f = fopen(p, "r");
  assert_non_null(f);
  char line[1024];
  int n = 0;
  assert_non_null(fgets(line, sizeof line, f)); /* header */
  while (n < max && fgets(line, sizeof line, f)) {
    double a, b, c, d, r;
    if (sscanf(line, "%lf,%lf,%lf,%lf,%lf", &a, &b, &c, &d, &r) == 5) t[n] = a, vf[n] = c, rho[n] = r, n++;
  }
  fclose(f);
  return n;
}

static void test_complete_run(void **st) {
  (void)st;
  char dir[4096];
  if (snprintf(dir, sizeof dir, "%s/report_synth_run", g_root) >= (int)sizeof dir) fail();
  assert_int_equal(syn_run_folder(dir, 12, 2688), 0);
  /* a resolved parameter set with one override and one warning (the model section; the folder
   * is also the one report_html_check.sh renders) */
  {
    const char *on[1] = {"t_rho"}, *oo[1] = {"--set"}, *w[1] = {"t_rho = 6e-07 is outside the published calibration "
                                                               "range [9.08244e-08, 5.44947e-07] MPa mm^3/cell"};
    const double ov[1] = {6e-7};
    assert_int_equal(syn_write_params(dir, "harbin2023", "harbin2023", 1, on, ov, oo, 1, w), 0);
  }
  bcs_err e;
  bcs_err_clear(&e);
  bcs_report_summary s;
  int rc = bcs_report_run_summary(dir, &s, &e);
  if (rc) print_error("report: %s\n", e.msg);
  assert_int_equal(rc, 0);
  assert_int_equal(s.partial, 0);
  json_object *j = load_json(dir, "report.json");
  assert_false(json_object_get_boolean(get(j, "partial")));
  /* numbers match curves.csv: minimum, its time, weekly values (linear interpolation) */
  static double t[4096], vf[4096], rho[4096];
  int n = read_curve(dir, t, vf, rho, 4096);
  assert_true(n > 100);
  int imin = 0;
  for (int i = 1; i < n; i++)
    if (vf[i] < vf[imin]) imin = i;
  assert_true(fabs(getd(j, "cavity.volume_fraction_min") - vf[imin]) < 1e-9);
  assert_true(fabs(getd(j, "cavity.volume_fraction_min_time_h") - t[imin]) < 1e-9);
  json_object *arr = get(j, "cavity.volume_fraction");
  assert_int_equal((int)json_object_array_length(arr), n);
  for (int i = 0; i < n; i++) assert_true(fabs(json_object_get_double(json_object_array_get_idx(arr, (size_t)i)) - vf[i]) < 1e-9 * fabs(vf[i]) + 1e-12);
  json_object *wk = get(j, "cavity.at_weeks");
  assert_int_equal((int)json_object_array_length(wk), 5);
  for (int k = 0; k < 5; k++) {
    json_object *w = json_object_array_get_idx(wk, (size_t)k);
    double tq = getd(w, "time_h"), v = NAN, r = NAN;
    for (int i = 1; i < n; i++)
      if (t[i - 1] <= tq && tq <= t[i]) {
        double a = (tq - t[i - 1]) / (t[i] - t[i - 1]);
        v = (1 - a) * vf[i - 1] + a * vf[i];
        r = (1 - a) * rho[i - 1] + a * rho[i];
        break;
      }
    assert_true(fabs(getd(w, "volume_fraction") - v) < 1e-9);
    assert_true(fabs(getd(w, "rho_centre_cells_per_mm3") - r) < 1e-6 * r);
    /* and the synthetic history itself (the rows are written with 10 digits) */
    assert_true(fabs(getd(w, "volume_fraction") - syn_vf(tq)) < 2e-3);
  }
  /* surface metrics: the synthetic dent of 4 mm (1 - exp(-t/300)) above the cavity */
  double d4 = getd(j, "surface.week4.max_inward_displacement_mm");
  double dl = getd(j, "surface.last.max_inward_displacement_mm");
  print_message("dent depth 4 weeks %.3f mm, 16 weeks %.3f mm\n", d4, dl);
  /* the mesh node nearest the dent centre is within h ~ 14 mm of it, so depth within
   * [exp(-14^2/(2*18^2)) = 0.74, 1.0] of the analytic amplitude */
  double a4 = 4 * (1 - exp(-672 / 300.0)), al = 4 * (1 - exp(-2688 / 300.0));
  assert_true(d4 <= a4 * 1.02 && d4 > 0.7 * a4);
  assert_true(dl <= al * 1.02 && dl > 0.7 * al);
  assert_string_equal(json_object_get_string(get(j, "surface.last.max_inward_location.quadrant")), "UOQ");
  assert_true(fabs(getd(j, "surface.last.time_h") - 2688) < 1e-9);
  assert_true(fabs(getd(j, "surface.week4.time_h") - 672) < 1e-9);
  /* risk: CBVP 8.7 % in the UOQ (limit 18-19 %) is low; the dent of ~3-4 mm is moderate */
  assert_string_equal(json_object_get_string(get(j, "risk.criteria.cbvp")), "low");
  assert_string_equal(json_object_get_string(get(j, "risk.criteria.dent_depth")), "moderate");
  assert_string_equal(json_object_get_string(get(j, "risk.category")), "moderate");
  assert_true(json_object_array_length(get(j, "risk.thresholds")) >= 3);
  assert_non_null(strstr(json_object_get_string(get(j, "risk.disclaimer")), "model estimate"));
  /* model and calibration targets: the rows at 168, 384, 672 h are used as they are */
  assert_string_equal(json_object_get_string(get(j, "model.name")), "harbin2023");
  assert_string_equal(json_object_get_string(get(j, "risk.model_basis")), "calibrated set with overrides");
  json_object *ta = get(j, "cavity.calibration_targets");
  assert_int_equal((int)json_object_array_length(ta), 3);
  for (int k = 0; k < 3; k++) {
    json_object *w = json_object_array_get_idx(ta, (size_t)k);
    double tq = getd(w, "time_h"), v = NAN;
    for (int i = 0; i < n; i++)
      if (t[i] == tq) v = vf[i];
    assert_true(json_object_get_boolean(get(w, "from_row_at_time")));
    assert_true(fabs(getd(w, "predicted") - v) < 1e-12);
    assert_true(fabs(getd(w, "difference") - (v - getd(w, "target"))) < 1e-12);
  }
  json_object_put(j);
  /* metrics.csv has the same numbers */
  size_t len;
  char *csv = slurp(dir, "metrics.csv", &len);
  assert_non_null(csv);
  char want[128];
  snprintf(want, sizeof want, "cavity_volume_fraction_min,%.10g,1\n", vf[imin]);
  assert_non_null(strstr(csv, want));
  /* HTML: self-contained (data: images only, no external references), every figure */
  char *html = slurp(dir, "report.html", &len);
  assert_non_null(html);
  assert_null(strstr(html, "http://"));
  assert_null(strstr(html, "https://"));
  assert_null(strstr(html, "src=\"figures"));
  assert_non_null(strstr(html, "model: harbin2023"));
  assert_non_null(strstr(html, "t_rho overridden to 6e-07 MPa mm^3/cell (--set)"));
  assert_non_null(strstr(html, "id=\"targets\""));
  assert_non_null(strstr(html, "id=\"histology\""));
  assert_non_null(strstr(html, "id=\"sources\""));
  int nimg = 0;
  for (const char *p = html; (p = strstr(p, "src=\"data:image/png;base64,")); p++) nimg++;
  assert_int_equal(nimg, 6);
  const char *figs[6] = {"contraction.png", "cavity_rho.png", "cavity_phi.png", "skin_frontal.png", "skin_lateral.png",
                         "section_jp.png"};
  for (int i = 0; i < 6; i++) {
    char p[4200];
    snprintf(p, sizeof p, "%s/figures/%s", dir, figs[i]);
    struct stat sb;
    assert_int_equal(stat(p, &sb), 0);
    assert_true(sb.st_size > 5000);
  }
  /* deterministic: a second run gives byte-identical outputs */
  char *j1 = slurp(dir, "report.json", &len);
  assert_int_equal(bcs_report_run(dir, &e), 0);
  char *j2 = slurp(dir, "report.json", &len), *html2 = slurp(dir, "report.html", &len);
  assert_string_equal(j1, j2);
  assert_true(strcmp(html, html2) == 0);
  free(csv), free(html), free(html2), free(j1), free(j2);
}

/* run the report in a child process so that a crash fails the test instead of killing it */
static int report_in_child(const char *dir, int *partial, char *msg, size_t nmsg) {
  int pfd[2];
  assert_int_equal(pipe(pfd), 0);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    close(pfd[0]);
    bcs_err e;
    bcs_err_clear(&e);
    bcs_report_summary s;
    int rc = bcs_report_run_summary(dir, &s, &e);
    char out[3000];
    int k = snprintf(out, sizeof out, "%d|%s", rc ? 0 : s.partial, rc ? e.msg : s.reasons);
    if (write(pfd[1], out, (size_t)k) < 0) _exit(99);
    _exit(rc);
  }
  close(pfd[1]);
  char buf[3000] = {0};
  ssize_t got = 0, r;
  while ((r = read(pfd[0], buf + got, sizeof buf - 1 - (size_t)got)) > 0) got += r;
  close(pfd[0]);
  int status;
  waitpid(pid, &status, 0);
  assert_true(WIFEXITED(status)); /* no crash */
  *partial = buf[0] == '1';
  snprintf(msg, nmsg, "%s", buf[0] ? buf + 2 : "");
  return WEXITSTATUS(status);
}

static void fresh(char *dir, size_t n, const char *name, double until) {
  if (snprintf(dir, n, "%s/report_%s", g_root, name) >= (int)n) fail_msg("path too long");
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  assert_int_equal(system(cmd), 0);
  assert_int_equal(syn_run_folder(dir, 6, until), 0);
}

static void rm(const char *dir, const char *name) {
  char p[4096];
  path_in(p, sizeof p, dir, name);
  remove(p);
}

static void test_partial_folders(void **st) {
  (void)st;
  char dir[4096], msg[3000];
  int partial;
  /* 1. missing fields.h5: report with cavity history only, marked partial */
  fresh(dir, sizeof dir, "nofields", 2688);
  rm(dir, "fields.h5");
  assert_int_equal(report_in_child(dir, &partial, msg, sizeof msg), 0);
  assert_true(partial);
  assert_non_null(strstr(msg, "fields.h5 is missing"));
  json_object *j = load_json(dir, "report.json");
  assert_true(json_object_get_boolean(get(j, "partial")));
  assert_null(get(j, "surface.last"));
  assert_non_null(get(j, "cavity.volume_fraction_min"));
  json_object_put(j);
  size_t len;
  char *html = slurp(dir, "report.html", &len);
  assert_non_null(strstr(html, "Partial report"));
  free(html);
  /* 2. unfinished run: solve.json partial, curves.csv with a cut last line, until 500 h */
  fresh(dir, sizeof dir, "unfinished", 500);
  assert_int_equal(syn_write_curves(dir, 500, 1), 0);
  assert_int_equal(syn_write_solve(dir, "partial", 500, 2688), 0);
  assert_int_equal(report_in_child(dir, &partial, msg, sizeof msg), 0);
  assert_true(partial);
  assert_non_null(strstr(msg, "status \"partial\""));
  assert_non_null(strstr(msg, "incomplete line"));
  j = load_json(dir, "report.json");
  /* weeks 1 and 2 reached, 4 not: no week-4 surface metrics, last time 500 h */
  assert_int_equal((int)json_object_array_length(get(j, "cavity.at_weeks")), 2);
  assert_null(get(j, "surface.week4"));
  assert_true(fabs(getd(j, "surface.last.time_h") - 500) < 1e-9);
  assert_true(fabs(getd(j, "cavity.last_time_h") - 500) < 1e-9); /* the cut row is ignored */
  json_object_put(j);
  /* 3. corrupt fields.h5 (garbage bytes) and no solve.json */
  fresh(dir, sizeof dir, "corrupt", 2688);
  assert_int_equal(syn_write_text(dir, "fields.h5", "this is not HDF5\n"), 0);
  rm(dir, "solve.json");
  assert_int_equal(report_in_child(dir, &partial, msg, sizeof msg), 0);
  assert_true(partial);
  assert_non_null(strstr(msg, "not a readable HDF5"));
  assert_non_null(strstr(msg, "solve.json is missing"));
  /* 4. fields from another mesh (node count mismatch) */
  fresh(dir, sizeof dir, "mismatch", 2688);
  {
    char other[4200];
    snprintf(other, sizeof other, "%s/other", dir);
    assert_int_equal(syn_run_folder(other, 4, 2688), 0);
    char cmd[8600];
    snprintf(cmd, sizeof cmd, "cp '%s/fields.h5' '%s/fields.h5'", other, dir);
    assert_int_equal(system(cmd), 0);
  }
  assert_int_equal(report_in_child(dir, &partial, msg, sizeof msg), 0);
  assert_true(partial);
  assert_non_null(strstr(msg, "different runs"));
  /* 5. missing mesh.h5 and missing curves.csv: nothing to report -> clear error */
  fresh(dir, sizeof dir, "nothing", 2688);
  rm(dir, "mesh.h5");
  rm(dir, "curves.csv");
  int rc = report_in_child(dir, &partial, msg, sizeof msg);
  assert_int_equal(rc, BCS_ESTATE);
  assert_non_null(strstr(msg, "nothing to report"));
  /* 6. no patient.json: clear error naming the file */
  fresh(dir, sizeof dir, "nopatient", 2688);
  rm(dir, "patient.json");
  rc = report_in_child(dir, &partial, msg, sizeof msg);
  assert_int_equal(rc, BCS_ESTATE);
  assert_non_null(strstr(msg, "patient.json"));
  /* 7. malformed patient.json */
  fresh(dir, sizeof dir, "badpatient", 2688);
  assert_int_equal(syn_write_text(dir, "patient.json", "{\"cbvp_pct\": 8.7, "), 0);
  rc = report_in_child(dir, &partial, msg, sizeof msg);
  assert_int_equal(rc, BCS_ESTATE);
  assert_non_null(strstr(msg, "not a valid JSON"));
  /* 8. a folder that does not exist */
  if (snprintf(dir, sizeof dir, "%s/report_does_not_exist", g_root) >= (int)sizeof dir) fail();
  rc = report_in_child(dir, &partial, msg, sizeof msg);
  assert_int_equal(rc, BCS_ESTATE);
  /* 9. the driver: `bcsplan report DIR` on the partial folder exits 0 (report written) */
  const char *bin = getenv("BCSPLAN");
  if (bin && access(bin, X_OK) == 0) {
    fresh(dir, sizeof dir, "driver", 500);
    assert_int_equal(syn_write_solve(dir, "partial", 500, 2688), 0);
    char cmd[8400];
    snprintf(cmd, sizeof cmd, "'%s' report '%s' > '%s/driver.log' 2>&1", bin, dir, dir);
    int s = system(cmd);
    assert_true(WIFEXITED(s));
    print_message("bcsplan report on a partial folder: exit %d\n", WEXITSTATUS(s));
    assert_int_equal(WEXITSTATUS(s), 0);
    /* and on the complete synthetic folder: the library build has the CGAL distances; the
     * deformed point of deepest dent lies about the dent depth from the intact skin, so
     * Hausdorff >= 0.9 x depth (it is 3.97 vs 3.97 mm here), and RMS <= Hausdorff */
    fresh(dir, sizeof dir, "driver_complete", 2688);
    snprintf(cmd, sizeof cmd, "'%s' report '%s' > '%s/driver.log' 2>&1", bin, dir, dir);
    s = system(cmd);
    assert_true(WIFEXITED(s));
    assert_int_equal(WEXITSTATUS(s), 0);
    json_object *jd = load_json(dir, "report.json");
    json_object *hd = get(jd, "surface.last.surface_hausdorff_distance_mm");
    assert_non_null(hd);
    double h = json_object_get_double(hd), r = getd(jd, "surface.last.surface_rms_distance_mm");
    double depth = getd(jd, "surface.last.max_inward_displacement_mm");
    print_message("bcsplan report: Hausdorff %.3f mm, RMS %.3f mm, dent depth %.3f mm\n", h, r, depth);
    assert_true(h >= 0.9 * depth && h <= 1.5 * depth);
    assert_true(r > 0 && r <= h);
    json_object_put(jd);
  } else {
    print_message("BCSPLAN not built: driver checks skipped\n");
  }
}

/* tet10 / tri6 run folder: the same synthetic dent measured on the quadratic mesh (skin
 * split into 4 triangles per tri6, tet10 volumes from 8 sub-tets): complete report, depth
 * within the same bounds as on tet4, and close to the tet4 value of the same mesh (the
 * extra edge nodes sample the Gaussian more finely: depth can only be closer to 4 mm) */
static void test_quadratic_run(void **st) {
  (void)st;
  char d1[2048], d2[2048];
  if (snprintf(d1, sizeof d1, "%s/report_p1", g_root) >= (int)sizeof d1) fail();
  if (snprintf(d2, sizeof d2, "%s/report_p2", g_root) >= (int)sizeof d2) fail();
  assert_int_equal(syn_run_folder_order(d1, 6, 1, 2688), 0);
  assert_int_equal(syn_run_folder_order(d2, 6, 2, 2688), 0);
  bcs_err e;
  assert_int_equal(bcs_report_run(d1, &e), 0);
  int rc = bcs_report_run(d2, &e);
  if (rc) print_error("%s\n", e.msg);
  assert_int_equal(rc, 0);
  json_object *j1 = load_json(d1, "report.json"), *j2 = load_json(d2, "report.json");
  assert_false(json_object_get_boolean(get(j2, "partial")));
  assert_int_equal(json_object_get_int(get(j2, "run.mesh_order")), 2);
  double a = 4 * (1 - exp(-2688 / 300.0));
  double p1 = getd(j1, "surface.last.max_inward_displacement_mm"), p2 = getd(j2, "surface.last.max_inward_displacement_mm");
  print_message("dent depth tet4 %.3f mm, tet10 %.3f mm (amplitude %.3f)\n", p1, p2, a);
  assert_true(p2 >= p1 - 1e-9 && p2 <= 1.02 * a);
  /* the same uniform pre-stress contraction: breast volume change vs intact equal within
   * the dent-volume difference of the two discretisations */
  double v1 = getd(j1, "surface.last.breast_volume_change_pct"), v2 = getd(j2, "surface.last.breast_volume_change_pct");
  assert_true(v1 < 0 && v2 < 0 && fabs(v1 - v2) < 0.5 * fabs(v1));
  json_object_put(j1);
  json_object_put(j2);
}

int main(void) {
  const char *b = getenv("BCS_BINARY_DIR");
  snprintf(g_root, sizeof g_root, "%s/tests", b ? b : ".");
  bcs_err e;
  if (bcs_mkdirs(g_root, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_complete_run), cmocka_unit_test(test_partial_folders),
                                     cmocka_unit_test(test_quadratic_run)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
