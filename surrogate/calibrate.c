/* calibrate.c - `bcsplan calibrate`: the paper's two-stage calibration on bcsplan's own model
 * and discretisation, by GP surrogates with active learning (issue 11).
 *
 *   stage 1: p_rho_c, d_rho_phi, p_phi, p_phi_c against the porcine histology (centre rho and
 *            phi at 4 and 16 weeks, mean +- SD; data/porcine_histology.csv); runs of 16 weeks;
 *            misfit sqrt(mean z^2), z = (prediction - mean) / SD.  Week 1 (0 +- 0 cells: an SD
 *            of zero is no likelihood) is not used.
 *   stage 2: t_rho, t_rho_c (as the ratio t_rho_c / t_rho), K_t, tau_lp against the human
 *            cavity contraction (V/V0 at 1 week, 16 days, 4 weeks;
 *            data/cavity_contraction_human.csv); runs of 4 weeks; misfit = RMS error of V/V0.
 * Ranges: data/params/calibration_ranges.json (the published ones, MODEL.md 5); a range wider
 * than 20:1 is sampled and modelled in log10.  Procedure, in DIR:
 *   round0/   a maximin Latin hypercube of --samples runs of the reference patient (cohort),
 *   roundK/   --per-round runs chosen by expected improvement of the misfit on the GPs (one
 *             GP per target quantity, Matern-5/2, refitted on every run so far), the first of
 *             them the current GP optimum; the loop stops when the largest expected
 *             improvement is below --ei-tol or after --rounds rounds,
 *   confirm/  one FE run at the final GP optimum (the GP's predicted misfit against the FE one),
 *   NAME.json the calibrated parameter set (extends --base), with its provenance,
 *   calibration.json every run, misfit, the optimum, bound hits.
 * Everything is deterministic for a seed; re-running the same command resumes (complete rows
 * are not re-run). */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_multimin.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include "bcs_calibrate.h"
#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"

/* ---- stages ---- */
static const char *STAGE_PARAMS[2][4] = {{"p_rho_c", "d_rho_phi", "p_phi", "p_phi_c"},
                                         {"t_rho", "t_rho_c", "K_t", "tau_lp"}};

static int read_ranges(bcs_cal_stage *st, bcs_err *e) {
  char path[4300], *text = NULL;
  size_t n;
  bcs_path(path, sizeof path, bcs_data_dir(), "params/calibration_ranges.json");
  BCS_TRY(bcs_read_text(path, &text, &n, e));
  json_object *root = json_tokener_parse(text), *rg = NULL;
  free(text);
  if (!root || !json_object_object_get_ex(root, "ranges", &rg)) {
    json_object_put(root);
    return bcs_fail(e, BCS_EINPUT, "%s: no \"ranges\" object", path);
  }
  for (int j = 0; j < st->np; j++) {
    bcs_cal_par *p = &st->p[j];
    json_object *o = NULL, *mn = NULL, *mx = NULL, *rel = NULL;
    if (!json_object_object_get_ex(rg, p->name, &o) || !json_object_object_get_ex(o, "min", &mn) ||
        !json_object_object_get_ex(o, "max", &mx)) {
      json_object_put(root);
      return bcs_fail(e, BCS_EINPUT, "%s: no range for %s", path, p->name);
    }
    p->raw_lo = json_object_get_double(mn), p->raw_hi = json_object_get_double(mx);
    p->ratio_of = -1;
    if (json_object_object_get_ex(o, "relative_to", &rel))
      for (int q = 0; q < st->np; q++)
        if (!strcmp(st->p[q].name, json_object_get_string(rel))) p->ratio_of = q;
    if (!(p->raw_hi > p->raw_lo)) {
      json_object_put(root);
      return bcs_fail(e, BCS_EINPUT, "%s: range of %s [%g, %g] is not usable", path, p->name,
                      p->raw_lo, p->raw_hi);
    }
    p->log = p->raw_lo > 0 && p->raw_hi / p->raw_lo > 20.0;
    p->lo = p->log ? log10(p->raw_lo) : p->raw_lo;
    p->hi = p->log ? log10(p->raw_hi) : p->raw_hi;
  }
  json_object_put(root);
  return BCS_OK;
}

/* data/<file> rows: stage 1 histology (week4, week16), stage 2 contraction (168, 384, 672). */
static int read_targets(bcs_cal_stage *st, bcs_err *e) {
  char path[4300], *text = NULL;
  size_t n;
  const char *file = st->id == 1 ? "porcine_histology.csv" : "cavity_contraction_human.csv";
  bcs_path(path, sizeof path, bcs_data_dir(), file);
  BCS_TRY(bcs_read_text(path, &text, &n, e));
  st->nt = 0;
  for (char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
    if (*l == '#' || !strncmp(l, "sample", 6) || !strncmp(l, "time_h", 6)) continue;
    if (st->id == 1) {
      char name[32];
      double t, rm, rs, pm, ps;
      if (sscanf(l, "%31[^,],%lf,%lf,%lf,%lf,%lf", name, &t, &rm, &rs, &pm, &ps) != 6) continue;
      if (!(rs > 0) || !(ps > 0)) continue; /* week 1: 0 +- 0 */
      int wk = (int)lround(t / 168.0);
      if (st->nt + 2 > BCS_CAL_MAXT) break;
      bcs_cal_tgt *a = &st->t[st->nt++], *b = &st->t[st->nt++];
      snprintf(a->metric, sizeof a->metric, "rho_centre_%dwk", wk);
      snprintf(b->metric, sizeof b->metric, "phi_centre_%dwk", wk);
      a->mean = rm, a->sd = rs, b->mean = pm, b->sd = ps;
      a->time_h = b->time_h = t;
    } else {
      double t, v;
      if (sscanf(l, "%lf,%lf", &t, &v) != 2 || t <= 0 || st->nt >= BCS_CAL_MAXT) continue;
      bcs_cal_tgt *a = &st->t[st->nt++];
      snprintf(a->metric, sizeof a->metric, "vv0_%gh", t);
      a->mean = v, a->sd = 1.0, a->time_h = t;
    }
  }
  free(text);
  if (st->nt == 0) return bcs_fail(e, BCS_EINPUT, "%s: no calibration targets found", path);
  return BCS_OK;
}

int bcs_cal_stage_init(int id, bcs_cal_stage *st, bcs_err *e) {
  memset(st, 0, sizeof *st);
  if (id != 1 && id != 2) return bcs_fail(e, BCS_EINPUT, "--stage %d: 1 (histology) or 2 (contraction)", id);
  st->id = id, st->np = 4;
  for (int j = 0; j < 4; j++) snprintf(st->p[j].name, sizeof st->p[j].name, "%s", STAGE_PARAMS[id - 1][j]);
  BCS_TRY(read_ranges(st, e));
  BCS_TRY(read_targets(st, e));
  double tmax = 0;
  for (int k = 0; k < st->nt; k++) tmax = fmax(tmax, st->t[k].time_h);
  st->until_h = tmax;
  return BCS_OK;
}

/* GP coordinates g (the box [lo, hi]) -> raw parameter values (ratio after its reference). */
void bcs_cal_to_raw(const bcs_cal_stage *st, const double *g, double *raw) {
  for (int j = 0; j < st->np; j++) raw[j] = st->p[j].log ? pow(10.0, g[j]) : g[j];
  for (int j = 0; j < st->np; j++)
    if (st->p[j].ratio_of >= 0) raw[j] = g[j] * raw[st->p[j].ratio_of];
}

int bcs_cal_from_raw(const bcs_cal_stage *st, const double *raw, double *g) {
  for (int j = 0; j < st->np; j++) {
    double v = raw[j];
    if (st->p[j].ratio_of >= 0) v /= raw[st->p[j].ratio_of];
    if (st->p[j].log) v = v > 0 ? log10(v) : NAN;
    g[j] = v;
    if (!isfinite(v)) return -1;
  }
  return 0;
}

double bcs_cal_misfit(const bcs_cal_stage *st, const double *pred) {
  double s = 0;
  for (int k = 0; k < st->nt; k++) {
    double z = (pred[k] - st->t[k].mean) / st->t[k].sd;
    s += z * z;
  }
  return sqrt(s / st->nt);
}

int bcs_cal_settle(const bcs_cal_data *d, int np, bcs_cal_data *conf) {
  int ib = -1;
  for (int i = 0; i < d->n; i++)
    if (ib < 0 || d->misfit[i] < d->misfit[ib]) ib = i;
  int failed = conf->n != 1;
  if (failed && ib < 0) return -2;
  if (!failed && (ib < 0 || !(d->misfit[ib] < conf->misfit[0]))) return -1;
  if (!failed) { /* keep the GP optimum's own run as row 1 */
    conf->gp_run = 1;
    memcpy(conf->g[1], conf->g[0], sizeof(double) * (size_t)np);
    memcpy(conf->y[1], conf->y[0], sizeof conf->y[1]);
    conf->misfit[1] = conf->misfit[0];
  }
  conf->n = 1;
  memcpy(conf->g[0], d->g[ib], sizeof(double) * (size_t)np);
  memcpy(conf->y[0], d->y[ib], sizeof conf->y[0]);
  conf->misfit[0] = d->misfit[ib];
  conf->round[0] = d->round[ib];
  return ib;
}

void bcs_cal_shift_targets(const bcs_cal_stage *st, const double *y_conv, const double *gp_cheap,
                           bcs_cal_stage *shifted) {
  *shifted = *st;
  for (int k = 0; k < st->nt; k++) shifted->t[k].mean = st->t[k].mean - (y_conv[k] - gp_cheap[k]);
}
