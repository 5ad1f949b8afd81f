/* collect.c - DIR/cohort.csv and DIR/cohort.json from the row folders, in design order.
 *
 * Per row: its varied inputs (as the design gives them), status (complete | failed | running |
 * pending), the error of a failed row, wall time (all attempts), and from a complete row's
 * curves.csv and metrics.csv: the end time, V/V0 at 168, 384, 672 and 2688 h (linear in time
 * between saved rows; empty when the run ended earlier), minimum V/V0 and its time, centre
 * rho and phi at 4 and 16 weeks, dent depth (largest inward skin displacement), skin area
 * dented more than 1 mm, dent volume, nipple displacement and the skin's Hausdorff distance
 * at the last time, the risk category and the report's partial flag; and from the row's
 * patient.json (every row that got that far) the resolved geometry and material: CBVP
 * (computed for an imported mesh or surface), breast and cavity volumes, fibroglandular
 * percentage, Young's modulus and the imported mesh's hash (empty for the parametric
 * breast; rows with equal hashes ran on the same mesh).  Nothing but the row
 * folders is read, so --collect works on a study whose rows ran anywhere (Slurm). */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"

static const double VV0_TIMES[4] = {168, 384, 672, 2688};

/* metrics.csv keys copied into cohort.csv (column name, metrics.csv key). */
static const char *METRIC_COLS[][2] = {
    {"vv0_min", "cavity_volume_fraction_min"},
    {"vv0_min_time_h", "cavity_volume_fraction_min_time"},
    {"rho_centre_4wk", "rho_centre_week4"},
    {"phi_centre_4wk", "phi_centre_week4"},
    {"rho_centre_16wk", "rho_centre_week16"},
    {"phi_centre_16wk", "phi_centre_week16"},
    {"dent_depth_mm", "max_inward_displacement_last"},
    {"dent_area_gt1mm_cm2", "skin_area_inward_gt_1mm_last"},
    {"dent_volume_cm3", "dent_volume_last"},
    {"nipple_displacement_mm", "nipple_displacement_magnitude_last"},
    {"hausdorff_mm", "surface_hausdorff_distance_last"},
    {"risk", "risk_category"},
    {"partial", "partial"}};
#define NMETRIC ((int)(sizeof METRIC_COLS / sizeof METRIC_COLS[0]))

static char *slurp(const char *dir, const char *name) {
  char path[4300];
  char *s = NULL;
  size_t n;
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_read_text(bcs_path(path, sizeof path, dir, name), &s, &n, &e)) return NULL;
  return s;
}

double bcs_curves_value_at(const char *text, const char *column, double t) {
  if (!text) return NAN;
  const char *nl = strchr(text, '\n');
  if (!nl) return NAN;
  /* column index in the header */
  int col = -1, k = 0;
  size_t cl = strlen(column);
  for (const char *c = text; c < nl; k++) {
    size_t w = strcspn(c, ",\n");
    if (w == cl && !strncmp(c, column, cl)) col = k;
    c += w;
    if (*c == ',') c++;
    else break;
  }
  if (col < 0) return NAN;
  double t0 = NAN, v0 = NAN;
  for (const char *line = nl + 1; *line;) {
    char *end;
    double tt = strtod(line, &end);
    if (end == line) break;
    const char *c = line;
    for (int q = 0; q < col && c; q++) {
      c = strchr(c, ',');
      if (c) c++;
    }
    const char *eol = strchr(line, '\n');
    if (!c || (eol && c > eol)) break;
    /* an empty field is a quantity the run did not compute (e.g. V/V0 of the radial level) */
    double v = (*c == ',' || *c == '\n' || *c == '\r' || !*c) ? NAN : strtod(c, NULL);
    if (tt == t) return v;
    if (tt > t) return isfinite(t0) ? v0 + (v - v0) * (t - t0) / (tt - t0) : NAN;
    t0 = tt, v0 = v;
    if (!eol) break;
    line = eol + 1;
  }
  return NAN;
}

/* Value of key in metrics.csv text ("" if absent or empty). */
static void metric(const char *text, const char *key, char *out, size_t n) {
  out[0] = '\0';
  if (!text) return;
  size_t kl = strlen(key);
  for (const char *l = text; l && *l;) {
    if (!strncmp(l, key, kl) && l[kl] == ',') {
      const char *v = l + kl + 1;
      size_t w = strcspn(v, ",\r\n");
      snprintf(out, n, "%.*s", (int)w, v);
      return;
    }
    l = strchr(l, '\n');
    if (l) l++;
  }
}

static void num(bcs_sbuf *b, double v) {
  if (isfinite(v)) bcs_sb_printf(b, ",%.10g", v);
  else bcs_sb_printf(b, ",");
}

/* The resolved-patient columns from ROW/patient.json (empty when absent or stale). */
static void patient_cols(bcs_sbuf *c, const char *row, int stale) {
  char path[4300];
  json_object *o = stale ? NULL : json_object_from_file(bcs_path(path, sizeof path, row, "patient.json"));
  static const struct {
    const char *key;
    double scale;
  } K[] = {{"cbvp_pct", 1}, {"breast_volume_mm3", 1e-3}, {"cavity_volume_mm3", 1e-3},
           {"fibro_frac", 100}, {"E_MPa", 1000}};
  for (size_t k = 0; k < sizeof K / sizeof *K; k++) {
    json_object *v;
    if (o && json_object_object_get_ex(o, K[k].key, &v) &&
        (json_object_is_type(v, json_type_double) || json_object_is_type(v, json_type_int)))
      num(c, json_object_get_double(v) * K[k].scale);
    else
      bcs_sb_printf(c, ",");
  }
  json_object *h;
  if (o && json_object_object_get_ex(o, "mesh_hash", &h) && json_object_is_type(h, json_type_string)) {
    bcs_sb_printf(c, ",");
    bcs_csv_field(c, json_object_get_string(h));
  } else {
    bcs_sb_printf(c, ",");
  }
  if (o) json_object_put(o);
}

int bcs_cohort_collect(const bcs_design *d, const char *out_dir, int counts[4], bcs_err *e) {
  bcs_sbuf c = {0}, j = {0};
  int cnt[4] = {0, 0, 0, 0};
  double wall_total = 0;
  /* header */
  bcs_sb_printf(&c, "row,folder");
  for (int v = 0; v < d->nvars; v++) {
    bcs_sb_printf(&c, ",");
    bcs_csv_field(&c, d->var[v].name);
  }
  bcs_sb_printf(&c, ",status,error,wall_s,attempts,t_end_h");
  for (int k = 0; k < 4; k++) bcs_sb_printf(&c, ",vv0_%gh", VV0_TIMES[k]);
  for (int m = 0; m < NMETRIC; m++) bcs_sb_printf(&c, ",%s", METRIC_COLS[m][0]);
  bcs_sb_printf(&c, ",cbvp_pct,breast_volume_cm3,cavity_volume_cm3,fibro_pct,E_kPa,mesh_hash\n");
  bcs_sb_printf(&j, "{\n  \"name\": ");
  bcs_sb_json_str(&j, d->name);
  bcs_sb_printf(&j, ",\n  \"design_file\": ");
  bcs_sb_json_str(&j, d->path);
  bcs_sb_printf(&j, ",\n  \"kind\": \"%s\",\n  \"nrows\": %d,\n  \"variables\": [", d->kind, d->nrows);
  for (int v = 0; v < d->nvars; v++) {
    bcs_sb_printf(&j, "%s{\"name\": ", v ? ", " : "");
    bcs_sb_json_str(&j, d->var[v].name);
    bcs_sb_printf(&j, ", \"kind\": \"%s\"}", d->var[v].is_param ? "parameter" : "patient");
  }
  bcs_sb_printf(&j, "],\n");
  if (!strcmp(d->kind, "lhs"))
    bcs_sb_printf(&j, "  \"lhs\": {\"samples\": %d, \"seed\": %lu, \"candidates\": %d, "
                  "\"min_distance_unit_cube\": %.6g},\n", d->samples, d->seed, d->candidates,
                  d->lhs_min_dist);
  bcs_sb_printf(&j, "  \"rows\": [\n");
  double sum672 = 0, min672 = INFINITY, max672 = -INFINITY;
  int n672 = 0;
  for (int i = 0; i < d->nrows; i++) {
    char row[4200];
    bcs_row_dir(out_dir, i, d->nrows, row, sizeof row);
    bcs_row_state s;
    bcs_row_state_read(row, d->row_json[i], d->row_geom ? d->row_geom[i] : NULL, &s);
    cnt[s.status]++;
    wall_total += s.wall_s;
    const char *rel = row + strlen(out_dir) + 1;
    bcs_sb_printf(&c, "%d,%s", i, rel);
    for (int v = 0; v < d->nvars; v++) {
      bcs_sb_printf(&c, ",");
      bcs_csv_field(&c, d->row_val[(size_t)i * d->nvars + v]);
    }
    bcs_sb_printf(&c, ",%s,", bcs_row_status_name(s.status));
    bcs_csv_field(&c, s.status == BCS_ROW_FAILED ? s.error : "");
    if (s.attempts) bcs_sb_printf(&c, ",%.1f,%d", s.wall_s, s.attempts);
    else bcs_sb_printf(&c, ",,");
    char *curves = s.status == BCS_ROW_COMPLETE ? slurp(row, "curves.csv") : NULL;
    char *metrics = s.status == BCS_ROW_COMPLETE ? slurp(row, "metrics.csv") : NULL;
    char tend[64];
    metric(metrics, "time_last", tend, sizeof tend);
    bcs_sb_printf(&c, ",%s", tend);
    double vv[4];
    for (int k = 0; k < 4; k++) {
      vv[k] = bcs_curves_value_at(curves, "cavity_volume_fraction", VV0_TIMES[k]);
      num(&c, vv[k]);
    }
    if (isfinite(vv[2])) {
      sum672 += vv[2], n672++;
      if (vv[2] < min672) min672 = vv[2];
      if (vv[2] > max672) max672 = vv[2];
    }
    for (int m = 0; m < NMETRIC; m++) {
      char val[128];
      metric(metrics, METRIC_COLS[m][1], val, sizeof val);
      bcs_sb_printf(&c, ",");
      bcs_csv_field(&c, val);
    }
    patient_cols(&c, row, s.stale);
    bcs_sb_printf(&c, "\n");
    char risk[32];
    metric(metrics, "risk_category", risk, sizeof risk);
    bcs_sb_printf(&j, "    {\"row\": %d, \"folder\": ", i);
    bcs_sb_json_str(&j, rel);
    bcs_sb_printf(&j, ", \"status\": \"%s\", \"risk\": ", bcs_row_status_name(s.status));
    bcs_sb_json_str(&j, risk);
    if (s.status == BCS_ROW_FAILED) {
      bcs_sb_printf(&j, ", \"error\": ");
      bcs_sb_json_str(&j, s.error);
    }
    bcs_sb_printf(&j, "}%s\n", i + 1 < d->nrows ? "," : "");
    free(curves);
    free(metrics);
  }
  bcs_sb_printf(&j, "  ],\n  \"summary\": {\"complete\": %d, \"failed\": %d, \"running\": %d, "
                "\"pending\": %d, \"wall_s_total\": %.1f", cnt[BCS_ROW_COMPLETE],
                cnt[BCS_ROW_FAILED], cnt[BCS_ROW_RUNNING], cnt[BCS_ROW_PENDING], wall_total);
  if (n672)
    bcs_sb_printf(&j, ", \"vv0_672h\": {\"n\": %d, \"min\": %.6g, \"mean\": %.6g, \"max\": %.6g}",
                  n672, min672, sum672 / n672, max672);
  bcs_sb_printf(&j, "},\n  \"design\": %s\n}\n", d->design_json ? d->design_json : "null");
  char path[4300];
  int rc;
  if (c.oom || j.oom) rc = bcs_fail(e, BCS_ENOMEM, "cohort.csv: out of memory");
  else rc = bcs_write_text(bcs_path(path, sizeof path, out_dir, "cohort.csv"), c.s, e);
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, out_dir, "cohort.json"), j.s, e);
  free(c.s);
  free(j.s);
  if (counts) memcpy(counts, cnt, sizeof cnt);
  return rc;
}
