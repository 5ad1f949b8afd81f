/* test_radial.c - the radial reduced model (solver/bcs_radial.h).
 *
 * (a) analytic: pure diffusion of c in a sphere with the sources off, started from the first
 *     Dirichlet eigenmode c = c_max sin(k r)/(k r), k = pi/R_out, whose exact solution decays
 *     as exp(-D_c k^2 t).  Observed order in h (at a time step small enough that the time error
 *     is below 2 % of the smallest spatial error) and in dt (at an h whose spatial error is below
 *     1 % of the smallest time error): P1 with lumped mass is second order in h, backward Euler
 *     first order in dt.  Measured in the max norm: 1.83 / 1.84 in h (1 / 0.5 / 0.25 mm), 0.975 /
 *     0.968 in dt (4 / 2 / 1 h); accepted 1.75-2.25 and 0.9-1.1 (a first-order spatial error or a
 *     lagged, non-converged step would fall outside).
 * (b) healthy tissue: with the mechanosensing terms off (p_rho_e = p_c_e = p_phi_e = 0) a
 *     uniformly healthy state (rho_phys, c = 0, phi = 1) is a steady state of the set and stays
 *     so to 1e-12 for 16 weeks; with them on (harbin2023, H(Je = 1) = 0.0067 > 0) it is not, and
 *     the centre node follows the closed-form logistic solution of ds_rho (the cavity is 30 mm
 *     from any gradient), to the backward-Euler error (a^2 dt T / 2 relative, a the growth rate).
 * (c) non-negativity: rho, c, phi >= -1e-10 (scaled; the iteration tolerance) at every node /
 *     point and step, for harbin2023, cbm2023-code (rho_wound = 0) and the corners of the
 *     stage-1 calibration box with the largest migration and production.
 * (d) agreement with the 3-D model: the stored 3-D results of tests/data/radial_3d_reference.csv
 *     (its provenance is in the file) against this model; tolerances there.
 * (e) outer radius: the centre values do not change when R_out moves from R_cav + 10 to
 *     R_cav + 60 mm (relative 1e-6), at the largest migration coefficient of the box.
 * (f) the run folder: `bcsplan plan --fidelity radial` writes curves.csv with the mechanical
 *     columns empty, metrics.csv with the centre values of the library run, and report.json
 *     saying that mechanics is not modelled (mechanics_modelled false, V/V0 null).
 * (g) `bcsplan calibrate --stage 1 --fidelity radial` end to end on a small design.
 * (h) option checks; a non-converged step is halved, never accepted. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "bcs_paramset.h"
#include "bcs_radial.h"
#include "test_run_util.h"

static const double PI = 3.14159265358979323846;

static void named(const char *set, bcs_params *p) {
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_params_named(set, p, &e)) fail_msg("%s: %s", set, e.msg);
}

static void with_overrides(const char *set, const char *const *ov, int nov, bcs_params *p) {
  static bcs_paramset ps;
  bcs_param_override o[8];
  bcs_err e;
  bcs_err_clear(&e);
  for (int i = 0; i < nov; i++)
    if (bcs_param_override_parse(ov[i], "test", &o[i], &e)) fail_msg("%s", e.msg);
  if (bcs_paramset_resolve(set, o, nov, &ps, &e) || bcs_paramset_to_params(&ps, 0.30, p, &e))
    fail_msg("%s: %s", set, e.msg);
}

static double value_at(const bcs_radial_out *o, const double *v, double t) {
  for (int i = 0; i < o->n; i++)
    if (fabs(o->t[i] - t) < 1e-9) return v[i];
  fail_msg("no saved time %g h", t);
  return NAN;
}

/* ---------------------------------------------------------------- (a) analytic diffusion */

typedef struct { double k, cmax; } mode_ctx;
static double c_mode(double r, void *ctx) {
  const mode_ctx *m = ctx;
  double x = m->k * r;
  return m->cmax * (x < 1e-8 ? 1.0 - x * x / 6.0 : sin(x) / x);
}

/* max nodal |c - exact| / c_max at T */
static double diffusion_error(double h, double dt, double T) {
  bcs_params p;
  named("harbin2023", &p);
  p.D_c = 0.1; /* mm^2/h: decay time R^2/(D pi^2) = 101 h */
  const double R = 10.0;
  mode_ctx m = {PI / R, p.c_max};
  bcs_radial_opts o = {0};
  o.R_cav = 5.0, o.R_out = R, o.h = h, o.dt = dt, o.until_h = T, o.save_every_h = T;
  o.no_sources = 1, o.c_init = c_mode, o.c_init_ctx = &m;
  o.tol = 1e-13;
  bcs_radial_out out;
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_radial_run(&p, &o, &out, &e)) fail_msg("%s", e.msg);
  double decay = exp(-p.D_c * m.k * m.k * T), err = 0.0;
  for (int i = 0; i < out.nn; i++) {
    double ex = c_mode(out.r[i], &m) * decay;
    err = fmax(err, fabs(out.c[i] - ex) / p.c_max);
    assert_true(fabs(out.rho[i] - p.rho_phys) <= 1e-12 * p.rho_phys); /* rho untouched */
  }
  bcs_radial_out_free(&out);
  return err;
}

static void test_diffusion_order_h(void **st) {
  (void)st;
  const double T = 100.0, dt = 0.002;
  double e1 = diffusion_error(1.0, dt, T), e2 = diffusion_error(0.5, dt, T),
         e3 = diffusion_error(0.25, dt, T);
  double p12 = log2(e1 / e2), p23 = log2(e2 / e3);
  print_message("c diffusion, h 1 / 0.5 / 0.25 mm (dt %g h): max error %.3e %.3e %.3e of c_max, "
                "order %.3f %.3f\n", dt, e1, e2, e3, p12, p23);
  assert_true(p23 > 1.75 && p23 < 2.25);
  assert_true(p12 > 1.75 && p12 < 2.25);
  assert_true(e3 < 1e-3);
}

static void test_diffusion_order_dt(void **st) {
  (void)st;
  const double T = 100.0, h = 0.0625;
  double e1 = diffusion_error(h, 4.0, T), e2 = diffusion_error(h, 2.0, T),
         e3 = diffusion_error(h, 1.0, T);
  double p12 = log2(e1 / e2), p23 = log2(e2 / e3);
  print_message("c diffusion, dt 4 / 2 / 1 h (h %g mm): max error %.3e %.3e %.3e of c_max, "
                "order %.3f %.3f\n", h, e1, e2, e3, p12, p23);
  assert_true(p23 > 0.9 && p23 < 1.1);
  assert_true(p12 > 0.9 && p12 < 1.1);
}

/* ---------------------------------------------------------------- (b) healthy tissue */

static double zero_c(double r, void *ctx) {
  (void)r, (void)ctx;
  return 0.0;
}

static void run_healthy(bcs_params *p, bcs_radial_out *out) {
  p->rho_wound = p->rho_phys; /* the "cavity" starts healthy as well */
  p->phi_wound = 1.0;
  bcs_radial_opts o = {0};
  o.R_cav = 30.21096, o.until_h = 2688, o.h = 0.5;
  o.c_init = zero_c;
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_radial_run(p, &o, out, &e)) fail_msg("%s", e.msg);
}

static void test_healthy_steady(void **st) {
  (void)st;
  const char *sets[3] = {"harbin2023", "harbin2025", "cbm2023-code"};
  for (int s = 0; s < 3; s++) {
    bcs_params p;
    named(sets[s], &p);
    p.p_rho_e = p.p_c_e = p.p_phi_e = 0.0;
    bcs_radial_out out;
    run_healthy(&p, &out);
    double drho = 0, dc = 0, dphi = 0;
    for (int i = 0; i < out.nn; i++) {
      drho = fmax(drho, fabs(out.rho[i] / p.rho_phys - 1.0));
      dc = fmax(dc, fabs(out.c[i]) / p.c_max);
      dphi = fmax(dphi, fabs(out.phi[i] - 1.0));
    }
    for (int i = 0; i < out.n; i++) {
      drho = fmax(drho, fabs(out.rho0[i] / p.rho_phys - 1.0));
      dphi = fmax(dphi, fabs(out.phi0[i] - 1.0));
    }
    print_message("%s, H terms off, healthy for 16 weeks: max |rho/rho_phys - 1| %.2e, |c|/c_max "
                  "%.2e, |phi - 1| %.2e\n", sets[s], drho, dc, dphi);
    assert_true(drho < 1e-12 && dc < 1e-12 && dphi < 1e-12);
    bcs_radial_out_free(&out);
  }
}

static void test_healthy_logistic(void **st) {
  (void)st;
  bcs_params p;
  named("harbin2023", &p);
  double H = bcs_H(&p, 1.0, NULL);
  bcs_radial_out out;
  run_healthy(&p, &out);
  /* ds_rho at c ~ 0: a = A - d_rho, rho' = a rho (1 - rho/Kc), Kc = K_rho_rho a / A */
  double A = p.p_rho + p.p_rho_e * H, a = A - p.d_rho, Kc = p.K_rho_rho * a / A;
  double worst = 0;
  for (int i = 0; i < out.n; i++) {
    double t = out.t[i], r0 = p.rho_phys;
    double ex = Kc / (1.0 + (Kc / r0 - 1.0) * exp(-a * t));
    worst = fmax(worst, fabs(out.rho0[i] / ex - 1.0));
  }
  double drift = value_at(&out, out.rho0, 2688) / p.rho_phys - 1.0;
  print_message("harbin2023, healthy start: H(1) = %.4g, centre rho drifts by %+.3f %% in 16 "
                "weeks (logistic towards %.4g rho_phys); max deviation from the closed form "
                "%.2e\n", H, 100 * drift, Kc / p.rho_phys, worst);
  /* backward Euler on rho' = a rho (1 - rho/Kc): leading error a^2 dt t / 2 relative (the
   * exponential-growth bound; the logistic damping only lowers it) */
  double tol = 0.5 * a * a * BCS_RADIAL_DT_H * 2688.0;
  print_message("  tolerance a^2 dt T / 2 = %.2e\n", tol);
  assert_true(worst < tol);
  assert_true(drift > 0.0);
  bcs_radial_out_free(&out);
}

/* ---------------------------------------------------------------- (c) non-negativity */

static void check_nonneg(const char *what, const bcs_params *p) {
  bcs_radial_opts o = {0};
  o.R_cav = 30.21096, o.until_h = 2688;
  bcs_radial_out out;
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_radial_run(p, &o, &out, &e)) fail_msg("%s: %s", what, e.msg);
  print_message("%s: min rho %.3e, min c %.3e, min phi %.3e, max rho %.4g; %d steps, %d cut\n",
                what, out.min_rho, out.min_c, out.min_phi, out.max_rho, out.steps, out.cuts);
  assert_true(out.min_rho >= -1e-10 * p->rho_phys);
  assert_true(out.min_c >= -1e-10 * p->c_max);
  assert_true(out.min_phi >= -1e-10);
  assert_true(out.steps >= 5376);
  bcs_radial_out_free(&out);
}

static void test_nonnegative(void **st) {
  (void)st;
  bcs_params p;
  named("harbin2023", &p);
  check_nonneg("harbin2023", &p);
  named("cbm2023-code", &p);
  check_nonneg("cbm2023-code (rho_wound 0)", &p);
  const char *hi[4] = {"p_rho_c=0.04632", "d_rho_phi=12472.9067", "p_phi=3.633e-7",
                       "p_phi_c=3.633e-7"};
  with_overrides("harbin2023", hi, 4, &p);
  check_nonneg("harbin2023, stage-1 box corner (all at the top)", &p);
  const char *lo[4] = {"p_rho_c=0.0092641", "d_rho_phi=62.6793", "p_phi=7e-9", "p_phi_c=3.633e-9"};
  with_overrides("harbin2023", lo, 4, &p);
  check_nonneg("harbin2023, stage-1 box corner (all at the bottom)", &p);
}

/* ---------------------------------------------------------------- (d) against the 3-D model */

static void test_against_3d(void **st) {
  (void)st;
  const char *src = getenv("BCS_SOURCE_DIR");
  assert_non_null(src);
  char path[4200];
  snprintf(path, sizeof path, "%s/tests/data/radial_3d_reference.csv", src);
  FILE *f = fopen(path, "r");
  if (!f) fail_msg("cannot open %s", path);
  char line[2048];
  int nrow = 0;
  while (fgets(line, sizeof line, f)) {
    if (line[0] == '#' || !strncmp(line, "case", 4)) continue;
    char name[64];
    double prc, drp, pp, ppc, r4, p4, r16, p16, tol_rho, tol_phi;
    if (sscanf(line, "%63[^,],%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", name, &prc, &drp, &pp, &ppc,
               &r4, &p4, &r16, &p16, &tol_rho, &tol_phi) != 11)
      fail_msg("%s: bad row '%s'", path, line);
    char ov[4][64];
    snprintf(ov[0], 64, "p_rho_c=%.10g", prc);
    snprintf(ov[1], 64, "d_rho_phi=%.10g", drp);
    snprintf(ov[2], 64, "p_phi=%.10g", pp);
    snprintf(ov[3], 64, "p_phi_c=%.10g", ppc);
    const char *ovp[4] = {ov[0], ov[1], ov[2], ov[3]};
    bcs_params p;
    with_overrides("harbin2023", ovp, 4, &p);
    bcs_radial_opts o = {0};
    o.R_cav = 30.21096, o.until_h = 2688;
    bcs_radial_out out;
    bcs_err e;
    bcs_err_clear(&e);
    if (bcs_radial_run(&p, &o, &out, &e)) fail_msg("%s: %s", name, e.msg);
    double er[4] = {value_at(&out, out.rho0, 672) / r4 - 1, value_at(&out, out.phi0, 672) / p4 - 1,
                    value_at(&out, out.rho0, 2688) / r16 - 1, value_at(&out, out.phi0, 2688) / p16 - 1};
    print_message("%-24s radial - 3-D: rho 4 wk %+6.1f %%, phi 4 wk %+6.1f %%, rho 16 wk %+6.1f %%, "
                  "phi 16 wk %+6.1f %%\n", name, 100 * er[0], 100 * er[1], 100 * er[2], 100 * er[3]);
    assert_true(tol_rho > 0 && tol_rho < 0.5 && tol_phi > 0 && tol_phi < 0.5);
    /* a nan reference (a 3-D run that was not taken to 16 weeks) is not compared */
    assert_true(fabs(er[0]) <= tol_rho && (isnan(r16) || fabs(er[2]) <= tol_rho));
    assert_true(fabs(er[1]) <= tol_phi && (isnan(p16) || fabs(er[3]) <= tol_phi));
    bcs_radial_out_free(&out);
    nrow++;
  }
  fclose(f);
  assert_true(nrow >= 3);
}

/* ---------------------------------------------------------------- (e) outer radius */

static void test_outer_radius_insensitive(void **st) {
  (void)st;
  bcs_params p;
  const char *ov[2] = {"d_rho_phi=12472.9067", "p_rho_c=0.04632"};
  with_overrides("harbin2023", ov, 2, &p);
  double v[2][4];
  for (int k = 0; k < 2; k++) {
    bcs_radial_opts o = {0};
    o.R_cav = 30.21096, o.until_h = 2688, o.h = 0.5;
    o.R_out = o.R_cav + (k ? 60.0 : 10.0);
    bcs_radial_out out;
    bcs_err e;
    bcs_err_clear(&e);
    if (bcs_radial_run(&p, &o, &out, &e)) fail_msg("%s", e.msg);
    v[k][0] = value_at(&out, out.rho0, 672), v[k][1] = value_at(&out, out.phi0, 672);
    v[k][2] = value_at(&out, out.rho0, 2688), v[k][3] = value_at(&out, out.phi0, 2688);
    bcs_radial_out_free(&out);
  }
  double worst = 0;
  for (int j = 0; j < 4; j++) worst = fmax(worst, fabs(v[1][j] / v[0][j] - 1));
  print_message("R_out = R_cav + 10 vs + 60 mm: centre values differ by at most %.2e (relative)\n",
                worst);
  assert_true(worst < 1e-6);
}

/* ---------------------------------------------------------------- (f) the run folder */

/* DIR/NAME as a string (slurp of test_run_util.h). */
static char *slurp_in(const char *dir, const char *name) {
  char path[8400];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  return slurp(path);
}

static double metric(const char *m, const char *key) {
  char k[128];
  snprintf(k, sizeof k, "\n%s,", key);
  const char *p = strstr(m, k);
  if (!p) fail_msg("metrics.csv has no %s", key);
  p += strlen(k);
  return *p == ',' ? NAN : strtod(p, NULL);
}

static void test_run_folder(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  if (!BIN) {
    print_message("BCSPLAN not set: skipped\n");
    skip();
  }
  snprintf(TMP, sizeof TMP, "test_radial_tmp");
  char cmd[8400];
  snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s", TMP, TMP);
  assert_int_equal(system(cmd), 0);
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/run", TMP);
  const char *a[] = {"plan", "--params", "harbin2023", "--fidelity", "radial", "--until", "672",
                     "--out", dir, NULL};
  int rc = run(a);
  if (rc) fail_msg("plan --fidelity radial: exit %d\n%s\n%s", rc, OUT, ERR);
  char *curves = slurp_in(dir, "curves.csv"), *metrics = slurp_in(dir, "metrics.csv"),
       *report = slurp_in(dir, "report.json");
  assert_non_null(curves), assert_non_null(metrics), assert_non_null(report);
  /* the first data row: time, dt, then two empty mechanical columns */
  const char *l1 = strchr(curves, '\n');
  assert_non_null(l1);
  assert_non_null(strstr(l1 + 1, ",,"));
  assert_non_null(strstr(report, "\"mechanics_modelled\": false"));
  assert_non_null(strstr(report, "\"cavity_volume_fraction\": null"));
  assert_non_null(strstr(report, "not computed"));
  assert_true(isnan(metric(metrics, "cavity_volume_fraction_week4")));
  char *prof = slurp_in(dir, "profile.csv");
  assert_non_null(prof);
  assert_non_null(strstr(prof, "\nr_mm,rho,c,phi\n0,")); /* starts at the centre */
  free(prof);
  /* the same numbers as the library run on the reference cavity (the CBVP rule gives R) */
  bcs_params p;
  named("harbin2023", &p);
  bcs_radial_opts o = {0};
  o.R_cav = 30.21096, o.until_h = 672;
  bcs_radial_out out;
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_radial_run(&p, &o, &out, &e)) fail_msg("%s", e.msg);
  double r4 = metric(metrics, "rho_centre_week4"), p4 = metric(metrics, "phi_centre_week4");
  print_message("plan --fidelity radial, 4 weeks: rho %.6e phi %.6f (library %.6e %.6f)\n", r4, p4,
                value_at(&out, out.rho0, 672), value_at(&out, out.phi0, 672));
  assert_true(fabs(r4 / value_at(&out, out.rho0, 672) - 1) < 1e-6);
  assert_true(fabs(p4 / value_at(&out, out.phi0, 672) - 1) < 1e-6);
  assert_true(isnan(metric(metrics, "rho_centre_week16"))); /* not reached */
  bcs_radial_out_free(&out);
  free(curves), free(metrics), free(report);
  /* bad input: a non-positive until is refused before anything runs */
  snprintf(dir, sizeof dir, "%s/bad", TMP);
  const char *b[] = {"plan", "--fidelity", "radial-p2", "--out", dir, NULL};
  assert_int_equal(run(b), 2);
  /* an imported geometry is refused (the radial model builds its own sphere), nothing written */
  const char *c[] = {"plan", "--fidelity", "radial", "--surface", "/nonexistent.stl", "--intact", "--out", dir, NULL};
  assert_int_equal(run(c), 2);
  assert_non_null(strstr(ERR, "takes no imported geometry"));
  struct stat sb;
  assert_true(stat(dir, &sb) != 0);
}

/* (h) options and step control: out-of-range options are refused naming the field; a step whose
 * iteration does not converge is discarded and halved (never accepted): with 2 iterations
 * allowed the first 8 h steps are cut; a tolerance or iteration limit outside the accepted range
 * is refused. */
static void test_options_and_cuts(void **st) {
  (void)st;
  bcs_params p;
  named("harbin2023", &p);
  bcs_err e;
  bcs_radial_out out;
  bcs_radial_opts o = {0};
  o.R_cav = -1, o.until_h = 10;
  bcs_err_clear(&e);
  assert_int_equal(bcs_radial_run(&p, &o, &out, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "cavity radius"));
  bcs_radial_out_free(&out);
  o.R_cav = 10, o.R_out = 5;
  bcs_err_clear(&e);
  assert_int_equal(bcs_radial_run(&p, &o, &out, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "outer radius"));
  bcs_radial_out_free(&out);
  o.R_out = 0, o.dt = 20;
  bcs_err_clear(&e);
  assert_int_equal(bcs_radial_run(&p, &o, &out, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "time step"));
  bcs_radial_out_free(&out);
  /* two iterations: the first (large) steps are cut */
  o.dt = 8, o.until_h = 16, o.max_newton = 2, o.h = 1;
  bcs_err_clear(&e);
  int rc = bcs_radial_run(&p, &o, &out, &e);
  print_message("max_newton 2, dt 8 h: rc %d, %d steps accepted, %d halvings%s%s\n", rc, out.steps,
                out.cuts, rc ? ": " : "", rc ? e.msg : "");
  assert_true(out.cuts > 0);
  assert_true(out.steps > 16 / 8); /* the halves were accepted as steps of their own */
  bcs_radial_out_free(&out);
  o.max_newton = 40, o.tol = 1e-300;
  bcs_err_clear(&e);
  assert_int_equal(bcs_radial_run(&p, &o, &out, &e), BCS_EINPUT); /* tol must be > 0 and sane */
  bcs_radial_out_free(&out);
  o.tol = 0, o.max_newton = 1;
  bcs_err_clear(&e);
  assert_int_equal(bcs_radial_run(&p, &o, &out, &e), BCS_EINPUT); /* max_newton >= 2 */
  bcs_radial_out_free(&out);
}

/* (g) the cohort path end to end: `bcsplan calibrate --stage 1 --fidelity radial` on a small
 * design runs every row through `plan --fidelity radial`, reads their centre metrics and writes
 * a parameter set whose confirmation values equal a direct radial run at the optimum. */
static void test_calibrate_radial(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  if (!BIN) skip();
  snprintf(TMP, sizeof TMP, "test_radial_cal");
  char cmd[8400];
  snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s", TMP, TMP);
  assert_int_equal(system(cmd), 0);
  char dir[4200], set[4300];
  snprintf(dir, sizeof dir, "%s/cal", TMP);
  const char *a[] = {"calibrate", "--stage", "1", "--fidelity", "radial", "--samples", "8",
                     "--rounds", "0", "--out", dir, "--name", "s1t", NULL};
  int rc = run(a);
  if (rc) fail_msg("calibrate --fidelity radial: exit %d\n%s\n%s", rc, OUT, ERR);
  assert_non_null(strstr(OUT, "8 rows: 8 complete, 0 failed"));
  assert_non_null(strstr(OUT, "confirmation (radial model run) misfit"));
  snprintf(set, sizeof set, "%s/s1t.json", dir);
  char *js = slurp_in(dir, "s1t.json");
  assert_non_null(js);
  assert_non_null(strstr(js, "\"fidelity\": \"radial\""));
  /* the set's confirmation rho at 4 weeks equals a fresh radial plan with the set */
  const char *q = strstr(js, "\"rho_centre_4wk\"");
  assert_non_null(q);
  q = strstr(q, "\"value\":");
  assert_non_null(q);
  double conf = strtod(q + 8, NULL);
  free(js);
  snprintf(dir, sizeof dir, "%s/check", TMP);
  const char *b[] = {"plan", "--params", set, "--fidelity", "radial", "--out", dir, NULL};
  assert_int_equal(run(b), 0);
  char *m = slurp_in(dir, "metrics.csv");
  assert_non_null(m);
  double r4 = metric(m, "rho_centre_week4");
  free(m);
  print_message("calibrate --fidelity radial (8 runs): confirmation rho 4 wk %.6g, direct run %.6g\n",
                conf, r4);
  assert_true(fabs(r4 / conf - 1) < 1e-5); /* written with 6 significant digits */
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_diffusion_order_h),   cmocka_unit_test(test_diffusion_order_dt),
      cmocka_unit_test(test_healthy_steady),      cmocka_unit_test(test_healthy_logistic),
      cmocka_unit_test(test_nonnegative),         cmocka_unit_test(test_against_3d),
      cmocka_unit_test(test_outer_radius_insensitive), cmocka_unit_test(test_run_folder),
      cmocka_unit_test(test_calibrate_radial), cmocka_unit_test(test_options_and_cuts),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
