/* test_band.c - `bcsplan band DIR --posterior FILE.csv` on a short quick run: the band's lowest /
 * median / highest V/V0 against the sample runs themselves, band.json's intervals against the
 * sample runs' metrics, the report showing the band (report.json, report.html), a run planned
 * with a parameter file, a sample at which the model breaks down, and refusals
 * (missing posterior, one sample, a folder without a plan). */
#include <json-c/json.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"
#include "test_run_util.h"

static char RUN[4200], POST[4200];

static int setup(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  if (!BIN) return -1;
  snprintf(TMP, sizeof TMP, "/tmp/bcs_test_band_%d", (int)getpid());
  mkdir(TMP, 0755);
  snprintf(RUN, sizeof RUN, "%s/run", TMP);
  snprintf(POST, sizeof POST, "%s/post.csv", TMP);
  FILE *f = fopen(POST, "w");
  fputs("# three samples of two stage-2 parameters\nt_rho,K_t\n2e-7,0.2\n3.5e-7,0.3\n4.5e-7,0.25\n", f);
  fclose(f);
  const char *plan[] = {"plan", "--fidelity", "quick", "--until", "24", "--out", RUN, NULL};
  return run(plan) == 0 ? 0 : -1;
}

static int teardown(void **st) {
  (void)st;
  char cmd[4300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", TMP);
  return system(cmd) == 0 ? 0 : -1;
}

static void test_band(void **st) {
  (void)st;
  const char *b[] = {"band", RUN, "--posterior", POST, NULL};
  int rc = run(b);
  if (rc) fail_msg("band: %s", ERR);
  char path[4300], *text = NULL, *cv[3];
  size_t n;
  bcs_err e;
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, RUN, "band.csv"), &text, &n, &e), 0);
  for (int k = 0; k < 3; k++) {
    char rd[4300];
    snprintf(rd, sizeof rd, "%s/band/rows/%04d/curves.csv", RUN, k);
    assert_int_equal(bcs_read_text(rd, &cv[k], &n, &e), 0);
  }
  int rows = 0;
  for (char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
    double t, lo, md, hi;
    if (*l == '#' || sscanf(l, "%lf,%lf,%lf,%lf", &t, &lo, &md, &hi) != 4) continue;
    double v[3];
    for (int k = 0; k < 3; k++) v[k] = bcs_curves_value_at(cv[k], "cavity_volume_fraction", t);
    double mn = fmin(v[0], fmin(v[1], v[2])), mx = fmax(v[0], fmax(v[1], v[2]));
    double med = v[0] + v[1] + v[2] - mn - mx;
    assert_true(fabs(lo - mn) < 1e-8 && fabs(hi - mx) < 1e-8 && fabs(md - med) < 1e-8);
    rows++;
  }
  assert_true(rows > 5);
  free(text);
  for (int k = 0; k < 3; k++) free(cv[k]);
  /* band.json: intervals = min / max of the sample rows' metrics */
  json_object *bj = json_object_from_file(bcs_path(path, sizeof path, RUN, "band.json")), *d, *lo, *hi;
  assert_non_null(bj);
  assert_true(json_object_object_get_ex(bj, "dent_depth_mm", &d));
  assert_true(json_object_object_get_ex(d, "lo", &lo) && json_object_object_get_ex(d, "hi", &hi));
  assert_true(json_object_get_double(lo) <= json_object_get_double(hi));
  bcs_csv_table t = {0};
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, RUN, "band/cohort.csv"), &text, &n, &e), 0);
  assert_int_equal(bcs_csv_parse(text, path, &t, &e), 0);
  free(text);
  int c = -1;
  for (int q = 0; q < t.ncols; q++)
    if (!strcmp(bcs_csv_get(&t, 0, q), "dent_depth_mm")) c = q;
  assert_true(c >= 0);
  double mn = INFINITY, mx = -INFINITY;
  for (int r = 0; r < t.nrows; r++) {
    double v = atof(bcs_csv_get(&t, r + 1, c));
    mn = fmin(mn, v), mx = fmax(mx, v);
  }
  bcs_csv_free(&t);
  assert_true(fabs(json_object_get_double(lo) - mn) < 1e-5 * fmax(1, fabs(mn)));
  assert_true(fabs(json_object_get_double(hi) - mx) < 1e-5 * fmax(1, fabs(mx)));
  json_object_put(bj);
  /* the report shows it */
  json_object *r = json_object_from_file(bcs_path(path, sizeof path, RUN, "report.json")), *band, *ns;
  assert_non_null(r);
  assert_true(json_object_object_get_ex(r, "band", &band));
  assert_true(json_object_object_get_ex(band, "samples", &ns));
  assert_int_equal(json_object_get_int(ns), 3);
  json_object_put(r);
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, RUN, "report.html"), &text, &n, &e), 0);
  assert_non_null(strstr(text, "over the uncertainty band (3 parameter samples"));
  free(text);
}

/* The value of override NAME in a run's params.json "overrides" array (NaN if absent). */
static double override_value(json_object *ov, const char *name) {
  for (size_t i = 0; i < json_object_array_length(ov); i++) {
    json_object *o = json_object_array_get_idx(ov, i), *nm, *v;
    assert_true(json_object_object_get_ex(o, "name", &nm) && json_object_object_get_ex(o, "value", &v));
    if (!strcmp(json_object_get_string(nm), name)) return json_object_get_double(v);
  }
  return NAN;
}

/* A run planned with a parameter FILE: patient.json keeps only the file's name, so the band's
 * sample runs must rebuild the set from the run's params.json: the base, every override the
 * posterior does not vary (here tau_lp, which must reach every sample row), and the posterior's
 * own values for the ones it does (t_rho). */
static void test_band_param_file(void **st) {
  (void)st;
  char set[4300], run2[4300], post2[4300], path[8700];
  snprintf(set, sizeof set, "%s/myset.json", TMP);
  snprintf(run2, sizeof run2, "%s/run_file", TMP);
  snprintf(post2, sizeof post2, "%s/post_t_rho.csv", TMP);
  FILE *f = fopen(set, "w");
  fputs("{\"extends\": \"harbin2023\", \"name\": \"myset\", \"parameters\": {"
        "\"tau_lp\": {\"value\": 0.0777}, \"t_rho\": {\"value\": 3.0e-7}}}\n", f);
  fclose(f);
  f = fopen(post2, "w");
  fputs("t_rho\n2.5e-7\n3.5e-7\n", f);
  fclose(f);
  const char *plan[] = {"plan", "--params", set, "--fidelity", "quick", "--until", "6", "--out", run2, NULL};
  if (run(plan)) fail_msg("plan: %s", ERR);
  const char *b[] = {"band", run2, "--posterior", post2, NULL};
  if (run(b)) fail_msg("band: %s", ERR);
  const double want[2] = {2.5e-7, 3.5e-7};
  for (int k = 0; k < 2; k++) {
    snprintf(path, sizeof path, "%s/band/rows/%04d/params.json", run2, k);
    json_object *p = json_object_from_file(path), *ov = NULL, *base = NULL;
    assert_non_null(p);
    assert_true(json_object_object_get_ex(p, "base", &base));
    assert_string_equal(json_object_get_string(base), "harbin2023");
    assert_true(json_object_object_get_ex(p, "overrides", &ov));
    double tau = override_value(ov, "tau_lp"), tr = override_value(ov, "t_rho");
    json_object_put(p);
    assert_true(fabs(tau - 0.0777) < 1e-15);
    assert_true(fabs(tr - want[k]) < 1e-20);
  }
}

/* A sample at which the model breaks down (t_rho 5e-6, ~10x the published range's top: the
 * t = 0+ equilibrium has no solution) fails its row; the band is over the completed samples,
 * band.json counts the failure, and the report's risk summary says so. */
static void test_band_failed_sample(void **st) {
  (void)st;
  char run3[4300], post3[4300], path[8700], *text = NULL;
  size_t n;
  bcs_err e;
  snprintf(run3, sizeof run3, "%s/run_fail", TMP);
  snprintf(post3, sizeof post3, "%s/post_fail.csv", TMP);
  FILE *f = fopen(post3, "w");
  fputs("t_rho\n2.5e-7\n5e-6\n3.5e-7\n", f);
  fclose(f);
  const char *plan[] = {"plan", "--fidelity", "quick", "--until", "6", "--out", run3, NULL};
  if (run(plan)) fail_msg("plan: %s", ERR);
  const char *b[] = {"band", run3, "--posterior", post3, NULL};
  if (run(b)) fail_msg("band: %s", ERR);
  json_object *bj = json_object_from_file(bcs_path(path, sizeof path, run3, "band.json")), *v;
  assert_non_null(bj);
  assert_true(json_object_object_get_ex(bj, "samples", &v));
  assert_int_equal(json_object_get_int(v), 2);
  assert_true(json_object_object_get_ex(bj, "failed_samples", &v));
  assert_int_equal(json_object_get_int(v), 1);
  json_object_put(bj);
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, run3, "report.html"), &text, &n, &e), 0);
  assert_non_null(strstr(text, "at 1 further sample the model broke down"));
  free(text);
}

static void test_refusals(void **st) {
  (void)st;
  char one[4300];
  snprintf(one, sizeof one, "%s/one.csv", TMP);
  FILE *f = fopen(one, "w");
  fputs("t_rho\n2e-7\n", f);
  fclose(f);
  const char *a[] = {"band", RUN, "--posterior", "/nonexistent.csv", NULL};
  assert_int_equal(run(a), 3);
  const char *b[] = {"band", RUN, "--posterior", one, NULL};
  assert_int_equal(run(b), 2);
  assert_non_null(strstr(ERR, "at least 2 parameter samples"));
  const char *c[] = {"band", TMP, "--posterior", POST, NULL};
  assert_int_equal(run(c), 8);
  assert_non_null(strstr(ERR, "no readable patient.json"));
  /* no --posterior: the set's shipped samples; harbin2023 ships none, and the message says
   * where it looked and what to give */
  const char *d[] = {"band", RUN, NULL};
  assert_int_equal(run(d), 2);
  assert_non_null(strstr(ERR, "ships no posterior samples"));
  assert_non_null(strstr(ERR, "harbin2023.posterior.csv"));
  assert_non_null(strstr(ERR, "--posterior FILE.csv"));
}

/* A shipped set with DATA/params/NAME.posterior.csv: band uses it without --posterior (a
 * copy of the data folder with one more set, through BCS_DATA_DIR). */
static void test_band_shipped_posterior(void **st) {
  (void)st;
  char set[4400], post[4400], run4[4300], path[8700], data[4300], cmd[9000];
  snprintf(data, sizeof data, "%s/data", TMP);
  snprintf(cmd, sizeof cmd, "cp -r '%s' '%s'", bcs_data_dir(), data);
  assert_int_equal(system(cmd), 0);
  snprintf(set, sizeof set, "%s/params/shipped.json", data);
  snprintf(post, sizeof post, "%s/params/shipped.posterior.csv", data);
  snprintf(run4, sizeof run4, "%s/run_shipped", TMP);
  const char *old_data = getenv("BCS_DATA_DIR");
  char saved[4300] = "";
  if (old_data) snprintf(saved, sizeof saved, "%s", old_data);
  setenv("BCS_DATA_DIR", data, 1);
  FILE *f = fopen(set, "w");
  fputs("{\"extends\": \"harbin2023\", \"name\": \"shipped\", \"parameters\": {"
        "\"t_rho\": {\"value\": 3.0e-7}}}\n", f);
  fclose(f);
  f = fopen(post, "w");
  fputs("# two samples\nt_rho\n2.6e-7\n3.4e-7\n", f);
  fclose(f);
  const char *plan[] = {"plan", "--params", "shipped", "--fidelity", "quick", "--until", "6", "--out", run4, NULL};
  int rc1 = run(plan);
  const char *b[] = {"band", run4, NULL};
  int rc2 = rc1 ? -1 : run(b);
  if (old_data) setenv("BCS_DATA_DIR", saved, 1);
  else unsetenv("BCS_DATA_DIR");
  if (rc1) fail_msg("plan: %s", ERR);
  if (rc2) fail_msg("band: %s", ERR);
  assert_non_null(strstr(OUT, "shipped.posterior.csv"));
  const double want[2] = {2.6e-7, 3.4e-7};
  for (int k = 0; k < 2; k++) {
    snprintf(path, sizeof path, "%s/band/rows/%04d/params.json", run4, k);
    json_object *p = json_object_from_file(path), *ov = NULL;
    assert_non_null(p);
    assert_true(json_object_object_get_ex(p, "overrides", &ov));
    double tr = override_value(ov, "t_rho");
    json_object_put(p);
    assert_true(fabs(tr - want[k]) < 1e-20);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_band), cmocka_unit_test(test_band_param_file),
                                     cmocka_unit_test(test_band_failed_sample),
                                     cmocka_unit_test(test_refusals),
                                     cmocka_unit_test(test_band_shipped_posterior)};
  return cmocka_run_group_tests(tests, setup, teardown);
}
