/* cal_sens.c - the sensitivity part of a calibration (the paper's Figure 7 and Sobol indices):
 * a surrogate of every run of DIR/round* (curve and every metric, inputs the stage's raw
 * parameters) saved as DIR/surrogate.json, Sobol indices of V/V0 at 4 weeks and of the dent
 * depth over the stage's box (DIR/sobol_METRIC.png / .json), the pair maps of V/V0 at 4 weeks
 * with the other parameters at the calibrated values (DIR/maps_vv0_672h.png), and
 * DIR/calibration.html showing them with the calibration's result. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_calibrate.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"
#include "bcs_surrogate.h"

int bcs_sur_sobol_main(int argc, char **argv, bcs_err *e);
int bcs_sur_maps_main(int argc, char **argv, bcs_err *e);

static const char *SENS_METRICS[] = {"vv0_672h", "dent_depth_mm"};

int bcs_cal_sensitivity(const bcs_cal_opts *o, int nrounds, const char *set_path, bcs_err *e) {
  bcs_surrogate s;
  char dir[4300], model[4400];
  int have = 0, rc = 0;
  for (int r = 0; r < nrounds && !rc; r++) {
    snprintf(dir, sizeof dir, "%s/round%d", o->out, r);
    char des[4400];
    snprintf(des, sizeof des, "%s/design.json", dir);
    if (!bcs_exists(des)) continue;
    bcs_surrogate b;
    bcs_err tmp;
    if (bcs_sur_read_cohort(dir, have ? &b : &s, &tmp)) continue; /* a round with no complete run */
    if (have) {
      rc = bcs_sur_merge(&s, &b, e);
      bcs_sur_free(&b);
    }
    have = 1;
  }
  if (!rc && !have)
    printf("sensitivity: no round has V/V0 curves (fidelity %s computes none): the surrogate, "
           "Sobol indices and maps are skipped\n", o->fidelity);
  if (rc || !have) return rc;
  if (s.n < s.d + 2) {
    printf("sensitivity: %d complete runs for %d parameters: too few for a surrogate; skipped\n", s.n, s.d);
    bcs_sur_free(&s);
    return BCS_OK;
  }
  s.kernel = BCS_GP_MATERN52, s.nstarts = 4, s.seed = o->seed;
  snprintf(model, sizeof model, "%s/surrogate.json", o->out);
  rc = bcs_sur_fit(&s, e);
  if (!rc) rc = bcs_sur_save(&s, model, e);
  int has[2];
  for (int k = 0; k < 2; k++) has[k] = bcs_sur_metric_index(&s, SENS_METRICS[k]) >= 0;
  bcs_sur_free(&s);
  for (int k = 0; k < 2 && !rc; k++) {
    if (!has[k]) continue;
    char png[4400], js[4400];
    snprintf(png, sizeof png, "%s/sobol_%s.png", o->out, SENS_METRICS[k]);
    snprintf(js, sizeof js, "%s/sobol_%s.json", o->out, SENS_METRICS[k]);
    char *av[] = {"bcsplan", "sobol", model, "--metric", (char *)SENS_METRICS[k], "--png", png, "--json", js, NULL};
    rc = bcs_sur_sobol_main(9, av, e);
  }
  if (!rc && has[0]) {
    char png[4400];
    snprintf(png, sizeof png, "%s/maps_vv0_672h.png", o->out);
    char *av[] = {"bcsplan", "maps", model, "--metric", "vv0_672h", "--out", png, "--base", (char *)set_path, NULL};
    rc = bcs_sur_maps_main(9, av, e);
  }
  return rc;
}

/* DIR/calibration.html: the result, the per-target checks (from the printed summary's data),
 * the pictures. */
int bcs_cal_html(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *gopt,
                 double gp_misfit, const bcs_cal_data *d, const bcs_cal_data *conf,
                 const bcs_cal_conv *cv, bcs_err *e) {
  bcs_sbuf b = {0};
  double raw[BCS_CAL_MAXP];
  bcs_cal_to_raw(st, gopt, raw);
  bcs_sb_printf(&b, "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>bcsplan calibration, "
                "stage %d</title><style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
                "table{border-collapse:collapse}td,th{border:1px solid #aaa;padding:3px 8px}"
                ".no{color:#b00}</style></head><body>\n<h1>Calibration, stage %d (%s)</h1>\n", o->stage,
                o->stage, o->stage == 1 ? "porcine histology" : "human cavity contraction");
  bcs_sb_printf(&b, "<p>Reference patient, fidelity %s, base set %s; %d FE runs (Latin hypercube and "
                "expected-improvement rounds); GP optimum confirmed by one FE run. Files: "
                "calibration.json, %s.json (the calibrated set), posterior.csv, surrogate.json.</p>\n",
                o->fidelity, o->base, d->n, o->name);
  bcs_sb_printf(&b, "<h2>Calibrated values</h2><table><tr><th>parameter</th><th>value</th><th>published "
                "range</th><th>position in the range</th></tr>\n");
  for (int j = 0; j < st->np; j++) {
    double f = (gopt[j] - st->p[j].lo) / (st->p[j].hi - st->p[j].lo);
    bcs_sb_printf(&b, "<tr><td>%s%s</td><td>%.5g</td><td>%.4g - %.4g</td><td>%.0f %%%s</td></tr>\n",
                  st->p[j].name, st->p[j].ratio_of >= 0 ? " (ratio to t_rho)" : "",
                  st->p[j].ratio_of >= 0 ? raw[j] / raw[st->p[j].ratio_of] : raw[j], st->p[j].raw_lo,
                  st->p[j].raw_hi, 100 * f, f < 0.02 || f > 0.98 ? " <b class=\"no\">at a bound</b>" : "");
  }
  bcs_sb_printf(&b, "</table>\n<h2>Targets</h2><table><tr><th>quantity</th><th>target</th><th>FE "
                "(confirmation)</th><th>check</th></tr>\n");
  for (int k = 0; k < st->nt; k++) {
    const bcs_cal_tgt *t = &st->t[k];
    double y = conf->y[0][k];
    if (st->id == 1) {
      int ok = fabs(y - t->mean) <= t->sd;
      bcs_sb_printf(&b, "<tr><td>%s</td><td>%.4g &plusmn; %.4g</td><td>%.4g</td><td%s>z = %+.2f (%s)</td></tr>\n",
                    t->metric, t->mean, t->sd, y, ok ? "" : " class=\"no\"", (y - t->mean) / t->sd,
                    ok ? "within 1 SD" : "outside 1 SD");
    } else {
      int ok = fabs(y - t->mean) <= 0.03;
      bcs_sb_printf(&b, "<tr><td>%s</td><td>%.4f</td><td>%.4f</td><td%s>%+.2f points (%s)</td></tr>\n",
                    t->metric, t->mean, y, ok ? "" : " class=\"no\"", 100 * (y - t->mean),
                    ok ? "within 3 points" : "more than 3 points off");
    }
  }
  bcs_sb_printf(&b, "</table><p>GP misfit at the optimum %.4g; FE misfit %.4g (fidelity %s).</p>\n",
                gp_misfit, conf->misfit[0], o->fidelity);
  if (cv && cv->n > 0) {
    bcs_sb_printf(&b, "<h2>At a converged discretisation (%s)</h2><p>The set run at %s; where a target "
                  "was missed, the discretisation error measured there (FE at %s minus the GP of %s) "
                  "shifted the targets and the GP was minimised again (output space mapping). The "
                  "calibrated set is run %d.</p><table><tr><th>run</th>", o->converged, o->converged,
                  o->converged, o->fidelity, cv->chosen);
    for (int k = 0; k < st->nt; k++) bcs_sb_printf(&b, "<th>%s (target %.4g)</th>", st->t[k].metric, st->t[k].mean);
    bcs_sb_printf(&b, "<th>misfit</th></tr>\n");
    for (int i = 0; i < cv->n; i++) {
      bcs_sb_printf(&b, "<tr><td>%d%s</td>", i, i == cv->chosen ? " (the set)" : "");
      for (int k = 0; k < st->nt; k++) {
        if (!cv->done[i]) {
          bcs_sb_printf(&b, "<td>failed</td>");
          continue;
        }
        double y = cv->y[i][k], tol = st->id == 1 ? st->t[k].sd : 0.03;
        bcs_sb_printf(&b, "<td%s>%.4g (%s GP %.4g)</td>", fabs(y - st->t[k].mean) <= tol ? "" : " class=\"no\"",
                      y, o->fidelity, cv->gp[i][k]);
      }
      if (cv->done[i]) bcs_sb_printf(&b, "<td>%.4g</td></tr>\n", cv->misfit[i]);
      else bcs_sb_printf(&b, "<td></td></tr>\n");
    }
    bcs_sb_printf(&b, "</table>\n");
  }
  const char *pics[][2] = {{"maps_vv0_672h.png", "V/V0 at 4 weeks over each pair of parameters, the others at "
                            "the calibrated values (grey: the GP's 95 % half-width above 3 points)"},
                           {"sobol_vv0_672h.png", "Sobol indices of V/V0 at 4 weeks over the box"},
                           {"sobol_dent_depth_mm.png", "Sobol indices of the dent depth over the box"}};
  bcs_sb_printf(&b, "<h2>Sensitivity</h2>\n");
  for (int k = 0; k < 3; k++) {
    char p[4400];
    snprintf(p, sizeof p, "%s/%s", o->out, pics[k][0]);
    if (bcs_exists(p))
      bcs_sb_printf(&b, "<figure><img src=\"%s\" alt=\"%s\"><figcaption>%s</figcaption></figure>\n",
                    pics[k][0], pics[k][1], pics[k][1]);
  }
  bcs_sb_printf(&b, "</body></html>\n");
  char path[4400];
  snprintf(path, sizeof path, "%s/calibration.html", o->out);
  int rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(path, b.s, e);
  free(b.s);
  return rc;
}
