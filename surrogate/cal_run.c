#define _XOPEN_SOURCE 700 /* realpath */
/* cal_run.c - `bcsplan calibrate`: options, the rounds of cohort runs, the confirmation run
 * and the calibrated parameter-set file (procedure: calibrate.c). */
#include <json-c/json.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include "bcs_calibrate.h"
#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "bcs_strbuf.h"

static const char USAGE[] =
    "usage: bcsplan calibrate --stage 1|2 --out DIR [--base SET|FILE] [--name NAME] "
    "[--fidelity L] [--samples N] [--rounds R] [--per-round K] [--ei-tol X] [--jobs J] "
    "[--candidates N] [--seed S] [--range NAME=LO:HI ...] [--converged L [--converged-rounds N]]";

static int num_arg(const char *opt, const char *v, double lo, double hi, double *out, bcs_err *e) {
  char *end;
  double x = v ? strtod(v, &end) : NAN;
  if (!v || end == v || *end || !(x >= lo && x <= hi))
    return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted %g to %g (%s)", opt, v ? v : "", lo, hi, USAGE);
  *out = x;
  return BCS_OK;
}

static int parse(int argc, char **argv, bcs_cal_opts *o, bcs_err *e) {
  memset(o, 0, sizeof *o);
  snprintf(o->base, sizeof o->base, "harbin2023");
  snprintf(o->fidelity, sizeof o->fidelity, "quick-p2");
  o->samples = 20, o->rounds = 3, o->per_round = 3, o->jobs = 1, o->candidates = 4000;
  o->ei_tol = -1, o->seed = 1, o->conv_rounds = 2;
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    double x;
    if (!v) return bcs_fail(e, BCS_EINPUT, "%s needs a value (%s)", a, USAGE);
    i++;
    if (!strcmp(a, "--stage")) {
      BCS_TRY(num_arg(a, v, 1, 2, &x, e));
      o->stage = (int)x;
    }
    else if (!strcmp(a, "--out")) snprintf(o->out, sizeof o->out, "%s", v);
    else if (!strcmp(a, "--base")) snprintf(o->base, sizeof o->base, "%s", v);
    else if (!strcmp(a, "--name")) snprintf(o->name, sizeof o->name, "%s", v);
    else if (!strcmp(a, "--range")) {
      char nm[32];
      double lo, hi;
      if (o->nrange >= BCS_CAL_MAXP || sscanf(v, "%31[^=]=%lf:%lf", nm, &lo, &hi) != 3 || !(hi > lo))
        return bcs_fail(e, BCS_EINPUT, "--range '%s': expected NAME=LO:HI with LO < HI, at most %d "
                        "(%s)", v, BCS_CAL_MAXP, USAGE);
      snprintf(o->range_name[o->nrange], 32, "%s", nm);
      o->range_lo[o->nrange] = lo, o->range_hi[o->nrange++] = hi;
    }
    else if (!strcmp(a, "--fidelity")) snprintf(o->fidelity, sizeof o->fidelity, "%s", v);
    else if (!strcmp(a, "--converged")) {
      if (!bcs_fidelity_valid(v) || !strcmp(v, "radial") || strlen(v) >= sizeof o->converged)
        return bcs_fail(e, BCS_EINPUT, "--converged '%s': accepted a 3-D fidelity level (quick, "
                        "coarse, standard or fine, optionally -p2), e.g. standard-p2, the level "
                        "whose answer the set must meet (%s)", v, USAGE);
      snprintf(o->converged, sizeof o->converged, "%s", v);
    }
    else if (!strcmp(a, "--converged-rounds")) {
      BCS_TRY(num_arg(a, v, 0, BCS_CAL_MAXCONV - 1, &x, e));
      o->conv_rounds = (int)x;
    }
    else if (!strcmp(a, "--samples")) {
      BCS_TRY(num_arg(a, v, 6, 200, &x, e));
      o->samples = (int)x;
    }
    else if (!strcmp(a, "--rounds")) {
      BCS_TRY(num_arg(a, v, 0, 20, &x, e));
      o->rounds = (int)x;
    }
    else if (!strcmp(a, "--per-round")) {
      BCS_TRY(num_arg(a, v, 1, 20, &x, e));
      o->per_round = (int)x;
    }
    else if (!strcmp(a, "--jobs")) {
      BCS_TRY(num_arg(a, v, 1, 64, &x, e));
      o->jobs = (int)x;
    }
    else if (!strcmp(a, "--candidates")) {
      BCS_TRY(num_arg(a, v, 100, 1e6, &x, e));
      o->candidates = (int)x;
    }
    else if (!strcmp(a, "--ei-tol")) {
      BCS_TRY(num_arg(a, v, 0, 10, &x, e));
      o->ei_tol = x;
    }
    else if (!strcmp(a, "--seed")) {
      BCS_TRY(num_arg(a, v, 0, 1e9, &x, e));
      o->seed = (unsigned long)x;
    }
    else return bcs_fail(e, BCS_EINPUT, "calibrate: unknown option '%s' (%s)", a, USAGE);
  }
  if (!o->stage || !o->out[0]) return bcs_fail(e, BCS_EINPUT, "calibrate: give --stage and --out (%s)", USAGE);
  if (!o->name[0]) snprintf(o->name, sizeof o->name, "calibrated-stage%d", o->stage);
  for (const char *c = o->name; *c; c++)
    if (!((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') ||
          *c == '-' || *c == '_'))
      return bcs_fail(e, BCS_EINPUT, "--name '%s': letters, digits, '-' and '_' only (it becomes "
                      "a file name and a parameter-set name)", o->name);
  /* the base set must resolve (a file is made absolute: the rows' folders are elsewhere) */
  if (bcs_paramset_is_file_spec(o->base)) {
    char abs[PATH_MAX];
    if (!realpath(o->base, abs))
      return bcs_fail(e, BCS_EINPUT, "--base '%s': no such parameter file", o->base);
    snprintf(o->base, sizeof o->base, "%s", abs);
  }
  static bcs_paramset ps;
  BCS_TRY(bcs_paramset_resolve(o->base, NULL, 0, &ps, e));
  if (o->ei_tol < 0) o->ei_tol = o->stage == 1 ? 0.02 : 0.002; /* 0.02 SD / 0.2 V/V0 points */
  return BCS_OK;
}

/* 1 if the base set resolves with the stage's parameters at raw values (derived values of
 * the set stay valid, e.g. K_phi_rho = rho_phys p_phi / d_phi - 1 > 0). */
static int feasible(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *raw, bcs_err *e) {
  static bcs_paramset ps;
  bcs_param_override ov[BCS_CAL_MAXP];
  for (int j = 0; j < st->np; j++)
    if (bcs_param_override_make(st->p[j].name, raw[j], "calibrate", &ov[j], e)) return 0;
  return bcs_paramset_resolve(o->base, ov, st->np, &ps, e) == 0;
}

/* Shrink each parameter's box to where the set resolves with the others at the base values
 * (bisection on the GP coordinate, then 1 % of the range inside); say what was cut and why. */
static int feasible_box(const bcs_cal_opts *o, bcs_cal_stage *st, bcs_err *e) {
  static bcs_paramset base;
  BCS_TRY(bcs_paramset_resolve(o->base, NULL, 0, &base, e));
  double g0[BCS_CAL_MAXP], raw0[BCS_CAL_MAXP];
  for (int j = 0; j < st->np; j++) raw0[j] = bcs_paramset_get(&base, st->p[j].name);
  if (bcs_cal_from_raw(st, raw0, g0))
    return bcs_fail(e, BCS_EINPUT, "calibrate: the base set %s has a non-positive value of a "
                    "log-scaled parameter", o->base);
  for (int j = 0; j < st->np; j++) {
    bcs_cal_par *p = &st->p[j];
    for (int side = 0; side < 2; side++) {
      double g[BCS_CAL_MAXP], raw[BCS_CAL_MAXP];
      memcpy(g, g0, sizeof g);
      g[j] = side ? p->hi : p->lo;
      bcs_cal_to_raw(st, g, raw);
      bcs_err why;
      if (feasible(o, st, raw, &why)) continue;
      double in = fmin(p->hi, fmax(p->lo, g0[j])), out = g[j];
      memcpy(g, g0, sizeof g);
      g[j] = in;
      bcs_cal_to_raw(st, g, raw);
      if (!feasible(o, st, raw, e))
        return bcs_fail(e, BCS_EINPUT, "calibrate: the base set %s does not resolve at its own "
                        "values of the stage's parameters", o->base);
      for (int it = 0; it < 50; it++) {
        double mid = 0.5 * (in + out);
        g[j] = mid;
        bcs_cal_to_raw(st, g, raw);
        bcs_err tmp;
        if (feasible(o, st, raw, &tmp)) in = mid;
        else out = mid;
      }
      double cut = in + (side ? -0.01 : 0.01) * (p->hi - p->lo);
      double was = side ? p->hi : p->lo;
      if (side) p->hi = cut;
      else p->lo = cut;
      g[j] = was;
      printf("  %s: the published range's %s end is infeasible in %s (%s); calibrated over "
             "[%.4g, %.4g]%s\n", p->name, side ? "upper" : "lower", o->base, why.msg,
             p->log ? pow(10, p->lo) : p->lo, p->log ? pow(10, p->hi) : p->hi,
             p->ratio_of >= 0 ? " (ratio)" : "");
      if (!(p->hi > p->lo))
        return bcs_fail(e, BCS_EINPUT, "calibrate: no feasible range of %s", p->name);
    }
  }
  return BCS_OK;
}

/* A cohort design of the given rows (GP coordinates) for the reference patient. */
static int write_design(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *g, int n,
                        const char *path, const char *title, const char *fidelity, bcs_err *e) {
  bcs_sbuf b = {0};
  bcs_sb_printf(&b, "{\"kind\": \"table\", \"name\": ");
  bcs_sb_json_str(&b, title);
  bcs_sb_printf(&b, ",\n \"fixed\": {\"params\": ");
  bcs_sb_json_str(&b, o->base);
  bcs_sb_printf(&b, ", \"fidelity\": ");
  bcs_sb_json_str(&b, fidelity ? fidelity : o->fidelity);
  bcs_sb_printf(&b, ", \"until\": %g},\n \"rows\": [", st->until_h);
  int nw = 0;
  for (int i = 0; i < n; i++) {
    double raw[BCS_CAL_MAXP];
    bcs_cal_to_raw(st, g + (size_t)i * st->np, raw);
    bcs_err why;
    if (!feasible(o, st, raw, &why)) { /* jointly infeasible: not run */
      printf("  skipped a design point (%s)\n", why.msg);
      continue;
    }
    bcs_sb_printf(&b, "%s\n  {", nw++ ? "," : "");
    for (int j = 0; j < st->np; j++) bcs_sb_printf(&b, "%s\"%s\": %.9g", j ? ", " : "", st->p[j].name, raw[j]);
    bcs_sb_printf(&b, "}");
  }
  bcs_sb_printf(&b, "\n]}\n");
  int rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(path, b.s, e);
  free(b.s);
  return rc;
}

static int run_cohort(const char *design, const char *dir, int jobs, bcs_err *e) {
  char j[16];
  snprintf(j, sizeof j, "%d", jobs);
  char *argv[] = {"bcsplan", "cohort", (char *)design, "--out", (char *)dir, "--jobs", j, NULL};
  int rc = bcs_cohort_main(7, argv, e);
  if (rc) {
    /* rows that failed (the model broke down there) are data, not an error: accept the round
     * when every row has ended (complete or failed) */
    char path[4300], *text = NULL;
    size_t n;
    bcs_csv_table t = {0};
    bcs_err e2;
    int ended = 0, cs = -1;
    if (!bcs_read_text(bcs_path(path, sizeof path, dir, "cohort.csv"), &text, &n, &e2) &&
        !bcs_csv_parse(text, path, &t, &e2)) {
      for (int c = 0; c < t.ncols; c++)
        if (!strcmp(bcs_csv_get(&t, 0, c), "status")) cs = c;
      ended = cs >= 0 && t.nrows > 0;
      for (int r = 0; ended && r < t.nrows; r++) {
        const char *st = bcs_csv_get(&t, r + 1, cs);
        ended = !strcmp(st, "complete") || !strcmp(st, "failed");
      }
    }
    free(text);
    bcs_csv_free(&t);
    if (ended) {
      printf("  (%s: %s; the failed rows feed the feasibility model)\n", dir, e->msg);
      bcs_err_clear(e);
      return BCS_OK;
    }
    bcs_err_context(e, "calibration cohort %s", dir);
  }
  return rc;
}

/* Append the complete rows of a round's cohort.csv to d. */
static int read_round(const bcs_cal_stage *st, const char *dir, int round, bcs_cal_data *d,
                      bcs_err *e) {
  char path[4300], *text = NULL;
  size_t n;
  bcs_csv_table t = {0};
  BCS_TRY(bcs_read_text(bcs_path(path, sizeof path, dir, "cohort.csv"), &text, &n, e));
  int rc = bcs_csv_parse(text, path, &t, e);
  free(text);
  if (rc) return rc;
  int cp[BCS_CAL_MAXP], ct[BCS_CAL_MAXT], cs = -1;
  for (int c = 0; c < t.ncols; c++)
    if (!strcmp(bcs_csv_get(&t, 0, c), "status")) cs = c;
  for (int j = 0; j < st->np; j++) {
    cp[j] = -1;
    for (int c = 0; c < t.ncols; c++)
      if (!strcmp(bcs_csv_get(&t, 0, c), st->p[j].name)) cp[j] = c;
  }
  for (int k = 0; k < st->nt; k++) {
    ct[k] = -1;
    for (int c = 0; c < t.ncols; c++)
      if (!strcmp(bcs_csv_get(&t, 0, c), st->t[k].metric)) ct[k] = c;
  }
  for (int r = 0; !rc && r < t.nrows; r++) {
    if (d->n >= BCS_CAL_MAXRUN || d->nf >= BCS_CAL_MAXRUN) {
      rc = bcs_fail(e, BCS_EINPUT, "calibration: more than %d runs", BCS_CAL_MAXRUN);
      break;
    }
    const char *status = cs >= 0 ? bcs_csv_get(&t, r + 1, cs) : "";
    double raw[BCS_CAL_MAXP];
    int ok = 1;
    for (int j = 0; j < st->np; j++) ok &= cp[j] >= 0 && (raw[j] = strtod(bcs_csv_get(&t, r + 1, cp[j]), NULL), 1);
    if (!strcmp(status, "failed")) { /* the model broke down there: the feasibility GP's data */
      if (ok && !bcs_cal_from_raw(st, raw, d->gf[d->nf])) d->nf++;
      continue;
    }
    if (strcmp(status, "complete")) continue;
    for (int k = 0; k < st->nt; k++) {
      const char *v = ct[k] >= 0 ? bcs_csv_get(&t, r + 1, ct[k]) : "";
      ok &= *v != 0;
      if (*v) d->y[d->n][k] = strtod(v, NULL);
    }
    if (!ok || bcs_cal_from_raw(st, raw, d->g[d->n])) continue;
    d->misfit[d->n] = bcs_cal_misfit(st, d->y[d->n]);
    d->round[d->n++] = round;
  }
  bcs_csv_free(&t);
  return rc;
}

static void print_point(const bcs_cal_stage *st, const double *g) {
  double raw[BCS_CAL_MAXP];
  bcs_cal_to_raw(st, g, raw);
  for (int j = 0; j < st->np; j++) printf(" %s=%.4g", st->p[j].name, raw[j]);
}

/* Next runs: the GP optimum first, then the largest expected improvement, each pick added to
 * the GPs as its predicted mean (kriging believer) so that the picks spread. */
static int propose(const bcs_cal_opts *o, const bcs_cal_stage *st, bcs_cal_model *m,
                   double best, double *gnext, double *ei_max, bcs_err *e) {
  int np = st->np, nt = st->nt, ns = 128;
  double *u = malloc(sizeof(double) * o->candidates * np), *z = malloc(sizeof(double) * ns * nt);
  if (!u || !z) {
    free(u), free(z);
    return bcs_fail(e, BCS_ENOMEM, "out of memory");
  }
  gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
  gsl_rng_set(rng, o->seed + 7);
  for (int i = 0; i < ns * nt; i++) z[i] = gsl_ran_gaussian(rng, 1.0);
  gsl_rng_free(rng);
  int rc = bcs_lhs(o->candidates, np, o->seed + 3, 1, u, NULL, e);
  double gopt[BCS_CAL_MAXP];
  bcs_cal_model_minimise(m, o->candidates, o->seed + 5, gopt);
  *ei_max = 0;
  for (int k = 0; !rc && k < o->per_round; k++) {
    double gb[BCS_CAL_MAXP], eb = -1;
    for (int c = 0; c < o->candidates; c++) {
      double g[BCS_CAL_MAXP];
      for (int j = 0; j < np; j++) g[j] = st->p[j].lo + u[(size_t)c * np + j] * (st->p[j].hi - st->p[j].lo);
      double ei = bcs_cal_model_ei(m, g, best, z, ns);
      if (ei > eb) eb = ei, memcpy(gb, g, sizeof gb);
    }
    double eo = bcs_cal_model_ei(m, gopt, best, z, ns);
    if (k == 0) {
      *ei_max = fmax(eb, eo);
      memcpy(gb, gopt, sizeof gb); /* exploit first */
      eb = eo;
    }
    memcpy(gnext + (size_t)k * np, gb, sizeof(double) * np);
    printf("  next %d: expected improvement %.4g at", k + 1, eb);
    print_point(st, gb);
    printf("\n");
    for (int q = 0; !rc && q < nt; q++) {
      bcs_gp aug;
      double mu;
      bcs_gp_predict(&m->gp[q], gb, &mu, NULL, NULL);
      rc = bcs_gp_append(&m->gp[q], gb, mu, &aug, e);
      if (!rc) bcs_gp_free(&m->gp[q]), m->gp[q] = aug;
    }
  }
  free(u), free(z);
  return rc;
}

/* Every target met: within one SD (stage 1) or 3 V/V0 points (stage 2), as the checks. */
static int targets_met(const bcs_cal_stage *st, const double *y) {
  for (int k = 0; k < st->nt; k++)
    if (!(fabs(y[k] - st->t[k].mean) <= (st->id == 1 ? st->t[k].sd : 0.03))) return 0;
  return 1;
}

/* The set at a converged discretisation (--converged L).  The rounds ran at the cheaper
 * o->fidelity, whose answer differs from L's by its discretisation error.  Run the set at L;
 * if a target is missed, correct by output space mapping (an additive bias) in a trust region:
 * delta = (y at L) - (the cheap model's GP mean) at the best run at L so far, assumed constant
 * near it, so the cheap model must hit the targets shifted by -delta; minimise that on the GP
 * within +-r of the best point (r a fraction of each coordinate's box, 0.15 at first: delta is
 * a local measurement), and run the new point at L.  A run that fails (the model breaks down)
 * or does not improve the misfit halves r around the same best point.  At most
 * o->conv_rounds corrections, stopping when every target is met.  The set becomes the run at L
 * with the smallest misfit (gopt, gp_pred, gp_sd, *gp_f updated to it). */
static int converged_check(const bcs_cal_opts *o, const bcs_cal_stage *st, bcs_cal_model *m,
                           double *gopt, double *gp_f, double *gp_pred, double *gp_sd,
                           bcs_cal_conv *cv, bcs_cal_stage *post_st, bcs_err *e) {
  int rc = BCS_OK;
  double r = 0.15;
  cv->chosen = -1;
  for (int it = 0; !rc && it <= o->conv_rounds && it < BCS_CAL_MAXCONV; it++) {
    char dir[4200], des[4300], title[96];
    snprintf(dir, sizeof dir, "%s/converged%d", o->out, it);
    snprintf(des, sizeof des, "%s/converged%d.design.json", o->out, it);
    snprintf(title, sizeof title, "calibration: the set at fidelity %s (%s)", o->converged,
             it ? "after a discretisation correction" : "as calibrated");
    rc = write_design(o, st, gopt, 1, des, title, o->converged, e);
    if (!rc) rc = run_cohort(des, dir, o->jobs, e);
    static bcs_cal_data one;
    memset(&one, 0, sizeof one);
    if (!rc) rc = read_round(st, dir, it, &one, e);
    if (rc) break;
    int k = cv->n++;
    memcpy(cv->g[k], gopt, sizeof(double) * st->np);
    bcs_cal_model_misfit(m, gopt, cv->gp[k], NULL);
    cv->done[k] = one.n == 1;
    int improved = 0;
    if (!cv->done[k]) {
      printf("converged check %d: the run at %s failed (see %s)\n", it, o->converged, dir);
    } else {
      memcpy(cv->y[k], one.y[0], sizeof cv->y[k]);
      cv->misfit[k] = one.misfit[0];
      printf("converged check %d (%s): misfit %.4g\n", it, o->converged, cv->misfit[k]);
      for (int q = 0; q < st->nt; q++)
        printf("  %-16s %s %.4f  %s GP %.4f  (discretisation %+.4f)  target %.4f\n", st->t[q].metric,
               o->converged, cv->y[k][q], o->fidelity, cv->gp[k][q], cv->y[k][q] - cv->gp[k][q],
               st->t[q].mean);
      improved = cv->chosen < 0 || cv->misfit[k] < cv->misfit[cv->chosen];
      if (improved) cv->chosen = k;
      if (targets_met(st, cv->y[k])) break;
    }
    if (cv->chosen < 0 || it == o->conv_rounds) break; /* nothing to correct from, or done */
    if (k > 0 && !improved) r *= 0.5;
    /* the next point: targets shifted by the best run's delta, inside the trust region */
    const int b = cv->chosen;
    static bcs_cal_stage shifted;
    bcs_cal_shift_targets(st, cv->y[b], cv->gp[b], &shifted);
    for (int j = 0; j < st->np; j++) {
      double w = st->p[j].hi - st->p[j].lo;
      shifted.p[j].lo = fmax(st->p[j].lo, cv->g[b][j] - r * w);
      shifted.p[j].hi = fmin(st->p[j].hi, cv->g[b][j] + r * w);
    }
    m->st = &shifted;
    bcs_cal_model_minimise(m, o->candidates * 5, o->seed + 23 + (unsigned long)it, gopt);
    m->st = st;
    printf("  corrected point (trust region +-%.3g of each range around converged run %d):", r, b);
    print_point(st, gopt);
    printf("\n");
  }
  *post_st = *st;
  if (!rc && cv->chosen >= 0) {
    /* the posterior then weighs the corrected prediction GP + delta (delta of the set's run) */
    bcs_cal_shift_targets(st, cv->y[cv->chosen], cv->gp[cv->chosen], post_st);
    memcpy(gopt, cv->g[cv->chosen], sizeof(double) * st->np);
    bcs_cal_model_misfit(m, gopt, gp_pred, gp_sd);
    *gp_f = bcs_cal_model_misfit(m, gopt, NULL, NULL);
  }
  return rc;
}

int bcs_calibrate_main(int argc, char **argv, bcs_err *e) {
  static bcs_cal_opts o;
  static bcs_cal_stage st;
  static bcs_cal_data d, conf;
  BCS_TRY(parse(argc, argv, &o, e));
  BCS_TRY(bcs_cal_stage_init(o.stage, &st, e));
  BCS_TRY(bcs_mkdirs(o.out, e));
  memset(&d, 0, sizeof d);
  printf("bcsplan: calibrate stage %d (%s) on the reference patient, fidelity %s, base %s, "
         "%d targets to %g h\n", o.stage, o.stage == 1 ? "histology" : "contraction", o.fidelity,
         o.base, st.nt, st.until_h);
  for (int r = 0; r < o.nrange; r++) { /* user-narrowed ranges, inside the published ones */
    int j = 0;
    while (j < st.np && strcmp(st.p[j].name, o.range_name[r])) j++;
    if (j == st.np) return bcs_fail(e, BCS_EINPUT, "--range %s: not a parameter of stage %d", o.range_name[r], o.stage);
    bcs_cal_par *p = &st.p[j];
    if (o.range_lo[r] < p->raw_lo || o.range_hi[r] > p->raw_hi)
      return bcs_fail(e, BCS_EINPUT, "--range %s=%g:%g: must lie inside the published range [%g, %g]",
                      p->name, o.range_lo[r], o.range_hi[r], p->raw_lo, p->raw_hi);
    p->lo = p->log ? log10(o.range_lo[r]) : o.range_lo[r];
    p->hi = p->log ? log10(o.range_hi[r]) : o.range_hi[r];
    printf("  %s: narrowed by --range to [%g, %g] (published [%g, %g])\n", p->name, o.range_lo[r],
           o.range_hi[r], p->raw_lo, p->raw_hi);
  }
  BCS_TRY(feasible_box(&o, &st, e));
  char dir[4300], des[4400];
  /* round 0: Latin hypercube */
  double *g = malloc(sizeof(double) * (o.samples + o.per_round) * st.np);
  if (!g) return bcs_fail(e, BCS_ENOMEM, "out of memory");
  int rc = bcs_lhs(o.samples, st.np, o.seed, 50, g, NULL, e);
  for (int i = 0; !rc && i < o.samples; i++)
    for (int j = 0; j < st.np; j++)
      g[(size_t)i * st.np + j] = st.p[j].lo + g[(size_t)i * st.np + j] * (st.p[j].hi - st.p[j].lo);
  snprintf(dir, sizeof dir, "%s/round0", o.out);
  snprintf(des, sizeof des, "%s/round0.design.json", o.out);
  if (!rc) rc = write_design(&o, &st, g, o.samples, des, "calibration round 0 (Latin hypercube)", NULL, e);
  if (!rc) rc = run_cohort(des, dir, o.jobs, e);
  if (!rc) rc = read_round(&st, dir, 0, &d, e);
  bcs_cal_model m;
  memset(&m, 0, sizeof m);
  double gopt[BCS_CAL_MAXP], gp_f = NAN, gp_pred[BCS_CAL_MAXT], gp_sd[BCS_CAL_MAXT];
  for (int r = 1; !rc; r++) {
    double best = INFINITY;
    int ib = -1;
    for (int i = 0; i < d.n; i++)
      if (d.misfit[i] < best) best = d.misfit[i], ib = i;
    if (d.n < st.np + 2) {
      rc = bcs_fail(e, BCS_ENUM, "calibration: only %d of the runs completed; a GP over %d "
                    "parameters needs %d (the failed runs and their causes: %s/round0/cohort.csv; where "
                    "the model fails in part of a published range, narrow it with --range)",
                    d.n, st.np, st.np + 2, o.out);
      break;
    }
    bcs_cal_model_free(&m);
    if ((rc = bcs_cal_model_fit(&st, &d, o.seed, &m, e))) break;
    gp_f = bcs_cal_model_minimise(&m, o.candidates * 5, o.seed + 5, gopt);
    bcs_cal_model_misfit(&m, gopt, gp_pred, gp_sd);
    printf("round %d: %d runs (%d more failed), best FE misfit %.4g (run %d), GP optimum misfit %.4g "
           "(P(run completes) %.2f) at", r - 1, d.n, d.nf, best, ib, gp_f, bcs_cal_model_pfeas(&m, gopt));
    print_point(&st, gopt);
    printf("\n");
    if (r > o.rounds) break;
    double ei_max = 0;
    /* propose() augments m's GPs; they are refitted at the next round */
    if ((rc = propose(&o, &st, &m, best, g, &ei_max, e))) break;
    if (ei_max < o.ei_tol) {
      printf("converged: largest expected improvement %.3g below --ei-tol %g\n", ei_max, o.ei_tol);
      break;
    }
    snprintf(dir, sizeof dir, "%s/round%d", o.out, r);
    snprintf(des, sizeof des, "%s/round%d.design.json", o.out, r);
    char title[64];
    snprintf(title, sizeof title, "calibration round %d (expected improvement)", r);
    if (!rc) rc = write_design(&o, &st, g, o.per_round, des, title, NULL, e);
    if (!rc) rc = run_cohort(des, dir, o.jobs, e);
    if (!rc) rc = read_round(&st, dir, r, &d, e);
  }
  /* the GPs on every run (propose() may have augmented them with believed points) */
  if (!rc) {
    bcs_cal_model_free(&m);
    rc = bcs_cal_model_fit(&st, &d, o.seed, &m, e);
  }
  /* confirmation run at the optimum */
  memset(&conf, 0, sizeof conf);
  if (!rc) {
    snprintf(dir, sizeof dir, "%s/confirm", o.out);
    snprintf(des, sizeof des, "%s/confirm.design.json", o.out);
    rc = write_design(&o, &st, gopt, 1, des, "calibration: confirmation run at the GP optimum", NULL, e);
    if (!rc) rc = run_cohort(des, dir, o.jobs, e);
    if (!rc) rc = read_round(&st, dir, -1, &conf, e);
    if (!rc) {
      int failed = conf.n != 1;
      double gp_misfit_run = failed ? NAN : conf.misfit[0];
      int ib = bcs_cal_settle(&d, st.np, &conf);
      if (ib == -2) {
        rc = bcs_fail(e, BCS_ENUM, "calibration: the confirmation run did not complete (see %s) and no run did", dir);
      } else if (ib >= 0) {
        if (failed)
          printf("the confirmation run at the GP optimum failed (see %s): the calibrated set is the best "
                 "completed run (round %d, FE misfit %.4g)\n", dir, d.round[ib], d.misfit[ib]);
        else
          printf("the confirmation run at the GP optimum has FE misfit %.4g, more than the best "
                 "completed run's %.4g (round %d): the calibrated set is that run; the GP "
                 "optimum's run is kept in %s\n", gp_misfit_run, d.misfit[ib], d.round[ib], dir);
        memcpy(gopt, d.g[ib], sizeof(double) * st.np);
        bcs_cal_model_misfit(&m, gopt, gp_pred, gp_sd);
        gp_f = bcs_cal_model_misfit(&m, gopt, NULL, NULL);
      }
    }
  }
  static bcs_cal_conv cv;
  memset(&cv, 0, sizeof cv);
  cv.chosen = -1;
  static bcs_cal_stage post_st; /* the targets the posterior weighs the GP against */
  post_st = st;
  if (!rc && o.converged[0])
    rc = converged_check(&o, &st, &m, gopt, &gp_f, gp_pred, gp_sd, &cv, &post_st, e);
  /* parameter samples consistent with the data: DIR/posterior.csv */
  if (!rc) {
    enum { K = 16 };
    double gk[K * BCS_CAL_MAXP], obs[BCS_CAL_MAXT];
    /* stage 1: the histology SDs; stage 2: the published mean curve has no SD: the 3-point
     * target tolerance stands in for it */
    for (int k = 0; k < st.nt; k++) obs[k] = st.id == 1 ? st.t[k].sd : 0.03;
    m.st = &post_st;
    double ess = bcs_cal_posterior(&m, obs, o.candidates * 5, K, o.seed + 11, gk, NULL);
    bcs_sbuf pb = {0};
    bcs_sb_printf(&pb, "# Parameter samples consistent with the calibration data (bcsplan calibrate "
                  "--stage %d): %d Latin-hypercube points of the box weighted by the Gaussian "
                  "likelihood of the targets (SD per target: %s, plus the GP variance), %d drawn by "
                  "systematic resampling; effective sample size %.1f.%s\n", o.stage,
                  o.candidates * 5, st.id == 1 ? "the histology SD" : "0.03 V/V0", K, ess,
                  cv.chosen >= 0 ? " The prediction weighed is the GP of the calibration "
                  "fidelity plus the discretisation error measured at the set by --converged "
                  "(output space mapping; calibration.json \"converged\")." : "");
    for (int j = 0; j < st.np; j++) bcs_sb_printf(&pb, "%s%s", j ? "," : "", st.p[j].name);
    bcs_sb_printf(&pb, "\n");
    for (int i = 0; i < K; i++) {
      double raw[BCS_CAL_MAXP];
      bcs_cal_to_raw(&st, gk + (size_t)i * st.np, raw);
      for (int j = 0; j < st.np; j++) bcs_sb_printf(&pb, "%s%.9g", j ? "," : "", raw[j]);
      bcs_sb_printf(&pb, "\n");
    }
    char path[4400];
    snprintf(path, sizeof path, "%s/posterior.csv", o.out);
    rc = pb.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(path, pb.s, e);
    free(pb.s);
    if (!rc) printf("wrote %s (%d parameter samples; effective sample size %.1f)\n", path, K, ess);
    /* independent draws (another candidate set) for checking a band's coverage */
    if (!rc) {
      enum { KC = 8 };
      double gc[KC * BCS_CAL_MAXP];
      bcs_cal_posterior(&m, obs, o.candidates * 5, KC, o.seed + 1011, gc, NULL);
      m.st = &st;
      bcs_sbuf cb = {0};
      bcs_sb_printf(&cb, "# %d further samples as posterior.csv, from an independent candidate set: for "
                    "checking the coverage of a band built from posterior.csv\n", KC);
      for (int j = 0; j < st.np; j++) bcs_sb_printf(&cb, "%s%s", j ? "," : "", st.p[j].name);
      bcs_sb_printf(&cb, "\n");
      for (int i = 0; i < KC; i++) {
        double raw[BCS_CAL_MAXP];
        bcs_cal_to_raw(&st, gc + (size_t)i * st.np, raw);
        for (int j = 0; j < st.np; j++) bcs_sb_printf(&cb, "%s%.9g", j ? "," : "", raw[j]);
        bcs_sb_printf(&cb, "\n");
      }
      snprintf(path, sizeof path, "%s/posterior_check.csv", o.out);
      rc = cb.oom ? bcs_fail(e, BCS_ENOMEM, "out of memory") : bcs_write_text(path, cb.s, e);
      free(cb.s);
    }
  }
  char prov[16384] = "";
  if (!rc) {
    char path[4400];
    snprintf(path, sizeof path, "%s/calibration.json", o.out);
    rc = bcs_cal_write_report(&o, &st, &d, gopt, gp_f, gp_pred, gp_sd, &conf, &cv, path, prov, sizeof prov, e);
  }
  if (!rc) {
    char path[4400];
    snprintf(path, sizeof path, "%s/%s.json", o.out, o.name);
    rc = bcs_cal_write_set(&o, &st, gopt, prov, path, e);
    if (!rc) printf("wrote %s (use it with --params %s, or copy it into data/params/)\n", path, path);
    if (!rc) rc = bcs_cal_sensitivity(&o, o.rounds + 1, path, e);
    if (!rc) rc = bcs_cal_html(&o, &st, gopt, gp_f, &d, &conf, &cv, e);
    if (!rc) printf("wrote %s/calibration.html\n", o.out);
  }
  bcs_cal_model_free(&m);
  free(g);
  return rc;
}
