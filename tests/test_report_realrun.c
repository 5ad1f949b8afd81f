/* test_report_realrun.c - the report of a short real run (issue 5): `bcsplan plan --fidelity
 * coarse --until 72 --out DIR` then `bcsplan report DIR`; report.json parses and its numbers
 * match curves.csv.  Exits 77 (CTest SKIP_RETURN_CODE) with a message while the solver stage
 * is not implemented (bcsplan plan/solve failing with "not implemented"). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <ctype.h>
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_fs.h"

static char g_dir[4096], g_bin[4096];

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

static void test_real_run_report(void **st) {
  (void)st;
  char cmd[16384], p[4200];
  snprintf(cmd, sizeof cmd, "'%s' report '%s' > '%s/report.log' 2>&1", g_bin, g_dir, g_dir);
  int s = system(cmd);
  assert_true(WIFEXITED(s));
  assert_int_equal(WEXITSTATUS(s), 0);
  snprintf(p, sizeof p, "%s/report.json", g_dir);
  json_object *j = json_object_from_file(p);
  assert_non_null(j);
  assert_false(json_object_get_boolean(get(j, "partial")));
  /* curves.csv columns by name */
  snprintf(p, sizeof p, "%s/curves.csv", g_dir);
  FILE *f = fopen(p, "r");
  assert_non_null(f);
  char line[4096];
  assert_non_null(fgets(line, sizeof line, f));
  int ct = -1, cv = -1, col = 0;
  for (char *k = strtok(line, ",\n"); k; k = strtok(NULL, ",\n"), col++) {
    if (strcmp(k, "time_h") == 0) ct = col;
    if (strcmp(k, "cavity_volume_fraction") == 0) cv = col;
  }
  assert_true(ct >= 0 && cv >= 0);
  json_object *jt = get(j, "cavity.time_h"), *jv = get(j, "cavity.volume_fraction");
  assert_non_null(jt);
  int n = 0;
  double vmin = INFINITY, tmin = NAN, tlast = NAN;
  while (fgets(line, sizeof line, f)) {
    double t = NAN, v = NAN;
    col = 0;
    for (char *k = strtok(line, ",\n"); k; k = strtok(NULL, ",\n"), col++) {
      if (col == ct) t = strtod(k, NULL);
      if (col == cv) v = strtod(k, NULL);
    }
    assert_true(n < (int)json_object_array_length(jt));
    assert_true(fabs(json_object_get_double(json_object_array_get_idx(jt, (size_t)n)) - t) <= 1e-9 * fabs(t));
    assert_true(fabs(json_object_get_double(json_object_array_get_idx(jv, (size_t)n)) - v) <= 1e-9 * fabs(v));
    if (v < vmin) vmin = v, tmin = t;
    tlast = t;
    n++;
  }
  fclose(f);
  assert_true(n > 0);
  assert_int_equal(n, (int)json_object_array_length(jt));
  assert_true(fabs(json_object_get_double(get(j, "cavity.volume_fraction_min")) - vmin) <= 1e-9 * vmin);
  assert_true(fabs(json_object_get_double(get(j, "cavity.volume_fraction_min_time_h")) - tmin) <= 1e-9 * tmin);
  assert_true(fabs(tlast - 72) < 1e-6);
  /* the last saved fields give surface metrics at 72 h */
  assert_non_null(get(j, "surface.last"));
  assert_true(fabs(json_object_get_double(get(j, "surface.last.time_h")) - 72) < 1e-6);
  print_message("real run: V/V0 min %.4f at %g h; dent %.3f mm; nipple %.3f mm; risk %s\n", vmin, tmin,
                json_object_get_double(get(j, "surface.last.max_inward_displacement_mm")),
                json_object_get_double(get(j, "surface.last.nipple_displacement_magnitude_mm")),
                json_object_get_string(get(j, "risk.category")));
  /* the model: the default set, written by the input stage as params.json (issue 8) */
  snprintf(p, sizeof p, "%s/params.json", g_dir);
  if (bcs_exists(p)) {
    assert_true(json_object_get_boolean(get(j, "model.known")));
    assert_string_equal(json_object_get_string(get(j, "model.name")), "harbin2023");
    assert_string_equal(json_object_get_string(get(j, "risk.model_basis")), "calibrated");
    assert_true(json_object_get_int(get(j, "model.parameter_count")) > 10);
  } else {
    print_message("no params.json in the run folder (input stage without parameter sets)\n");
    assert_string_equal(json_object_get_string(get(j, "risk.model_basis")), "uncalibrated");
  }
  json_object_put(j);
  snprintf(p, sizeof p, "%s/report.html", g_dir);
  assert_true(bcs_exists(p));
  /* no absolute path of the run folder or of the source tree (the data folder's parent) */
  const char *names[3] = {"report.json", "report.html", "metrics.csv"};
  const char *src = getenv("BCS_SOURCE_DIR");
  for (int i = 0; i < 3; i++) {
    char *text = NULL;
    size_t len = 0;
    bcs_err e;
    snprintf(p, sizeof p, "%s/%s", g_dir, names[i]);
    assert_int_equal(bcs_read_text(p, &text, &len, &e), 0);
    if (strstr(text, g_dir)) fail_msg("%s contains the run folder %s", names[i], g_dir);
    if (src && strstr(text, src)) fail_msg("%s contains the source folder %s", names[i], src);
    free(text);
  }
}

static int contains_ci(const char *hay, const char *needle) {
  size_t n = strlen(needle);
  for (const char *p = hay; *p; p++) {
    size_t i = 0;
    while (i < n && p[i] && tolower((unsigned char)p[i]) == tolower((unsigned char)needle[i])) i++;
    if (i == n) return 1;
  }
  return 0;
}

int main(void) {
  const char *bin = getenv("BCSPLAN"), *b = getenv("BCS_BINARY_DIR");
  if (!bin || access(bin, X_OK) != 0) {
    fprintf(stderr, "test_report_realrun: FAIL: BCSPLAN (%s) is not an executable\n", bin ? bin : "unset");
    return 1;
  }
  snprintf(g_bin, sizeof g_bin, "%s", bin);
  snprintf(g_dir, sizeof g_dir, "%s/tests/report_realrun", b ? b : ".");
  char cmd[16384];
  snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", g_dir, g_dir);
  if (system(cmd) != 0) return 1;
  char log[4200];
  snprintf(log, sizeof log, "%s.log", g_dir);
  snprintf(cmd, sizeof cmd, "'%s' plan --fidelity coarse --until 72 --out '%s' > '%s' 2>&1", bin, g_dir, log);
  int s = system(cmd);
  if (!WIFEXITED(s) || WEXITSTATUS(s) != 0) {
    char *text = NULL;
    size_t len = 0;
    bcs_err e;
    if (bcs_read_text(log, &text, &len, &e) == 0 && contains_ci(text, "not implemented")) {
      printf("SKIP: test_report_realrun: the solver stage is not implemented yet (bcsplan plan said: %s)\n",
             text);
      free(text);
      return 77;
    }
    fprintf(stderr, "test_report_realrun: FAIL: bcsplan plan exited with status %d:\n%s\n",
            WIFEXITED(s) ? WEXITSTATUS(s) : -1, text ? text : "(no output)");
    free(text);
    return 1;
  }
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_real_run_report)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
