/* radial_run.c - the radial fidelity level on a run folder (bcs_radial_run_folder).
 *
 * Geometry from patient.json as the 3-D pipeline computes it: the cavity volume (CBVP x breast
 * volume; an ellipsoid enters through its volume) becomes the equal-volume sphere.  Outer
 * radius R_cav + 30 mm (BCS_RADIAL_MARGIN_MM): the centre values do not depend on it (healthy
 * tissue is a steady state of the model, and the cells reaching the cavity come from the first
 * millimetres of the wall; tests/test_radial.c test_outer_radius_insensitive measures it).
 * Writes curves.csv with the 3-D solver's columns (the mechanical ones empty: not computed),
 * solve.json, metrics.csv (the report's keys for the centre biology; mechanical and surface
 * keys empty), profile.csv (r, rho, c, phi at the last time) and report.json saying what the
 * level does not model. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"
#include "bcs_radial.h"
#include "bcs_strbuf.h"

static const char *NOT_MODELLED =
    "the radial fidelity level models no mechanics: cavity contraction (V/V0), active stress, "
    "plastic remodelling (J^p), skin deformation (dent, nipple displacement) and the risk "
    "category are not computed; it gives the cavity-centre biology (rho, c, phi) of a "
    "spherical cavity of the patient's cavity volume";

static double interp(const bcs_radial_out *o, const double *v, double t) {
  if (o->n < 1 || t > o->t[o->n - 1] + 1e-9 || t < 0) return NAN;
  for (int i = 1; i < o->n; i++)
    if (o->t[i] >= t - 1e-12) {
      double a = o->t[i - 1], b = o->t[i];
      return b > a ? v[i - 1] + (v[i] - v[i - 1]) * (t - a) / (b - a) : v[i];
    }
  return v[o->n - 1];
}

static void num(bcs_sbuf *b, double v) {
  if (isfinite(v)) bcs_sb_printf(b, "%.10g", v);
  else bcs_sb_printf(b, "null");
}

static void csv_row(bcs_sbuf *b, const char *k, double v, const char *unit) {
  if (isfinite(v)) bcs_sb_printf(b, "%s,%.10g,%s\n", k, v, unit);
  else bcs_sb_printf(b, "%s,,%s\n", k, unit);
}

static int write_outputs(const char *dir, const bcs_patient *pat, const bcs_paramset *ps,
                         const bcs_radial_out *o, const char *status, const char *err,
                         double until, bcs_err *e) {
  static const int WEEKS[5] = {1, 2, 4, 8, 16};
  char path[4300];
  int rc = BCS_OK;
  /* curves.csv: every saved time; mechanics columns empty */
  bcs_sbuf c = {0};
  bcs_sb_printf(&c, "time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,"
                "c_centre,phi_centre,jp_cavity_mean,newton_iterations,stagger_iterations,"
                "jp_wall_mean\n");
  for (int i = 1; i < o->n; i++)
    bcs_sb_printf(&c, "%.10g,%.6g,,,%.10g,%.10g,%.10g,,,,\n", o->t[i], o->dt, o->rho0[i],
                  o->c0[i], o->phi0[i]);
  double pk = -1, pkt = NAN;
  for (int i = 0; i < o->n; i++)
    if (o->rho0[i] > pk) pk = o->rho0[i], pkt = o->t[i];
  double t_last = o->n ? o->t[o->n - 1] : 0.0;
  /* solve.json */
  bcs_sbuf s = {0};
  bcs_sb_printf(&s, "{\n  \"status\": \"%s\",\n  \"fidelity\": \"radial\",\n", status);
  bcs_sb_printf(&s, "  \"model\": \"radial reduced model (spherical cavity, transport of rho "
                "and c with the collagen ODE, no mechanics)\",\n  \"t_reached_h\": %.12g,\n"
                "  \"until_h\": %.12g,\n  \"steps\": %d,\n  \"rejected_steps\": %d,\n"
                "  \"newton_iterations\": %d,\n  \"cpu_s\": %.3f,\n", t_last, until, o->steps,
                o->cuts, o->newton_its, o->cpu_s);
  bcs_sb_printf(&s, "  \"cavity_radius_mm\": %.10g,\n  \"outer_radius_mm\": %.10g,\n"
                "  \"h_cavity_mm\": %.6g,\n  \"h_tissue_mm\": %.6g,\n  \"dt_h\": %.6g,\n"
                "  \"nnodes\": %d,\n  \"params\": ", o->R_cav, o->R_out, o->h_cav, o->h_tis,
                o->dt, o->nn);
  bcs_sb_json_str(&s, ps->name);
  bcs_sb_printf(&s, ",\n  \"params_hash\": \"%016llx\",\n  \"min_rho\": ", ps->hash);
  num(&s, o->min_rho);
  bcs_sb_printf(&s, ",\n  \"min_c\": ");
  num(&s, o->min_c);
  bcs_sb_printf(&s, ",\n  \"min_phi\": ");
  num(&s, o->min_phi);
  bcs_sb_printf(&s, ",\n  \"rho_centre_peak\": ");
  num(&s, pk >= 0 ? pk : NAN);
  bcs_sb_printf(&s, ",\n  \"rho_centre_peak_time_h\": ");
  num(&s, pkt);
  if (err) {
    bcs_sb_printf(&s, ",\n  \"error\": ");
    bcs_sb_json_str(&s, err);
  }
  bcs_sb_printf(&s, ",\n  \"not_modelled\": ");
  bcs_sb_json_str(&s, NOT_MODELLED);
  bcs_sb_printf(&s, "\n}\n");
  /* metrics.csv: the report's keys (cohort.csv reads rho/phi_centre_weekK and time_last) */
  bcs_sbuf m = {0};
  int partial = strcmp(status, "complete") != 0;
  bcs_sb_printf(&m, "metric,value,unit\n");
  csv_row(&m, "partial", partial, "bool");
  csv_row(&m, "cbvp", pat->cbvp_pct, "%");
  csv_row(&m, "time_last", t_last, "h");
  csv_row(&m, "cavity_volume_fraction_min", NAN, "1");
  csv_row(&m, "cavity_volume_fraction_min_time", NAN, "h");
  for (int k = 0; k < 5; k++) {
    char key[64];
    double tq = 168.0 * WEEKS[k];
    snprintf(key, sizeof key, "cavity_volume_fraction_week%d", WEEKS[k]);
    csv_row(&m, key, NAN, "1");
    snprintf(key, sizeof key, "rho_centre_week%d", WEEKS[k]);
    csv_row(&m, key, interp(o, o->rho0, tq), "cells/mm^3");
    snprintf(key, sizeof key, "phi_centre_week%d", WEEKS[k]);
    csv_row(&m, key, interp(o, o->phi0, tq), "1");
  }
  csv_row(&m, "rho_centre_peak", pk >= 0 ? pk : NAN, "cells/mm^3");
  csv_row(&m, "rho_centre_peak_time", pkt, "h");
  bcs_sb_printf(&m, "risk_category,,\nmechanics_modelled,0,bool\n");
  /* report.json */
  bcs_sbuf r = {0};
  bcs_sb_printf(&r, "{\n  \"fidelity\": \"radial\",\n  \"partial\": %s,\n",
                partial ? "true" : "false");
  bcs_sb_printf(&r, "  \"mechanics_modelled\": false,\n  \"not_modelled\": ");
  bcs_sb_json_str(&r, NOT_MODELLED);
  bcs_sb_printf(&r, ",\n  \"not_computed\": [\"cavity_volume_fraction\", \"jp\", "
                "\"dent_depth\", \"dent_area\", \"dent_volume\", \"nipple_displacement\", "
                "\"surface_hausdorff_distance\", \"risk_category\"],\n");
  bcs_sb_printf(&r, "  \"use\": \"cavity-centre rho and phi (e.g. stage-1 calibration against "
                "the porcine histology); not for contraction, surface deformation or risk\",\n");
  bcs_sb_printf(&r, "  \"level_error\": \"see data/fidelity_levels.csv row radial (centre rho "
                "and phi against the 3-D model)\",\n");
  bcs_sb_printf(&r, "  \"params\": ");
  bcs_sb_json_str(&r, ps->name);
  bcs_sb_printf(&r, ",\n  \"cbvp_pct\": %.6g,\n  \"cavity_volume_mm3\": %.10g,\n"
                "  \"cavity_radius_mm\": %.10g,\n  \"outer_radius_mm\": %.10g,\n",
                pat->cbvp_pct, pat->cavity_volume_mm3, o->R_cav, o->R_out);
  bcs_sb_printf(&r, "  \"cavity_volume_fraction\": null,\n  \"surface\": null,\n"
                "  \"risk_category\": null,\n  \"centre\": [");
  for (int k = 0; k < 5; k++) {
    double tq = 168.0 * WEEKS[k];
    bcs_sb_printf(&r, "%s\n    {\"week\": %d, \"time_h\": %g, \"rho_centre_cells_per_mm3\": ",
                  k ? "," : "", WEEKS[k], tq);
    num(&r, interp(o, o->rho0, tq));
    bcs_sb_printf(&r, ", \"c_centre_g_per_mm3\": ");
    num(&r, interp(o, o->c0, tq));
    bcs_sb_printf(&r, ", \"phi_centre\": ");
    num(&r, interp(o, o->phi0, tq));
    bcs_sb_printf(&r, "}");
  }
  bcs_sb_printf(&r, "\n  ],\n  \"rho_centre_peak\": {\"value_cells_per_mm3\": ");
  num(&r, pk >= 0 ? pk : NAN);
  bcs_sb_printf(&r, ", \"time_h\": ");
  num(&r, pkt);
  bcs_sb_printf(&r, "}\n}\n");
  /* profile.csv: the radial profiles at the last time (phi averaged from the Gauss points) */
  bcs_sbuf pr = {0};
  bcs_sb_printf(&pr, "# radial profiles at t = %.10g h (r from the cavity centre; cavity r <= %.10g mm)\n"
                "r_mm,rho,c,phi\n", t_last, o->R_cav);
  for (int i = 0; i < o->nn; i++)
    bcs_sb_printf(&pr, "%.10g,%.10g,%.10g,%.10g\n", o->r[i], o->rho[i], o->c[i], o->phi[i]);
  if (c.oom || s.oom || m.oom || r.oom || pr.oom) rc = bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
  /* curves, solve.json and metrics first; report.json (what marks a cohort row complete) last */
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "curves.csv"), c.s, e);
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "solve.json"), s.s, e);
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "metrics.csv"), m.s, e);
  if (!rc && o->nn > 0) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "profile.csv"), pr.s, e);
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, dir, "report.json"), r.s, e);
  free(c.s), free(s.s), free(m.s), free(r.s), free(pr.s);
  return rc;
}

int bcs_radial_run_folder(const char *dir, double until_h, int verbose, bcs_err *e) {
  char path[4300];
  bcs_patient pat;
  bcs_path(path, sizeof path, dir, "patient.json");
  if (!bcs_exists(path))
    return bcs_fail(e, BCS_ESTATE, "'%s' is missing: run `bcsplan plan --fidelity radial --out "
                    "%s` first", path, dir);
  BCS_TRY(bcs_patient_read_json(&pat, path, e));
  if (pat.intact)
    return bcs_fail(e, BCS_EINPUT, "radial fidelity: the patient is intact (no cavity); the "
                    "radial model needs a cavity");
  bcs_paramset *ps = malloc(sizeof *ps);
  if (!ps) return bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
  bcs_params par;
  int rc = bcs_paramset_for_run(dir, pat.params_hash, verbose, ps, NULL, e);
  if (!rc) rc = bcs_paramset_to_params(ps, pat.fibro_frac, &par, e);
  if (rc) {
    free(ps);
    return bcs_err_context(e, "radial fidelity");
  }
  bcs_radial_opts o;
  memset(&o, 0, sizeof o);
  o.R_cav = bcs_radial_sphere_radius(pat.cavity_volume_mm3);
  o.until_h = until_h > 0 ? until_h : pat.until_h > 0 ? pat.until_h : 2688.0;
  if (pat.max_dt_h > 0 && pat.max_dt_h < BCS_RADIAL_DT_H) o.dt = pat.max_dt_h;
  bcs_radial_out out;
  rc = bcs_radial_run(&par, &o, &out, e);
  if (rc == BCS_EINPUT || rc == BCS_ENOMEM) {
    bcs_radial_out_free(&out);
    free(ps);
    return bcs_err_context(e, "radial fidelity");
  }
  /* a numerical failure keeps what was computed up to the last accepted step, marked partial */
  bcs_err we;
  bcs_err_clear(&we);
  int wrc = write_outputs(dir, &pat, ps, &out, rc ? "partial" : "complete", rc ? e->msg : NULL,
                          o.until_h, &we);
  if (!rc && verbose)
    printf("bcsplan: radial: R_cav %.3f mm, R_out %.3f mm, %d nodes, %d steps (%d cut), %.2f s "
           "CPU\n", out.R_cav, out.R_out, out.nn, out.steps, out.cuts, out.cpu_s);
  bcs_radial_out_free(&out);
  free(ps);
  if (rc) return bcs_err_context(e, "radial fidelity");
  if (wrc) {
    *e = we;
    return bcs_err_context(e, "radial fidelity");
  }
  return BCS_OK;
}
