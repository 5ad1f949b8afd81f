/* test_cohort_determinism.c - a cohort is deterministic (issue 12), through the real binary
 * ($BCSPLAN): one small design (3 table rows: two CBVPs, and one with a model parameter set),
 * coarse fidelity to 6 h, run three times into three folders: twice with --jobs 1, each with a
 * mesh cache of its own (so every mesh is made afresh), and once with --jobs 2 (rows in
 * parallel).  cohort.csv is byte-identical between the three once its wall-time column
 * (wall_s) is removed, and every row's curves.csv and metrics.csv are byte-identical.
 * About a minute on 2 busy cores. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "test_run_util.h"

/* Index of the header field `name` in CSV text (header fields are plain), -1 if absent. */
static int column_of(const char *csv, const char *name) {
  size_t len = strlen(name);
  int col = 0;
  for (const char *p = csv; *p && *p != '\n'; col++) {
    const char *q = p;
    while (*q && *q != ',' && *q != '\n') q++;
    if ((size_t)(q - p) == len && !strncmp(p, name, len)) return col;
    p = *q == ',' ? q + 1 : q;
  }
  return -1;
}

/* CSV text without field `col` of every record (quoted fields, "" escapes, line breaks in
 * quotes understood).  Caller frees. */
static char *drop_column(const char *csv, int col) {
  char *out = malloc(strlen(csv) + 1), *w = out;
  int field = 0, quoted = 0;
  for (const char *p = csv; *p; p++) {
    char c = *p;
    if (quoted) {
      if (c == '"' && p[1] == '"') {
        if (field != col) *w++ = c, *w++ = c;
        p++;
        continue;
      }
      if (c == '"') quoted = 0;
      if (field != col) *w++ = c;
      continue;
    }
    if (c == '"') {
      quoted = 1;
      if (field != col) *w++ = c;
    } else if (c == ',') {
      /* the comma before the dropped field goes with it (or the one after, for field 0) */
      if (field + 1 != col && !(col == 0 && field == 0)) *w++ = c;
      field++;
    } else if (c == '\n') {
      *w++ = c;
      field = 0;
    } else if (field != col) {
      *w++ = c;
    }
  }
  *w = '\0';
  return out;
}

static void test_drop_column(void **st) {
  (void)st;
  const char *t = "a,wall_s,b\n1,\"x,\"\"y\",2\n3,4.5,\"p\nq\"\n";
  assert_int_equal(column_of(t, "wall_s"), 1);
  assert_int_equal(column_of(t, "b"), 2);
  assert_int_equal(column_of(t, "nope"), -1);
  char *d = drop_column(t, 1);
  assert_string_equal(d, "a,b\n1,2\n3,\"p\nq\"\n");
  free(d);
  d = drop_column(t, 0);
  assert_string_equal(d, "wall_s,b\n\"x,\"\"y\",2\n4.5,\"p\nq\"\n");
  free(d);
  d = drop_column(t, 2);
  assert_string_equal(d, "a,wall_s\n1,\"x,\"\"y\"\n3,4.5\n");
  free(d);
}

static int setup(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  if (!BIN) return -1;
  snprintf(TMP, sizeof TMP, "/tmp/bcs_cohort_det_XXXXXX");
  return mkdtemp(TMP) ? 0 : -1;
}

static int teardown(void **st) {
  (void)st;
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMP);
  return system(cmd) == 0 ? 0 : -1;
}

/* Run the design into TMP/<name> with its own mesh cache TMP/cache-<name>. */
static void study(const char *design, const char *name, const char *jobs) {
  char out[4200], cache[4200];
  snprintf(out, sizeof out, "%s/%s", TMP, name);
  snprintf(cache, sizeof cache, "%s/cache-%s", TMP, name);
  setenv("BCS_CACHE_DIR", cache, 1);
  int rc = run((const char *[]){"cohort", design, "--out", out, "--fidelity", "coarse", "--until",
                                "6", "--jobs", jobs, NULL});
  if (rc != 0) fprintf(stderr, "%s\n%s\n", OUT, ERR);
  assert_int_equal(rc, 0);
}

static char *cohort_csv_without_wall(const char *name) {
  char path[4300];
  snprintf(path, sizeof path, "%s/%s/cohort.csv", TMP, name);
  char *t = slurp(path);
  assert_non_null(t);
  int col = column_of(t, "wall_s");
  assert_true(col > 0);
  char *d = drop_column(t, col);
  assert_null(strstr(d, "wall_s"));
  free(t);
  return d;
}

static void assert_same_row_file(const char *a, const char *b, int row, const char *file) {
  char pa[4300], pb[4300];
  snprintf(pa, sizeof pa, "%s/%s/rows/%04d/%s", TMP, a, row, file);
  snprintf(pb, sizeof pb, "%s/%s/rows/%04d/%s", TMP, b, row, file);
  char *x = slurp(pa), *y = slurp(pb);
  assert_non_null(x);
  assert_non_null(y);
  assert_true(strlen(x) > 20);
  if (strcmp(x, y)) fail_msg("%s and %s differ", pa, pb);
  free(x);
  free(y);
}

static void test_cohort_twice(void **st) {
  (void)st;
  char design[4200];
  snprintf(design, sizeof design, "%s/design.json", TMP);
  FILE *f = fopen(design, "w");
  assert_non_null(f);
  fputs("{\"kind\": \"table\", \"name\": \"determinism\",\n"
        " \"rows\": [{\"cbvp\": 1}, {\"cbvp\": 4}, {\"cbvp\": 2, \"t_rho\": 3e-7}]}\n", f);
  fclose(f);
  study(design, "a", "1");
  study(design, "b", "1");
  study(design, "c", "2");
  char *a = cohort_csv_without_wall("a"), *b = cohort_csv_without_wall("b"),
       *c = cohort_csv_without_wall("c");
  /* three complete rows: header + 3 records */
  int lines = 0;
  for (const char *p = a; *p; p++) lines += *p == '\n';
  assert_int_equal(lines, 4);
  assert_non_null(strstr(a, ",complete,"));
  assert_string_equal(a, b);
  assert_string_equal(a, c);
  free(a), free(b), free(c);
  for (int r = 0; r < 3; r++) {
    assert_same_row_file("a", "b", r, "curves.csv");
    assert_same_row_file("a", "c", r, "curves.csv");
    assert_same_row_file("a", "b", r, "metrics.csv");
    assert_same_row_file("a", "c", r, "metrics.csv");
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_drop_column),
      cmocka_unit_test(test_cohort_twice),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
