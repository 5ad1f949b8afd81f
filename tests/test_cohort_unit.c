/* test_cohort_unit.c - the pure parts of cohorts/: CSV parsing, Latin hypercube strata and
 * maximin, design expansion (grid order, tables, parameters into "set"), whole-design
 * validation messages, curves interpolation, and collection from fabricated row folders. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"

static char TMPD[4096];

static int setup(void **st) {
  (void)st;
  snprintf(TMPD, sizeof TMPD, "/tmp/bcs_cohort_unit_XXXXXX");
  return mkdtemp(TMPD) ? 0 : -1;
}

static int teardown(void **st) {
  (void)st;
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMPD);
  return system(cmd) == 0 ? 0 : -1;
}

/* ---- CSV ---- */
static void test_csv_quotes_crlf(void **st) {
  (void)st;
  bcs_csv_table t;
  bcs_err e;
  bcs_err_clear(&e);
  const char *text = "cbvp, location ,note\r\n3,UOQ,\"a, \"\"b\"\"\"\r\n\r\n4,,\"two\nlines\"\n";
  assert_int_equal(bcs_csv_parse(text, "t.csv", &t, &e), BCS_OK);
  assert_int_equal(t.ncols, 3);
  assert_int_equal(t.nrows, 2);
  assert_string_equal(bcs_csv_get(&t, 0, 1), "location");
  assert_string_equal(bcs_csv_get(&t, 1, 2), "a, \"b\"");
  assert_string_equal(bcs_csv_get(&t, 2, 1), "");
  assert_string_equal(bcs_csv_get(&t, 2, 2), "two\nlines");
  assert_int_equal(t.line[1], 2);
  assert_int_equal(t.line[2], 4); /* the blank line is skipped but counted */
  bcs_csv_free(&t);
  assert_int_equal(bcs_csv_parse("a,b\n1,2\n3\n", "t.csv", &t, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "t.csv line 3 has 1 fields"));
  assert_int_equal(bcs_csv_parse("a\n\"open\n", "t.csv", &t, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "not closed"));
  /* writing: quoted only when needed */
  bcs_sbuf b = {0};
  bcs_csv_field(&b, "plain");
  bcs_sb_printf(&b, "|");
  bcs_csv_field(&b, "x, \"y\"");
  assert_string_equal(b.s, "plain|\"x, \"\"y\"\"\"");
  free(b.s);
}

/* ---- Latin hypercube ---- */
static void check_strata(const double *u, int n, int d) {
  for (int j = 0; j < d; j++) {
    int *seen = calloc((size_t)n, sizeof *seen);
    for (int i = 0; i < n; i++) {
      double x = u[i * d + j];
      assert_true(x >= 0 && x < 1);
      seen[(int)(x * n)]++;
    }
    for (int k = 0; k < n; k++) assert_int_equal(seen[k], 1);
    free(seen);
  }
}

static void test_lhs_strata_and_seed(void **st) {
  (void)st;
  bcs_err e;
  bcs_err_clear(&e);
  int sizes[][2] = {{1, 1}, {7, 2}, {20, 3}, {64, 5}};
  for (int s = 0; s < 4; s++) {
    int n = sizes[s][0], d = sizes[s][1];
    double *u = malloc((size_t)n * d * sizeof *u), *v = malloc((size_t)n * d * sizeof *v);
    assert_int_equal(bcs_lhs(n, d, 42, 1, u, NULL, &e), BCS_OK);
    check_strata(u, n, d);
    assert_int_equal(bcs_lhs(n, d, 42, 1, v, NULL, &e), BCS_OK);
    assert_memory_equal(u, v, (size_t)n * d * sizeof *u); /* deterministic */
    if (n > 1) {
      assert_int_equal(bcs_lhs(n, d, 43, 1, v, NULL, &e), BCS_OK);
      assert_memory_not_equal(u, v, (size_t)n * d * sizeof *u);
    }
    free(u), free(v);
  }
  assert_int_equal(bcs_lhs(0, 2, 1, 1, NULL, NULL, &e), BCS_EINPUT);
}

static void test_lhs_maximin(void **st) {
  (void)st;
  bcs_err e;
  bcs_err_clear(&e);
  int n = 20, d = 2;
  double u1[40], u50[40], m1, m50;
  assert_int_equal(bcs_lhs(n, d, 7, 1, u1, &m1, &e), BCS_OK);
  assert_int_equal(bcs_lhs(n, d, 7, 50, u50, &m50, &e), BCS_OK);
  check_strata(u50, n, d);
  assert_float_equal(m50, bcs_lhs_min_distance(u50, n, d), 0);
  assert_float_equal(m1, bcs_lhs_min_distance(u1, n, d), 0);
  /* the first candidate is the plain design: the best of 50 is at least as spread, and over
   * 50 independent hypercubes strictly better in practice */
  assert_true(m50 > m1);
  /* brute-force check of the distance */
  double pts[6] = {0, 0, 0.3, 0.4, 1, 1};
  assert_float_equal(bcs_lhs_min_distance(pts, 3, 2), 0.5, 1e-15);
  assert_true(isinf(bcs_lhs_min_distance(pts, 1, 2)));
}

/* ---- design expansion ---- */
static void test_grid_order_and_params(void **st) {
  (void)st;
  bcs_design d;
  bcs_err e;
  bcs_err_clear(&e);
  const char *text = "{\"kind\": \"grid\", \"fixed\": {\"side\": \"left\", \"tau_lp\": 0.1},"
                     " \"vary\": {\"cbvp\": [1, 4, 8.7], \"density\": [\"A\", \"D\"], \"t_rho\": [3e-7]},"
                     " \"until\": 24}";
  bcs_design_opts o = {0};
  o.has_fidelity = 1;
  snprintf(o.fidelity, sizeof o.fidelity, "coarse");
  assert_int_equal(bcs_design_parse(text, NULL, &o, &d, &e), BCS_OK);
  assert_int_equal(d.nrows, 6);
  assert_int_equal(d.nvars, 3);
  assert_false(d.var[0].is_param);
  assert_true(d.var[2].is_param);
  /* first key slowest */
  const char *cb[6] = {"1", "1", "4", "4", "8.7", "8.7"}, *de[6] = {"A", "D", "A", "D", "A", "D"};
  for (int i = 0; i < 6; i++) {
    assert_string_equal(d.row_val[i * 3 + 0], cb[i]);
    assert_string_equal(d.row_val[i * 3 + 1], de[i]);
    assert_string_equal(d.row_val[i * 3 + 2], "3e-07");
  }
  assert_non_null(strstr(d.row_json[5], "\"cbvp\": 8.7"));
  assert_non_null(strstr(d.row_json[5], "\"side\": \"left\""));
  assert_non_null(strstr(d.row_json[5], "\"fidelity\": \"coarse\""));
  assert_non_null(strstr(d.row_json[5], "\"until\": 24"));
  /* parameters, fixed or varied, go into "set" */
  const char *set = strstr(d.row_json[0], "\"set\"");
  assert_non_null(set);
  assert_non_null(strstr(set, "\"tau_lp\": 0.1"));
  assert_non_null(strstr(set, "\"t_rho\""));
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_OK);
  bcs_design_free(&d);
}

static void test_design_errors_name_row_and_field(void **st) {
  (void)st;
  bcs_design d;
  bcs_err e;
  bcs_err_clear(&e);
  /* a value out of range in one row: the whole design fails naming that row */
  assert_int_equal(bcs_design_parse("{\"kind\": \"table\", \"rows\": [{\"cbvp\": 4}, {\"cbvp\": 4, "
                                    "\"density\": \"E\"}]}", NULL, NULL, &d, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, 0, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "\"density\" (design row 1)"));
  assert_non_null(strstr(e.msg, "accepted a BI-RADS density letter"));
  bcs_design_free(&d);
  /* a cavity that does not fit */
  assert_int_equal(bcs_design_parse("{\"kind\": \"grid\", \"vary\": {\"cbvp\": [2, 60]}}", NULL,
                                    NULL, &d, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "design row 1"));
  bcs_design_free(&d);
  /* a parameter value the set refuses */
  assert_int_equal(bcs_design_parse("{\"kind\": \"table\", \"rows\": [{\"t_rho\": -1}]}", NULL,
                                    NULL, &d, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "design row 0"));
  assert_non_null(strstr(e.msg, "t_rho"));
  bcs_design_free(&d);
  /* unknown names and malformed designs fail at parse time */
  static const char *bad[][2] = {
      {"{\"kind\": \"grid\", \"vary\": {\"t_rhoo\": [1]}}", "did you mean t_rho"},
      {"{\"kind\": \"grid\", \"vary\": {\"cbvp\": []}}", "non-empty list"},
      {"{\"kind\": \"cube\"}", "accepted table"},
      {"{\"kind\": \"grid\", \"vary\": {\"cbvp\": [1]}, \"samples\": 3}", "belongs to a lhs design"},
      {"{\"kind\": \"lhs\", \"ranges\": {\"cbvp\": [5, 1]}, \"samples\": 3}", "lo < hi"},
      {"{\"kind\": \"lhs\", \"ranges\": {\"cbvp\": [1, 5]}}", "needs \"samples\""},
      {"{\"kind\": \"table\", \"rows\": [{\"cbvp\": 4}], \"colour\": 1}", "unknown key \"colour\""},
      {"{\"kind\": \"table\"}", "either \"csv\""},
      {"{\"kind\": \"grid\", \"vary\": {\"set\": [1]}}", "not a variable"},
      {"{\"kind\": ", "not valid JSON"}};
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
    bcs_err_clear(&e);
    assert_int_equal(bcs_design_parse(bad[k][0], NULL, NULL, &d, &e), BCS_EINPUT);
    if (!strstr(e.msg, bad[k][1])) fail_msg("design %s: message '%s' lacks '%s'", bad[k][0], e.msg, bad[k][1]);
  }
}

static void test_table_csv_and_lhs_design(void **st) {
  (void)st;
  char csv[4300], des[4300];
  bcs_path(csv, sizeof csv, TMPD, "rows.csv");
  bcs_path(des, sizeof des, TMPD, "design.json");
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_write_text(csv, "cbvp,location,t_rho\n3,UOQ,3e-7\n\n5,,\n", &e), BCS_OK);
  assert_int_equal(bcs_write_text(des, "{\"kind\": \"table\", \"csv\": \"rows.csv\"}", &e), BCS_OK);
  bcs_design d;
  assert_int_equal(bcs_design_load(des, NULL, &d, &e), BCS_OK);
  assert_int_equal(d.nrows, 2);
  assert_int_equal(d.row_line[1], 4);
  assert_string_equal(d.row_val[1 * 3 + 1], ""); /* empty cell: not given */
  assert_null(strstr(d.row_json[1], "location"));
  /* the self-contained design inlines the table; reading it back gives the same rows */
  assert_null(strstr(d.design_json, "rows.csv"));
  bcs_design d2;
  assert_int_equal(bcs_design_parse(d.design_json, des, NULL, &d2, &e), BCS_OK);
  assert_int_equal(d2.nrows, d.nrows);
  for (int i = 0; i < d.nrows; i++) assert_string_equal(d2.row_json[i], d.row_json[i]);
  bcs_design_free(&d2);
  bcs_design_free(&d);
  /* a bad cell names the row and the CSV line */
  assert_int_equal(bcs_write_text(csv, "cbvp,location\n3,UOQ\n4,XYZ\n", &e), BCS_OK);
  assert_int_equal(bcs_design_load(des, NULL, &d, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "\"location\" (design row 1, rows.csv line 3) 'XYZ'"));
  bcs_design_free(&d);
  /* LHS rows: within the ranges, one per stratum, categorical levels all present */
  const char *lhs = "{\"kind\": \"lhs\", \"ranges\": {\"cbvp\": [0.43, 8.7], \"location\": "
                    "[\"UOQ\", \"UIQ\", \"LOQ\", \"LIQ\"]}, \"samples\": 8, \"seed\": 3, \"maximin\": true}";
  assert_int_equal(bcs_design_parse(lhs, NULL, NULL, &d, &e), BCS_OK);
  assert_int_equal(d.nrows, 8);
  assert_int_equal(d.candidates, 100);
  int seen[8] = {0}, lev[4] = {0};
  for (int i = 0; i < 8; i++) {
    double x = atof(d.row_val[i * 2]);
    assert_true(x >= 0.43 && x <= 8.7);
    int k = (int)((x - 0.43) / (8.7 - 0.43) * 8);
    if (k > 7) k = 7;
    seen[k]++;
    static const char *L[4] = {"UOQ", "UIQ", "LOQ", "LIQ"};
    for (int q = 0; q < 4; q++) lev[q] += !strcmp(d.row_val[i * 2 + 1], L[q]);
  }
  for (int k = 0; k < 8; k++) assert_int_equal(seen[k], 1);
  for (int q = 0; q < 4; q++) assert_int_equal(lev[q], 2);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_OK);
  bcs_design_free(&d);
}

/* ---- collection ---- */
static void test_curves_value_at(void **st) {
  (void)st;
  const char *c = "time_h,dt_h,cavity_volume_fraction\n0,0,1\n100,100,0.8\n200,100,0.6\n";
  assert_float_equal(bcs_curves_value_at(c, "cavity_volume_fraction", 0), 1.0, 0);
  assert_float_equal(bcs_curves_value_at(c, "cavity_volume_fraction", 150), 0.7, 1e-12);
  assert_float_equal(bcs_curves_value_at(c, "cavity_volume_fraction", 200), 0.6, 0);
  assert_true(isnan(bcs_curves_value_at(c, "cavity_volume_fraction", 201)));
  assert_true(isnan(bcs_curves_value_at(c, "nope", 10)));
  assert_true(isnan(bcs_curves_value_at(NULL, "cavity_volume_fraction", 10)));
  /* empty fields (a quantity not computed, e.g. V/V0 of --fidelity radial) are NaN, not 0 */
  const char *r = "time_h,dt_h,cavity_volume_fraction,rho_centre\n12,0.5,,100\n24,0.5,,200\n";
  assert_true(isnan(bcs_curves_value_at(r, "cavity_volume_fraction", 12)));
  assert_true(isnan(bcs_curves_value_at(r, "cavity_volume_fraction", 18)));
  assert_float_equal(bcs_curves_value_at(r, "rho_centre", 18), 150.0, 1e-12);
  const char *l = "time_h,v\n0,1\n10,\n";
  assert_true(isnan(bcs_curves_value_at(l, "v", 10)));
}

static void put(const char *dir, const char *name, const char *text) {
  char p[4300];
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_write_text(bcs_path(p, sizeof p, dir, name), text, &e), BCS_OK);
}

static void test_collect_states(void **st) {
  (void)st;
  bcs_design d;
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_design_parse("{\"kind\": \"grid\", \"vary\": {\"cbvp\": [1, 2, 3, 4, 5]}}",
                                    NULL, NULL, &d, &e), BCS_OK);
  char out[4300], row[4300];
  bcs_path(out, sizeof out, TMPD, "study");
  char host[128] = "";
  gethostname(host, sizeof host - 1);
  for (int i = 0; i < 5; i++) {
    bcs_row_dir(out, i, d.nrows, row, sizeof row);
    assert_int_equal(bcs_mkdirs(row, &e), BCS_OK);
    put(row, "input.json", i == 4 ? "{\"cbvp\": 99}" : d.row_json[i]);
  }
  /* 0 complete */
  bcs_row_dir(out, 0, d.nrows, row, sizeof row);
  put(row, "status.json", "{\"status\": \"complete\", \"attempts\": 2, \"wall_s\": 12.5}");
  put(row, "report.json", "{}");
  put(row, "curves.csv", "time_h,dt_h,cavity_volume_fraction\n0,0,1\n168,1,0.7\n384,1,0.3\n672,1,0.25\n");
  put(row, "metrics.csv", "metric,value,unit\npartial,0,bool\ncavity_volume_fraction_min,0.25,1\n"
                          "time_last,672,h\nmax_inward_displacement_last,3.5,mm\nrisk_category,moderate,\n");
  /* 1 failed */
  bcs_row_dir(out, 1, d.nrows, row, sizeof row);
  put(row, "status.json", "{\"status\": \"failed\", \"attempts\": 1, \"wall_s\": 1, \"error\": \"solve stage: no convergence, at 3 h\"}");
  /* 2 running in this very process (alive) */
  bcs_row_dir(out, 2, d.nrows, row, sizeof row);
  char s[512];
  snprintf(s, sizeof s, "{\"status\": \"running\", \"attempts\": 1, \"host\": \"%s\", \"pid\": %ld}", host, (long)getpid());
  put(row, "status.json", s);
  /* 3 running but its process is gone, with a checkpoint: interrupted (pending) */
  bcs_row_dir(out, 3, d.nrows, row, sizeof row);
  snprintf(s, sizeof s, "{\"status\": \"running\", \"attempts\": 1, \"host\": \"%s\", \"pid\": 999999999}", host);
  put(row, "status.json", s);
  put(row, "checkpoint.h5", "x");
  bcs_row_state rs;
  bcs_row_state_read(row, d.row_json[3], d.row_geom[3], &rs);
  assert_int_equal(rs.status, BCS_ROW_PENDING);
  assert_true(rs.interrupted);
  /* 3 again: recorded failed because its supervisor was killed (the session ended): an
   * interruption, pending and resumed, not kept as a model failure */
  put(row, "status.json", "{\"status\": \"failed\", \"attempts\": 1, \"error\": \"row supervisor "
                          "killed by signal 9\"}");
  bcs_row_state_read(row, d.row_json[3], d.row_geom[3], &rs);
  assert_int_equal(rs.status, BCS_ROW_PENDING);
  assert_true(rs.interrupted);
  snprintf(s, sizeof s, "{\"status\": \"running\", \"attempts\": 1, \"host\": \"%s\", \"pid\": 999999999}", host);
  put(row, "status.json", s);
  /* 4: input.json of another patient (the design changed): stale, pending */
  bcs_row_dir(out, 4, d.nrows, row, sizeof row);
  put(row, "status.json", "{\"status\": \"complete\"}");
  put(row, "report.json", "{}");
  bcs_row_state_read(row, d.row_json[4], d.row_geom[4], &rs);
  assert_true(rs.stale);
  assert_int_equal(rs.status, BCS_ROW_PENDING);
  int counts[4];
  assert_int_equal(bcs_cohort_collect(&d, out, counts, &e), BCS_OK);
  assert_int_equal(counts[BCS_ROW_COMPLETE], 1);
  assert_int_equal(counts[BCS_ROW_FAILED], 1);
  assert_int_equal(counts[BCS_ROW_RUNNING], 1);
  assert_int_equal(counts[BCS_ROW_PENDING], 2);
  char p[4300], *csv = NULL;
  size_t n;
  assert_int_equal(bcs_read_text(bcs_path(p, sizeof p, out, "cohort.csv"), &csv, &n, &e), BCS_OK);
  bcs_csv_table t;
  assert_int_equal(bcs_csv_parse(csv, "cohort.csv", &t, &e), BCS_OK);
  assert_int_equal(t.nrows, 5);
  int cs = -1, ce = -1, c168 = -1, c672 = -1, c2688 = -1, cmin = -1, cdent = -1, crisk = -1, cw = -1;
  for (int j = 0; j < t.ncols; j++) {
    const char *h = bcs_csv_get(&t, 0, j);
    if (!strcmp(h, "status")) cs = j;
    if (!strcmp(h, "error")) ce = j;
    if (!strcmp(h, "vv0_168h")) c168 = j;
    if (!strcmp(h, "vv0_672h")) c672 = j;
    if (!strcmp(h, "vv0_2688h")) c2688 = j;
    if (!strcmp(h, "vv0_min")) cmin = j;
    if (!strcmp(h, "dent_depth_mm")) cdent = j;
    if (!strcmp(h, "risk")) crisk = j;
    if (!strcmp(h, "wall_s")) cw = j;
  }
  assert_true(cs >= 0 && ce >= 0 && c168 >= 0 && c672 >= 0 && c2688 >= 0 && cmin >= 0 && cdent >= 0 && crisk >= 0);
  const char *want[5] = {"complete", "failed", "running", "pending", "pending"};
  for (int i = 0; i < 5; i++) {
    char idx[8];
    snprintf(idx, sizeof idx, "%d", i);
    assert_string_equal(bcs_csv_get(&t, i + 1, 0), idx);
    assert_string_equal(bcs_csv_get(&t, i + 1, cs), want[i]);
  }
  assert_string_equal(bcs_csv_get(&t, 1, c168), "0.7");
  assert_string_equal(bcs_csv_get(&t, 1, c672), "0.25");
  assert_string_equal(bcs_csv_get(&t, 1, c2688), ""); /* the run ended at 672 h */
  assert_string_equal(bcs_csv_get(&t, 1, cmin), "0.25");
  assert_string_equal(bcs_csv_get(&t, 1, cdent), "3.5");
  assert_string_equal(bcs_csv_get(&t, 1, crisk), "moderate");
  assert_string_equal(bcs_csv_get(&t, 1, cw), "12.5");
  assert_string_equal(bcs_csv_get(&t, 2, ce), "solve stage: no convergence, at 3 h");
  bcs_csv_free(&t);
  free(csv);
  bcs_design_free(&d);
}

/* rows share resolved parameter sets (a small cache): more distinct sets than the cache holds,
 * repeats, and a bad value after the cache has turned over are all judged as on their own */
static void test_validate_set_cache(void **st) {
  (void)st;
  bcs_design d;
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_design_parse("{\"kind\": \"grid\", \"vary\": {\"t_rho\": [2e-7, 2.1e-7, "
                                    "2.2e-7, 2.3e-7, 2.4e-7, 2.5e-7, 2e-7, 2.2e-7, -1e-7]}}", NULL,
                                    NULL, &d, &e), BCS_OK);
  for (int i = 0; i < 8; i++) assert_int_equal(bcs_design_validate(&d, i, &e), BCS_OK);
  assert_int_equal(bcs_design_validate(&d, -1, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "design row 8"));
  assert_non_null(strstr(e.msg, "t_rho"));
  bcs_design_free(&d);
}

/* every design shipped in cohorts/designs/ expands and validates */
static void test_shipped_designs(void **st) {
  (void)st;
  const char *src = getenv("BCS_SOURCE_DIR");
  if (!src) skip();
  static const char *names[] = {"cbvp.json", "fibroglandular.json", "location.json",
                                "cbvp_location.json", "sensitivity_lhs.json"};
  static const int rows[] = {9, 11, 5, 25, 20};
  for (int k = 0; k < 5; k++) {
    char p[4300];
    snprintf(p, sizeof p, "%s/cohorts/designs/%s", src, names[k]);
    bcs_design d;
    bcs_err e;
    bcs_err_clear(&e);
    if (bcs_design_load(p, NULL, &d, &e) || bcs_design_validate(&d, -1, &e))
      fail_msg("%s: %s", names[k], e.msg);
    assert_int_equal(d.nrows, rows[k]);
    bcs_design_free(&d);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_csv_quotes_crlf),
      cmocka_unit_test(test_lhs_strata_and_seed),
      cmocka_unit_test(test_lhs_maximin),
      cmocka_unit_test(test_grid_order_and_params),
      cmocka_unit_test(test_design_errors_name_row_and_field),
      cmocka_unit_test(test_table_csv_and_lhs_design),
      cmocka_unit_test(test_curves_value_at),
      cmocka_unit_test(test_collect_states),
      cmocka_unit_test(test_validate_set_cache),
      cmocka_unit_test(test_shipped_designs),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
