/* band.c - `bcsplan band DIR --posterior FILE.csv`: the uncertainty band of a finished run.
 *
 * The patient of DIR (patient.json) is run again, as a cohort in DIR/band/, once per parameter
 * sample of FILE.csv (bcsplan calibrate's posterior.csv: samples of the calibrated parameters
 * consistent with the calibration data).  At each saved time of DIR's curve the band is the
 * lowest and highest V/V0 of the K sample runs (with K equally weighted samples a new sample
 * falls inside with probability (K - 1) / (K + 1): 88 % for K = 16), and the same for the dent
 * depth and the nipple displacement.  DIR/band.csv, DIR/band.json; then DIR's report is
 * rewritten and shows the band, and its risk summary says when the band straddles a category
 * threshold.  The discretisation error of the fidelity level is not in the band (the report
 * states it separately). */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_report.h"
#include "bcs_strbuf.h"

static const char USAGE[] = "usage: bcsplan band DIR [--posterior FILE.csv] [--jobs J]";

static double jget(json_object *o, const char *k) {
  json_object *v = NULL;
  return json_object_object_get_ex(o, k, &v) ? json_object_get_double(v) : NAN;
}

static const char *jstr(json_object *o, const char *k) {
  json_object *v = NULL;
  return json_object_object_get_ex(o, k, &v) ? json_object_get_string(v) : NULL;
}

/* The run's parameter set when it came from a user's file: patient.json keeps only the file's
 * name, so the set is rebuilt from DIR/params.json (its base and every override), minus the
 * parameters the posterior varies (names[nn]). */
static int params_from_run(const char *dir, const char names[][64], int nn, bcs_sbuf *b, bcs_err *e) {
  char path[4300];
  json_object *p = json_object_from_file(bcs_path(path, sizeof path, dir, "params.json"));
  json_object *base = NULL, *ov = NULL;
  if (!p || !json_object_object_get_ex(p, "base", &base) || !json_object_object_get_ex(p, "overrides", &ov) ||
      !json_object_is_type(ov, json_type_array)) {
    if (p) json_object_put(p);
    return bcs_fail(e, BCS_ESTATE, "%s/params.json: no readable \"base\" and \"overrides\" (the run's "
                    "parameter set came from a file; re-plan the run)", dir);
  }
  bcs_sb_printf(b, ", \"params\": ");
  bcs_sb_json_str(b, json_object_get_string(base));
  for (size_t i = 0; i < json_object_array_length(ov); i++) {
    json_object *o = json_object_array_get_idx(ov, i), *nm = NULL, *v = NULL;
    if (!json_object_object_get_ex(o, "name", &nm) || !json_object_object_get_ex(o, "value", &v)) continue;
    const char *name = json_object_get_string(nm);
    int varied = 0;
    for (int k = 0; k < nn; k++) varied |= !strcmp(names[k], name);
    if (!varied) bcs_sb_printf(b, ", \"%s\": %.17g", name, json_object_get_double(v));
  }
  json_object_put(p);
  return BCS_OK;
}

/* The patient file that reproduces DIR's patient (centre through clock, distance and depth);
 * names[nn]: the parameters the posterior varies. */
static int patient_json(const char *dir, const char names[][64], int nn, bcs_sbuf *b, bcs_err *e) {
  char path[4300];
  json_object *p = json_object_from_file(bcs_path(path, sizeof path, dir, "patient.json"));
  if (!p) return bcs_fail(e, BCS_ESTATE, "%s: no readable patient.json (run `bcsplan plan ... --out %s` first)", dir, dir);
  json_object *v = NULL;
  int rc = BCS_OK;
  if (json_object_object_get_ex(p, "mesh_file", &v) || json_object_object_get_ex(p, "imported_mesh", &v) ||
      json_object_object_get_ex(p, "cavity_rotation", &v) || json_object_object_get_ex(p, "rotation_deg", &v)) {
    rc = bcs_fail(e, BCS_EINPUT, "%s: band supports the parametric breast with an axis-aligned cavity "
                  "(this run has an imported mesh or a rotated cavity)", dir);
    goto out;
  }
  const char *side = jstr(p, "side"), *cav = jstr(p, "cavity_shape"), *fid = jstr(p, "fidelity"),
             *par = jstr(p, "params");
  double cbvp = jget(p, "cbvp_pct"), clk = jget(p, "clock_h"), dist = jget(p, "distance_mm"),
         depth = jget(p, "depth_mm"), f = jget(p, "fibro_frac"), bv = jget(p, "breast_volume_mm3"),
         until = jget(p, "until_h");
  if (!side || !cav || !fid || !isfinite(cbvp) || !isfinite(clk) || !isfinite(dist) || !isfinite(depth) ||
      !isfinite(f) || !isfinite(bv) || !isfinite(until)) {
    rc = bcs_fail(e, BCS_ESTATE, "%s/patient.json lacks a field band needs (cbvp_pct, side, clock_h, "
                  "distance_mm, depth_mm, fibro_frac, breast_volume_mm3, until_h, fidelity)", dir);
    goto out;
  }
  bcs_sb_printf(b, "{\"cbvp\": %.17g, \"side\": \"%s\", \"clock\": %.17g, \"distance\": %.17g, "
                "\"depth\": %.17g, \"fibroglandular\": %.17g, \"breast_volume\": %.17g, \"cavity\": \"%s\"",
                cbvp, side, clk, dist, depth, 100 * f, bv / 1000, cav);
  if (!strcmp(cav, "ellipsoid")) {
    json_object *ax = NULL;
    if (json_object_object_get_ex(p, "axes_ratio", &ax) && json_object_array_length(ax) == 3)
      bcs_sb_printf(b, ", \"axes\": [%.17g, %.17g, %.17g]",
                    json_object_get_double(json_object_array_get_idx(ax, 0)),
                    json_object_get_double(json_object_array_get_idx(ax, 1)),
                    json_object_get_double(json_object_array_get_idx(ax, 2)));
  }
  bcs_sb_printf(b, ", \"fidelity\": \"%s\", \"until\": %.17g", fid, until);
  if (par && (strchr(par, '/') || strstr(par, ".json"))) {
    rc = params_from_run(dir, names, nn, b, e);
  } else if (par) {
    bcs_sb_printf(b, ", \"params\": ");
    bcs_sb_json_str(b, par);
  }
  bcs_sb_printf(b, "}");
out:
  json_object_put(p);
  return rc;
}

/* posterior.csv -> design rows (comment lines '#', a header of parameter names, numbers). */
static int posterior_rows(const char *file, bcs_sbuf *b, int *n, char names[16][64], int *nnames,
                          bcs_err *e) {
  char *text = NULL;
  size_t len;
  BCS_TRY(bcs_read_text(file, &text, &len, e));
  int nn = 0, rc = BCS_OK;
  *n = 0;
  for (char *l = text; l && *l && !rc;) {
    char *nl = strchr(l, '\n');
    if (nl) *nl = 0;
    if (*l && *l != '#') {
      if (!nn) {
        for (char *tok = strtok(l, ","); tok && nn < 16; tok = strtok(NULL, ","))
          snprintf(names[nn++], sizeof names[0], "%s", tok);
      } else {
        bcs_sb_printf(b, "%s\n  {", *n ? "," : "");
        int k = 0;
        for (char *tok = strtok(l, ","); tok; tok = strtok(NULL, ","), k++) {
          char *end;
          double v = strtod(tok, &end);
          if (end == tok || !isfinite(v) || k >= nn) {
            rc = bcs_fail(e, BCS_EINPUT, "%s: sample %d: '%s' is not a number under a header name", file, *n + 1, tok);
            break;
          }
          bcs_sb_printf(b, "%s\"%s\": %.17g", k ? ", " : "", names[k], v);
        }
        if (!rc && k != nn) rc = bcs_fail(e, BCS_EINPUT, "%s: sample %d has %d values for %d names", file, *n + 1, k, nn);
        bcs_sb_printf(b, "}");
        (*n)++;
      }
    }
    l = nl ? nl + 1 : NULL;
  }
  free(text);
  *nnames = nn;
  if (!rc && *n < 2) rc = bcs_fail(e, BCS_EINPUT, "%s: a band needs at least 2 parameter samples (have %d)", file, *n);
  return rc;
}

static int cmp_d(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static int col(const bcs_csv_table *t, const char *name) {
  for (int c = 0; c < t->ncols; c++)
    if (!strcmp(bcs_csv_get(t, 0, c), name)) return c;
  return -1;
}

/* band.csv / band.json from the sample runs at the times of DIR's own curve. */
static int summarise(const char *dir, const char *bdir, const char *post, bcs_err *e) {
  char path[4300], *text = NULL, *main_cv = NULL;
  size_t n;
  bcs_csv_table t = {0};
  BCS_TRY(bcs_read_text(bcs_path(path, sizeof path, bdir, "cohort.csv"), &text, &n, e));
  int rc = bcs_csv_parse(text, path, &t, e);
  free(text);
  if (rc) return rc;
  if (!rc) rc = bcs_read_text(bcs_path(path, sizeof path, dir, "curves.csv"), &main_cv, &n, e);
  int cs = col(&t, "status"), cf = col(&t, "folder"), cd = col(&t, "dent_depth_mm"),
      cn = col(&t, "nipple_displacement_mm");
  char **cv = calloc(t.nrows + 1, sizeof *cv);
  double dent[2] = {INFINITY, -INFINITY}, nip[2] = {INFINITY, -INFINITY};
  int k = 0, failed = 0;
  for (int r = 0; !rc && cv && r < t.nrows; r++) {
    const char *status = cs >= 0 ? bcs_csv_get(&t, r + 1, cs) : "";
    if (strcmp(status, "complete")) {
      if (strcmp(status, "failed")) {
        rc = bcs_fail(e, BCS_ESTATE, "band: sample run %d in %s has status '%s' (not ended: re-run "
                      "bcsplan band to finish it)", r, bdir, status);
        break;
      }
      failed++;
      continue;
    }
    char rd[4300];
    bcs_path(rd, sizeof rd, bdir, bcs_csv_get(&t, r + 1, cf));
    if ((rc = bcs_read_text(bcs_path(path, sizeof path, rd, "curves.csv"), &cv[k], &n, e))) break;
    k++;
    double dv = cd >= 0 ? strtod(bcs_csv_get(&t, r + 1, cd), NULL) : NAN;
    double nv = cn >= 0 ? strtod(bcs_csv_get(&t, r + 1, cn), NULL) : NAN;
    dent[0] = fmin(dent[0], dv), dent[1] = fmax(dent[1], dv);
    nip[0] = fmin(nip[0], nv), nip[1] = fmax(nip[1], nv);
  }
  if (!rc && k < 2) rc = bcs_fail(e, BCS_ENUM, "band: only %d of the %d sample runs completed (see %s/cohort.csv)", k, t.nrows, bdir);
  bcs_sbuf b = {0}, j = {0};
  if (!rc) {
    bcs_sb_printf(&b, "# V/V0 over %d runs at parameter samples of %s: lowest, median, highest\n"
                  "time_h,vv0_lo,vv0_median,vv0_hi\n", k, post);
    double vals[1024];
    for (const char *l = strchr(main_cv, '\n'); l && l[1]; l = strchr(l + 1, '\n')) {
      double tt = strtod(l + 1, NULL);
      int m = 0;
      for (int q = 0; q < k && q < 1024; q++) {
        double v = bcs_curves_value_at(cv[q], "cavity_volume_fraction", tt);
        if (isfinite(v)) vals[m++] = v;
      }
      if (m < k) continue; /* a time some sample run does not reach */
      qsort(vals, m, sizeof(double), cmp_d);
      double med = m % 2 ? vals[m / 2] : 0.5 * (vals[m / 2 - 1] + vals[m / 2]);
      bcs_sb_printf(&b, "%.10g,%.10g,%.10g,%.10g\n", tt, vals[0], med, vals[m - 1]);
    }
    double cover = 100.0 * (k - 1) / (k + 1);
    bcs_sb_printf(&j, "{\n  \"samples\": %d,\n  \"failed_samples\": %d,\n  \"posterior\": ", k, failed);
    bcs_sb_json_str(&j, post);
    bcs_sb_printf(&j, ",\n  \"definition\": \"lowest to highest of %d runs of this patient at parameter "
                  "samples consistent with the calibration data (bcsplan calibrate posterior.csv): a new "
                  "sample falls inside with probability (K-1)/(K+1) = %.0f %%; the fidelity level's "
                  "discretisation error is not included%s\",\n", k, cover,
                  failed ? "; samples whose run failed (the model broke down there) are not in "
                           "the band, see failed_samples" : "");
    bcs_sb_printf(&j, "  \"dent_depth_mm\": {\"lo\": %.6g, \"hi\": %.6g},\n  \"nipple_displacement_mm\": "
                  "{\"lo\": %.6g, \"hi\": %.6g}\n}\n", dent[0], dent[1], nip[0], nip[1]);
    if (b.oom || j.oom) rc = bcs_fail(e, BCS_ENOMEM, "out of memory");
    if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "band.csv"), b.s, e);
    if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "band.json"), j.s, e);
    if (!rc)
      printf("band: %d sample runs (%d failed): dent depth %.2f-%.2f mm, nipple displacement %.2f-%.2f mm "
             "-> %s/band.csv, band.json\n", k, failed, dent[0], dent[1], nip[0], nip[1], dir);
  }
  free(b.s), free(j.s);
  for (int q = 0; cv && q < k; q++) free(cv[q]);
  free(cv);
  free(main_cv);
  bcs_csv_free(&t);
  return rc;
}

/* Without --posterior: the posterior shipped with the run's parameter set,
 * DATA/params/NAME.posterior.csv (NAME the set's name, or a set file's base name without
 * .json: a shipped set given by its path finds its samples too). */
static int shipped_posterior(const char *dir, char *out, size_t n, bcs_err *e) {
  char path[4300];
  json_object *p = json_object_from_file(bcs_path(path, sizeof path, dir, "patient.json"));
  if (!p) return bcs_fail(e, BCS_ESTATE, "%s: no readable patient.json (run `bcsplan plan ... --out %s` first)", dir, dir);
  const char *par = jstr(p, "params");
  char set[4096];
  snprintf(set, sizeof set, "%s", par && *par ? par : "harbin2023");
  json_object_put(p);
  /* patient.json keeps a file's base name only: look in the data folder's params/ */
  const char *base = strrchr(set, '/') ? strrchr(set, '/') + 1 : set;
  char stem[4096];
  snprintf(stem, sizeof stem, "%s", base);
  size_t l = strlen(stem);
  if (l > 5 && !strcmp(stem + l - 5, ".json")) stem[l - 5] = '\0';
  snprintf(out, n, "%s/params/%s.posterior.csv", bcs_data_dir(), stem);
  if (!bcs_exists(out))
    return bcs_fail(e, BCS_EINPUT, "band: the run's parameter set '%s' ships no posterior samples "
                    "(looked for %s): give --posterior FILE.csv, e.g. a calibration's "
                    "posterior.csv (%s)", par && *par ? par : "harbin2023", out, USAGE);
  return BCS_OK;
}

int bcs_band_main(int argc, char **argv, bcs_err *e) {
  const char *dir = NULL, *post = NULL, *jobs = "1";
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--posterior") && v) post = v, i++;
    else if (!strcmp(a, "--jobs") && v) jobs = v, i++;
    else if (a[0] != '-' && !dir) dir = a;
    else return bcs_fail(e, BCS_EINPUT, "band: unexpected argument '%s' (%s)", a, USAGE);
  }
  if (!dir) return bcs_fail(e, BCS_EINPUT, "band: give DIR (%s)", USAGE);
  static char shipped[4400];
  if (!post) {
    BCS_TRY(shipped_posterior(dir, shipped, sizeof shipped, e));
    post = shipped;
    printf("band: the posterior samples shipped with the run's parameter set: %s\n", post);
  }
  bcs_sbuf fixed = {0}, rows = {0}, des = {0};
  char names[16][64];
  int n = 0, nn = 0, rc = posterior_rows(post, &rows, &n, names, &nn, e);
  if (!rc) rc = patient_json(dir, (const char(*)[64])names, nn, &fixed, e);
  char dpath[4300], bdir[4300];
  bcs_path(dpath, sizeof dpath, dir, "band.design.json");
  bcs_path(bdir, sizeof bdir, dir, "band");
  if (!rc) {
    bcs_sb_printf(&des, "{\"kind\": \"table\", \"name\": \"uncertainty band: %d parameter samples\",\n"
                  " \"fixed\": %s,\n \"rows\": [%s\n]}\n", n, fixed.s, rows.s);
    rc = des.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(dpath, des.s, e);
  }
  if (!rc) {
    char *av[] = {"bcsplan", "cohort", dpath, "--out", bdir, "--jobs", (char *)jobs, NULL};
    rc = bcs_cohort_main(7, av, e);
    /* a sample at which the model breaks down (e.g. the cavity collapses) is a failed row, not
     * a failed band: the band is over the completed samples and says how many failed
     * (summarise refuses fewer than 2, or rows that did not end) */
    if (rc == BCS_ESTATE && strstr(e->msg, "rows failed")) {
      fprintf(stderr, "bcsplan: band: %s; the band is over the completed samples\n", e->msg);
      rc = BCS_OK;
    }
    if (rc) bcs_err_context(e, "band runs in %s", bdir);
  }
  if (!rc) rc = summarise(dir, bdir, post, e);
  if (!rc) rc = bcs_report_run(dir, e);
  if (!rc) printf("band: report rewritten with the band -> %s/report.html\n", dir);
  free(fixed.s), free(rows.s), free(des.s);
  return rc;
}
