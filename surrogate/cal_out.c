/* cal_out.c - what calibration leaves behind: DIR/calibration.json (every run, the optimum,
 * the confirmation, the bound hits) and the calibrated parameter-set file with its
 * provenance. */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_calibrate.h"
#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "bcs_strbuf.h"

static void params_obj(bcs_sbuf *b, const bcs_cal_stage *st, const double *g) {
  double raw[BCS_CAL_MAXP];
  bcs_cal_to_raw(st, g, raw);
  bcs_sb_printf(b, "{");
  for (int j = 0; j < st->np; j++) bcs_sb_printf(b, "%s\"%s\": %.9g", j ? ", " : "", st->p[j].name, raw[j]);
  bcs_sb_printf(b, "}");
}

static void outputs_obj(bcs_sbuf *b, const bcs_cal_stage *st, const double *y) {
  bcs_sb_printf(b, "{");
  for (int k = 0; k < st->nt; k++) bcs_sb_printf(b, "%s\"%s\": %.9g", k ? ", " : "", st->t[k].metric, y[k]);
  bcs_sb_printf(b, "}");
}

/* Per target: within one SD (stage 1) or the error in V/V0 points (stage 2). */
static void check_obj(bcs_sbuf *b, const bcs_cal_stage *st, const double *y, int *all_ok) {
  bcs_sb_printf(b, "[");
  *all_ok = 1;
  for (int k = 0; k < st->nt; k++) {
    const bcs_cal_tgt *t = &st->t[k];
    bcs_sb_printf(b, "%s{\"metric\": \"%s\", \"target\": %.6g, \"value\": %.6g", k ? ", " : "",
                  t->metric, t->mean, y[k]);
    if (st->id == 1) {
      int ok = fabs(y[k] - t->mean) <= t->sd;
      *all_ok &= ok;
      bcs_sb_printf(b, ", \"sd\": %.6g, \"z\": %.3f, \"within_1sd\": %s}", t->sd,
                    (y[k] - t->mean) / t->sd, ok ? "true" : "false");
    } else {
      double pts = 100 * (y[k] - t->mean);
      int ok = fabs(pts) <= 3.0;
      *all_ok &= ok;
      bcs_sb_printf(b, ", \"error_points\": %.3f, \"within_3_points\": %s}", pts, ok ? "true" : "false");
    }
  }
  bcs_sb_printf(b, "]");
}

int bcs_cal_write_report(const bcs_cal_opts *o, const bcs_cal_stage *st, const bcs_cal_data *d,
                         const double *gopt, double gp_misfit, const double *gp_pred,
                         const double *gp_sd, const bcs_cal_data *conf,
                         const bcs_cal_conv *cv, const char *path, char *prov, size_t nprov,
                         bcs_err *e) {
  bcs_sbuf b = {0}, p = {0};
  int ok = 0;
  bcs_sb_printf(&b, "{\n  \"stage\": %d,\n  \"fidelity\": \"%s\",\n  \"base\": ", o->stage, o->fidelity);
  bcs_sb_json_str(&b, o->base);
  bcs_sb_printf(&b, ",\n  \"misfit\": \"%s\",\n  \"targets\": [",
                st->id == 1 ? "sqrt(mean(((prediction - mean) / SD)^2)) over the targets"
                            : "RMS error of V/V0 over the targets");
  for (int k = 0; k < st->nt; k++)
    bcs_sb_printf(&b, "%s{\"metric\": \"%s\", \"time_h\": %g, \"mean\": %.6g, \"sd\": %.6g}",
                  k ? ", " : "", st->t[k].metric, st->t[k].time_h, st->t[k].mean,
                  st->id == 1 ? st->t[k].sd : 0.0);
  bcs_sb_printf(&b, "],\n  \"parameters\": [");
  for (int j = 0; j < st->np; j++) {
    const bcs_cal_par *q = &st->p[j];
    bcs_sb_printf(&b, "%s{\"name\": \"%s\", \"range\": [%.6g, %.6g], \"scale\": \"%s\"%s}",
                  j ? ", " : "", q->name, q->raw_lo, q->raw_hi, q->log ? "log10" : "linear",
                  q->ratio_of >= 0 ? ", \"as_ratio_of\": \"t_rho\"" : "");
  }
  bcs_sb_printf(&b, "],\n  \"box\": [");
  for (int j = 0; j < st->np; j++)
    bcs_sb_printf(&b, "%s[%.6g, %.6g]", j ? ", " : "", st->p[j].log ? pow(10, st->p[j].lo) : st->p[j].lo,
                  st->p[j].log ? pow(10, st->p[j].hi) : st->p[j].hi);
  bcs_sb_printf(&b, "],\n  \"narrowed_by_user\": [");
  for (int r = 0; r < o->nrange; r++)
    bcs_sb_printf(&b, "%s{\"name\": \"%s\", \"lo\": %.6g, \"hi\": %.6g}", r ? ", " : "", o->range_name[r],
                  o->range_lo[r], o->range_hi[r]);
  bcs_sb_printf(&b, "],\n  \"runs\": [");
  for (int i = 0; i < d->n; i++) {
    bcs_sb_printf(&b, "%s\n    {\"round\": %d, \"params\": ", i ? "," : "", d->round[i]);
    params_obj(&b, st, d->g[i]);
    bcs_sb_printf(&b, ", \"outputs\": ");
    outputs_obj(&b, st, d->y[i]);
    bcs_sb_printf(&b, ", \"misfit\": %.6g}", d->misfit[i]);
  }
  bcs_sb_printf(&b, "],\n  \"failed_runs\": [");
  for (int i = 0; i < d->nf; i++) {
    bcs_sb_printf(&b, "%s\n    ", i ? "," : "");
    params_obj(&b, st, d->gf[i]);
  }
  bcs_sb_printf(&b, "],\n  \"optimum\": {\"params\": ");
  params_obj(&b, st, gopt);
  bcs_sb_printf(&b, ", \"gp_prediction\": ");
  outputs_obj(&b, st, gp_pred);
  bcs_sb_printf(&b, ", \"gp_sd\": ");
  outputs_obj(&b, st, gp_sd);
  bcs_sb_printf(&b, ", \"gp_misfit\": %.6g},\n  \"bound_hits\": [", gp_misfit);
  int nh = 0;
  for (int j = 0; j < st->np; j++) {
    double f = (gopt[j] - st->p[j].lo) / (st->p[j].hi - st->p[j].lo);
    if (f < 0.02 || f > 0.98)
      bcs_sb_printf(&b, "%s{\"name\": \"%s\", \"bound\": \"%s\", \"fraction_of_range\": %.4f}",
                    nh++ ? ", " : "", st->p[j].name, f < 0.5 ? "lower" : "upper", f);
  }
  bcs_sb_printf(&b, "],\n  \"confirmation\": {\"fe_outputs\": ");
  outputs_obj(&b, st, conf->y[0]);
  bcs_sb_printf(&b, ", \"fe_misfit\": %.6g, \"checks\": ", conf->misfit[0]);
  check_obj(&b, st, conf->y[0], &ok);
  bcs_sb_printf(&b, ", \"all_met\": %s", ok ? "true" : "false");
  if (conf->gp_run) {
    int ok1 = 0;
    bcs_sb_printf(&b, ", \"set_is_run_of_round\": %d, \"gp_optimum_run\": {\"params\": ", conf->round[0]);
    params_obj(&b, st, conf->g[1]);
    bcs_sb_printf(&b, ", \"fe_outputs\": ");
    outputs_obj(&b, st, conf->y[1]);
    bcs_sb_printf(&b, ", \"fe_misfit\": %.6g, \"checks\": ", conf->misfit[1]);
    check_obj(&b, st, conf->y[1], &ok1);
    bcs_sb_printf(&b, "}");
  }
  bcs_sb_printf(&b, "}");
  int conv_ok = 0, have_conv = cv && cv->n > 0;
  if (have_conv) {
    bcs_sb_printf(&b, ",\n  \"converged\": {\"fidelity\": \"%s\", \"method\": \"output space mapping: "
                  "delta = FE at this fidelity - GP of the calibration fidelity at the same point; "
                  "the next point minimises the GP misfit against the targets shifted by -delta\", "
                  "\"runs\": [", o->converged);
    for (int k = 0; k < cv->n; k++) {
      bcs_sb_printf(&b, "%s\n    {\"params\": ", k ? "," : "");
      params_obj(&b, st, cv->g[k]);
      bcs_sb_printf(&b, ", \"completed\": %s, \"gp_%s\": ", cv->done[k] ? "true" : "false", o->fidelity);
      outputs_obj(&b, st, cv->gp[k]);
      if (cv->done[k]) {
        int okk;
        bcs_sb_printf(&b, ", \"fe_outputs\": ");
        outputs_obj(&b, st, cv->y[k]);
        bcs_sb_printf(&b, ", \"fe_misfit\": %.6g, \"checks\": ", cv->misfit[k]);
        check_obj(&b, st, cv->y[k], &okk);
      }
      bcs_sb_printf(&b, "}");
    }
    bcs_sb_printf(&b, "], \"set_is_run\": %d", cv->chosen);
    if (cv->chosen >= 0) {
      bcs_sb_printf(&b, ", \"all_met\": ");
      bcs_sbuf tmp = {0};
      check_obj(&tmp, st, cv->y[cv->chosen], &conv_ok);
      free(tmp.s);
      bcs_sb_printf(&b, "%s", conv_ok ? "true" : "false");
    }
    bcs_sb_printf(&b, "}");
  }
  bcs_sb_printf(&b, "\n}\n");
  /* provenance for the parameter file: the essentials */
  bcs_sb_printf(&p, "{\"method\": \"bcsplan calibrate --stage %d: GP surrogates (Matern-5/2, one "
                "per target) on a maximin Latin hypercube of %d runs plus expected-improvement "
                "rounds, optimum confirmed by %s\", \"fidelity\": \"%s\", \"base\": ",
                o->stage, o->samples,
                strcmp(o->fidelity, "radial") ? "an FE run"
                : "a run of the same model (fidelity radial: the radial reduced model without "
                  "mechanics, solver/bcs_radial.h; 'fe_misfit' is that run's misfit)",
                o->fidelity);
  bcs_sb_json_str(&p, o->base);
  bcs_sb_printf(&p, ", \"folder\": ");
  bcs_sb_json_str(&p, o->out);
  for (int r = 0; r < o->nrange; r++)
    bcs_sb_printf(&p, "%s%s=%g:%g", r ? ", " : ", \"narrowed_by_user\": \"", o->range_name[r], o->range_lo[r],
                  o->range_hi[r]);
  if (o->nrange) bcs_sb_printf(&p, "\"");
  bcs_sb_printf(&p, ", \"failed_runs\": %d", d->nf);
  /* after a discretisation correction the set is no longer the point the calibration-fidelity
   * run confirmed: that run is then recorded as what it is, and targets_met is the converged
   * check's */
  int moved = have_conv && cv->chosen > 0, ok_cal = ok;
  bcs_sb_printf(&p, ", \"runs\": %d, \"seed\": %lu, \"gp_misfit\": %.6g, \"fe_misfit\": %.6g, "
                "\"targets_met\": %s, \"targets_met_at\": \"%s\", \"%s\": ", d->n, o->seed, gp_misfit,
                have_conv && cv->chosen >= 0 ? cv->misfit[cv->chosen] : conf->misfit[0],
                (have_conv && cv->chosen >= 0 ? conv_ok : ok) ? "true" : "false",
                have_conv && cv->chosen >= 0 ? o->converged : o->fidelity,
                moved ? "confirmation_before_correction" : "confirmation");
  check_obj(&p, st, conf->y[0], &ok);
  if (moved) {
    bcs_sb_printf(&p, ", \"confirmation_before_correction_params\": ");
    params_obj(&p, st, conf->g[0]);
  }
  ok = ok_cal;
  if (conf->gp_run)
    bcs_sb_printf(&p, ", \"set_is\": \"the best FE run (round %d): the GP optimum's own run "
                  "fitted worse (FE misfit %.6g); see calibration.json\"", conf->round[0],
                  conf->misfit[1]);
  if (have_conv && cv->chosen >= 0) {
    bcs_sb_printf(&p, ", \"converged\": {\"fidelity\": \"%s\", \"runs\": %d, \"fe_misfit\": %.6g, "
                  "\"targets_met\": %s, \"checks\": ", o->converged, cv->n, cv->misfit[cv->chosen],
                  conv_ok ? "true" : "false");
    check_obj(&p, st, cv->y[cv->chosen], &conv_ok);
    bcs_sb_printf(&p, "}");
  } else if (have_conv) {
    bcs_sb_printf(&p, ", \"converged\": {\"fidelity\": \"%s\", \"runs\": %d, \"completed\": 0}",
                  o->converged, cv->n);
  }
  bcs_sb_printf(&p, "}");
  int rc = (b.oom || p.oom) ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(path, b.s, e);
  if (!rc && strlen(p.s) + 1 > nprov) rc = bcs_fail(e, BCS_ENOMEM, "calibration provenance too long");
  if (!rc) snprintf(prov, nprov, "%s", p.s);
  /* summary */
  if (!rc) {
    printf("calibration stage %d: %d runs; optimum", o->stage, d->n);
    double raw[BCS_CAL_MAXP];
    bcs_cal_to_raw(st, gopt, raw);
    for (int j = 0; j < st->np; j++) printf(" %s=%.5g", st->p[j].name, raw[j]);
    printf("\n  GP misfit %.4g, confirmation %s misfit %.4g\n", gp_misfit,
           strcmp(o->fidelity, "radial") ? "FE" : "(radial model run)", conf->misfit[0]);
    for (int k = 0; k < st->nt; k++) {
      const bcs_cal_tgt *t = &st->t[k];
      if (st->id == 1)
        printf("  %-16s FE %.4g  target %.4g +- %.4g  (z = %+.2f)  GP %.4g +- %.3g\n", t->metric,
               conf->y[0][k], t->mean, t->sd, (conf->y[0][k] - t->mean) / t->sd, gp_pred[k], gp_sd[k]);
      else
        printf("  %-16s FE %.4f  target %.4f  (%+.2f points)  GP %.4f +- %.4f\n", t->metric,
               conf->y[0][k], t->mean, 100 * (conf->y[0][k] - t->mean), gp_pred[k], gp_sd[k]);
    }
    for (int j = 0; j < st->np; j++) {
      double f = (gopt[j] - st->p[j].lo) / (st->p[j].hi - st->p[j].lo);
      if (f < 0.02 || f > 0.98)
        printf("  %s is at the %s bound of its published range (%.1f %% of the range)\n",
               st->p[j].name, f < 0.5 ? "lower" : "upper", 100 * f);
    }
    printf("  targets %s at %s\n", ok ? "met" : "NOT all met", o->fidelity);
    if (have_conv && cv->chosen >= 0) {
      const double *y = cv->y[cv->chosen];
      printf("  the set at %s (converged run %d of %d, misfit %.4g)%s:\n", o->converged,
             cv->chosen, cv->n, cv->misfit[cv->chosen],
             cv->chosen ? ", after the discretisation correction" : "");
      for (int k = 0; k < st->nt; k++) {
        const bcs_cal_tgt *t = &st->t[k];
        if (st->id == 1)
          printf("  %-16s FE %.4g  target %.4g +- %.4g  (z = %+.2f)\n", t->metric, y[k], t->mean,
                 t->sd, (y[k] - t->mean) / t->sd);
        else
          printf("  %-16s FE %.4f  target %.4f  (%+.2f points)\n", t->metric, y[k], t->mean,
                 100 * (y[k] - t->mean));
      }
      printf("  targets %s at %s\n", conv_ok ? "met" : "NOT all met", o->converged);
    } else if (have_conv) {
      printf("  no run at %s completed: the set is checked at %s only\n", o->converged, o->fidelity);
    }
  }
  free(b.s), free(p.s);
  return rc;
}

int bcs_cal_write_set(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *g,
                      const char *prov_json, const char *path, bcs_err *e) {
  json_object *root = NULL;
  if (bcs_paramset_is_file_spec(o->base)) { /* a file: extend what it extends, keep its values */
    char *text = NULL;
    size_t n;
    BCS_TRY(bcs_read_text(o->base, &text, &n, e));
    root = json_tokener_parse(text);
    free(text);
    if (!root || !json_object_is_type(root, json_type_object)) {
      json_object_put(root);
      return bcs_fail(e, BCS_EINPUT, "%s: not a parameter-set file", o->base);
    }
  } else {
    root = json_object_new_object();
    json_object_object_add(root, "extends", json_object_new_string(o->base));
  }
  json_object_object_add(root, "name", json_object_new_string(o->name));
  char txt[512];
  snprintf(txt, sizeof txt, "Calibrated by bcsplan (stage %d: %s) on the reference patient at "
           "fidelity %s", o->stage, o->stage == 1 ? "porcine histology" : "human cavity contraction",
           o->fidelity);
  json_object_object_add(root, "title", json_object_new_string(txt));
  json_object *pars = NULL;
  if (!json_object_object_get_ex(root, "parameters", &pars)) {
    pars = json_object_new_object();
    json_object_object_add(root, "parameters", pars);
  }
  double raw[BCS_CAL_MAXP];
  bcs_cal_to_raw(st, g, raw);
  char src[256];
  snprintf(src, sizeof src, "bcsplan calibrate --stage %d (provenance below)", o->stage);
  for (int j = 0; j < st->np; j++) {
    json_object *v = json_object_new_object();
    if (st->p[j].ratio_of >= 0) {
      char f[128];
      snprintf(f, sizeof f, "%.6g * %s", raw[j] / raw[st->p[j].ratio_of], st->p[st->p[j].ratio_of].name);
      json_object_object_add(v, "derived", json_object_new_string(f));
    } else {
      json_object_object_add(v, "value", json_object_new_double(raw[j]));
    }
    json_object_object_add(v, "source", json_object_new_string(src));
    json_object_object_add(pars, st->p[j].name, v);
  }
  json_object *prov = NULL, *pj = json_tokener_parse(prov_json);
  if (!json_object_object_get_ex(root, "provenance", &prov) || !json_object_is_type(prov, json_type_object)) {
    prov = json_object_new_object();
    json_object_object_add(root, "provenance", prov);
  }
  char key[16];
  snprintf(key, sizeof key, "stage%d", o->stage);
  json_object_object_add(prov, key, pj ? pj : json_object_new_string(prov_json));
  const char *s = json_object_to_json_string_ext(root, JSON_C_TO_STRING_PRETTY | JSON_C_TO_STRING_SPACED);
  int rc = bcs_write_text(path, s, e);
  json_object_put(root);
  if (rc) return rc;
  /* the file must load as a parameter set */
  static bcs_paramset ps;
  rc = bcs_paramset_resolve(path, NULL, 0, &ps, e);
  if (rc) bcs_err_context(e, "the calibrated set %s does not load", path);
  return rc;
}
