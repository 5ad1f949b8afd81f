/* report.c - the report stage: read the run folder, compute the clinical metrics, judge the
 * cosmetic risk, draw the pictures and write report.json, metrics.csv, report.html and
 * figures/ (see bcs_report.h). */
#include <json-c/json.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "report_internal.h"

#define WEEK_H 168.0
static const int report_weeks[5] = {1, 2, 4, 8, 16};

/* ---------------------------------------------------------------- data folder */
typedef struct rp_ref {
  /* cavity_contraction_human.csv */
  int ntarget;
  double target_t[16], target_vf[16];
  /* porcine_histology.csv */
  int nhist;
  double hist_t[8], rho_m[8], rho_sd[8], phi_m[8], phi_sd[8];
  double healthy_rho, healthy_phi;
  /* cbvp_limits.csv */
  int nlim;
  char lim_loc[16][16];
  double lim_lo[16], lim_hi[16];
  /* clinical_reference.csv */
  int nclin;
  char clin_key[16][64], clin_unit[16][16], clin_src[16][256];
  double clin_val[16];
  /* published_model_values.csv: rows key,value,unit,time_h,description,source */
  int npub;
  char pub_key[8][64], pub_unit[8][16], pub_src[8][256];
  double pub_val[8], pub_t[8];
  /* its row rho_centre_peak, the published model's cavity-centre fibroblast peak (NAN if the
   * file has no usable row: the report then does not compare the run's peak) */
  double peak_ref_rho, peak_ref_t;
  char peak_ref_src[768];
  /* fidelity_levels.csv: the measured cost and error of each fidelity level (issue 9) */
  int nfid;
  char fid_level[12][24], fid_measured[12][64];
  double fid_wall[12], fid_peak[12], fid_verr[12], fid_dent[12], fid_nip[12];
  /* the files above, by name, with their citations (in this order) */
  rp_source src[6];
} rp_ref;

enum { SRC_TARGETS, SRC_HISTOLOGY, SRC_CBVP, SRC_CLINICAL, SRC_PUBLISHED, SRC_FIDELITY, NSRC };

static const char *basename_of(const char *p) {
  const char *b = strrchr(p, '/');
  return b && b[1] ? b + 1 : p;
}

static double csv_num(const char *s) {
  char *end;
  double v = strtod(s, &end);
  return end == s ? NAN : v;
}

static void load_refs(rp_ref *R, rp_msgs *warn) {
  memset(R, 0, sizeof *R);
  R->healthy_rho = R->healthy_phi = NAN;
  const char *dd = bcs_data_dir();
  static const char *const files[NSRC] = {"cavity_contraction_human.csv", "porcine_histology.csv",
                                          "cbvp_limits.csv", "clinical_reference.csv",
                                          "published_model_values.csv", "fidelity_levels.csv"};
  static const char *const used[NSRC] = {
      "calibration targets of the cavity V/V0 curve",
      "cavity-centre fibroblast density and collagen against histology",
      "CBVP limits of the cosmetic-risk summary",
      "nipple-displacement and dent-depth thresholds of the cosmetic-risk summary",
      "the published model's cavity-centre fibroblast peak, against the run's",
      "the measured cost and error of the run's fidelity level"};
  for (int k = 0; k < NSRC; k++) {
    snprintf(R->src[k].file, sizeof R->src[k].file, "%s", files[k]);
    snprintf(R->src[k].used_for, sizeof R->src[k].used_for, "%s", used[k]);
    rp_source_cite(&R->src[k], dd);
  }
  char path[4096];
  rp_csv c;
  bcs_err e;
  bcs_err_clear(&e);
  bcs_path(path, sizeof path, dd, "cavity_contraction_human.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int ct = rp_csv_col(&c, "time_h"), cv = rp_csv_col(&c, "volume_fraction");
    for (int i = 0; i < c.nrow && ct >= 0 && cv >= 0 && R->ntarget < 16; i++) {
      R->target_t[R->ntarget] = csv_num(c.cell[i][ct]);
      R->target_vf[R->ntarget++] = csv_num(c.cell[i][cv]);
    }
    R->src[SRC_TARGETS].loaded = R->ntarget > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  bcs_path(path, sizeof path, dd, "porcine_histology.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int cs = rp_csv_col(&c, "sample"), ct = rp_csv_col(&c, "time_h");
    int c1 = rp_csv_col(&c, "rho_mean_cells_per_mm3"), c2 = rp_csv_col(&c, "rho_sd");
    int c3 = rp_csv_col(&c, "phi_mean"), c4 = rp_csv_col(&c, "phi_sd");
    if (cs >= 0 && ct >= 0 && c1 >= 0 && c2 >= 0 && c3 >= 0 && c4 >= 0)
      for (int i = 0; i < c.nrow && R->nhist < 8; i++) {
        if (strcmp(c.cell[i][cs], "healthy") == 0) {
          R->healthy_rho = csv_num(c.cell[i][c1]);
          R->healthy_phi = csv_num(c.cell[i][c3]);
          continue;
        }
        int k = R->nhist++;
        R->hist_t[k] = csv_num(c.cell[i][ct]);
        R->rho_m[k] = csv_num(c.cell[i][c1]), R->rho_sd[k] = csv_num(c.cell[i][c2]);
        R->phi_m[k] = csv_num(c.cell[i][c3]), R->phi_sd[k] = csv_num(c.cell[i][c4]);
      }
    R->src[SRC_HISTOLOGY].loaded = R->nhist > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  bcs_path(path, sizeof path, dd, "cbvp_limits.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int cl = rp_csv_col(&c, "location"), c1 = rp_csv_col(&c, "cbvp_limit_low_pct"),
        c2 = rp_csv_col(&c, "cbvp_limit_high_pct");
    for (int i = 0; i < c.nrow && cl >= 0 && c1 >= 0 && c2 >= 0 && R->nlim < 16; i++) {
      snprintf(R->lim_loc[R->nlim], 16, "%s", c.cell[i][cl]);
      R->lim_lo[R->nlim] = csv_num(c.cell[i][c1]);
      R->lim_hi[R->nlim++] = csv_num(c.cell[i][c2]);
    }
    R->src[SRC_CBVP].loaded = R->nlim > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  bcs_path(path, sizeof path, dd, "clinical_reference.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int ck = rp_csv_col(&c, "quantity"), cv = rp_csv_col(&c, "value"), cu = rp_csv_col(&c, "unit"),
        cs = rp_csv_col(&c, "source");
    for (int i = 0; i < c.nrow && ck >= 0 && cv >= 0 && R->nclin < 16; i++) {
      int k = R->nclin++;
      snprintf(R->clin_key[k], 64, "%s", c.cell[i][ck]);
      R->clin_val[k] = csv_num(c.cell[i][cv]);
      snprintf(R->clin_unit[k], 16, "%s", cu >= 0 ? c.cell[i][cu] : "");
      snprintf(R->clin_src[k], 256, "%s", cs >= 0 ? c.cell[i][cs] : "");
    }
    R->src[SRC_CLINICAL].loaded = R->nclin > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  bcs_path(path, sizeof path, dd, "published_model_values.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int ck = rp_csv_col(&c, "key"), cv = rp_csv_col(&c, "value"), cu = rp_csv_col(&c, "unit"),
        ct = rp_csv_col(&c, "time_h"), cs = rp_csv_col(&c, "source");
    for (int i = 0; i < c.nrow && ck >= 0 && cv >= 0 && ct >= 0 && R->npub < 8; i++) {
      int k = R->npub++;
      snprintf(R->pub_key[k], sizeof R->pub_key[k], "%s", c.cell[i][ck]);
      R->pub_val[k] = csv_num(c.cell[i][cv]);
      R->pub_t[k] = csv_num(c.cell[i][ct]);
      snprintf(R->pub_unit[k], sizeof R->pub_unit[k], "%s", cu >= 0 ? c.cell[i][cu] : "");
      snprintf(R->pub_src[k], sizeof R->pub_src[k], "%s", cs >= 0 ? c.cell[i][cs] : "");
    }
    R->src[SRC_PUBLISHED].loaded = R->npub > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  bcs_path(path, sizeof path, dd, "fidelity_levels.csv");
  if (rp_csv_read(path, &c, &e) == BCS_OK) {
    int cl = rp_csv_col(&c, "level"), cw = rp_csv_col(&c, "wall_s"), cp = rp_csv_col(&c, "peak_mb"),
        cv = rp_csv_col(&c, "vv0_err_max_pts"), cd = rp_csv_col(&c, "dent_err_pct"),
        cn = rp_csv_col(&c, "nipple_err_pct"), cm = rp_csv_col(&c, "measured");
    for (int i = 0; i < c.nrow && cl >= 0 && cv >= 0 && R->nfid < 12; i++) {
      int k = R->nfid++;
      snprintf(R->fid_level[k], sizeof R->fid_level[k], "%s", c.cell[i][cl]);
      R->fid_wall[k] = cw >= 0 ? csv_num(c.cell[i][cw]) : NAN;
      R->fid_peak[k] = cp >= 0 ? csv_num(c.cell[i][cp]) : NAN;
      R->fid_verr[k] = csv_num(c.cell[i][cv]);
      R->fid_dent[k] = cd >= 0 ? csv_num(c.cell[i][cd]) : NAN;
      R->fid_nip[k] = cn >= 0 ? csv_num(c.cell[i][cn]) : NAN;
      snprintf(R->fid_measured[k], sizeof R->fid_measured[k], "%s", cm >= 0 ? c.cell[i][cm] : "");
    }
    R->src[SRC_FIDELITY].loaded = R->nfid > 0;
    rp_csv_free(&c);
  } else rp_msg(warn, "data file %s could not be read (%s)", basename_of(path), e.msg);
  R->peak_ref_rho = R->peak_ref_t = NAN;
  int kp = -1;
  for (int k = 0; k < R->npub && kp < 0; k++)
    if (strcmp(R->pub_key[k], "rho_centre_peak") == 0) kp = k;
  if (kp >= 0 && isfinite(R->pub_val[kp]) && R->pub_val[kp] > 0 && isfinite(R->pub_t[kp]) && R->pub_t[kp] > 0 &&
      (!R->pub_unit[kp][0] || strcmp(R->pub_unit[kp], "cells/mm^3") == 0)) {
    R->peak_ref_rho = R->pub_val[kp];
    R->peak_ref_t = R->pub_t[kp];
    snprintf(R->peak_ref_src, sizeof R->peak_ref_src, "%s",
             R->pub_src[kp][0] ? R->pub_src[kp] : R->src[SRC_PUBLISHED].citation);
  } else
    rp_msg(warn, "the cavity-centre fibroblast peak is not compared with the published model: "
                 "published_model_values.csv has no usable row rho_centre_peak (columns key,value,unit,time_h; "
                 "a value > 0 in cells/mm^3 at a time > 0 h)");
}

static double jget_num(json_object *o, const char *k);

/* The level name of a run in fidelity_levels.csv: the fidelity, "-bdf2" appended for a BDF2
 * run (solve.json "time_order": 2), whose error is measured separately. */
static void fid_level_of(const char *fidelity, json_object *solve, char *out, size_t n) {
  double to = solve ? jget_num(solve, "time_order") : NAN;
  snprintf(out, n, "%s%s", fidelity && fidelity[0] ? fidelity : "standard", to == 2.0 ? "-bdf2" : "");
}

/* Row of fidelity_levels.csv for the level (exact name, e.g. "standard-p2"), or -1. */
static int fid_find(const rp_ref *R, const char *level) {
  for (int k = 0; k < R->nfid; k++)
    if (strcmp(R->fid_level[k], level[0] ? level : "standard") == 0) return k;
  return -1;
}

/* One sentence: the level's measured error (or that it was not measured). */
static void fid_text(const rp_ref *R, const char *level, char *out, size_t n) {
  int k = fid_find(R, level);
  const char *lv = level[0] ? level : "standard";
  if (k < 0) {
    snprintf(out, n, "%s (its error was not measured: no row in fidelity_levels.csv)", lv);
    return;
  }
  char d[64] = "", nn[64] = "";
  if (isfinite(R->fid_dent[k])) snprintf(d, sizeof d, ", dent depth within %.0f %% of the standard level's", R->fid_dent[k]);
  if (isfinite(R->fid_nip[k])) snprintf(nn, sizeof nn, ", nipple displacement within %.0f %%", R->fid_nip[k]);
  snprintf(out, n, "%s: measured on the reference patient under harbin2023, V/V0 within %.1f points of the "
           "converged answer (1 week to 16 weeks)%s%s (fidelity_levels.csv%s%s); under another parameter "
           "set the error can be larger", lv, R->fid_verr[k], d, nn,
           R->fid_measured[k][0] ? ", " : "", R->fid_measured[k]);
}

static int clin_find(const rp_ref *R, const char *key) {
  for (int k = 0; k < R->nclin; k++)
    if (strcmp(R->clin_key[k], key) == 0) return k;
  return -1;
}

static int lim_find(const rp_ref *R, const char *loc) {
  for (int k = 0; k < R->nlim; k++)
    if (strcmp(R->lim_loc[k], loc) == 0) return k;
  return -1;
}

/* ---------------------------------------------------------------- context */
#define NFIG 7
#define NREASON 10
typedef struct rp_ctx {
  const char *dir;
  rp_patient pat;
  json_object *solve, *meshinfo;
  rp_curves cv;
  int have_curves;
  bcs_mesh m;
  int have_mesh;
  rp_fields F;
  int have_fields;
  bcs_skin skin;
  int have_skin;
  /* imported breast (issue 13): mesh, displacements and the cavity centre are expressed in
   * its chest-wall frame (bcs_chest_frame) before any metric or picture */
  int have_frame;
  double frame_o[3], frame_Q[9];
  double *ui; /* intact displacement [3N] (zeros if absent) */
  int have_intact;
  /* surface metrics: [0] at 4 weeks, [1] at the last saved time */
  bcs_surface_metrics sm[2];
  int have_sm[2], sm_step[2];
  double *u_last, *jp_last;
  rp_msgs warn, partial;
  rp_ref ref;
  int is_reference;
  /* cavity */
  double vf_min, vf_min_t;
  double wk_vf[5], wk_rho[5], wk_c[5], wk_phi[5], wk_t[5];
  int wk_have[5];
  double t_last;
  /* the model (params.json) and the predictions against the references */
  rp_model model;
  int ntarg;
  rp_target_row targ[16];
  int nhrow;
  rp_hist_row hrow[8];
  int have_peak, peak_at_last;
  double peak_rho, peak_t;
  /* risk */
  char risk[16];
  char risk_basis[768]; /* what the predictions come from (calibrated set or not) */
  int nreason;
  char reason[NREASON][512];
  char crit_name[NREASON][32], crit_level[NREASON][16];
  int ncrit;
  int nthr;
  char thr[12][512];
  rp_png fig[NFIG];
  int nfig;
  /* folders whose paths must not appear in the outputs (run folder, data folder; as given and
   * resolved) */
  char *scrub[4];
  int nscrub;
  rp_band band; /* DIR/band.csv (bcsplan band), n = 0 if none */
  int have_band;
} rp_ctx;

static void ctx_free(rp_ctx *c) {
  if (c->solve) json_object_put(c->solve);
  if (c->meshinfo) json_object_put(c->meshinfo);
  rp_curves_free(&c->cv);
  bcs_mesh_free(&c->m);
  rp_fields_close(&c->F);
  bcs_skin_free(&c->skin);
  free(c->ui);
  free(c->u_last);
  free(c->jp_last);
  rp_band_free(&c->band);
  for (int i = 0; i < c->nfig; i++) free(c->fig[i].data);
  for (int i = 0; i < c->nscrub; i++) free(c->scrub[i]);
}

static void scrub_setup(rp_ctx *c) {
  const char *dd = bcs_data_dir();
  const char *given[2] = {c->dir, dd};
  for (int k = 0; k < 2; k++) {
    if (given[k] && (c->scrub[c->nscrub] = strdup(given[k]))) c->nscrub++;
    if ((c->scrub[c->nscrub] = rp_realpath(given[k]))) c->nscrub++;
  }
}

/* Every text of the outputs names files, never the folders of the machine that ran it. */
static void scrub_all(rp_ctx *c) {
  const char *const *p = (const char *const *)c->scrub;
  int n = c->nscrub;
#define SCRUB(str) rp_scrub_paths(str, sizeof(str), p, n)
  for (int i = 0; i < c->warn.n; i++) SCRUB(c->warn.m[i]);
  for (int i = 0; i < c->partial.n; i++) SCRUB(c->partial.m[i]);
  for (int i = 0; i < c->nreason; i++) SCRUB(c->reason[i]);
  for (int i = 0; i < c->nthr; i++) SCRUB(c->thr[i]);
  SCRUB(c->risk_basis);
  SCRUB(c->model.name);
  SCRUB(c->model.status);
  SCRUB(c->model.unreadable);
  for (int i = 0; i < c->model.n_warning; i++) SCRUB(c->model.warning[i]);
  for (int i = 0; i < c->model.n_override; i++) SCRUB(c->model.ovr[i].origin);
  for (int k = 0; k < NSRC; k++) {
    SCRUB(c->ref.src[k].citation);
    SCRUB(c->ref.src[k].what);
  }
  SCRUB(c->ref.peak_ref_src);
  for (int i = 0; i < c->nfig; i++) SCRUB(c->fig[i].caption);
  SCRUB(c->pat.version);
  SCRUB(c->pat.p.location);
  SCRUB(c->pat.p.fidelity);
#undef SCRUB
}

static json_object *read_json_file(const char *path, rp_msgs *warn, const char *what) {
  if (!bcs_exists(path)) return NULL;
  char *text = NULL;
  size_t len = 0;
  bcs_err e;
  if (bcs_read_text(path, &text, &len, &e) != BCS_OK) {
    rp_msg(warn, "%s: %s", what, e.msg);
    return NULL;
  }
  json_object *o = json_tokener_parse(text);
  free(text);
  if (!o || !json_object_is_type(o, json_type_object)) {
    if (o) json_object_put(o);
    rp_msg(warn, "%s is not a valid JSON object (truncated?)", what);
    return NULL;
  }
  return o;
}

static double jget_num(json_object *o, const char *k) {
  json_object *v;
  if (o && json_object_object_get_ex(o, k, &v) &&
      (json_object_is_type(v, json_type_double) || json_object_is_type(v, json_type_int)))
    return json_object_get_double(v);
  return NAN;
}
static const char *jget_str(json_object *o, const char *k) {
  json_object *v;
  if (o && json_object_object_get_ex(o, k, &v) && json_object_is_type(v, json_type_string))
    return json_object_get_string(v);
  return NULL;
}

/* ---------------------------------------------------------------- reading */
static int read_inputs(rp_ctx *c, bcs_err *e) {
  char path[4096];
  BCS_TRY(rp_patient_read(bcs_path(path, sizeof path, c->dir, "patient.json"), &c->pat, &c->warn, e));
  {
    /* the shared validating reader: a file it rejects is still reported (values as found) */
    bcs_patient chk;
    bcs_err ev;
    bcs_err_clear(&ev);
    if (bcs_patient_read_json(&chk, path, &ev) != BCS_OK)
      rp_msg(&c->warn, "patient.json does not pass bcsplan's validation (%s); the report uses its values as found",
             ev.msg);
  }
  const bcs_patient *p = &c->pat.p;
  c->is_reference = strcmp(p->location, "reference") == 0 ||
                    (fabs(p->cbvp_pct - 8.7) < 0.05 && fabs(p->fibro_frac - 0.30) < 0.005 &&
                     p->side == BCS_SIDE_RIGHT && fabs(p->centre_mm[0] + 17.5) < 0.5 &&
                     fabs(p->centre_mm[1] - 22.5) < 0.5 && fabs(p->centre_mm[2] - 35.5) < 0.5);
  /* params.json: the parameter set of the run (absent in run folders that predate sets) */
  rp_model_read(bcs_path(path, sizeof path, c->dir, "params.json"), &c->model, &c->warn);
  /* solve.json */
  bcs_path(path, sizeof path, c->dir, "solve.json");
  c->solve = read_json_file(path, &c->warn, "solve.json");
  if (!c->solve) rp_msg(&c->partial, "solve.json is missing or unreadable: the run state is unknown");
  else {
    const char *st = jget_str(c->solve, "status");
    if (!st || strcmp(st, "complete") != 0)
      rp_msg(&c->partial, "the solver reports status \"%s\" (reached t = %g h of %g h)", st ? st : "?",
             jget_num(c->solve, "t_reached_h"), jget_num(c->solve, "until_h"));
  }
  bcs_path(path, sizeof path, c->dir, "mesh.json");
  c->meshinfo = read_json_file(path, &c->warn, "mesh.json");
  /* curves.csv */
  bcs_path(path, sizeof path, c->dir, "curves.csv");
  bcs_err e2;
  bcs_err_clear(&e2);
  if (!bcs_exists(path)) rp_msg(&c->partial, "curves.csv is missing: no cavity-volume history");
  else if (rp_curves_read(path, &c->cv, &c->warn, &e2) != BCS_OK) rp_msg(&c->partial, "%s", e2.msg);
  else {
    c->have_curves = c->cv.n > 0;
    if (!c->have_curves) rp_msg(&c->partial, "curves.csv has no complete data row");
    if (c->cv.truncated) rp_msg(&c->partial, "curves.csv ends with an incomplete line (interrupted run)");
  }
  c->have_band = rp_band_read(c->dir, &c->band);
  /* mesh + fields */
  bcs_path(path, sizeof path, c->dir, "mesh.h5");
  if (!bcs_exists(path)) rp_msg(&c->partial, "mesh.h5 is missing: no surface metrics or pictures");
  else if (bcs_mesh_read_h5(&c->m, path, &e2) != BCS_OK) rp_msg(&c->partial, "%s", e2.msg);
  else c->have_mesh = 1;
  bcs_path(path, sizeof path, c->dir, "fields.h5");
  if (!bcs_exists(path)) rp_msg(&c->partial, "fields.h5 is missing: no surface metrics or pictures");
  else if (rp_fields_open(path, &c->F, &e2) != BCS_OK) rp_msg(&c->partial, "%s", e2.msg);
  else if (c->F.nsteps == 0) rp_msg(&c->partial, "fields.h5 holds no saved time step");
  else c->have_fields = 1;
  if (!c->have_curves && !(c->have_mesh && c->have_fields))
    return bcs_fail(e, BCS_ESTATE, "nothing to report in '%s': no readable curves.csv and no mesh.h5 + "
                    "fields.h5 (%s); run `bcsplan solve %s` first", c->dir,
                    c->partial.n ? c->partial.m[0] : "", c->dir);
  return BCS_OK;
}

/* ---------------------------------------------------------------- cavity metrics */
static void cavity_metrics(rp_ctx *c) {
  c->vf_min = c->vf_min_t = NAN;
  c->t_last = NAN;
  for (int k = 0; k < 5; k++) c->wk_vf[k] = c->wk_rho[k] = c->wk_c[k] = c->wk_phi[k] = NAN;
  if (!c->have_curves) return;
  const rp_curves *cv = &c->cv;
  int n = cv->n;
  c->t_last = cv->v[RC_T][n - 1];
  for (int i = 0; i < n; i++) {
    double v = cv->v[RC_VF][i];
    if (isfinite(v) && !(v >= c->vf_min)) c->vf_min = v, c->vf_min_t = cv->v[RC_T][i];
  }
  /* V/V0 with the initial state V/V0(0) = 1 prepended when the first row is after t = 0 */
  double *t = malloc(sizeof(double) * (size_t)(n + 1)), *v = malloc(sizeof(double) * (size_t)(n + 1));
  if (!t || !v) {
    free(t), free(v);
    return;
  }
  int off = cv->v[RC_T][0] > 0 ? 1 : 0;
  if (off) t[0] = 0, v[0] = 1.0;
  for (int i = 0; i < n; i++) t[i + off] = cv->v[RC_T][i], v[i + off] = cv->v[RC_VF][i];
  for (int k = 0; k < 5; k++) {
    double tq = report_weeks[k] * WEEK_H;
    c->wk_t[k] = tq;
    if (tq > c->t_last + 1e-6) continue;
    c->wk_have[k] = 1;
    bcs_err e;
    if (bcs_interp_linear(t, v, n + off, tq, &c->wk_vf[k], &e)) c->wk_vf[k] = NAN;
    if (tq >= cv->v[RC_T][0]) {
      if (bcs_interp_linear(cv->v[RC_T], cv->v[RC_RHO], n, tq, &c->wk_rho[k], &e)) c->wk_rho[k] = NAN;
      if (bcs_interp_linear(cv->v[RC_T], cv->v[RC_C], n, tq, &c->wk_c[k], &e)) c->wk_c[k] = NAN;
      if (bcs_interp_linear(cv->v[RC_T], cv->v[RC_PHI], n, tq, &c->wk_phi[k], &e)) c->wk_phi[k] = NAN;
    }
  }
  free(t), free(v);
}

/* The predictions against the references: V/V0 at the calibration target times (the rows of
 * curves.csv at exactly those times; interpolated, and said so, where a row is missing),
 * centre rho and phi at the histology times, and the centre-rho peak. */
static void reference_comparison(rp_ctx *c) {
  const rp_ref *R = &c->ref;
  if (!c->have_curves) return;
  c->ntarg = rp_targets_compare(&c->cv, R->target_t, R->target_vf, R->ntarget, c->targ);
  c->nhrow = rp_histology_compare(&c->cv, R->hist_t, R->rho_m, R->rho_sd, R->phi_m, R->phi_sd, R->nhist, c->hrow);
  c->have_peak = rp_curve_peak(&c->cv, RC_RHO, &c->peak_rho, &c->peak_t, &c->peak_at_last);
}

/* ---------------------------------------------------------------- chest-wall frame */
/* An imported mesh or surface keeps the file's coordinates, while the nipple, the frontal
 * view, clock positions and quadrants are defined in the parametric frame (chest wall z = 0,
 * nipple axis +z through the origin).  For an imported breast the mesh (and later every
 * displacement field and the cavity centre) is moved into its chest-wall frame, found from
 * the skin's rim (bcs_chest_frame); the parametric breast is left as it is. */
static void chest_frame(rp_ctx *c) {
  if (!c->have_mesh || !c->pat.p.mesh_file[0]) return;
  bcs_skin sk;
  bcs_err e2;
  bcs_err_clear(&e2);
  if (bcs_skin_extract(&c->m, BCS_FACE_SKIN, &sk, &e2) != BCS_OK) return;
  double o[3], Q[9];
  int found = bcs_chest_frame(&c->m, &sk, o, Q);
  bcs_skin_free(&sk);
  if (!found) {
    rp_msg(&c->warn, "the imported skin has no open rim on a chest wall: surface metrics use the "
           "file's frame (chest wall z = 0, nipple axis +z assumed)");
    return;
  }
  c->have_frame = 1;
  memcpy(c->frame_o, o, sizeof o);
  memcpy(c->frame_Q, Q, sizeof Q);
  for (int64_t i = 0; i < c->m.nnodes; i++) {
    double *x = c->m.x + 3 * i, d[3] = {x[0] - o[0], x[1] - o[1], x[2] - o[2]};
    for (int r = 0; r < 3; r++) x[r] = Q[r] * d[0] + Q[3 + r] * d[1] + Q[6 + r] * d[2];
  }
  if (c->pat.have_centre) {
    double *x = c->pat.p.centre_mm, d[3] = {x[0] - o[0], x[1] - o[1], x[2] - o[2]};
    for (int r = 0; r < 3; r++) x[r] = Q[r] * d[0] + Q[3 + r] * d[1] + Q[6 + r] * d[2];
  }
}

/* A displacement field [3N] into the chest-wall frame (a rotation only). */
static void frame_vectors(const rp_ctx *c, double *u, int64_t n) {
  if (!c->have_frame) return;
  const double *Q = c->frame_Q;
  for (int64_t i = 0; i < n; i++) {
    double *x = u + 3 * i, d[3] = {x[0], x[1], x[2]};
    for (int r = 0; r < 3; r++) x[r] = Q[r] * d[0] + Q[3 + r] * d[1] + Q[6 + r] * d[2];
  }
}

/* ---------------------------------------------------------------- surface metrics */
static int surface_metrics(rp_ctx *c, bcs_err *e) {
  if (!(c->have_mesh && c->have_fields)) return BCS_OK;
  const bcs_mesh *m = &c->m;
  bcs_err e2;
  bcs_err_clear(&e2);
  if (bcs_skin_extract(m, BCS_FACE_SKIN, &c->skin, &e2) != BCS_OK) {
    rp_msg(&c->partial, "%s", e2.msg);
    return BCS_OK;
  }
  c->have_skin = 1;
  size_t n3 = 3 * (size_t)m->nnodes;
  c->ui = calloc(n3 + 1, sizeof(double));
  double *u = malloc(sizeof(double) * (n3 + 1));
  if (!c->ui || !u) {
    free(u);
    return bcs_fail(e, BCS_ENOMEM, "report: out of memory for %lld nodes", (long long)m->nnodes);
  }
  if (c->F.have_intact && rp_fields_read(&c->F, -1, "u", c->ui, (int64_t)n3, &e2) == BCS_OK) {
    c->have_intact = 1;
    frame_vectors(c, c->ui, m->nnodes);
  } else {
    memset(c->ui, 0, sizeof(double) * n3);
    rp_msg(&c->partial, "fields.h5 has no usable /intact/u%s%s: surface metrics are measured against the "
           "reference configuration and include the t = 0+ pre-stress contraction",
           c->F.have_intact ? " (" : "", c->F.have_intact ? e2.msg : "");
  }
  int nsave = c->F.nsteps;
  int last = nsave - 1, k4 = -1;
  double t4 = 4 * WEEK_H;
  if (c->F.time[last] >= t4 - 1e-6) {
    k4 = 0;
    for (int k = 1; k < nsave; k++)
      if (fabs(c->F.time[k] - t4) < fabs(c->F.time[k4] - t4)) k4 = k;
    if (fabs(c->F.time[k4] - t4) > 0.5 * WEEK_H) {
      rp_msg(&c->warn, "fields.h5 has no saved step near 4 weeks (nearest %g h)", c->F.time[k4]);
      k4 = -1;
    }
  }
  double R = c->pat.have_radius ? c->pat.p.breast_radius_mm : -1;
  int which[2] = {k4, last};
  for (int s = 0; s < 2; s++) {
    int k = which[s];
    if (k < 0) continue;
    /* a step that cannot be read (interrupted write): fall back to the previous one */
    int tries = 0;
    while (k >= 0 && rp_fields_read(&c->F, k, "u", u, (int64_t)n3, &e2) != BCS_OK) {
      rp_msg(&c->partial, "%s", e2.msg);
      k = s == 1 && ++tries < 3 ? k - 1 : -1; /* the last step may be a cut write */
    }
    if (k < 0) continue;
    frame_vectors(c, u, m->nnodes);
    int st = bcs_surface_metrics_compute(m, &c->skin, c->ui, u, R, c->pat.p.side, 0.1, &c->sm[s], &e2);
    if (st == BCS_ENOMEM) {
      free(u);
      return bcs_fail(e, st, "%s", e2.msg);
    }
    if (st) {
      rp_msg(&c->partial, "surface metrics at t = %g h: %s", c->F.time[k], e2.msg);
      continue;
    }
    c->sm[s].time_h = c->F.time[k];
    c->have_sm[s] = 1;
    c->sm_step[s] = k;
    if (s == 1) {
      c->u_last = u;
      u = NULL;
      c->jp_last = malloc(sizeof(double) * (size_t)(m->nelem + 1));
      if (c->jp_last && rp_fields_read(&c->F, k, "Jp", c->jp_last, m->nelem, &e2) != BCS_OK) {
        rp_msg(&c->warn, "%s (no cross-section picture)", e2.msg);
        free(c->jp_last);
        c->jp_last = NULL;
      }
    }
  }
  free(u);
  return BCS_OK;
}

static void clock_text(double h, char *b, size_t n);

/* ---------------------------------------------------------------- risk */
static int level_of(const char *s) { return strcmp(s, "high") == 0 ? 2 : strcmp(s, "moderate") == 0 ? 1 : 0; }

static void add_reason(rp_ctx *c, const char *crit, const char *level, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void add_reason(rp_ctx *c, const char *crit, const char *level, const char *fmt, ...) {
  if (c->nreason < NREASON) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->reason[c->nreason++], 512, fmt, ap);
    va_end(ap);
  }
  if (c->ncrit < NREASON) {
    snprintf(c->crit_name[c->ncrit], 32, "%s", crit);
    snprintf(c->crit_level[c->ncrit++], 16, "%s", level);
  }
}

static void add_thr(rp_ctx *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void add_thr(rp_ctx *c, const char *fmt, ...) {
  if (c->nthr >= 12) return;
  char tmp[512];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(tmp, sizeof tmp, fmt, ap);
  va_end(ap);
  memcpy(c->thr[c->nthr++], tmp, sizeof tmp);
}

static void risk_summary(rp_ctx *c) {
  const bcs_patient *p = &c->pat.p;
  const rp_ref *R = &c->ref;
  int worst = -1;
  /* 0. what the predictions come from */
  const rp_model *md = &c->model;
  if (md->basis == RP_MODEL_CALIBRATED)
    snprintf(c->risk_basis, sizeof c->risk_basis, "prediction from the calibrated parameter set %s%s%s%s", md->name,
             strcmp(md->name, md->base) ? " (based on " : "", strcmp(md->name, md->base) ? md->base : "",
             strcmp(md->name, md->base) ? ")" : "");
  else if (md->basis == RP_MODEL_CALIBRATED_MODIFIED) {
    char list[256] = "";
    for (int i = 0; i < md->n_override; i++) {
      size_t l = strlen(list);
      snprintf(list + l, sizeof list - l, "%s%s", i ? ", " : "", md->ovr[i].name);
    }
    snprintf(c->risk_basis, sizeof c->risk_basis, "prediction from the calibrated parameter set %s with %d overridden "
             "value%s (%s): the overridden values are not the calibrated ones", md->base, md->n_override,
             md->n_override == 1 ? "" : "s", list);
  } else if (!md->present)
    snprintf(c->risk_basis, sizeof c->risk_basis, "prediction from an uncalibrated parameter set (parameter set "
             "unknown: %s)", md->unreadable[0] ? md->unreadable : "the run folder predates parameter sets");
  else
    snprintf(c->risk_basis, sizeof c->risk_basis, "prediction from an uncalibrated parameter set (%s%s%s%s)", md->name,
             md->base[0] && strcmp(md->base, md->name) ? ", based on " : "",
             md->base[0] && strcmp(md->base, md->name) ? md->base : "",
             strcmp(md->base, "cbm2023-code") == 0 ? ": the 2023 public code snapshot, not the calibrated model"
                                                   : ": not a calibrated set");
  /* 1. CBVP against the location's limit */
  const char *quad = NULL;
  int central = strcmp(p->location, "central") == 0;
  if (!central && c->pat.have_centre) {
    if (hypot(p->centre_mm[0], p->centre_mm[1]) < 1.0) central = 1;
    else quad = bcs_quadrant_of(p->centre_mm[0], p->centre_mm[1], p->side);
  } else if (!central && lim_find(R, p->location) >= 0)
    quad = p->location;
  int kq = quad ? lim_find(R, quad) : -1, kg = lim_find(R, "any_good"), kp = lim_find(R, "any_poor");
  if (p->intact) {
    add_reason(c, "cbvp", "low", "intact breast (no cavity): CBVP not applicable");
  } else if (!isfinite(p->cbvp_pct)) {
    add_reason(c, "cbvp", "unknown", "CBVP unknown (patient.json): not assessed");
  } else if (kq >= 0) {
    const char *lv = p->cbvp_pct > R->lim_hi[kq] ? "high" : p->cbvp_pct >= R->lim_lo[kq] ? "moderate" : "low";
    char clk[16];
    clock_text(c->pat.have_centre ? bcs_clock_hours(p->centre_mm[0], p->centre_mm[1]) : NAN, clk, sizeof clk);
    add_reason(c, "cbvp", lv, "CBVP %.1f %% in the %s (cavity centre at %s o'clock) against that quadrant's "
               "limit %g-%g %%: %s", p->cbvp_pct, quad, clk, R->lim_lo[kq], R->lim_hi[kq],
               strcmp(lv, "low") == 0 ? "below the limit" : strcmp(lv, "moderate") == 0 ? "within the limit band"
                                                                                    : "above the limit");
    worst = level_of(lv) > worst ? level_of(lv) : worst;
  } else if (kg >= 0 && kp >= 0) {
    const char *lv = p->cbvp_pct > R->lim_lo[kp] ? "high" : p->cbvp_pct >= R->lim_hi[kg] ? "moderate" : "low";
    add_reason(c, "cbvp", lv, "CBVP %.1f %% (%s location: global bands, < %g %% good, > %g %% poor): %s",
               p->cbvp_pct, central ? "central" : "unknown", R->lim_hi[kg], R->lim_lo[kp],
               strcmp(lv, "low") == 0 ? "good band" : strcmp(lv, "moderate") == 0 ? "intermediate band" : "poor band");
    worst = level_of(lv) > worst ? level_of(lv) : worst;
  }
  add_thr(c, "CBVP per quadrant (low below, moderate within, high above the band): "
           "UOQ 18-19 %%, LOQ 14-15 %%, UIQ 8-9 %%, LIQ 9-10 %% (Pukancsik et al., Eur J Surg Oncol 2017); "
           "central or unknown location: < 10 %% low, 10-20 %% moderate, > 20 %% high (Cochrane et al., "
           "Br J Surg 2003). From cbvp_limits.csv.");
  /* cavity contraction: a prediction shown with the criteria, graded through its effect on the
   * shape (there is no published clinical threshold for V/V0; none is made up here) */
  if (!p->intact) {
    if (c->have_curves && isfinite(c->vf_min)) {
      char at4[96] = "";
      if (c->wk_have[2] && isfinite(c->wk_vf[2])) snprintf(at4, sizeof at4, "%.3f at 4 weeks, ", c->wk_vf[2]);
      add_reason(c, "contraction", "not graded", "predicted cavity volume V/V0 %sminimum %.3f at %g h: no "
                 "published clinical threshold for cavity contraction exists, so it does not grade the category "
                 "itself; its effect on the breast shape is graded through the dent depth and the nipple "
                 "displacement", at4, c->vf_min, c->vf_min_t);
    } else add_reason(c, "contraction", "unknown", "no cavity history (curves.csv): contraction not assessed");
  }
  /* 2. dent depth and 3. nipple displacement, worst of 4 weeks and the last time */
  int s_use = c->have_sm[1] ? 1 : c->have_sm[0] ? 0 : -1;
  int kdm = clin_find(R, "dent_depth_moderate_mm"), kdh = clin_find(R, "dent_depth_high_mm");
  int knu = clin_find(R, "nipple_displacement_untreated_mean_mm"),
      knus = clin_find(R, "nipple_displacement_untreated_sd_mm"),
      knb = clin_find(R, "nipple_displacement_bct_mean_mm"), knbs = clin_find(R, "nipple_displacement_bct_sd_mm");
  if (s_use >= 0 && kdm >= 0 && kdh >= 0) {
    double d = -INFINITY, td = NAN;
    for (int s = 0; s < 2; s++)
      if (c->have_sm[s] && c->sm[s].max_inward_mm > d) d = c->sm[s].max_inward_mm, td = c->sm[s].time_h;
    const char *lv = d >= R->clin_val[kdh] ? "high" : d >= R->clin_val[kdm] ? "moderate" : "low";
    add_reason(c, "dent_depth", lv, "predicted dent depth %.2f mm (t = %g h) against %g mm (moderate) and "
               "%g mm (high)", d, td, R->clin_val[kdm], R->clin_val[kdh]);
    worst = level_of(lv) > worst ? level_of(lv) : worst;
    add_thr(c, "dent depth: moderate from %g mm, high from %g mm (%s)", R->clin_val[kdm],
             R->clin_val[kdh], R->clin_src[kdm]);
  }
  if (s_use >= 0 && knu >= 0 && knb >= 0) {
    double d = -INFINITY, td = NAN;
    for (int s = 0; s < 2; s++)
      if (c->have_sm[s] && c->sm[s].nipple_frontal_mag_mm > d) d = c->sm[s].nipple_frontal_mag_mm, td = c->sm[s].time_h;
    const char *lv = d >= R->clin_val[knb] ? "high" : d >= R->clin_val[knu] ? "moderate" : "low";
    add_reason(c, "nipple_displacement", lv, "predicted frontal-plane nipple displacement %.2f mm (t = %g h) against "
               "the breast retraction assessment of untreated breasts %g +/- %g mm and after breast-conserving "
               "therapy %g +/- %g mm", d, td, R->clin_val[knu], knus >= 0 ? R->clin_val[knus] : NAN,
               R->clin_val[knb], knbs >= 0 ? R->clin_val[knbs] : NAN);
    worst = level_of(lv) > worst ? level_of(lv) : worst;
    add_thr(c, "nipple displacement (frontal plane, surgery-induced): low below the untreated "
             "mean %g mm, high from the post-BCT mean %g mm (%s)", R->clin_val[knu], R->clin_val[knb], R->clin_src[knu]);
  }
  if (c->have_band && kdm >= 0 && kdh >= 0 && knu >= 0 && knb >= 0) {
    const rp_band *B = &c->band;
    const char *dl = isfinite(B->dent[0]) ? (B->dent[0] >= R->clin_val[kdh] ? "high" : B->dent[0] >= R->clin_val[kdm] ? "moderate" : "low") : "unknown";
    const char *dh = isfinite(B->dent[1]) ? (B->dent[1] >= R->clin_val[kdh] ? "high" : B->dent[1] >= R->clin_val[kdm] ? "moderate" : "low") : "unknown";
    const char *nl = isfinite(B->nipple[0]) ? (B->nipple[0] >= R->clin_val[knb] ? "high" : B->nipple[0] >= R->clin_val[knu] ? "moderate" : "low") : "unknown";
    const char *nh = isfinite(B->nipple[1]) ? (B->nipple[1] >= R->clin_val[knb] ? "high" : B->nipple[1] >= R->clin_val[knu] ? "moderate" : "low") : "unknown";
    int straddle = strcmp(dl, dh) || strcmp(nl, nh);
    char fails[256] = "";
    if (B->nfailed > 0)
      snprintf(fails, sizeof fails, "; at %d further sample%s the model broke down before the end "
               "(not in the band: the prediction is less certain than the band shows)", B->nfailed,
               B->nfailed > 1 ? "s" : "");
    add_reason(c, "uncertainty", straddle || B->nfailed > 0 ? "straddles" : "stable",
               "over the uncertainty band (%d parameter samples consistent with the calibration data, "
               "bcsplan band): dent depth %.2f-%.2f mm (%s to %s), nipple displacement %.2f-%.2f mm (%s to %s): %s%s",
               B->nsamples, B->dent[0], B->dent[1], dl, dh, B->nipple[0], B->nipple[1], nl, nh,
               straddle ? "the band STRADDLES a category threshold, the category is uncertain"
                        : "the whole band is in one category for each criterion", fails);
  }
  if (s_use < 0) add_reason(c, "surface", "unknown", "no surface metrics (see the partial-report reasons): dent depth and "
                            "nipple displacement not assessed");
  snprintf(c->risk, sizeof c->risk, "%s", worst < 0 ? "unknown" : worst == 2 ? "high" : worst == 1 ? "moderate" : "low");
}

/* ---------------------------------------------------------------- figures */
static rp_png *new_fig(rp_ctx *c, const char *name, const char *alt, const char *caption) {
  if (c->nfig >= NFIG) return NULL;
  rp_png *f = &c->fig[c->nfig];
  memset(f, 0, sizeof *f);
  snprintf(f->name, sizeof f->name, "%s", name);
  snprintf(f->alt, sizeof f->alt, "%s", alt);
  snprintf(f->caption, sizeof f->caption, "%s", caption);
  return f;
}

static int figures(rp_ctx *c, bcs_err *e) {
  const rp_ref *R = &c->ref;
  if (c->have_curves) {
    int n = c->cv.n, off = c->cv.v[RC_T][0] > 0;
    double *tw = malloc(sizeof(double) * (size_t)(n + 1)), *vf = malloc(sizeof(double) * (size_t)(n + 1));
    if (!tw || !vf) {
      free(tw), free(vf);
      return bcs_fail(e, BCS_ENOMEM, "report figures: out of memory");
    }
    if (off) tw[0] = 0, vf[0] = 1;
    for (int i = 0; i < n; i++) tw[i + off] = c->cv.v[RC_T][i] / WEEK_H, vf[i + off] = c->cv.v[RC_VF][i];
    double ttw[16];
    for (int i = 0; i < R->ntarget; i++) ttw[i] = R->target_t[i] / WEEK_H;
    rp_series s[4] = {{tw, vf, NULL, NULL, n + off, {0.12, 0.35, 0.7}, 0, "this patient (model)"},
                      {ttw, R->target_vf, NULL, NULL, R->ntarget, {0.85, 0.3, 0.1}, 1,
                       "calibration targets, reference patient (CBVP 8.7 %, UOQ, 30 % fibroglandular)"}};
    double *bt = NULL;
    int ns = R->ntarget > 0 ? 2 : 1;
    char blabel[160];
    if (c->have_band && (bt = malloc(sizeof(double) * c->band.n))) {
      for (int i = 0; i < c->band.n; i++) bt[i] = c->band.t[i] / WEEK_H;
      snprintf(blabel, sizeof blabel, "band: lowest / highest of %d parameter samples", c->band.nsamples);
      s[ns] = (rp_series){bt, c->band.lo, NULL, NULL, c->band.n, {0.12, 0.35, 0.7}, 2, blabel};
      s[ns + 1] = (rp_series){bt, c->band.hi, NULL, NULL, c->band.n, {0.12, 0.35, 0.7}, 2, NULL};
      ns += 2;
    }
    char cap[1024];
    snprintf(cap, sizeof cap, "Cavity volume V/V0 over time. Points: the calibration targets of the reference "
             "patient (published calibrated model tracking the mean of 34 patients, Prendergast et al. 2009)%s.",
             c->is_reference ? "; this run is the reference patient" : "; this patient is not the reference patient, "
             "the targets are shown for scale only");
    rp_png *f = new_fig(c, "contraction.png", "cavity volume fraction over time", cap);
    int st = rp_plot_xy(f, 820, 420, "Cavity contraction", "time (weeks)", "cavity volume V/V0 (-)", s,
                        ns, 0, 1.05, e);
    free(bt);
    if (st) {
      free(tw), free(vf);
      return st;
    }
    c->nfig++;
    /* rho and phi at the cavity centre with the porcine histology */
    double *rho = malloc(sizeof(double) * (size_t)(n + 1)), *phi = malloc(sizeof(double) * (size_t)(n + 1));
    if (!rho || !phi) {
      free(tw), free(vf), free(rho), free(phi);
      return bcs_fail(e, BCS_ENOMEM, "report figures: out of memory");
    }
    for (int i = 0; i < n; i++) {
      tw[i] = c->cv.v[RC_T][i] / WEEK_H;
      rho[i] = c->cv.v[RC_RHO][i];
      phi[i] = c->cv.v[RC_PHI][i];
    }
    double ht[8], rlo[8], rhi[8], plo[8], phh[8], hx[2] = {0, tw[n - 1] > 16 ? tw[n - 1] : 16}, hr[2], hp[2];
    for (int i = 0; i < R->nhist; i++) {
      ht[i] = R->hist_t[i] / WEEK_H;
      rlo[i] = R->rho_m[i] - R->rho_sd[i], rhi[i] = R->rho_m[i] + R->rho_sd[i];
      plo[i] = R->phi_m[i] - R->phi_sd[i], phh[i] = R->phi_m[i] + R->phi_sd[i];
    }
    hr[0] = hr[1] = R->healthy_rho;
    hp[0] = hp[1] = R->healthy_phi;
    rp_series sr[3] = {{tw, rho, NULL, NULL, n, {0.12, 0.35, 0.7}, 0, "cavity centre (model)"},
                       {ht, R->rho_m, rlo, rhi, R->nhist, {0.85, 0.3, 0.1}, 1, "porcine histology, mean +/- SD (Puls et al. 2021)"},
                       {hx, hr, NULL, NULL, 2, {0.4, 0.4, 0.4}, 2, "healthy tissue"}};
    f = new_fig(c, "cavity_rho.png", "fibroblast density at the cavity centre",
                "Fibroblast density at the cavity centre (model) with the porcine histology (mean +/- SD; Puls et "
                "al. 2021, quantified by Harbin et al. 2023), against which the published calibration was checked; "
                "the pig data are a different species and cavity, a reference for the model rather than a target "
                "for this patient.");
    st = rp_plot_xy(f, 820, 420, "Cavity-centre fibroblast density", "time (weeks)", "rho (cells/mm^3)", sr,
                    R->nhist > 0 ? 3 : 1, 0, NAN, e);
    if (!st) {
      c->nfig++;
      rp_series sp[3] = {{tw, phi, NULL, NULL, n, {0.12, 0.35, 0.7}, 0, "cavity centre (model)"},
                         {ht, R->phi_m, plo, phh, R->nhist, {0.85, 0.3, 0.1}, 1, "porcine histology, mean +/- SD (Puls et al. 2021)"},
                         {hx, hp, NULL, NULL, 2, {0.4, 0.4, 0.4}, 2, "healthy tissue"}};
      f = new_fig(c, "cavity_phi.png", "collagen at the cavity centre",
                  "Normalised collagen content phi at the cavity centre (model; healthy tissue = 1) with the porcine "
                  "histology (mean +/- SD; Puls et al. 2021, quantified by Harbin et al. 2023).");
      st = rp_plot_xy(f, 820, 420, "Cavity-centre collagen", "time (weeks)", "phi (-)", sp, R->nhist > 0 ? 3 : 1, 0,
                      NAN, e);
      if (!st) c->nfig++;
    }
    free(tw), free(vf), free(rho), free(phi);
    if (st) return st;
  }
  if (c->have_sm[1] && c->u_last) {
    double *xi, *xd, *w;
    BCS_TRY(rp_skin_state(&c->m, &c->skin, c->ui, c->u_last, &xi, &xd, &w, e));
    char cap[1024], title[128];
    for (int view = 0; view < 2; view++) {
      snprintf(title, sizeof title, "%s view at t = %.4g h (%.3g weeks)", view == 0 ? "Frontal" : "Lateral",
               c->sm[1].time_h, c->sm[1].time_h / WEEK_H);
      snprintf(cap, sizeof cap, "%s view of the breast surface at t = %g h, coloured by the inward displacement "
               "relative to the intact breast (red = inward, i.e. a dent; blue = outward); dashed: outline of the "
               "intact breast%s.", view == 0 ? "Frontal (seen from the front, the patient's left on the right)"
                                              : "Lateral (seen from the outer side of this breast)",
               c->sm[1].time_h, c->have_intact ? "" : " (reference configuration: no intact solution stored)");
      rp_png *f = new_fig(c, view == 0 ? "skin_frontal.png" : "skin_lateral.png",
                          view == 0 ? "frontal view of the skin coloured by inward displacement"
                                    : "lateral view of the skin coloured by inward displacement", cap);
      int st = rp_plot_surface(f, 530, 480, title, xi, xd, w, c->skin.nn, c->skin.tri, c->skin.nt, view,
                               c->pat.p.side, "inward displacement (mm)", e);
      if (st) {
        free(xi), free(xd), free(w);
        return st;
      }
      c->nfig++;
    }
    free(xi), free(xd), free(w);
  }
  if (c->have_sm[1] && c->u_last && c->jp_last && c->pat.have_centre) {
    char cap[1024], title[128];
    snprintf(title, sizeof title, "Section through the cavity centre, t = %.4g h", c->sm[1].time_h);
    snprintf(cap, sizeof cap, "Cross-section through the cavity centre (%.1f, %.1f, %.1f) mm in the plane containing "
             "the nipple axis, deformed configuration at t = %g h, elements coloured by the permanent volume change "
             "Jp (1 = none, < 1 = permanent contraction); dashed: intact skin; white: cavity surface.",
             c->pat.p.centre_mm[0], c->pat.p.centre_mm[1], c->pat.p.centre_mm[2], c->sm[1].time_h);
    rp_png *f = new_fig(c, "section_jp.png", "cross-section through the cavity coloured by Jp", cap);
    bcs_err e2;
    if (rp_plot_section(f, 760, 520, title, &c->m, c->u_last, c->ui, c->jp_last, c->pat.p.centre_mm,
                        "Jp (-)", &e2) == BCS_OK)
      c->nfig++;
    else rp_msg(&c->warn, "%s", e2.msg);
  }
  return BCS_OK;
}

/* ---------------------------------------------------------------- JSON */
static json_object *jd(double v) {
  if (!isfinite(v)) return NULL;
  char b[40];
  snprintf(b, sizeof b, "%.10g", v);
  return json_object_new_double_s(v, b);
}
static void jset(json_object *o, const char *k, json_object *v) { json_object_object_add(o, k, v); }
static json_object *jarr(const double *v, int n) {
  json_object *a = json_object_new_array();
  for (int i = 0; i < n; i++) json_object_array_add(a, jd(v[i]));
  return a;
}
static json_object *jvec(const double *v) { return jarr(v, 3); }

static void clock_text(double h, char *b, size_t n) {
  if (!isfinite(h)) {
    snprintf(b, n, "-");
    return;
  }
  int hh = (int)floor(h), mm = (int)floor((h - hh) * 60 + 0.5);
  if (mm == 60) hh++, mm = 0;
  hh %= 12;
  snprintf(b, n, "%d:%02d", hh == 0 ? 12 : hh, mm);
}

static const char *birads_band(char b) {
  switch (b) {
    case 'A': return "A: almost entirely fatty (< 25 % fibroglandular)";
    case 'B': return "B: scattered fibroglandular (25-50 %)";
    case 'C': return "C: heterogeneously dense (51-75 %)";
    case 'D': return "D: extremely dense (> 75 %)";
    default: return "unknown";
  }
}

static json_object *surface_json(const bcs_surface_metrics *s) {
  json_object *o = json_object_new_object();
  char clk[16];
  jset(o, "time_h", jd(s->time_h));
  jset(o, "max_inward_displacement_mm", jd(s->max_inward_mm));
  json_object *loc = json_object_new_object();
  jset(loc, "clock_h", jd(s->max_inward_clock_h));
  clock_text(s->max_inward_clock_h, clk, sizeof clk);
  jset(loc, "clock", json_object_new_string(clk));
  jset(loc, "quadrant", json_object_new_string(s->max_inward_quadrant));
  jset(loc, "distance_from_nipple_mm", jd(s->max_inward_dist_nipple_mm));
  jset(loc, "distance_from_nipple_axis_mm", jd(s->max_inward_dist_axis_mm));
  jset(loc, "intact_position_mm", jvec(s->max_inward_x_mm));
  jset(loc, "node", json_object_new_int64(s->max_inward_node));
  jset(o, "max_inward_location", loc);
  jset(o, "skin_area_inward_gt_1mm_cm2", jd(s->area_inward_gt_1mm_cm2));
  jset(o, "skin_area_inward_gt_2mm_cm2", jd(s->area_inward_gt_2mm_cm2));
  jset(o, "dent_volume_cm3", jd(s->dent_volume_cm3));
  jset(o, "net_inward_volume_cm3", jd(s->net_inward_volume_cm3));
  jset(o, "nipple_node", json_object_new_int64(s->nipple_node));
  jset(o, "nipple_displacement_mm", jvec(s->nipple_disp_mm));
  jset(o, "nipple_displacement_magnitude_mm", jd(s->nipple_disp_mag_mm));
  jset(o, "breast_volume_intact_cm3", jd(s->breast_volume_intact_cm3));
  jset(o, "breast_volume_cm3", jd(s->breast_volume_cm3));
  jset(o, "breast_volume_change_pct", jd(s->breast_volume_change_pct));
  jset(o, "surface_rms_distance_mm", s->have_distance ? jd(s->surface_rms_mm) : NULL);
  jset(o, "surface_hausdorff_distance_mm", s->have_distance ? jd(s->surface_hausdorff_mm) : NULL);
  json_object *f = json_object_new_object();
  jset(f, "nipple_shift_horizontal_mm", jd(s->frontal_nipple_dx_mm));
  jset(f, "nipple_shift_vertical_mm", jd(s->frontal_nipple_dy_mm));
  jset(f, "nipple_shift_lateral_mm", jd(s->frontal_nipple_lateral_mm));
  jset(f, "nipple_shift_magnitude_mm", jd(s->nipple_frontal_mag_mm));
  jset(f, "lower_contour_level_intact_mm", jd(s->lower_contour_intact_y_mm));
  jset(f, "lower_contour_level_mm", jd(s->lower_contour_y_mm));
  jset(f, "lower_contour_level_shift_mm", jd(s->lower_contour_shift_mm));
  jset(f, "projected_area_intact_cm2", jd(s->projected_area_intact_cm2));
  jset(f, "projected_area_cm2", jd(s->projected_area_cm2));
  jset(f, "projected_area_difference_cm2", jd(s->projected_area_diff_cm2));
  jset(o, "frontal", f);
  return o;
}

static const char *DISCLAIMER =
    "This is a model estimate from a computational healing simulation (Harbin et al. 2023 model, as "
    "implemented by bcsplan), not a clinical measurement or prediction for an individual; it has not been "
    "validated for clinical decisions.";

static const char *METHODS =
    "Surface metrics are measured against the equilibrated intact breast (fields.h5 /intact/u). Inward "
    "displacement = -(x - x_intact) . n_intact at each skin node (n_intact: area-weighted outward normal of the "
    "intact skin); areas above 1 and 2 mm and the dent volume (integral of the positive part) are exact integrals "
    "of its piecewise-linear interpolant over the intact skin triangles (tri6 split into 4). Nipple: the skin node "
    "nearest (0, 0, R) in the reference configuration. Clock positions as the surgeon facing the patient reads "
    "them (12 superior, 3 towards the patient's left); distance from the nipple is the straight-line distance in "
    "the intact configuration. Frontal view: projection on the x-y plane; lower-contour level = lowest y of the "
    "projected skin (the lowest point of the silhouette, the inframammary end of the breast base), shift = "
    "deformed minus intact (+ = raised); projected area = area of the union of the projected skin triangles "
    "(rasterised at 0.1 mm). Breast volume: breast and cavity elements (tet10 as 8 straight sub-tetrahedra). "
    "Weekly cavity values are linearly interpolated in curves.csv (V/V0 = 1 at t = 0).";

static json_object *build_json(rp_ctx *c) {
  const bcs_patient *p = &c->pat.p;
  json_object *root = json_object_new_object();
  jset(root, "bcsplan_report_format", json_object_new_int(1));
  jset(root, "partial", json_object_new_boolean(c->partial.n > 0));
  json_object *a = json_object_new_array();
  for (int i = 0; i < c->partial.n; i++) json_object_array_add(a, json_object_new_string(c->partial.m[i]));
  jset(root, "partial_reasons", a);
  a = json_object_new_array();
  for (int i = 0; i < c->warn.n; i++) json_object_array_add(a, json_object_new_string(c->warn.m[i]));
  jset(root, "warnings", a);
  /* patient */
  json_object *po = json_object_new_object();
  char clk[16];
  jset(po, "cbvp_pct", jd(p->cbvp_pct));
  jset(po, "side", json_object_new_string(p->side == BCS_SIDE_LEFT ? "left" : "right"));
  jset(po, "location", json_object_new_string(p->location));
  jset(po, "clock_h", jd(p->clock_h));
  clock_text(p->clock_h, clk, sizeof clk);
  jset(po, "clock", json_object_new_string(clk));
  jset(po, "quadrant", c->pat.have_centre ? json_object_new_string(hypot(p->centre_mm[0], p->centre_mm[1]) < 1
                                                                       ? "central"
                                                                       : bcs_quadrant_of(p->centre_mm[0], p->centre_mm[1], p->side))
                                          : NULL);
  jset(po, "distance_mm", jd(p->distance_mm));
  jset(po, "height_mm", jd(p->height_mm));
  jset(po, "depth_mm", jd(p->depth_mm));
  char br[2] = {p->birads, 0};
  jset(po, "birads", json_object_new_string(br));
  jset(po, "birads_band", json_object_new_string(birads_band(p->birads)));
  jset(po, "fibro_frac", jd(p->fibro_frac));
  jset(po, "breast_volume_cm3", jd(p->breast_volume_mm3 / 1000));
  jset(po, "cavity_volume_cm3", jd(p->cavity_volume_mm3 / 1000));
  jset(po, "cavity_shape", json_object_new_string(p->cavity_shape == BCS_CAVITY_ELLIPSOID ? "ellipsoid" : "sphere"));
  jset(po, "semi_axes_mm", jvec(p->semi_axes_mm));
  jset(po, "centre_mm", jvec(p->centre_mm));
  jset(po, "breast_radius_mm", jd(p->breast_radius_mm));
  jset(po, "E_kPa", jd(p->E_MPa * 1000));
  jset(po, "nu", jd(p->nu));
  jset(po, "intact", json_object_new_boolean(p->intact));
  jset(po, "is_reference_patient", json_object_new_boolean(c->is_reference));
  jset(root, "patient", po);
  /* the model: parameter set, overrides, warnings */
  const rp_model *md = &c->model;
  json_object *mdo = json_object_new_object();
  jset(mdo, "name", md->present ? json_object_new_string(md->name) : NULL);
  jset(mdo, "base", md->present && md->base[0] ? json_object_new_string(md->base) : NULL);
  jset(mdo, "hash", md->present && md->hash[0] ? json_object_new_string(md->hash) : NULL);
  jset(mdo, "known", json_object_new_boolean(md->present));
  jset(mdo, "calibrated", json_object_new_boolean(md->calibrated));
  jset(mdo, "basis", json_object_new_string(rp_model_basis_name(md->basis)));
  jset(mdo, "summary", json_object_new_string(md->status));
  a = json_object_new_array();
  for (int i = 0; i < md->n_override; i++) {
    json_object *x = json_object_new_object();
    char t[512];
    rp_override_text(&md->ovr[i], t, sizeof t);
    jset(x, "name", json_object_new_string(md->ovr[i].name));
    jset(x, "value", jd(md->ovr[i].value));
    jset(x, "unit", json_object_new_string(md->ovr[i].unit));
    jset(x, "origin", json_object_new_string(md->ovr[i].origin));
    jset(x, "text", json_object_new_string(t));
    json_object_array_add(a, x);
  }
  jset(mdo, "overrides", a);
  a = json_object_new_array();
  for (int i = 0; i < md->n_warning; i++) json_object_array_add(a, json_object_new_string(md->warning[i]));
  jset(mdo, "warnings", a);
  jset(mdo, "parameter_count", json_object_new_int(md->n_parameters));
  jset(root, "model", mdo);
  /* data sources: by file name and citation */
  a = json_object_new_array();
  for (int k = 0; k < NSRC; k++) {
    const rp_source *sr = &c->ref.src[k];
    json_object *x = json_object_new_object();
    jset(x, "file", json_object_new_string(sr->file));
    jset(x, "used_for", json_object_new_string(sr->used_for));
    jset(x, "what", json_object_new_string(sr->what));
    jset(x, "citation", json_object_new_string(sr->citation));
    jset(x, "citation_from", json_object_new_string(sr->citation_from));
    jset(x, "loaded", json_object_new_boolean(sr->loaded));
    json_object_array_add(a, x);
  }
  jset(root, "data_sources", a);
  /* run facts */
  json_object *ro = json_object_new_object();
  jset(ro, "bcsplan_version", json_object_new_string(c->pat.version));
  jset(ro, "input_hash", json_object_new_string(c->pat.input_hash));
  jset(ro, "fidelity", json_object_new_string(p->fidelity));
  {
    const rp_ref *R = &c->ref;
    char lv[80];
    fid_level_of(p->fidelity, c->solve, lv, sizeof lv);
    int k = fid_find(R, lv);
    json_object *fe = NULL;
    if (k >= 0) {
      fe = json_object_new_object();
      jset(fe, "level", json_object_new_string(R->fid_level[k]));
      jset(fe, "vv0_err_max_pts", json_object_new_double(R->fid_verr[k]));
      jset(fe, "dent_err_pct", isfinite(R->fid_dent[k]) ? json_object_new_double(R->fid_dent[k]) : NULL);
      jset(fe, "nipple_err_pct", isfinite(R->fid_nip[k]) ? json_object_new_double(R->fid_nip[k]) : NULL);
      jset(fe, "reference_wall_s", isfinite(R->fid_wall[k]) ? json_object_new_double(R->fid_wall[k]) : NULL);
      jset(fe, "reference_peak_mb", isfinite(R->fid_peak[k]) ? json_object_new_double(R->fid_peak[k]) : NULL);
      jset(fe, "measured", json_object_new_string(R->fid_measured[k]));
      jset(fe, "source_file", json_object_new_string("fidelity_levels.csv"));
    }
    jset(ro, "fidelity_error", fe);
  }
  if (c->solve) {
    json_object *so = NULL;
    json_object_deep_copy(c->solve, &so, NULL);
    rp_scrub_json(so, (const char *const *)c->scrub, c->nscrub);
    jset(ro, "solve", so);
  } else jset(ro, "solve", NULL);
  if (c->meshinfo) {
    json_object *mo = NULL;
    json_object_deep_copy(c->meshinfo, &mo, NULL);
    rp_scrub_json(mo, (const char *const *)c->scrub, c->nscrub);
    jset(ro, "mesh", mo);
  } else jset(ro, "mesh", NULL);
  if (c->have_mesh) {
    jset(ro, "mesh_nodes", json_object_new_int64(c->m.nnodes));
    jset(ro, "mesh_elements", json_object_new_int64(c->m.nelem));
    jset(ro, "mesh_order", json_object_new_int(c->m.order));
  }
  if (c->have_frame) { /* the frame the surface metrics and pictures are expressed in */
    json_object *fo = json_object_new_object();
    double nrm[3] = {c->frame_Q[2], c->frame_Q[5], c->frame_Q[8]};
    jset(fo, "origin_mm", jvec(c->frame_o));
    jset(fo, "normal", jvec(nrm));
    jset(ro, "chest_frame", fo);
  }
  jset(ro, "saved_steps", json_object_new_int(c->have_fields ? c->F.nsteps : 0));
  jset(ro, "curve_rows", json_object_new_int(c->have_curves ? c->cv.n : 0));
  jset(ro, "intact_reference_available", json_object_new_boolean(c->have_intact));
  jset(root, "run", ro);
  /* cavity */
  json_object *co = json_object_new_object();
  int n = c->have_curves ? c->cv.n : 0;
  jset(co, "time_h", n ? jarr(c->cv.v[RC_T], n) : json_object_new_array());
  jset(co, "volume_fraction", n ? jarr(c->cv.v[RC_VF], n) : json_object_new_array());
  jset(co, "rho_centre_cells_per_mm3", n ? jarr(c->cv.v[RC_RHO], n) : json_object_new_array());
  jset(co, "c_centre_g_per_mm3", n ? jarr(c->cv.v[RC_C], n) : json_object_new_array());
  jset(co, "phi_centre", n ? jarr(c->cv.v[RC_PHI], n) : json_object_new_array());
  jset(co, "volume_fraction_min", jd(c->vf_min));
  jset(co, "volume_fraction_min_time_h", jd(c->vf_min_t));
  jset(co, "last_time_h", jd(c->t_last));
  jset(co, "volume_fraction_last", n ? jd(c->cv.v[RC_VF][n - 1]) : NULL);
  json_object *wk = json_object_new_array();
  for (int k = 0; k < 5; k++) {
    if (!c->wk_have[k]) continue;
    json_object *w = json_object_new_object();
    jset(w, "week", json_object_new_int(report_weeks[k]));
    jset(w, "time_h", jd(c->wk_t[k]));
    jset(w, "volume_fraction", jd(c->wk_vf[k]));
    jset(w, "rho_centre_cells_per_mm3", jd(c->wk_rho[k]));
    jset(w, "c_centre_g_per_mm3", jd(c->wk_c[k]));
    jset(w, "phi_centre", jd(c->wk_phi[k]));
    json_object_array_add(wk, w);
  }
  jset(co, "at_weeks", wk);
  /* against the calibration targets and the histology */
  const rp_ref *R = &c->ref;
  json_object *ta = json_object_new_array();
  for (int i = 0; i < c->ntarg; i++) {
    const rp_target_row *r = &c->targ[i];
    json_object *w = json_object_new_object();
    jset(w, "time_h", jd(r->t_h));
    jset(w, "predicted", jd(r->predicted));
    jset(w, "target", jd(r->target));
    jset(w, "difference", jd(r->diff));
    jset(w, "reached", json_object_new_boolean(r->reached));
    jset(w, "from_row_at_time", json_object_new_boolean(r->exact));
    json_object_array_add(ta, w);
  }
  jset(co, "calibration_targets", ta);
  jset(co, "calibration_targets_source", json_object_new_string(R->src[SRC_TARGETS].file));
  json_object *ha = json_object_new_array();
  static const char *const qn[2] = {"rho_centre_cells_per_mm3", "phi_centre"};
  for (int i = 0; i < c->nhrow; i++) {
    const rp_hist_row *r = &c->hrow[i];
    json_object *w = json_object_new_object();
    jset(w, "time_h", jd(r->t_h));
    jset(w, "weeks", jd(r->t_h / WEEK_H));
    jset(w, "reached", json_object_new_boolean(r->reached));
    jset(w, "from_row_at_time", json_object_new_boolean(r->exact));
    for (int q = 0; q < 2; q++) {
      json_object *x = json_object_new_object();
      jset(x, "predicted", jd(q ? r->phi : r->rho));
      jset(x, "mean", jd(q ? r->phi_mean : r->rho_mean));
      jset(x, "sd", jd(q ? r->phi_sd : r->rho_sd));
      int wi = q ? r->phi_within : r->rho_within;
      jset(x, "within_1sd", wi < 0 ? NULL : json_object_new_boolean(wi));
      jset(w, qn[q], x);
    }
    json_object_array_add(ha, w);
  }
  jset(co, "histology", ha);
  jset(co, "histology_source", json_object_new_string(R->src[SRC_HISTOLOGY].file));
  json_object *pk = json_object_new_object();
  jset(pk, "value_cells_per_mm3", c->have_peak ? jd(c->peak_rho) : NULL);
  jset(pk, "time_h", c->have_peak ? jd(c->peak_t) : NULL);
  jset(pk, "still_rising_at_last_time", json_object_new_boolean(c->have_peak && c->peak_at_last));
  int have_ref = isfinite(R->peak_ref_rho);
  jset(pk, "reference_cells_per_mm3", jd(R->peak_ref_rho));
  jset(pk, "reference_time_h", jd(R->peak_ref_t));
  jset(pk, "reference_time_weeks", jd(R->peak_ref_t / WEEK_H));
  jset(pk, "ratio_to_reference", c->have_peak && have_ref ? jd(c->peak_rho / R->peak_ref_rho) : NULL);
  jset(pk, "reference_source", have_ref ? json_object_new_string(R->peak_ref_src) : NULL);
  jset(pk, "reference_file", json_object_new_string(R->src[SRC_PUBLISHED].file));
  jset(co, "rho_centre_peak", pk);
  jset(root, "cavity", co);
  /* surface */
  json_object *so = json_object_new_object();
  jset(so, "week4", c->have_sm[0] ? surface_json(&c->sm[0]) : NULL);
  jset(so, "last", c->have_sm[1] ? surface_json(&c->sm[1]) : NULL);
  jset(so, "reference_state", json_object_new_string(c->have_intact ? "intact breast (fields.h5 /intact/u)"
                                                                    : "reference configuration (no intact solution)"));
  jset(so, "methods", json_object_new_string(METHODS));
  jset(root, "surface", so);
  /* risk */
  json_object *rk = json_object_new_object();
  jset(rk, "category", json_object_new_string(c->risk));
  jset(rk, "model_basis", json_object_new_string(rp_model_basis_name(c->model.basis)));
  jset(rk, "basis", json_object_new_string(c->risk_basis));
  a = json_object_new_array();
  for (int i = 0; i < c->nreason; i++) json_object_array_add(a, json_object_new_string(c->reason[i]));
  jset(rk, "reasons", a);
  json_object *cr = json_object_new_object();
  for (int i = 0; i < c->ncrit; i++) jset(cr, c->crit_name[i], json_object_new_string(c->crit_level[i]));
  jset(rk, "criteria", cr);
  a = json_object_new_array();
  for (int i = 0; i < c->nthr; i++) json_object_array_add(a, json_object_new_string(c->thr[i]));
  jset(rk, "thresholds", a);
  jset(rk, "disclaimer", json_object_new_string(DISCLAIMER));
  jset(root, "risk", rk);
  if (c->have_band) {
    json_object *bo = json_object_new_object();
    jset(bo, "samples", json_object_new_int(c->band.nsamples));
    jset(bo, "failed_samples", json_object_new_int(c->band.nfailed));
    jset(bo, "definition", json_object_new_string(c->band.definition));
    json_object *bd = json_object_new_object(), *bn = json_object_new_object();
    jset(bd, "lo", json_object_new_double(c->band.dent[0]));
    jset(bd, "hi", json_object_new_double(c->band.dent[1]));
    jset(bn, "lo", json_object_new_double(c->band.nipple[0]));
    jset(bn, "hi", json_object_new_double(c->band.nipple[1]));
    jset(bo, "dent_depth_mm", bd);
    jset(bo, "nipple_displacement_mm", bn);
    jset(root, "band", bo);
  }
  return root;
}

/* ---------------------------------------------------------------- metrics.csv */
static void csv_row(rp_buf *b, const char *k, double v, const char *unit) {
  if (isfinite(v)) rp_buf_printf(b, "%s,%.10g,%s\n", k, v, unit);
  else rp_buf_printf(b, "%s,,%s\n", k, unit);
}

static void build_csv(rp_ctx *c, rp_buf *b) {
  rp_buf_puts(b, "metric,value,unit\n");
  csv_row(b, "partial", c->partial.n > 0, "bool");
  csv_row(b, "cbvp", c->pat.p.cbvp_pct, "%");
  csv_row(b, "cavity_volume_fraction_min", c->vf_min, "1");
  csv_row(b, "cavity_volume_fraction_min_time", c->vf_min_t, "h");
  for (int k = 0; k < 5; k++) {
    char key[64];
    snprintf(key, sizeof key, "cavity_volume_fraction_week%d", report_weeks[k]);
    csv_row(b, key, c->wk_have[k] ? c->wk_vf[k] : NAN, "1");
    snprintf(key, sizeof key, "rho_centre_week%d", report_weeks[k]);
    csv_row(b, key, c->wk_have[k] ? c->wk_rho[k] : NAN, "cells/mm^3");
    snprintf(key, sizeof key, "phi_centre_week%d", report_weeks[k]);
    csv_row(b, key, c->wk_have[k] ? c->wk_phi[k] : NAN, "1");
  }
  for (int i = 0; i < c->ntarg; i++) {
    char key[64];
    snprintf(key, sizeof key, "cavity_volume_fraction_at_%gh", c->targ[i].t_h);
    csv_row(b, key, c->targ[i].predicted, "1");
    snprintf(key, sizeof key, "cavity_volume_fraction_target_%gh", c->targ[i].t_h);
    csv_row(b, key, c->targ[i].target, "1");
    snprintf(key, sizeof key, "cavity_volume_fraction_minus_target_%gh", c->targ[i].t_h);
    csv_row(b, key, c->targ[i].diff, "1");
  }
  for (int i = 0; i < c->nhrow; i++) {
    char key[64];
    const rp_hist_row *r = &c->hrow[i];
    snprintf(key, sizeof key, "rho_centre_within_1sd_histology_%gh", r->t_h);
    csv_row(b, key, r->rho_within < 0 ? NAN : r->rho_within, "bool");
    snprintf(key, sizeof key, "phi_centre_within_1sd_histology_%gh", r->t_h);
    csv_row(b, key, r->phi_within < 0 ? NAN : r->phi_within, "bool");
  }
  csv_row(b, "rho_centre_peak", c->have_peak ? c->peak_rho : NAN, "cells/mm^3");
  csv_row(b, "rho_centre_peak_time", c->have_peak ? c->peak_t : NAN, "h");
  csv_row(b, "model_calibrated", c->model.calibrated, "bool");
  const char *tag[2] = {"week4", "last"};
  for (int s = 0; s < 2; s++) {
    const bcs_surface_metrics *m = &c->sm[s];
    int h = c->have_sm[s];
    char key[96];
#define ROW(name, val, unit)                                   \
  do {                                                         \
    snprintf(key, sizeof key, "%s_%s", name, tag[s]);          \
    csv_row(b, key, h ? (val) : NAN, unit);                    \
  } while (0)
    ROW("time", m->time_h, "h");
    ROW("max_inward_displacement", m->max_inward_mm, "mm");
    ROW("max_inward_clock", m->max_inward_clock_h, "h");
    ROW("max_inward_distance_from_nipple", m->max_inward_dist_nipple_mm, "mm");
    ROW("skin_area_inward_gt_1mm", m->area_inward_gt_1mm_cm2, "cm^2");
    ROW("skin_area_inward_gt_2mm", m->area_inward_gt_2mm_cm2, "cm^2");
    ROW("dent_volume", m->dent_volume_cm3, "cm^3");
    ROW("nipple_displacement_x", m->nipple_disp_mm[0], "mm");
    ROW("nipple_displacement_y", m->nipple_disp_mm[1], "mm");
    ROW("nipple_displacement_z", m->nipple_disp_mm[2], "mm");
    ROW("nipple_displacement_magnitude", m->nipple_disp_mag_mm, "mm");
    ROW("breast_volume_change", m->breast_volume_change_pct, "%");
    ROW("surface_rms_distance", m->have_distance ? m->surface_rms_mm : NAN, "mm");
    ROW("surface_hausdorff_distance", m->have_distance ? m->surface_hausdorff_mm : NAN, "mm");
    ROW("frontal_nipple_shift_horizontal", m->frontal_nipple_dx_mm, "mm");
    ROW("frontal_nipple_shift_vertical", m->frontal_nipple_dy_mm, "mm");
    ROW("frontal_lower_contour_level_shift", m->lower_contour_shift_mm, "mm");
    ROW("frontal_projected_area_difference", m->projected_area_diff_cm2, "cm^2");
#undef ROW
  }
  rp_buf_printf(b, "risk_category,%s,\n", c->risk);
  rp_buf_printf(b, "risk_model_basis,%s,\n", rp_model_basis_name(c->model.basis));
}

/* ---------------------------------------------------------------- HTML */
static void html_row(rp_buf *b, const char *k, const char *v) {
  rp_buf_puts(b, "<tr><th>");
  rp_buf_html(b, k);
  rp_buf_puts(b, "</th><td>");
  rp_buf_html(b, v);
  rp_buf_puts(b, "</td></tr>\n");
}
static void html_num(rp_buf *b, const char *k, double v, const char *fmt, const char *unit) {
  char s[128];
  if (isfinite(v)) {
    char t[64];
    snprintf(t, sizeof t, fmt, v);
    snprintf(s, sizeof s, "%s%s%s", t, unit[0] ? " " : "", unit);
  } else snprintf(s, sizeof s, "n/a");
  html_row(b, k, s);
}

static const char *CSS =
    "body{font-family:'DejaVu Sans',Arial,sans-serif;margin:24px auto;max-width:1100px;color:#222;line-height:1.4}"
    "h1{font-size:1.6em;margin-bottom:0.2em}h2{border-bottom:2px solid #ccc;padding-bottom:3px;margin-top:1.6em}"
    "table{border-collapse:collapse;margin:8px 0}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;"
    "vertical-align:top}th{background:#f3f3f3;font-weight:normal}td.n{text-align:right}"
    ".partial{background:#fff3cd;border:2px solid #e0a800;padding:10px;margin:12px 0}"
    ".risk{padding:10px;margin:12px 0;border:2px solid}.low{background:#e6f4ea;border-color:#2e7d32}"
    ".moderate{background:#fff8e1;border-color:#f9a825}.high{background:#fdecea;border-color:#c62828}"
    ".unknown{background:#eee;border-color:#888}figure{margin:16px 0}figcaption{font-size:0.9em;color:#444;"
    "max-width:820px}img{max-width:100%;height:auto;border:1px solid #ddd}.small{font-size:0.85em;color:#555}"
    ".two{display:flex;flex-wrap:wrap;gap:12px}.two figure{margin:8px 0;max-width:540px}";

static void html_fig(rp_buf *b, const rp_png *f) {
  char *b64 = bcs_base64(f->data, f->n);
  if (!b64) {
    b->oom = 1;
    return;
  }
  rp_buf_puts(b, "<figure><img alt=\"");
  rp_buf_html(b, f->alt);
  rp_buf_puts(b, "\" src=\"data:image/png;base64,");
  rp_buf_puts(b, b64);
  rp_buf_puts(b, "\"><figcaption>");
  rp_buf_html(b, f->caption);
  rp_buf_printf(b, " <span class=\"small\">(figures/%s)</span></figcaption></figure>\n", f->name);
  free(b64);
}

static const rp_png *fig_named(const rp_ctx *c, const char *name) {
  for (int i = 0; i < c->nfig; i++)
    if (strcmp(c->fig[i].name, name) == 0) return &c->fig[i];
  return NULL;
}

static void html_surface_table(rp_buf *b, const rp_ctx *c) {
  rp_buf_puts(b, "<table><tr><th>metric</th>");
  const char *lab[2] = {"at 4 weeks", "at the last time"};
  for (int s = 0; s < 2; s++) {
    if (c->have_sm[s]) rp_buf_printf(b, "<th>%s (t = %g h)</th>", lab[s], c->sm[s].time_h);
    else rp_buf_printf(b, "<th>%s (not available)</th>", lab[s]);
  }
  rp_buf_puts(b, "</tr>\n");
#define SROW(label, expr, fmt)                                                  \
  do {                                                                          \
    rp_buf_puts(b, "<tr><th>" label "</th>");                                 \
    for (int s = 0; s < 2; s++) {                                               \
      const bcs_surface_metrics *m = &c->sm[s];                                 \
      double v = c->have_sm[s] ? (expr) : NAN;                                  \
      if (isfinite(v)) rp_buf_printf(b, "<td class=\"n\">" fmt "</td>", v);   \
      else rp_buf_puts(b, "<td class=\"n\">n/a</td>");                        \
    }                                                                           \
    rp_buf_puts(b, "</tr>\n");                                                 \
  } while (0)
  SROW("max inward skin displacement (dent depth), mm", m->max_inward_mm, "%.2f");
  rp_buf_puts(b, "<tr><th>where: clock, quadrant, distance from the nipple</th>");
  for (int s = 0; s < 2; s++) {
    if (!c->have_sm[s]) {
      rp_buf_puts(b, "<td>n/a</td>");
      continue;
    }
    char clk[16];
    clock_text(c->sm[s].max_inward_clock_h, clk, sizeof clk);
    rp_buf_printf(b, "<td>%s o'clock, %s, %.1f mm (%.1f mm from the axis)</td>", clk,
                  c->sm[s].max_inward_quadrant[0] ? c->sm[s].max_inward_quadrant : "at the nipple",
                  c->sm[s].max_inward_dist_nipple_mm, c->sm[s].max_inward_dist_axis_mm);
  }
  rp_buf_puts(b, "</tr>\n");
  SROW("skin area with inward displacement &gt; 1 mm, cm<sup>2</sup>", m->area_inward_gt_1mm_cm2, "%.2f");
  SROW("skin area with inward displacement &gt; 2 mm, cm<sup>2</sup>", m->area_inward_gt_2mm_cm2, "%.2f");
  SROW("dent volume, cm<sup>3</sup>", m->dent_volume_cm3, "%.3f");
  SROW("nipple displacement x (+ patient's left), mm", m->nipple_disp_mm[0], "%.2f");
  SROW("nipple displacement y (+ superior), mm", m->nipple_disp_mm[1], "%.2f");
  SROW("nipple displacement z (+ anterior), mm", m->nipple_disp_mm[2], "%.2f");
  SROW("nipple displacement magnitude, mm", m->nipple_disp_mag_mm, "%.2f");
  SROW("breast volume change vs intact, %", m->breast_volume_change_pct, "%.2f");
  SROW("RMS distance intact-deformed skin, mm", m->have_distance ? m->surface_rms_mm : NAN, "%.3f");
  SROW("Hausdorff distance intact-deformed skin, mm", m->have_distance ? m->surface_hausdorff_mm : NAN, "%.3f");
  SROW("frontal: nipple shift horizontal (+ patient's left), mm", m->frontal_nipple_dx_mm, "%.2f");
  SROW("frontal: nipple shift vertical (+ up), mm", m->frontal_nipple_dy_mm, "%.2f");
  SROW("frontal: lower-contour level shift (+ up), mm", m->lower_contour_shift_mm, "%.2f");
  SROW("frontal: projected-area difference, cm<sup>2</sup>", m->projected_area_diff_cm2, "%.2f");
#undef SROW
  rp_buf_puts(b, "</table>\n");
}

static void html_model(rp_buf *b, const rp_ctx *c) {
  const rp_model *m = &c->model;
  rp_buf_puts(b, "<h2>Model</h2>\n<p id=\"model\"><b>");
  rp_buf_html(b, m->status);
  rp_buf_puts(b, "</b></p>\n");
  if (!m->present) {
    rp_buf_puts(b, "<p class=\"small\">This run folder has no params.json, so the constants it was computed with are "
                   "not recorded; its predictions are treated as coming from an uncalibrated parameter set.</p>\n");
    return;
  }
  rp_buf_puts(b, "<table>\n");
  html_row(b, "parameter set", m->name);
  html_row(b, "based on the named set", m->base[0] ? m->base : "unknown");
  html_row(b, "calibrated", m->basis == RP_MODEL_CALIBRATED ? "yes: the paper's calibrated values"
                            : m->basis == RP_MODEL_CALIBRATED_MODIFIED ? "calibrated set, with overridden values"
                                                                       : "no");
  html_row(b, "parameter-set hash", m->hash[0] ? m->hash : "-");
  if (m->n_parameters > 0) {
    char t[32];
    snprintf(t, sizeof t, "%d", m->n_parameters);
    html_row(b, "parameters (all in params.json)", t);
  }
  rp_buf_puts(b, "</table>\n");
  if (m->n_override) {
    rp_buf_puts(b, "<p>Overridden values:</p><ul id=\"overrides\">");
    for (int i = 0; i < m->n_override; i++) {
      char t[512];
      rp_override_text(&m->ovr[i], t, sizeof t);
      rp_buf_puts(b, "<li>");
      rp_buf_html(b, t);
      rp_buf_puts(b, "</li>");
    }
    if (m->n_override_dropped) rp_buf_printf(b, "<li>... and %d more (see params.json)</li>", m->n_override_dropped);
    rp_buf_puts(b, "</ul>\n");
  } else rp_buf_puts(b, "<p>No value overridden.</p>\n");
  if (m->n_warning) {
    rp_buf_puts(b, "<div class=\"partial\"><b>Parameter warnings</b> (values outside the published calibration "
                   "ranges):<ul>");
    for (int i = 0; i < m->n_warning; i++) {
      rp_buf_puts(b, "<li>");
      rp_buf_html(b, m->warning[i]);
      rp_buf_puts(b, "</li>");
    }
    rp_buf_puts(b, "</ul></div>\n");
  }
}

static const char *within_text(int w) { return w < 0 ? "n/a" : w ? "yes" : "no"; }

static void html_targets(rp_buf *b, const rp_ctx *c) {
  if (!c->have_curves || c->ntarg == 0) return;
  rp_buf_printf(b, "<h3>Cavity volume against the calibration targets</h3>\n<p class=\"small\">Targets: %s "
                   "(reference patient: CBVP 8.7 %%, upper-outer quadrant, 30 %% fibroglandular). %s</p>\n",
                c->ref.src[SRC_TARGETS].file,
                c->is_reference ? "This run is the reference patient: the targets apply."
                                : "This patient is not the reference patient: the targets are shown for scale only.");
  rp_buf_puts(b, "<table id=\"targets\"><tr><th>time</th><th>predicted V/V0</th><th>target V/V0</th>"
                 "<th>difference</th><th>predicted value</th></tr>\n");
  for (int i = 0; i < c->ntarg; i++) {
    const rp_target_row *r = &c->targ[i];
    rp_buf_printf(b, "<tr><th>%g h (%.3g weeks)</th>", r->t_h, r->t_h / WEEK_H);
    if (!r->reached) {
      rp_buf_printf(b, "<td class=\"n\">n/a</td><td class=\"n\">%.4f</td><td class=\"n\">n/a</td><td>not reached "
                       "(last time %.4g h)</td></tr>\n", r->target, c->t_last);
      continue;
    }
    rp_buf_printf(b, "<td class=\"n\">%.4f</td><td class=\"n\">%.4f</td><td class=\"n\">%+.4f</td><td>%s</td></tr>\n",
                  r->predicted, r->target, r->diff, r->exact ? "curves.csv row at this time" : "interpolated between rows");
  }
  rp_buf_puts(b, "</table>\n");
}

static void html_histology(rp_buf *b, const rp_ctx *c) {
  if (!c->have_curves) return;
  if (c->nhrow > 0) {
    rp_buf_printf(b, "<h3>Cavity centre against the porcine histology</h3>\n<p class=\"small\">Histology: %s (pigs, "
                     "mean +/- SD); the published calibration was checked against it. \"Within 1 SD\" means "
                     "|predicted - mean| &lt;= SD (with SD 0, only the mean itself).</p>\n",
                  c->ref.src[SRC_HISTOLOGY].file);
    rp_buf_puts(b, "<table id=\"histology\"><tr><th>time</th><th>rho predicted, cells/mm<sup>3</sup></th>"
                   "<th>rho histology (mean +/- SD)</th><th>within 1 SD</th><th>phi predicted</th>"
                   "<th>phi histology (mean +/- SD)</th><th>within 1 SD</th></tr>\n");
    for (int i = 0; i < c->nhrow; i++) {
      const rp_hist_row *r = &c->hrow[i];
      rp_buf_printf(b, "<tr><th>%g h (%.3g weeks)</th>", r->t_h, r->t_h / WEEK_H);
      if (isfinite(r->rho)) rp_buf_printf(b, "<td class=\"n\">%.4g</td>", r->rho);
      else rp_buf_puts(b, "<td class=\"n\">not reached</td>");
      rp_buf_printf(b, "<td class=\"n\">%.6g +/- %.6g</td><td>%s</td>", r->rho_mean, r->rho_sd, within_text(r->rho_within));
      if (isfinite(r->phi)) rp_buf_printf(b, "<td class=\"n\">%.4f</td>", r->phi);
      else rp_buf_puts(b, "<td class=\"n\">not reached</td>");
      rp_buf_printf(b, "<td class=\"n\">%.4g +/- %.4g</td><td>%s</td></tr>\n", r->phi_mean, r->phi_sd,
                    within_text(r->phi_within));
    }
    rp_buf_puts(b, "</table>\n");
  }
  rp_buf_puts(b, "<p id=\"rho-peak\">");
  char t[2048];
  const rp_ref *R = &c->ref;
  const char *rising = c->peak_at_last ? " - still rising at the last time, not yet a peak" : "";
  if (c->have_peak && isfinite(R->peak_ref_rho))
    snprintf(t, sizeof t, "Cavity-centre fibroblast peak: %.4g cells/mm^3 at %g h (%.2f weeks)%s, against %.3g "
             "cells/mm^3 at about %g weeks in the published model (%s, %s): %.0f %% of it.", c->peak_rho, c->peak_t,
             c->peak_t / WEEK_H, rising, R->peak_ref_rho, R->peak_ref_t / WEEK_H, R->peak_ref_src,
             R->src[SRC_PUBLISHED].file, 100 * c->peak_rho / R->peak_ref_rho);
  else if (c->have_peak)
    snprintf(t, sizeof t, "Cavity-centre fibroblast peak: %.4g cells/mm^3 at %g h (%.2f weeks)%s; not compared with "
             "the published model (%s has no usable reference value, see the warnings).", c->peak_rho, c->peak_t,
             c->peak_t / WEEK_H, rising, R->src[SRC_PUBLISHED].file);
  else snprintf(t, sizeof t, "Cavity-centre fibroblast peak: not available (no rho_centre in curves.csv).");
  rp_buf_html(b, t);
  rp_buf_puts(b, "</p>\n");
}

static void html_sources(rp_buf *b, const rp_ctx *c) {
  rp_buf_puts(b, "<h2>Data sources</h2>\n<table id=\"sources\"><tr><th>file</th><th>used for</th><th>source</th></tr>\n");
  for (int k = 0; k < NSRC; k++) {
    const rp_source *sr = &c->ref.src[k];
    rp_buf_puts(b, "<tr><td>");
    rp_buf_html(b, sr->file);
    if (!sr->loaded) rp_buf_puts(b, " (not readable: not used)");
    rp_buf_puts(b, "</td><td>");
    rp_buf_html(b, sr->used_for);
    rp_buf_puts(b, "</td><td>");
    rp_buf_html(b, sr->citation);
    rp_buf_puts(b, "</td></tr>\n");
  }
  rp_buf_puts(b, "</table>\n<p class=\"small\">The data files are bcsplan's data folder (see its "
                 "README.md); the run's own inputs are params.json, patient.json and the files of the run folder.</p>\n");
}

static void build_html(rp_ctx *c, rp_buf *b) {
  const bcs_patient *p = &c->pat.p;
  char s[512], clk[16];
  rp_buf_puts(b, "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
                 "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
                 "style-src 'unsafe-inline'\">\n<title>bcsplan report</title>\n<style>");
  rp_buf_puts(b, CSS);
  rp_buf_puts(b, "</style></head><body>\n<h1>Breast-conserving surgery: predicted healing and shape</h1>\n");
  rp_buf_printf(b, "<p class=\"small\">bcsplan %s, run folder report. ", c->pat.version);
  rp_buf_html(b, DISCLAIMER);
  rp_buf_puts(b, "</p>\n");
  if (c->partial.n) {
    rp_buf_puts(b, "<div class=\"partial\" id=\"partial\"><b>Partial report.</b><ul>");
    for (int i = 0; i < c->partial.n; i++) {
      rp_buf_puts(b, "<li>");
      rp_buf_html(b, c->partial.m[i]);
      rp_buf_puts(b, "</li>");
    }
    rp_buf_puts(b, "</ul></div>\n");
  }
  /* risk first: it is what the reader looks for */
  rp_buf_printf(b, "<h2>Cosmetic-risk summary</h2>\n<div class=\"risk %s\"><b>Estimated cosmetic risk: %s</b>"
                   "<p id=\"risk-basis\">", c->risk, c->risk);
  rp_buf_html(b, c->risk_basis);
  rp_buf_puts(b, ".</p><ul>");
  for (int i = 0; i < c->nreason; i++) {
    rp_buf_printf(b, "<li>[%s] ", i < c->ncrit ? c->crit_level[i] : "");
    rp_buf_html(b, c->reason[i]);
    rp_buf_puts(b, "</li>");
  }
  rp_buf_puts(b, "</ul><p class=\"small\">The category is the worst of the criteria. Thresholds used:</p><ul class=\"small\">");
  for (int i = 0; i < c->nthr; i++) {
    rp_buf_puts(b, "<li>");
    rp_buf_html(b, c->thr[i]);
    rp_buf_puts(b, "</li>");
  }
  rp_buf_puts(b, "</ul><p class=\"small\">");
  rp_buf_html(b, DISCLAIMER);
  rp_buf_puts(b, "</p></div>\n");
  html_model(b, c);
  /* inputs */
  rp_buf_puts(b, "<h2>Patient inputs and resolved values</h2>\n<table>\n");
  html_num(b, "cavity-to-breast volume (CBVP)", p->cbvp_pct, "%.2f", "%");
  html_row(b, "side", p->side == BCS_SIDE_LEFT ? "left" : "right");
  html_row(b, "location (as given)", p->location);
  clock_text(p->clock_h, clk, sizeof clk);
  snprintf(s, sizeof s, "%s o'clock (%s)", clk,
           c->pat.have_centre ? (hypot(p->centre_mm[0], p->centre_mm[1]) < 1 ? "central"
                                                                            : bcs_quadrant_of(p->centre_mm[0], p->centre_mm[1], p->side))
                              : "?");
  html_row(b, "cavity position (resolved)", s);
  html_num(b, "distance from the nipple axis", p->distance_mm, "%.1f", "mm");
  html_num(b, "height above the chest wall", p->height_mm, "%.1f", "mm");
  html_num(b, "depth below the skin", p->depth_mm, "%.1f", "mm");
  snprintf(s, sizeof s, "(%.1f, %.1f, %.1f) mm", p->centre_mm[0], p->centre_mm[1], p->centre_mm[2]);
  html_row(b, "cavity centre", s);
  html_row(b, "breast density (BI-RADS)", birads_band(p->birads));
  html_num(b, "fibroglandular fraction", 100 * p->fibro_frac, "%.1f", "%");
  html_num(b, "Young's modulus (rule of mixtures)", 1000 * p->E_MPa, "%.2f", "kPa");
  html_num(b, "breast volume", p->breast_volume_mm3 / 1000, "%.1f", "cm^3");
  html_num(b, "breast radius (hemisphere)", p->breast_radius_mm, "%.2f", "mm");
  html_num(b, "cavity volume", p->cavity_volume_mm3 / 1000, "%.1f", "cm^3");
  snprintf(s, sizeof s, "%s, semi-axes %.1f x %.1f x %.1f mm", p->cavity_shape == BCS_CAVITY_ELLIPSOID ? "ellipsoid" : "sphere",
           p->semi_axes_mm[0], p->semi_axes_mm[1], p->semi_axes_mm[2]);
  html_row(b, "cavity shape", s);
  html_num(b, "simulated until", p->until_h, "%g", "h");
  html_row(b, "reference patient (calibration case)", c->is_reference ? "yes" : "no");
  rp_buf_puts(b, "</table>\n");
  /* cavity */
  rp_buf_puts(b, "<h2>Cavity healing</h2>\n");
  if (c->have_curves) {
    rp_buf_puts(b, "<table><tr><th>time</th><th>V/V0</th><th>rho centre, cells/mm<sup>3</sup></th>"
                   "<th>c centre, g/mm<sup>3</sup></th><th>phi centre</th></tr>\n");
    for (int k = 0; k < 5; k++) {
      if (!c->wk_have[k]) {
        rp_buf_printf(b, "<tr><th>week %d</th><td colspan=\"4\">not reached (last time %.4g h)</td></tr>\n",
                      report_weeks[k], c->t_last);
        continue;
      }
      rp_buf_printf(b, "<tr><th>week %d (%g h)</th><td class=\"n\">%.4f</td><td class=\"n\">%.5g</td>"
                       "<td class=\"n\">%.4g</td><td class=\"n\">%.4f</td></tr>\n",
                    report_weeks[k], c->wk_t[k], c->wk_vf[k], c->wk_rho[k], c->wk_c[k], c->wk_phi[k]);
    }
    rp_buf_puts(b, "</table>\n");
    rp_buf_printf(b, "<p>Minimum cavity volume V/V0 = %.4f at t = %g h (%.2f weeks); last time %g h, V/V0 = %.4f.</p>\n",
                  c->vf_min, c->vf_min_t, c->vf_min_t / WEEK_H, c->t_last, c->cv.v[RC_VF][c->cv.n - 1]);
  } else rp_buf_puts(b, "<p>No cavity history (curves.csv missing or empty).</p>\n");
  html_targets(b, c);
  if (fig_named(c, "contraction.png")) html_fig(b, fig_named(c, "contraction.png"));
  html_histology(b, c);
  if (fig_named(c, "cavity_rho.png")) html_fig(b, fig_named(c, "cavity_rho.png"));
  if (fig_named(c, "cavity_phi.png")) html_fig(b, fig_named(c, "cavity_phi.png"));
  /* surface */
  rp_buf_puts(b, "<h2>Breast surface</h2>\n");
  if (c->have_sm[0] || c->have_sm[1]) {
    html_surface_table(b, c);
    rp_buf_puts(b, "<p class=\"small\">");
    rp_buf_html(b, METHODS);
    rp_buf_puts(b, "</p>\n");
  } else rp_buf_puts(b, "<p>No surface metrics (mesh.h5 or fields.h5 missing or unreadable).</p>\n");
  rp_buf_puts(b, "<div class=\"two\">");
  if (fig_named(c, "skin_frontal.png")) html_fig(b, fig_named(c, "skin_frontal.png"));
  if (fig_named(c, "skin_lateral.png")) html_fig(b, fig_named(c, "skin_lateral.png"));
  rp_buf_puts(b, "</div>\n");
  if (fig_named(c, "section_jp.png")) html_fig(b, fig_named(c, "section_jp.png"));
  html_sources(b, c);
  /* run facts */
  rp_buf_puts(b, "<h2>Run facts</h2>\n<table>\n");
  if (c->have_mesh) {
    snprintf(s, sizeof s, "%lld nodes, %lld %s elements", (long long)c->m.nnodes, (long long)c->m.nelem,
             c->m.order == 2 ? "tet10" : "tet4");
    html_row(b, "mesh", s);
    if (c->have_frame) {
      snprintf(s, sizeof s, "chest-wall frame of the imported breast: origin (%.2f, %.2f, %.2f) mm, "
               "normal (%.4f, %.4f, %.4f) in the file's coordinates (nipple, clock positions, "
               "quadrants, frontal view and the cavity centre are given in it)", c->frame_o[0],
               c->frame_o[1], c->frame_o[2], c->frame_Q[2], c->frame_Q[5], c->frame_Q[8]);
      html_row(b, "coordinates", s);
    }
  } else html_row(b, "mesh", "not available");
  if (c->meshinfo) {
    html_num(b, "element quality (min SICN)", jget_num(c->meshinfo, "quality_min"), "%.3f", "");
    html_num(b, "mesh time", jget_num(c->meshinfo, "t_mesh_s"), "%.2f", "s");
  }
  {
    /* a BDF2 run's error is the row "<level>-bdf2" (solve.json "time_order": 2) */
    char ft[512], lv[80];
    fid_level_of(p->fidelity, c->solve, lv, sizeof lv);
    fid_text(&c->ref, lv, ft, sizeof ft);
    html_row(b, "fidelity", ft);
    html_row(b, "time stepping", strstr(lv, "-bdf2") ? "BDF2 (--time-order 2)" : "backward Euler");
  }
  if (c->solve) {
    const char *st = jget_str(c->solve, "status");
    html_row(b, "solver status", st ? st : "?");
    html_num(b, "time reached", jget_num(c->solve, "t_reached_h"), "%g", "h");
    html_num(b, "end time requested", jget_num(c->solve, "until_h"), "%g", "h");
    html_num(b, "accepted steps", jget_num(c->solve, "steps"), "%.0f", "");
    html_num(b, "rejected steps", jget_num(c->solve, "rejected_steps"), "%.0f", "");
    html_num(b, "Newton iterations", jget_num(c->solve, "newton_iterations"), "%.0f", "");
    html_num(b, "solver wall time", jget_num(c->solve, "wall_s"), "%.1f", "s");
  } else html_row(b, "solver", "solve.json missing");
  html_row(b, "bcsplan version", c->pat.version);
  html_row(b, "input hash", c->pat.input_hash);
  html_row(b, "surface reference", c->have_intact ? "equilibrated intact breast" : "reference configuration");
  rp_buf_puts(b, "</table>\n");
  if (c->warn.n) {
    rp_buf_puts(b, "<h2>Warnings</h2><ul class=\"small\">");
    for (int i = 0; i < c->warn.n; i++) {
      rp_buf_puts(b, "<li>");
      rp_buf_html(b, c->warn.m[i]);
      rp_buf_puts(b, "</li>");
    }
    rp_buf_puts(b, "</ul>\n");
  }
  rp_buf_puts(b, "<p class=\"small\">Data for spreadsheets: curves.csv and metrics.csv in the run folder; all values in "
                 "report.json.</p>\n</body></html>\n");
}

/* ---------------------------------------------------------------- outputs */
static int write_bytes(const char *path, const unsigned char *d, size_t n, bcs_err *e) {
  bcs_atomic a;
  BCS_TRY(bcs_atomic_open(&a, path, e));
  if (fwrite(d, 1, n, a.f) != n) {
    bcs_atomic_abort(&a);
    return bcs_fail(e, BCS_EIO, "cannot write '%s' (disk full?)", path);
  }
  return bcs_atomic_commit(&a, e);
}

int bcs_report_run_summary(const char *dir, bcs_report_summary *sum, bcs_err *e) {
  if (sum) memset(sum, 0, sizeof *sum);
  rp_ctx *c = calloc(1, sizeof *c);
  if (!c) return bcs_fail(e, BCS_ENOMEM, "report: out of memory");
  c->dir = dir;
  scrub_setup(c);
  int st = read_inputs(c, e);
  if (!st) {
    chest_frame(c);
    load_refs(&c->ref, &c->warn);
    cavity_metrics(c);
    reference_comparison(c);
    st = surface_metrics(c, e);
  }
  if (!st) {
    risk_summary(c);
    st = figures(c, e);
  }
  if (!st) scrub_all(c);
  char path[4096];
  if (!st) {
    bcs_path(path, sizeof path, dir, "figures");
    st = bcs_mkdirs(path, e);
    /* a picture this run cannot draw must not survive from an earlier report */
    static const char *known[] = {"contraction.png", "cavity_rho.png", "cavity_phi.png", "skin_frontal.png",
                                  "skin_lateral.png", "section_jp.png"};
    for (int i = 0; i < 6 && !st; i++) {
      int made = 0;
      for (int k = 0; k < c->nfig; k++) made |= strcmp(c->fig[k].name, known[i]) == 0;
      char fp[4200];
      snprintf(fp, sizeof fp, "%s/%s", path, known[i]);
      if (!made) remove(fp);
    }
    for (int i = 0; i < c->nfig && !st; i++) {
      char fp[4200];
      snprintf(fp, sizeof fp, "%s/%s", path, c->fig[i].name);
      st = write_bytes(fp, c->fig[i].data, c->fig[i].n, e);
    }
  }
  if (!st) {
    json_object *j = build_json(c);
    const char *txt = json_object_to_json_string_ext(j, JSON_C_TO_STRING_PRETTY | JSON_C_TO_STRING_NOSLASHESCAPE);
    rp_buf b = {0};
    rp_buf_puts(&b, txt);
    rp_buf_puts(&b, "\n");
    json_object_put(j);
    st = b.oom ? bcs_fail(e, BCS_ENOMEM, "report.json: out of memory")
               : bcs_write_text(bcs_path(path, sizeof path, dir, "report.json"), b.s, e);
    rp_buf_free(&b);
  }
  if (!st) {
    rp_buf b = {0};
    build_csv(c, &b);
    st = b.oom ? bcs_fail(e, BCS_ENOMEM, "metrics.csv: out of memory")
               : bcs_write_text(bcs_path(path, sizeof path, dir, "metrics.csv"), b.s, e);
    rp_buf_free(&b);
  }
  if (!st) {
    rp_buf b = {0};
    build_html(c, &b);
    st = b.oom ? bcs_fail(e, BCS_ENOMEM, "report.html: out of memory")
               : bcs_write_text(bcs_path(path, sizeof path, dir, "report.html"), b.s, e);
    rp_buf_free(&b);
  }
  if (!st && sum) {
    sum->partial = c->partial.n > 0;
    snprintf(sum->risk, sizeof sum->risk, "%s", c->risk);
    snprintf(sum->model, sizeof sum->model, "%s", c->model.present ? c->model.name : "unknown");
    sum->calibrated = c->model.basis == RP_MODEL_CALIBRATED;
    for (int i = 0; i < c->partial.n; i++) {
      size_t l = strlen(sum->reasons);
      snprintf(sum->reasons + l, sizeof sum->reasons - l, "%s%s", i ? "; " : "", c->partial.m[i]);
    }
  }
  if (st) bcs_err_context(e, "report of '%s'", dir);
  ctx_free(c);
  free(c);
  return st;
}

int bcs_report_run(const char *dir, bcs_err *e) { return bcs_report_run_summary(dir, NULL, e); }
