/* fuzz_cohort_design.c - libFuzzer target: a cohort design file (`bcsplan cohort DESIGN`),
 * through bcs_design_parse and bcs_design_validate (every row, with the patient inputs' and
 * the parameter set's rules) as the cohort command calls them; no row is run.
 *
 * Input: the design's JSON text, then optionally a NUL byte and the text of "rows.csv", which
 * is written next to the design file (so {"kind": "table", "csv": "rows.csv"} reads it and the
 * CSV reader is fuzzed too).  Inputs of length divisible by 3 are parsed with the command-line
 * overrides --until 6 --fidelity coarse.
 *
 * Properties: an error carries a message; a design that parses has at least one row, every
 * row's patient text and values; its self-contained form (design.json of a study, which
 * `--row I` and the Slurm tasks re-read) parses again to the same rows, byte for byte.
 *
 * The work a valid design legitimately asks for is bounded here (grid / table rows, hypercube
 * samples^2 x candidates), so that a timeout or out-of-memory is a finding, not a large study
 * (the parser's own limits are up to 10^6 rows).  FZ_VERBOSE=1 prints each input's outcome. */
#include <json-c/json.h>

#include "bcs_cohort.h"
#include "fuzz_util.h"

#define FZ_MAX_ROWS 200
#define FZ_MAX_LHS_WORK 4000000.0 /* samples^2 * candidates */

static long long fz_array_len(json_object *o, const char *key) {
  json_object *v;
  if (!json_object_object_get_ex(o, key, &v) || !json_object_is_type(v, json_type_array)) return 0;
  return (long long)json_object_array_length(v);
}

/* 1 if the design asks for more work than the fuzz budget (see the top). */
static int fz_too_big(const char *text, const char *csv, size_t ncsv) {
  size_t lines = 0;
  for (size_t i = 0; i < ncsv; i++) lines += csv[i] == '\n' || csv[i] == '\r';
  if (lines > FZ_MAX_ROWS) return 1;
  json_object *o = json_tokener_parse(text);
  if (!o) return 0;
  int big = 0;
  if (json_object_is_type(o, json_type_object)) {
    if (fz_array_len(o, "rows") > FZ_MAX_ROWS) big = 1;
    json_object *vary, *v;
    if (json_object_object_get_ex(o, "vary", &vary) && json_object_is_type(vary, json_type_object)) {
      double prod = 1;
      json_object_object_foreach(vary, k, l) {
        (void)k;
        if (json_object_is_type(l, json_type_array)) prod *= (double)json_object_array_length(l);
      }
      if (prod > FZ_MAX_ROWS) big = 1;
    }
    double samples = 1, cand = 100;
    if (json_object_object_get_ex(o, "samples", &v)) samples = json_object_get_double(v);
    if (json_object_object_get_ex(o, "candidates", &v)) cand = json_object_get_double(v);
    if (samples > FZ_MAX_ROWS || samples * samples * cand > FZ_MAX_LHS_WORK) big = 1;
  }
  json_object_put(o);
  return big;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n) {
  const uint8_t *nul = memchr(data, 0, n);
  size_t ntext = nul ? (size_t)(nul - data) : n;
  const char *csv = nul ? (const char *)nul + 1 : "";
  size_t ncsv = nul ? n - ntext - 1 : 0;
  char *text = malloc(ntext + 1);
  if (!text) abort();
  memcpy(text, data, ntext);
  text[ntext] = '\0';
  if (fz_too_big(text, csv, ncsv)) {
    free(text);
    return 0;
  }
  char path[512], csv_path[512];
  fz_write("rows.csv", (const uint8_t *)csv, ncsv, csv_path, sizeof csv_path);
  snprintf(path, sizeof path, "%s/design.json", fz_folder());

  bcs_design_opts opt;
  memset(&opt, 0, sizeof opt);
  if (n % 3 == 0) {
    opt.has_until = opt.has_fidelity = 1;
    opt.until_h = 6;
    snprintf(opt.fidelity, sizeof opt.fidelity, "coarse");
  }
  static bcs_design d, d2;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_design_parse(text, path, &opt, &d, &e);
  free(text);
  if (getenv("FZ_VERBOSE")) fprintf(stderr, "parse: %s\n", rc ? e.msg : "ok");
  if (rc != BCS_OK) {
    if (!e.msg[0]) abort();
    return 0;
  }
  if (d.nrows < 1 || !d.row_json || !d.row_val || !d.row_line || !d.design_json) abort();
  for (int i = 0; i < d.nrows; i++) {
    if (!d.row_json[i]) abort();
    for (int j = 0; j < d.nvars; j++)
      if (!d.row_val[(size_t)i * d.nvars + j]) abort();
  }
  /* the self-contained design gives the same rows (it already holds the overrides) */
  bcs_err_clear(&e);
  rc = bcs_design_parse(d.design_json, path, NULL, &d2, &e);
  if (rc != BCS_OK) abort();
  if (d2.nrows != d.nrows || d2.nvars != d.nvars) abort();
  for (int i = 0; i < d.nrows; i++)
    if (strcmp(d.row_json[i], d2.row_json[i])) abort();
  bcs_design_free(&d2);

  bcs_err_clear(&e);
  rc = bcs_design_validate(&d, -1, &e);
  if (getenv("FZ_VERBOSE")) fprintf(stderr, "%d rows, validate: %s\n", d.nrows, rc ? e.msg : "ok");
  if (rc != BCS_OK && !e.msg[0]) abort();
  bcs_design_free(&d);
  return 0;
}
