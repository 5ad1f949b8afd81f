/* test_report_model.c - what the report says about the model behind a run (issue 8): the
 * parameter set of params.json (absent, calibrated, with overrides and warnings, uncalibrated,
 * unreadable) and the risk summary's basis; V/V0 at the calibration target times taken from
 * the curves.csv rows at those times; centre rho and phi against the porcine histology (within
 * 1 SD: both outcomes); the centre-rho peak against the published model's, read from
 * data/published_model_values.csv (a changed value is followed; with the file absent or
 * malformed the report warns and omits the comparison); data files cited by file name; and no absolute
 * path of the run folder or the data folder anywhere in report.json, report.html or
 * metrics.csv. */
#define _XOPEN_SOURCE 700 /* realpath */
#include <ctype.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <json-c/json.h>
#include <unistd.h>

#include "report_internal.h"
#include "test_report_util.h"

static char g_root[2048];

static json_object *get(json_object *o, const char *path) {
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
static const char *gets_(json_object *o, const char *path) {
  json_object *v = get(o, path);
  assert_non_null(v);
  return json_object_get_string(v);
}

static char *slurp(const char *dir, const char *name) {
  char p[4200];
  snprintf(p, sizeof p, "%s/%s", dir, name);
  char *t = NULL;
  size_t len;
  bcs_err e;
  if (bcs_read_text(p, &t, &len, &e)) fail_msg("cannot read %s", p);
  return t;
}

static json_object *load_json(const char *dir) {
  char p[4200];
  snprintf(p, sizeof p, "%s/report.json", dir);
  json_object *o = json_object_from_file(p);
  assert_non_null(o);
  return o;
}

static void sh(const char *fmt, ...) {
  char cmd[8192];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(cmd, sizeof cmd, fmt, ap);
  va_end(ap);
  assert_int_equal(system(cmd), 0);
}

/* a light run folder: patient.json, solve.json and curves.csv only (the report is partial: no
 * mesh, no fields; the cavity part is complete) */
static void light_folder(char *dir, size_t n, const char *name, double until) {
  if (snprintf(dir, n, "%s/report_model_%s", g_root, name) >= (int)n) fail();
  sh("rm -rf '%s' && mkdir -p '%s'", dir, dir);
  assert_int_equal(syn_write_patient(dir, SYN_R), 0);
  assert_int_equal(syn_write_curves(dir, until, 0), 0);
  assert_int_equal(syn_write_solve(dir, "complete", until, until), 0);
}

static void run_report(const char *dir) {
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_report_run(dir, &e);
  if (rc) print_error("report: %s\n", e.msg);
  assert_int_equal(rc, 0);
}

/* ---------------------------------------------------------------- the model section */
static void test_model_absent(void **st) {
  (void)st;
  char dir[4096];
  light_folder(dir, sizeof dir, "absent", 700);
  run_report(dir);
  json_object *j = load_json(dir);
  assert_false(json_object_get_boolean(get(j, "model.known")));
  assert_string_equal(gets_(j, "model.summary"), "parameter set: unknown (run folder predates parameter sets)");
  assert_string_equal(gets_(j, "model.basis"), "uncalibrated");
  assert_int_equal((int)json_object_array_length(get(j, "model.overrides")), 0);
  assert_string_equal(gets_(j, "risk.model_basis"), "uncalibrated");
  assert_non_null(strstr(gets_(j, "risk.basis"), "prediction from an uncalibrated parameter set"));
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "parameter set: unknown (run folder predates parameter sets)"));
  assert_non_null(strstr(html, "prediction from an uncalibrated parameter set"));
  free(html);
  char *csv = slurp(dir, "metrics.csv");
  assert_non_null(strstr(csv, "model_calibrated,0,bool\n"));
  assert_non_null(strstr(csv, "risk_model_basis,uncalibrated,\n"));
  free(csv);
}

static void test_model_calibrated(void **st) {
  (void)st;
  char dir[4096];
  light_folder(dir, sizeof dir, "calibrated", 700);
  assert_int_equal(syn_write_params(dir, "harbin2023", "harbin2023", 0, NULL, NULL, NULL, 0, NULL), 0);
  run_report(dir);
  json_object *j = load_json(dir);
  assert_true(json_object_get_boolean(get(j, "model.known")));
  assert_string_equal(gets_(j, "model.name"), "harbin2023");
  assert_string_equal(gets_(j, "model.base"), "harbin2023");
  assert_string_equal(gets_(j, "model.hash"), "0123456789abcdef");
  assert_true(json_object_get_boolean(get(j, "model.calibrated")));
  assert_string_equal(gets_(j, "model.basis"), "calibrated");
  assert_int_equal((int)json_object_array_length(get(j, "model.overrides")), 0);
  assert_int_equal((int)json_object_array_length(get(j, "model.warnings")), 0);
  assert_int_equal(json_object_get_int(get(j, "model.parameter_count")), 3);
  assert_string_equal(gets_(j, "risk.basis"), "prediction from the calibrated parameter set harbin2023");
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "model: harbin2023 (calibrated parameter set)"));
  assert_non_null(strstr(html, "No value overridden."));
  assert_null(strstr(html, "uncalibrated"));
  free(html);
}

static void test_model_overrides(void **st) {
  (void)st;
  char dir[4096];
  light_folder(dir, sizeof dir, "overrides", 700);
  /* a user file (given by an absolute path: only its name may appear) built on harbin2023,
   * with a value from --set and one from the patient file */
  const char *on[3] = {"t_rho", "tau_lp", "p_rho_c"}, *oo[3] = {"--set", "patient file", "/home/someone/sets/mine.json"};
  const double ov[3] = {3e-7, 0.004, 0.02};
  const char *w[1] = {"tau_lp = 0.004 is outside the published calibration range [0.00485, 0.2425]"};
  assert_int_equal(syn_write_params(dir, "mine.json", "harbin2023", 3, on, ov, oo, 1, w), 0);
  run_report(dir);
  json_object *j = load_json(dir);
  assert_string_equal(gets_(j, "model.name"), "mine.json");
  assert_string_equal(gets_(j, "model.base"), "harbin2023");
  assert_string_equal(gets_(j, "model.basis"), "calibrated set with overrides");
  json_object *a = get(j, "model.overrides");
  assert_int_equal((int)json_object_array_length(a), 3);
  json_object *o0 = json_object_array_get_idx(a, 0), *o2 = json_object_array_get_idx(a, 2);
  assert_string_equal(gets_(o0, "name"), "t_rho");
  assert_true(fabs(getd(o0, "value") - 3e-7) < 1e-20);
  assert_string_equal(gets_(o0, "unit"), "MPa mm^3/cell");
  assert_string_equal(gets_(o0, "origin"), "--set");
  assert_string_equal(gets_(o0, "text"), "t_rho overridden to 3e-07 MPa mm^3/cell (--set)");
  assert_string_equal(gets_(o2, "origin"), "mine.json");
  assert_int_equal((int)json_object_array_length(get(j, "model.warnings")), 1);
  assert_non_null(strstr(json_object_get_string(json_object_array_get_idx(get(j, "model.warnings"), 0)),
                         "outside the published calibration range"));
  assert_non_null(strstr(gets_(j, "risk.basis"), "calibrated parameter set harbin2023 with 3 overridden values "
                                                  "(t_rho, tau_lp, p_rho_c)"));
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "model: mine.json (calibrated set harbin2023 with 3 overridden values)"));
  assert_non_null(strstr(html, "<li>t_rho overridden to 3e-07 MPa mm^3/cell (--set)</li>"));
  assert_non_null(strstr(html, "<li>tau_lp overridden to 0.004 (patient file)</li>"));
  assert_non_null(strstr(html, "(mine.json)</li>"));
  assert_non_null(strstr(html, "Parameter warnings"));
  assert_null(strstr(html, "/home/someone"));
  free(html);
}

static void test_model_uncalibrated_and_unreadable(void **st) {
  (void)st;
  char dir[4096];
  light_folder(dir, sizeof dir, "code2023", 700);
  assert_int_equal(syn_write_params(dir, "cbm2023-code", "cbm2023-code", 0, NULL, NULL, NULL, 0, NULL), 0);
  run_report(dir);
  json_object *j = load_json(dir);
  assert_false(json_object_get_boolean(get(j, "model.calibrated")));
  assert_string_equal(gets_(j, "risk.model_basis"), "uncalibrated");
  assert_non_null(strstr(gets_(j, "risk.basis"), "prediction from an uncalibrated parameter set (cbm2023-code"));
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "model: cbm2023-code (based on cbm2023-code, not a calibrated parameter set)"));
  assert_non_null(strstr(html, "prediction from an uncalibrated parameter set"));
  free(html);
  /* a truncated params.json: unknown set, a warning, still a report */
  light_folder(dir, sizeof dir, "badparams", 700);
  assert_int_equal(syn_write_text(dir, "params.json", "{\"name\": \"harbin2023\", \"ba"), 0);
  run_report(dir);
  j = load_json(dir);
  assert_false(json_object_get_boolean(get(j, "model.known")));
  assert_non_null(strstr(gets_(j, "model.summary"), "parameter set: unknown (params.json is unreadable"));
  assert_non_null(strstr(gets_(j, "risk.basis"), "prediction from an uncalibrated parameter set"));
  assert_true(json_object_array_length(get(j, "warnings")) >= 1);
  json_object_put(j);
}

/* ---------------------------------------------------------------- calibration targets */
/* curves.csv with the given rows (time, V/V0, rho, phi); other columns constant */
static void write_rows(const char *dir, int n, const double *t, const double *vf, const double *rho, const double *phi) {
  char path[4096];
  snprintf(path, sizeof path, "%s/curves.csv", dir);
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fprintf(f, "time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,c_centre,phi_centre,"
             "jp_cavity_mean,newton_iterations,stagger_iterations\n");
  for (int i = 0; i < n; i++)
    fprintf(f, "%.17g,%.17g,%.17g,0.99,%.17g,1e-5,%.17g,0.9,3,2\n", t[i], i ? t[i] - t[i - 1] : 0, vf[i], rho[i], phi[i]);
  assert_int_equal(fclose(f), 0);
}

static void test_targets_table(void **st) {
  (void)st;
  /* unit: rows at 168 and 672 h, none at 384 h (interpolated, flagged), a far point at 1000 h */
  double t[6] = {0, 100, 168, 300, 672, 1000}, vf[6] = {0.99, 0.8, 0.6123, 0.3, 0.3377, 0.5};
  double z[6] = {0};
  rp_curves cv;
  memset(&cv, 0, sizeof cv);
  cv.n = 6;
  cv.v[RC_T] = t, cv.v[RC_VF] = vf, cv.v[RC_RHO] = z, cv.v[RC_PHI] = z;
  cv.have[RC_T] = cv.have[RC_VF] = cv.have[RC_RHO] = cv.have[RC_PHI] = 1;
  const double tt[4] = {0, 168, 384, 672}, tv[4] = {1.0, 0.6649, 0.2090, 0.3143};
  rp_target_row r[4];
  assert_int_equal(rp_targets_compare(&cv, tt, tv, 4, r), 3); /* t = 0 skipped */
  assert_true(r[0].exact && r[0].reached && r[0].predicted == 0.6123);
  assert_true(fabs(r[0].diff - (0.6123 - 0.6649)) < 1e-15);
  assert_false(r[1].exact);
  double a = (384.0 - 300) / (672 - 300);
  assert_true(fabs(r[1].predicted - ((1 - a) * 0.3 + a * 0.3377)) < 1e-15);
  assert_true(r[2].exact && r[2].predicted == 0.3377);
  cv.n = 4; /* the run ended at 300 h: 384 and 672 not reached */
  assert_int_equal(rp_targets_compare(&cv, tt, tv, 4, r), 3);
  assert_true(r[0].reached);
  assert_false(r[1].reached);
  assert_false(r[2].reached);
  assert_true(isnan(r[2].predicted) && isnan(r[2].diff));

  /* through the report: rows at exactly 168, 384, 672 h with values far from any
   * interpolation of their neighbours */
  char dir[4096];
  light_folder(dir, sizeof dir, "targets", 700);
  double T[9] = {0, 100, 167, 168, 169, 384, 500, 672, 700};
  double V[9] = {0.99, 0.9, 0.8, 0.7001, 0.8, 0.2222, 0.3, 0.3333, 0.35};
  double R[9] = {0, 10, 20, 30, 40, 50, 60, 70, 80}, P[9] = {0, 0.1, 0.1, 0.1, 0.1, 0.2, 0.3, 0.4, 0.5};
  write_rows(dir, 9, T, V, R, P);
  run_report(dir);
  json_object *j = load_json(dir);
  json_object *ta = get(j, "cavity.calibration_targets");
  assert_int_equal((int)json_object_array_length(ta), 3);
  const double want_t[3] = {168, 384, 672}, want_p[3] = {0.7001, 0.2222, 0.3333}, want_tg[3] = {0.6649, 0.2090, 0.3143};
  for (int k = 0; k < 3; k++) {
    json_object *w = json_object_array_get_idx(ta, (size_t)k);
    assert_true(getd(w, "time_h") == want_t[k]);
    assert_true(fabs(getd(w, "predicted") - want_p[k]) < 1e-12);
    assert_true(fabs(getd(w, "target") - want_tg[k]) < 1e-12);
    assert_true(fabs(getd(w, "difference") - (want_p[k] - want_tg[k])) < 1e-9);
    assert_true(json_object_get_boolean(get(w, "from_row_at_time")));
  }
  assert_string_equal(gets_(j, "cavity.calibration_targets_source"), "cavity_contraction_human.csv");
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "<tr><th>384 h (2.29 weeks)</th><td class=\"n\">0.2222</td><td class=\"n\">0.2090</td>"
                               "<td class=\"n\">+0.0132</td><td>curves.csv row at this time</td></tr>"));
  free(html);
  char *csv = slurp(dir, "metrics.csv");
  assert_non_null(strstr(csv, "cavity_volume_fraction_at_384h,0.2222,1\n"));
  assert_non_null(strstr(csv, "cavity_volume_fraction_target_384h,0.209,1\n"));
  free(csv);
}

/* ---------------------------------------------------------------- histology */
static void test_within_sd(void **st) {
  (void)st;
  assert_int_equal(rp_within_sd(377504, 377504, 94279), 1);
  assert_int_equal(rp_within_sd(377504 + 94279, 377504, 94279), 1); /* the boundary counts */
  assert_int_equal(rp_within_sd(377504 - 94279.5, 377504, 94279), 0);
  assert_int_equal(rp_within_sd(1.7, 1.35, 0.25), 0);
  assert_int_equal(rp_within_sd(0, 0, 0), 1);   /* SD 0: only the mean itself */
  assert_int_equal(rp_within_sd(1e-3, 0, 0), 0);
  assert_int_equal(rp_within_sd(NAN, 0, 1), -1);
  assert_int_equal(rp_within_sd(1, 0, -1), -1);
}

/* 1 week: rho 0 and phi 0 (within, SD 0); 4 weeks: rho within (mean + 0.5 SD), phi outside
 * (mean + 2 SD); 16 weeks: rho outside (mean - 1.5 SD), phi within (mean - 0.9 SD); the
 * centre-rho peak 4.4e5 at 800 h.  The first n rows (n = 7: to 2688 h). */
static const double pk_t[7] = {0, 168, 400, 672, 800, 2000, 2688};
static const double pk_v[7] = {0.99, 0.7, 0.2, 0.3, 0.32, 0.35, 0.36};
static const double pk_r[7] = {0, 0, 2e5, 377504 + 0.5 * 94279, 4.4e5, 3e5, 215893 - 1.5 * 45150};
static const double pk_p[7] = {0, 0, 0.5, 1.35 + 2 * 0.25, 1.6, 2.0, 2.33 - 0.9 * 0.35};
static void peak_folder(char *dir, size_t n, const char *name, int rows) {
  light_folder(dir, n, name, pk_t[rows - 1]);
  write_rows(dir, rows, pk_t, pk_v, pk_r, pk_p);
}

static void test_histology_table(void **st) {
  (void)st;
  char dir[4096];
  peak_folder(dir, sizeof dir, "histology", 7);
  run_report(dir);
  json_object *j = load_json(dir);
  json_object *h = get(j, "cavity.histology");
  assert_int_equal((int)json_object_array_length(h), 3);
  const int rho_in[3] = {1, 1, 0}, phi_in[3] = {1, 0, 1};
  const double ht[3] = {168, 672, 2688};
  for (int k = 0; k < 3; k++) {
    json_object *w = json_object_array_get_idx(h, (size_t)k);
    assert_true(getd(w, "time_h") == ht[k]);
    assert_true(json_object_get_boolean(get(w, "from_row_at_time")));
    assert_true(fabs(getd(w, "rho_centre_cells_per_mm3.predicted") - pk_r[k == 0 ? 1 : k == 1 ? 3 : 6]) < 1e-6);
    assert_int_equal(json_object_get_boolean(get(w, "rho_centre_cells_per_mm3.within_1sd")), rho_in[k]);
    assert_int_equal(json_object_get_boolean(get(w, "phi_centre.within_1sd")), phi_in[k]);
  }
  assert_true(getd(json_object_array_get_idx(h, 1), "rho_centre_cells_per_mm3.mean") == 377504);
  assert_true(getd(json_object_array_get_idx(h, 1), "rho_centre_cells_per_mm3.sd") == 94279);
  assert_true(getd(json_object_array_get_idx(h, 2), "phi_centre.mean") == 2.33);
  assert_true(getd(json_object_array_get_idx(h, 2), "phi_centre.sd") == 0.35);
  /* peak */
  assert_true(getd(j, "cavity.rho_centre_peak.value_cells_per_mm3") == 4.4e5);
  assert_true(getd(j, "cavity.rho_centre_peak.time_h") == 800);
  assert_false(json_object_get_boolean(get(j, "cavity.rho_centre_peak.still_rising_at_last_time")));
  assert_true(getd(j, "cavity.rho_centre_peak.reference_cells_per_mm3") == 3.95e5);
  assert_true(getd(j, "cavity.rho_centre_peak.reference_time_weeks") == 4.5);
  assert_true(getd(j, "cavity.rho_centre_peak.reference_time_h") == 756);
  assert_true(fabs(getd(j, "cavity.rho_centre_peak.ratio_to_reference") - 4.4e5 / 3.95e5) < 1e-9);
  assert_string_equal(gets_(j, "cavity.rho_centre_peak.reference_source"),
                      "Harbin et al., Comput Biol Med 2023 (published calibrated model)");
  assert_string_equal(gets_(j, "cavity.rho_centre_peak.reference_file"), "published_model_values.csv");
  assert_string_equal(gets_(j, "cavity.histology_source"), "porcine_histology.csv");
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "<tr><th>672 h (4 weeks)</th><td class=\"n\">4.246e+05</td><td class=\"n\">377504 +/- "
                               "94279</td><td>yes</td><td class=\"n\">1.8500</td><td class=\"n\">1.35 +/- 0.25</td>"
                               "<td>no</td></tr>"));
  assert_non_null(strstr(html, "<td>no</td><td class=\"n\">2.0150</td><td class=\"n\">2.33 +/- 0.35</td><td>yes</td></tr>"));
  assert_non_null(strstr(html, "Cavity-centre fibroblast peak: 4.4e+05 cells/mm^3 at 800 h (4.76 weeks), against "
                               "3.95e+05 cells/mm^3 at about 4.5 weeks in the published model"));
  free(html);
  /* a run that stops at 500 h: 4 and 16 weeks not reached, the peak is still rising */
  light_folder(dir, sizeof dir, "histology_short", 500);
  write_rows(dir, 3, pk_t, pk_v, pk_r, pk_p);
  run_report(dir);
  j = load_json(dir);
  h = get(j, "cavity.histology");
  assert_false(json_object_get_boolean(get(json_object_array_get_idx(h, 1), "reached")));
  assert_null(get(json_object_array_get_idx(h, 1), "rho_centre_cells_per_mm3.within_1sd"));
  assert_true(json_object_get_boolean(get(j, "cavity.rho_centre_peak.still_rising_at_last_time")));
  json_object_put(j);
}

/* ---------------------------------------------------------------- the published peak from the data folder */
/* BCS_DATA_DIR set to dir (NULL: restored to what it was before the first call with a folder;
 * also the teardown of the tests that set it, so that a failed test does not leave it set) */
static void data_dir_env(const char *dir) {
  static char *old;
  static int saved;
  if (dir) {
    if (!saved) old = getenv("BCS_DATA_DIR") ? strdup(getenv("BCS_DATA_DIR")) : NULL;
    saved = 1;
    setenv("BCS_DATA_DIR", dir, 1);
    return;
  }
  if (!saved) return;
  if (old) setenv("BCS_DATA_DIR", old, 1);
  else unsetenv("BCS_DATA_DIR");
  free(old);
  old = NULL, saved = 0;
}

/* a copy of the checkout's data folder (CSV files and README.md) in g_root/NAME */
static void data_copy(char *data, size_t n, const char *name) {
  const char *src = getenv("BCS_SOURCE_DIR");
  assert_non_null(src);
  if (snprintf(data, n, "%s/%s", g_root, name) >= (int)n) fail();
  sh("rm -rf '%s' && mkdir -p '%s' && cp '%s'/data/*.csv '%s'/data/README.md '%s'/", data, data, src, src, data);
}

static int has_warning(json_object *j, const char *a, const char *b) {
  json_object *wa = get(j, "warnings");
  int seen = 0;
  for (size_t i = 0; wa && i < json_object_array_length(wa); i++) {
    const char *w = json_object_get_string(json_object_array_get_idx(wa, i));
    seen |= strstr(w, a) && (!b || strstr(w, b));
  }
  return seen;
}

/* the report without a usable reference peak: complete, a warning naming the file, no
 * reference and no ratio, the run's own peak still given */
static void assert_peak_omitted(const char *dir) {
  json_object *j = load_json(dir);
  assert_true(has_warning(j, "published_model_values.csv", "not compared with the published model"));
  assert_true(getd(j, "cavity.rho_centre_peak.value_cells_per_mm3") == 4.4e5);
  assert_null(get(j, "cavity.rho_centre_peak.ratio_to_reference"));
  assert_null(get(j, "cavity.rho_centre_peak.reference_cells_per_mm3"));
  assert_null(get(j, "cavity.rho_centre_peak.reference_time_weeks"));
  assert_null(get(j, "cavity.rho_centre_peak.reference_source"));
  assert_int_equal((int)json_object_array_length(get(j, "cavity.histology")), 3);
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "Cavity-centre fibroblast peak: 4.4e+05 cells/mm^3 at 800 h (4.76 weeks); not "
                               "compared with the published model (published_model_values.csv has no usable"));
  assert_null(strstr(html, "% of it."));
  assert_null(strstr(html, "3.95e+05"));
  free(html);
}

/* The run's fidelity level and its measured error (data/fidelity_levels.csv, issue 9): the
 * report shows the row of the run's own level and follows the file; without a row for the
 * level, or without the file, it says the error was not measured (and warns for the file). */
static void test_fidelity_error_from_file(void **st) {
  (void)st;
  char dir[4096], data[4096];
  peak_folder(dir, sizeof dir, "fid_err", 7);
  data_copy(data, sizeof data, "report_model_data_fid");
  data_dir_env(data);
  run_report(dir);
  json_object *j = load_json(dir);
  const char *lv = gets_(j, "run.fidelity");
  char level[32];
  snprintf(level, sizeof level, "%s", lv[0] ? lv : "standard");
  json_object_put(j);
  sh("printf '# test\\nlevel,wall_s,cpu_s,peak_mb,vv0_err_max_pts,dent_err_pct,nipple_err_pct,measured\\n"
     "other,1,1,1,1.5,,,x\\n%s,12,20,300,9.25,33,,test row\\n' > '%s/fidelity_levels.csv'", level, data);
  run_report(dir);
  j = load_json(dir);
  assert_true(getd(j, "run.fidelity_error.vv0_err_max_pts") == 9.25);
  assert_true(getd(j, "run.fidelity_error.dent_err_pct") == 33);
  assert_null(get(j, "run.fidelity_error.nipple_err_pct"));
  assert_string_equal(gets_(j, "run.fidelity_error.level"), level);
  assert_string_equal(gets_(j, "run.fidelity_error.measured"), "test row");
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "V/V0 within 9.2 points of the converged answer"));
  assert_non_null(strstr(html, "backward Euler"));
  free(html);
  /* a BDF2 run (solve.json "time_order": 2) takes the row "<level>-bdf2" */
  sh("sed -i 's/\"status\"/\"time_order\": 2, \"status\"/' '%s/solve.json'", dir);
  sh("printf 'level,vv0_err_max_pts,measured\n%s,9.25,be\n%s-bdf2,0.75,bdf2 row\n' > "
     "'%s/fidelity_levels.csv'", level, level, data);
  run_report(dir);
  j = load_json(dir);
  assert_true(getd(j, "run.fidelity_error.vv0_err_max_pts") == 0.75);
  char lb[48];
  snprintf(lb, sizeof lb, "%s-bdf2", level);
  assert_string_equal(gets_(j, "run.fidelity_error.level"), lb);
  json_object_put(j);
  html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "V/V0 within 0.8 points of the converged answer"));
  assert_non_null(strstr(html, "BDF2 (--time-order 2)"));
  free(html);
  /* no row for the level */
  sh("printf 'level,vv0_err_max_pts\\nother,1.5\\n' > '%s/fidelity_levels.csv'", data);
  run_report(dir);
  j = load_json(dir);
  assert_null(get(j, "run.fidelity_error"));
  json_object_put(j);
  html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "its error was not measured"));
  free(html);
  /* no file */
  sh("rm '%s/fidelity_levels.csv'", data);
  run_report(dir);
  j = load_json(dir);
  assert_true(has_warning(j, "fidelity_levels.csv", "could not be read"));
  json_object_put(j);
}

static void test_peak_reference_from_file(void **st) {
  (void)st;
  char dir[4096], data[4096];
  peak_folder(dir, sizeof dir, "peak_ref", 7);
  data_copy(data, sizeof data, "report_model_data_peak");
  /* (a) another peak value, time and source in the copy: the report follows the file */
  sh("sed -i -e 's|^rho_centre_peak,3.95e5,cells/mm^3,756,|rho_centre_peak,5.5e5,cells/mm^3,840,|' "
     "-e '/^rho_centre_peak,/s|\"Harbin[^\"]*\"$|\"test source X\"|' '%s/published_model_values.csv' && "
     "grep -q '^rho_centre_peak,5.5e5,cells/mm^3,840,.*,\"test source X\"$' '%s/published_model_values.csv'", data, data);
  data_dir_env(data);
  run_report(dir);
  json_object *j = load_json(dir);
  assert_true(getd(j, "cavity.rho_centre_peak.reference_cells_per_mm3") == 5.5e5);
  assert_true(getd(j, "cavity.rho_centre_peak.reference_time_h") == 840);
  assert_true(getd(j, "cavity.rho_centre_peak.reference_time_weeks") == 5);
  assert_true(fabs(getd(j, "cavity.rho_centre_peak.ratio_to_reference") - 4.4e5 / 5.5e5) < 1e-9);
  assert_string_equal(gets_(j, "cavity.rho_centre_peak.reference_source"), "test source X");
  assert_false(has_warning(j, "published_model_values.csv", NULL));
  json_object *ds = get(j, "data_sources");
  assert_int_equal((int)json_object_array_length(ds), 6);
  json_object *pub = json_object_array_get_idx(ds, 4);
  assert_string_equal(gets_(pub, "file"), "published_model_values.csv");
  assert_true(json_object_get_boolean(get(pub, "loaded")));
  assert_string_equal(gets_(pub, "citation_from"), "README.md");
  assert_non_null(strstr(gets_(pub, "citation"), "Harbin et al., Comput Biol Med 2023"));
  json_object_put(j);
  char *html = slurp(dir, "report.html");
  assert_non_null(strstr(html, "against 5.5e+05 cells/mm^3 at about 5 weeks in the published model (test source X, "
                               "published_model_values.csv): 80 % of it."));
  assert_non_null(strstr(html, "<tr><td>published_model_values.csv</td>"));
  free(html);
  /* (b) the file absent: the report completes, warns naming the file, omits the comparison */
  sh("rm '%s/published_model_values.csv'", data);
  run_report(dir);
  assert_peak_omitted(dir);
  j = load_json(dir);
  assert_true(has_warning(j, "data file published_model_values.csv could not be read", NULL));
  assert_false(json_object_get_boolean(get(json_object_array_get_idx(get(j, "data_sources"), 4), "loaded")));
  json_object_put(j);
  char *html2 = slurp(dir, "report.html");
  assert_non_null(strstr(html2, "<tr><td>published_model_values.csv (not readable: not used)</td>"));
  free(html2);
  /* (c) malformed: no rho_centre_peak row, a value that is no number, a wrong unit, no
   * time_h column; an empty file */
  static const char *const bad[] = {
      "key,value,unit,time_h,description,source\njp_wall,0.85,-,168,x,y\n",
      "key,value,unit,time_h,description,source\nrho_centre_peak,abc,cells/mm^3,756,x,y\n",
      "key,value,unit,time_h,description,source\nrho_centre_peak,3.95e5,cells/m^3,756,x,y\n",
      "key,value,unit,description,source\nrho_centre_peak,3.95e5,cells/mm^3,x,y\n",
      "# only a comment\n",
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    assert_int_equal(syn_write_text(data, "published_model_values.csv", bad[i]), 0);
    run_report(dir);
    assert_peak_omitted(dir);
  }
  data_dir_env(NULL);
}

static int restore_data_dir(void **st) {
  (void)st;
  data_dir_env(NULL);
  return 0;
}

/* ---------------------------------------------------------------- no absolute paths */
static void test_scrub_unit(void **st) {
  (void)st;
  const char *pre[2] = {"/srv/my runs/run 1", "/opt/bcs/data"};
  struct {
    const char *in, *out;
  } c[] = {
      {"'/srv/my runs/run 1/fields.h5' is not a readable HDF5 file", "'fields.h5' is not a readable HDF5 file"},
      {"report of '/srv/my runs/run 1'", "report of 'run 1'"},
      {"data file x.csv could not be read (cannot open '/opt/bcs/data/x.csv')", "data file x.csv could not be read (cannot open 'x.csv')"},
      {"seen in /usr/local/share/bcs/README.md today", "seen in README.md today"},
      {"d_rho 8.1e-4 /h, rho 3e5 cells/mm^3, 12 +/- 7 mm, 1/h, </td>", "d_rho 8.1e-4 /h, rho 3e5 cells/mm^3, 12 +/- 7 mm, 1/h, </td>"},
      {"'/srv/my runs/run 1/sub/x.h5'", "'sub/x.h5'"},
      {"/srv/my runs/run 10/x.h5", "/srv/my runs/run 10/x.h5"}, /* another folder, with spaces: left */
      {"the user file /home/u/sets/mine.json", "the user file mine.json"},
      {"fields.h5 has no usable /intact/u, dataset /step_000003/Jp", "fields.h5 has no usable /intact/u, dataset /step_000003/Jp"},
      {"/tmp/x/", "/tmp/x/"},
  };
  for (size_t i = 0; i < sizeof c / sizeof c[0]; i++) {
    char b[512];
    snprintf(b, sizeof b, "%s", c[i].in);
    rp_scrub_paths(b, sizeof b, pre, 2);
    if (strcmp(b, c[i].out)) fail_msg("scrub '%s' -> '%s', expected '%s'", c[i].in, b, c[i].out);
  }
}

/* None of the folders, and no '/'-rooted path under the top-level directory of any of them (for
 * /work/main/data: any "/work/..."), outside the data: URIs of the images. */
static void assert_no_abs_path(const char *text, const char *what, const char *const *folders, int nf) {
  char roots[8][256];
  int nr = 0;
  for (int k = 0; k < nf && nr < 8; k++) {
    if (!folders[k]) continue;
    if (strstr(text, folders[k])) fail_msg("%s contains the folder '%s'", what, folders[k]);
    if (folders[k][0] != '/') continue;
    const char *e = strchr(folders[k] + 1, '/');
    size_t l = e ? (size_t)(e - folders[k]) : strlen(folders[k]);
    if (l + 2 > sizeof roots[0]) continue;
    memcpy(roots[nr], folders[k], l);
    roots[nr][l] = '/', roots[nr][l + 1] = '\0';
    nr++;
  }
  for (const char *p = text; *p; p++) {
    if (strncmp(p, "data:image/png;base64,", 22) == 0) {
      p += 22;
      while (*p && *p != '"') p++;
      if (!*p) break;
      continue;
    }
    if (*p != '/' || (p > text && (isalnum((unsigned char)p[-1]) || strchr("._-~/<^*+", p[-1])))) continue;
    for (int r = 0; r < nr; r++)
      if (strncmp(p, roots[r], strlen(roots[r])) == 0) fail_msg("%s contains an absolute path: '%.60s'", what, p);
  }
}

static void test_no_absolute_paths(void **st) {
  (void)st;
  char dir[4096], data[4096];
  /* a complete run folder under an absolute path, with a corrupt fields.h5 (its read error
   * names the file) and a params.json whose user file was given by its absolute path */
  if (snprintf(dir, sizeof dir, "%s/report_model_paths", g_root) >= (int)sizeof dir) fail();
  assert_true(dir[0] == '/');
  sh("rm -rf '%s'", dir);
  assert_int_equal(syn_run_folder(dir, 6, 700), 0);
  assert_int_equal(syn_write_text(dir, "fields.h5", "not HDF5\n"), 0);
  const char *on[1] = {"t_rho"}, *oo[1] = {"/home/someone/sets/mine.json"};
  const double ov[1] = {3e-7};
  char name[4200];
  snprintf(name, sizeof name, "%s/mine.json", dir);
  assert_int_equal(syn_write_params(dir, name, "harbin2023", 1, on, ov, oo, 0, NULL), 0);
  /* a copy of the data folder without README.md and without clinical_reference.csv: the
   * citations come from the file headers, the missing file is a warning naming it */
  const char *src = getenv("BCS_SOURCE_DIR");
  data_copy(data, sizeof data, "report_model_data");
  sh("rm '%s/README.md' '%s/clinical_reference.csv'", data, data);
  data_dir_env(data);
  run_report(dir);
  char *dir_real = realpath(dir, NULL), *data_real = realpath(data, NULL);
  char srcdata[4200];
  snprintf(srcdata, sizeof srcdata, "%s/data", src);
  const char *folders[5] = {dir, dir_real, data, data_real, srcdata};
  const char *files[3] = {"report.json", "report.html", "metrics.csv"};
  for (int i = 0; i < 3; i++) {
    char *t = slurp(dir, files[i]);
    assert_no_abs_path(t, files[i], folders, 5);
    free(t);
  }
  json_object *j = load_json(dir);
  /* the errors are still there, by file name */
  int seen_h5 = 0, seen_data = 0;
  json_object *pr = get(j, "partial_reasons"), *wa = get(j, "warnings");
  for (size_t i = 0; i < json_object_array_length(pr); i++)
    seen_h5 |= strstr(json_object_get_string(json_object_array_get_idx(pr, i)), "'fields.h5' is not a readable HDF5") != NULL;
  for (size_t i = 0; i < json_object_array_length(wa); i++)
    seen_data |= strstr(json_object_get_string(json_object_array_get_idx(wa, i)), "clinical_reference.csv") != NULL;
  assert_true(seen_h5);
  assert_true(seen_data);
  assert_string_equal(gets_(j, "model.name"), "mine.json");
  json_object *ds = get(j, "data_sources");
  assert_int_equal((int)json_object_array_length(ds), 6);
  json_object *hist = json_object_array_get_idx(ds, 1);
  assert_string_equal(gets_(hist, "file"), "porcine_histology.csv");
  assert_non_null(strstr(gets_(hist, "citation"), "Puls et al., Sci Rep 2021"));
  assert_string_equal(gets_(hist, "citation_from"), "header of porcine_histology.csv");
  assert_false(json_object_get_boolean(get(json_object_array_get_idx(ds, 3), "loaded")));
  json_object_put(j);
  free(dir_real), free(data_real);
  /* the default data folder (compiled in as an absolute path) with its README.md */
  data_dir_env(NULL);
  run_report(dir);
  const char *dd = bcs_data_dir();
  char *dd_real = realpath(dd, NULL);
  const char *folders2[4] = {dir, dd, dd_real, srcdata};
  for (int i = 0; i < 3; i++) {
    char *t = slurp(dir, files[i]);
    assert_no_abs_path(t, files[i], folders2, 4);
    free(t);
  }
  free(dd_real);
  j = load_json(dir);
  ds = get(j, "data_sources");
  for (size_t i = 0; i < json_object_array_length(ds); i++) {
    json_object *x = json_object_array_get_idx(ds, i);
    assert_string_equal(gets_(x, "citation_from"), "README.md");
    assert_true(json_object_get_boolean(get(x, "loaded")));
  }
  assert_non_null(strstr(gets_(json_object_array_get_idx(ds, 0), "citation"), "Harbin et al., Comput Biol Med 2023"));
  /* the risk thresholds name the file, not its folder */
  int seen = 0;
  json_object *th = get(j, "risk.thresholds");
  for (size_t i = 0; i < json_object_array_length(th); i++)
    seen |= strstr(json_object_get_string(json_object_array_get_idx(th, i)), "From cbvp_limits.csv.") != NULL;
  assert_true(seen);
  json_object_put(j);
}

int main(void) {
  const char *b = getenv("BCS_BINARY_DIR");
  char cwd[1024];
  if (!b) b = getcwd(cwd, sizeof cwd);
  snprintf(g_root, sizeof g_root, "%s/tests", b ? b : ".");
  bcs_err e;
  if (bcs_mkdirs(g_root, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_model_absent),       cmocka_unit_test(test_model_calibrated),
      cmocka_unit_test(test_model_overrides),    cmocka_unit_test(test_model_uncalibrated_and_unreadable),
      cmocka_unit_test(test_targets_table),      cmocka_unit_test(test_within_sd),
      cmocka_unit_test(test_histology_table),
      cmocka_unit_test_teardown(test_peak_reference_from_file, restore_data_dir),
      cmocka_unit_test_teardown(test_fidelity_error_from_file, restore_data_dir),
      cmocka_unit_test(test_scrub_unit),
      cmocka_unit_test_teardown(test_no_absolute_paths, restore_data_dir)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
