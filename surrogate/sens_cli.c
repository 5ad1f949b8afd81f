/* sens_cli.c - sensitivity on a surrogate model file:
 *   bcsplan surrogate sobol MODEL.json --metric NAME [--N n] [--png FILE] [--json FILE]
 *     first-order and total Sobol indices of the metric's GP mean over the training box
 *     (numbers uniform over their range, a categorical input uniform over its levels);
 *   bcsplan surrogate maps MODEL.json --metric NAME --out FILE.png [--base SET|FILE]
 *     [--at NAME=VALUE ...] [--grey H]
 *     the paper's Figure 7: the metric's mean over every pair of the numeric inputs, the others
 *     at the base point (a parameter set's values for parameters, --at values, else the box
 *     centre), greyed where the 95 % half-width exceeds H (default 0.03 for V/V0 metrics: the
 *     3-point calibration tolerance; otherwise never). */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_maps.h"
#include "bcs_paramset.h"
#include "bcs_sobol.h"
#include "bcs_strbuf.h"
#include "bcs_surrogate.h"

typedef struct sens_ctx {
  const bcs_surrogate *s;
  int metric;
  int np, idx[BCS_SUR_MAXIN]; /* maps: the inputs on the map axes */
  double base[BCS_SUR_MAXIN]; /* encoded base point */
} sens_ctx;

static double unit_to_enc(const bcs_sur_input *in, double u) {
  if (in->nlev > 1) {
    int k = (int)floor(u * in->nlev);
    if (k >= in->nlev) k = in->nlev - 1;
    return (double)k / (in->nlev - 1);
  }
  if (in->nlev == 1) return 0.0;
  return in->lo + u * (in->hi - in->lo);
}

static int sobol_cb(const double *x, int n, int d, double *y, void *ctx, bcs_err *e) {
  const sens_ctx *c = ctx;
  (void)e;
  for (int i = 0; i < n; i++) {
    double xe[BCS_SUR_MAXIN], vf;
    for (int j = 0; j < d; j++) xe[j] = unit_to_enc(&c->s->in[j], x[(size_t)i * d + j]);
    bcs_gp_predict(&c->s->mg[c->metric], xe, &y[i], &vf, NULL);
  }
  return BCS_OK;
}

static int map_cb(const double *u, int n, int p, double *mean, double *sd, void *ctx, bcs_err *e) {
  const sens_ctx *c = ctx;
  (void)e;
  for (int i = 0; i < n; i++) {
    double xe[BCS_SUR_MAXIN], vf;
    memcpy(xe, c->base, sizeof(double) * c->s->d);
    for (int q = 0; q < p; q++) {
      const bcs_sur_input *in = &c->s->in[c->idx[q]];
      xe[c->idx[q]] = in->lo + u[(size_t)i * p + q] * (in->hi - in->lo);
    }
    bcs_gp_predict(&c->s->mg[c->metric], xe, &mean[i], &vf, NULL);
    sd[i] = sqrt(vf);
  }
  return BCS_OK;
}

static int load_metric(const char *model, const char *metric, bcs_surrogate *s, int *k, bcs_err *e) {
  if (!metric) return bcs_fail(e, BCS_EINPUT, "give --metric NAME (a metric of %s)", model);
  BCS_TRY(bcs_sur_load(model, s, e));
  *k = bcs_sur_metric_index(s, metric);
  if (*k < 0) {
    char list[512] = "";
    for (int m = 0; m < s->nm; m++) {
      size_t l = strlen(list);
      snprintf(list + l, sizeof list - l, "%s%s", m ? ", " : "", s->metric[m]);
    }
    bcs_sur_free(s);
    return bcs_fail(e, BCS_EINPUT, "--metric '%s': not a metric of %s (it has %s)", metric, model, list);
  }
  return BCS_OK;
}

int bcs_sur_sobol_main(int argc, char **argv, bcs_err *e) {
  const char *model = NULL, *metric = NULL, *png = NULL, *js = NULL;
  bcs_sobol_opts so;
  bcs_sobol_opts_default(&so);
  so.sampler = BCS_SOBOL_MC; /* independent rows: the bootstrap intervals are valid */
  so.N = 8192;
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    char *end = NULL;
    if (!strcmp(a, "--metric") && v) metric = v, i++;
    else if (!strcmp(a, "--png") && v) png = v, i++;
    else if (!strcmp(a, "--json") && v) js = v, i++;
    else if (!strcmp(a, "--N") && v && (so.N = (int)strtol(v, &end, 10), !*end) && so.N >= 64 && so.N <= 1 << 20) i++;
    else if (a[0] != '-' && !model) model = a;
    else return bcs_fail(e, BCS_EINPUT, "surrogate sobol: bad argument '%s' (usage: bcsplan surrogate "
                         "sobol MODEL.json --metric NAME [--N 64-1048576] [--png FILE] [--json FILE])", a);
  }
  if (!model) return bcs_fail(e, BCS_EINPUT, "surrogate sobol: give MODEL.json");
  bcs_surrogate s;
  int k;
  BCS_TRY(load_metric(model, metric, &s, &k, e));
  sens_ctx c = {&s, k, 0, {0}, {0}};
  bcs_sobol_result r;
  memset(&r, 0, sizeof r);
  int rc = bcs_sobol_indices(sobol_cb, &c, s.d, &so, &r, e);
  if (!rc) {
    printf("Sobol indices of %s (GP mean of %s, %d runs) over the training box, N = %d "
           "(%ld evaluations), %.0f %% bootstrap intervals:\n", metric, model, s.n, so.N, r.nevals,
           100 * r.conf);
    printf("  %-18s %-24s %-24s\n", "input", "first order S", "total ST");
    for (int j = 0; j < s.d; j++)
      printf("  %-18s %.3f [%.3f, %.3f]    %.3f [%.3f, %.3f]\n", s.in[j].name, r.S[j], r.S_lo[j],
             r.S_hi[j], r.ST[j], r.ST_lo[j], r.ST_hi[j]);
    printf("  output mean %.4g, variance %.4g\n", r.mean, r.var);
  }
  if (!rc && png) {
    const char *names[BCS_SUR_MAXIN];
    for (int j = 0; j < s.d; j++) names[j] = s.in[j].name;
    char title[160];
    snprintf(title, sizeof title, "Sobol indices of %s", metric);
    rc = bcs_sobol_plot(&r, names, title, 760, 380, png, e);
    if (!rc) printf("wrote %s\n", png);
  }
  if (!rc && js) {
    bcs_sbuf b = {0};
    bcs_sb_printf(&b, "{\"metric\": ");
    bcs_sb_json_str(&b, metric);
    bcs_sb_printf(&b, ", \"model\": ");
    bcs_sb_json_str(&b, model);
    bcs_sb_printf(&b, ", \"N\": %d, \"conf\": %g, \"indices\": [", so.N, r.conf);
    for (int j = 0; j < s.d; j++) {
      bcs_sb_printf(&b, "%s{\"input\": ", j ? ", " : "");
      bcs_sb_json_str(&b, s.in[j].name);
      bcs_sb_printf(&b, ", \"S\": %.6g, \"S_lo\": %.6g, \"S_hi\": %.6g, \"ST\": %.6g, \"ST_lo\": "
                    "%.6g, \"ST_hi\": %.6g}", r.S[j], r.S_lo[j], r.S_hi[j], r.ST[j], r.ST_lo[j], r.ST_hi[j]);
    }
    bcs_sb_printf(&b, "]}\n");
    rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(js, b.s, e);
    free(b.s);
  }
  bcs_sobol_result_free(&r);
  bcs_sur_free(&s);
  return rc;
}

/* Base point: --at values, then a parameter set's values for parameter inputs, else the box
 * centre (categorical: the first level). */
static int map_base(const bcs_surrogate *s, const char *set, char at[][96], int nat, double *base,
                    bcs_err *e) {
  static bcs_paramset ps;
  int have_ps = 0;
  if (set) {
    BCS_TRY(bcs_paramset_resolve(set, NULL, 0, &ps, e));
    have_ps = 1;
  }
  for (int j = 0; j < s->d; j++) {
    const bcs_sur_input *in = &s->in[j];
    base[j] = in->nlev ? 0.0 : 0.5 * (in->lo + in->hi);
    if (have_ps && in->is_param) {
      double v = bcs_paramset_get(&ps, in->name);
      if (isfinite(v)) base[j] = v;
    }
  }
  for (int a = 0; a < nat; a++) {
    char *eq = strchr(at[a], '=');
    if (!eq) return bcs_fail(e, BCS_EINPUT, "--at '%s': expected NAME=VALUE", at[a]);
    *eq = 0;
    int j = -1;
    for (int q = 0; q < s->d; q++)
      if (!strcmp(s->in[q].name, at[a])) j = q;
    if (j < 0) return bcs_fail(e, BCS_EINPUT, "--at %s: not an input of the surrogate", at[a]);
    BCS_TRY(bcs_sur_encode(&s->in[j], eq + 1, &base[j], e));
  }
  for (int j = 0; j < s->d; j++) {
    const bcs_sur_input *in = &s->in[j];
    if (!in->nlev && (base[j] < in->lo || base[j] > in->hi)) {
      /* a calibrated value on a bound of its range lies just outside the box the runs span:
       * draw the maps at the nearest point of the box rather than extrapolate the GP */
      double c = fmin(fmax(base[j], in->lo), in->hi);
      printf("maps: the base value %g of %s is outside the training box [%g, %g]: the maps are "
             "drawn at the nearest point of the box, %g\n", base[j], in->name, in->lo, in->hi, c);
      base[j] = c;
    }
  }
  return BCS_OK;
}

int bcs_sur_maps_main(int argc, char **argv, bcs_err *e) {
  const char *model = NULL, *metric = NULL, *out = NULL, *set = NULL;
  char at[BCS_SUR_MAXIN][96];
  int nat = 0;
  double grey = NAN;
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    char *end = NULL;
    if (!strcmp(a, "--metric") && v) metric = v, i++;
    else if (!strcmp(a, "--out") && v) out = v, i++;
    else if (!strcmp(a, "--base") && v) set = v, i++;
    else if (!strcmp(a, "--at") && v && nat < BCS_SUR_MAXIN) snprintf(at[nat++], sizeof at[0], "%s", v), i++;
    else if (!strcmp(a, "--grey") && v && (grey = strtod(v, &end), !*end) && grey > 0) i++;
    else if (a[0] != '-' && !model) model = a;
    else return bcs_fail(e, BCS_EINPUT, "surrogate maps: bad argument '%s' (usage: bcsplan surrogate "
                         "maps MODEL.json --metric NAME --out FILE.png [--base SET|FILE] [--at "
                         "NAME=VALUE ...] [--grey HALF_WIDTH > 0])", a);
  }
  if (!model || !out) return bcs_fail(e, BCS_EINPUT, "surrogate maps: give MODEL.json and --out FILE.png");
  bcs_surrogate s;
  int k;
  BCS_TRY(load_metric(model, metric, &s, &k, e));
  sens_ctx c = {&s, k, 0, {0}, {0}};
  bcs_map_param par[BCS_SUR_MAXIN];
  double base_u[BCS_SUR_MAXIN];
  int rc = map_base(&s, set, at, nat, c.base, e);
  for (int j = 0; !rc && j < s.d; j++)
    if (!s.in[j].nlev && s.in[j].hi > s.in[j].lo) {
      par[c.np].name = s.in[j].name;
      par[c.np].unit = "";
      par[c.np].lo = s.in[j].lo, par[c.np].hi = s.in[j].hi;
      base_u[c.np] = c.base[j];
      c.idx[c.np++] = j;
    }
  if (!rc && c.np < 2) rc = bcs_fail(e, BCS_EINPUT, "maps: %s has %d numeric inputs; a map needs 2", model, c.np);
  if (!rc) {
    if (!isfinite(grey)) grey = !strncmp(metric, "vv0", 3) ? 0.03 : INFINITY;
    bcs_map_spec sp;
    bcs_map_spec_default(&sp);
    sp.p = c.np, sp.par = par, sp.base = base_u, sp.grey_halfwidth = grey;
    char title[200];
    snprintf(title, sizeof title, "%s, GP mean of %d runs", metric, s.n);
    sp.title = title, sp.value_label = metric;
    rc = bcs_map_write(map_cb, &c, &sp, out, e);
    if (!rc) printf("wrote %s (%d panels; others at the base point)\n", out, bcs_map_npanels(c.np));
  }
  bcs_sur_free(&s);
  return rc;
}
