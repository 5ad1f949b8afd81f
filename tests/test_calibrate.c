/* test_calibrate.c - the calibration machinery without FE runs: stages read from the data
 * folder (targets, published ranges, log / ratio coordinates), the misfit, the GP-side
 * optimiser and expected improvement on synthetic outputs with a known optimum, and the
 * calibrated parameter-set file (loads; extends; keeps a base file's values). */
#include <json-c/json.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "bcs_calibrate.h"
#include "bcs_cohort.h"
#include "bcs_paramset.h"
#include "bcs_strbuf.h"

static void test_stages(void **st) {
  (void)st;
  bcs_cal_stage s1, s2;
  bcs_err e;
  assert_int_equal(bcs_cal_stage_init(1, &s1, &e), 0);
  assert_int_equal(bcs_cal_stage_init(2, &s2, &e), 0);
  assert_int_equal(bcs_cal_stage_init(3, &s2, &e), BCS_EINPUT);
  assert_int_equal(bcs_cal_stage_init(2, &s2, &e), 0);
  /* stage 1: rho, phi at 4 and 16 weeks (week 1 has SD 0: not a likelihood) */
  assert_int_equal(s1.nt, 4);
  assert_string_equal(s1.t[0].metric, "rho_centre_4wk");
  assert_true(fabs(s1.t[0].mean - 377504) < 1e-9 && fabs(s1.t[0].sd - 94279) < 1e-9);
  assert_string_equal(s1.t[3].metric, "phi_centre_16wk");
  assert_true(fabs(s1.t[3].mean - 2.33) < 1e-12 && fabs(s1.t[3].sd - 0.35) < 1e-12);
  assert_true(s1.until_h == 2688);
  /* stage 2: V/V0 at 168, 384, 672 h */
  assert_int_equal(s2.nt, 3);
  assert_string_equal(s2.t[1].metric, "vv0_384h");
  assert_true(fabs(s2.t[1].mean - 0.2090) < 1e-12);
  assert_true(s2.until_h == 672);
  /* coordinates: ranges wider than 20:1 in log10; t_rho_c as a ratio of t_rho */
  assert_string_equal(s1.p[1].name, "d_rho_phi");
  assert_true(s1.p[1].log && !s1.p[0].log && s1.p[2].log && s1.p[3].log);
  assert_true(!s2.p[0].log && s2.p[1].ratio_of == 0 && !s2.p[2].log && s2.p[3].log);
  assert_true(fabs(s2.p[1].lo - 1) < 1e-12 && fabs(s2.p[1].hi - 5) < 1e-12);
  assert_true(fabs(s1.p[1].lo - log10(62.6793)) < 1e-12);
  /* raw <-> GP coordinates */
  double g[4] = {2e-7, 3.0, 0.2, log10(0.05)}, raw[4], back[4];
  bcs_cal_to_raw(&s2, g, raw);
  assert_true(fabs(raw[1] - 6e-7) < 1e-20 && fabs(raw[3] - 0.05) < 1e-15);
  assert_int_equal(bcs_cal_from_raw(&s2, raw, back), 0);
  for (int j = 0; j < 4; j++) assert_true(fabs(back[j] - g[j]) < 1e-12 * fmax(1, fabs(g[j])));
  /* misfit: RMS of (pred - mean) / sd; stage 2 sd = 1 (V/V0 units) */
  double p[3] = {0.6649 + 0.03, 0.2090, 0.3143 - 0.04};
  assert_true(fabs(bcs_cal_misfit(&s2, p) - sqrt((0.03 * 0.03 + 0.04 * 0.04) / 3)) < 1e-12);
}

/* Synthetic outputs y_k = target_k + c_k |u - u*|^2 (u: the unit-box coordinates): the misfit
 * is c |u - u*|^2 with its only zero at u*.  The GPs fitted to 40 runs must put the optimum
 * within 3 % of each range of u*, the expected improvement is >= 0, and it is larger near u*
 * than at the corner far from it. */
static void test_search(void **st) {
  (void)st;
  static bcs_cal_stage s;
  static bcs_cal_data d;
  bcs_err e;
  assert_int_equal(bcs_cal_stage_init(2, &s, &e), 0);
  double ustar[4] = {0.3, 0.6, 0.45, 0.7}, c[3] = {0.5, -0.3, 0.4};
  double u[40 * 4];
  assert_int_equal(bcs_lhs(40, 4, 5, 20, u, NULL, &e), 0);
  d.n = 40;
  for (int i = 0; i < 40; i++) {
    double r2 = 0;
    for (int j = 0; j < 4; j++) {
      r2 += (u[i * 4 + j] - ustar[j]) * (u[i * 4 + j] - ustar[j]);
      d.g[i][j] = s.p[j].lo + u[i * 4 + j] * (s.p[j].hi - s.p[j].lo);
    }
    for (int k = 0; k < 3; k++) d.y[i][k] = s.t[k].mean + c[k] * r2;
    d.misfit[i] = bcs_cal_misfit(&s, d.y[i]);
  }
  bcs_cal_model m;
  assert_int_equal(bcs_cal_model_fit(&s, &d, 1, &m, &e), 0);
  double gb[4];
  double f = bcs_cal_model_minimise(&m, 5000, 3, gb);
  print_message("GP optimum misfit %.3g at u =", f);
  for (int j = 0; j < 4; j++) {
    double ub = (gb[j] - s.p[j].lo) / (s.p[j].hi - s.p[j].lo);
    print_message(" %.3f", ub);
    assert_true(fabs(ub - ustar[j]) < 0.03);
  }
  print_message("\n");
  assert_true(f < 0.005);
  /* discretisation correction (output space mapping): a "converged" model that differs from
   * the cheap one by a constant delta = -0.04 c has its optimum on the sphere r^2 = 0.04; one
   * correction step from the cheap optimum must land there */
  {
    double r2 = 0, pred[3], yc[3], yc2[3];
    for (int j = 0; j < 4; j++) {
      double ub = (gb[j] - s.p[j].lo) / (s.p[j].hi - s.p[j].lo);
      r2 += (ub - ustar[j]) * (ub - ustar[j]);
    }
    for (int k = 0; k < 3; k++) yc[k] = s.t[k].mean + c[k] * (r2 - 0.04);
    bcs_cal_model_misfit(&m, gb, pred, NULL);
    static bcs_cal_stage sh;
    bcs_cal_shift_targets(&s, yc, pred, &sh);
    for (int k = 0; k < 3; k++)
      assert_true(fabs(sh.t[k].mean - (s.t[k].mean - (yc[k] - pred[k]))) < 1e-15);
    double g2[4], r2b = 0;
    m.st = &sh;
    bcs_cal_model_minimise(&m, 5000, 4, g2);
    m.st = &s;
    for (int j = 0; j < 4; j++) {
      double ub = (g2[j] - s.p[j].lo) / (s.p[j].hi - s.p[j].lo);
      r2b += (ub - ustar[j]) * (ub - ustar[j]);
    }
    for (int k = 0; k < 3; k++) yc2[k] = s.t[k].mean + c[k] * (r2b - 0.04);
    double m1 = bcs_cal_misfit(&s, yc), m2 = bcs_cal_misfit(&s, yc2);
    print_message("converged-model misfit %.3g at the cheap optimum, %.3g after one correction "
                  "(r^2 %.4f, want 0.04)\n", m1, m2, r2b);
    /* the correction is as good as the GP: its misfit at its own optimum is allowed 0.005
     * above; a correction that did nothing would leave m2 = m1 */
    assert_true(m1 > 0.015);
    assert_true(m2 < 0.005 && m2 < m1 / 4);
  }
  double best = INFINITY;
  for (int i = 0; i < d.n; i++) best = fmin(best, d.misfit[i]);
  double z[64 * 3];
  for (int i = 0; i < 64 * 3; i++) z[i] = sin(12.9898 * (i + 1)) * 1.7; /* fixed draws */
  double far[4];
  for (int j = 0; j < 4; j++) far[j] = s.p[j].lo + 0.02 * (s.p[j].hi - s.p[j].lo) * (ustar[j] > 0.5 ? 1 : 49);
  double ei_opt = bcs_cal_model_ei(&m, gb, best, z, 64), ei_far = bcs_cal_model_ei(&m, far, best, z, 64);
  print_message("EI at the optimum %.3g, far corner %.3g (best run %.3g)\n", ei_opt, ei_far, best);
  assert_true(ei_opt >= 0 && ei_far >= 0);
  assert_true(ei_opt > ei_far);
  bcs_cal_model_free(&m);
}

/* Constrained search: the unconstrained optimum (u0 = 0.8) lies where runs fail (u0 > 0.6);
 * the constrained optimum must stay where runs complete (P >= 1/2, u0 <= 0.65) and the
 * expected improvement deep in the failing region must be ~0. */
static void test_feasibility(void **st) {
  (void)st;
  static bcs_cal_stage s;
  static bcs_cal_data d;
  bcs_err e;
  assert_int_equal(bcs_cal_stage_init(2, &s, &e), 0);
  double ustar[4] = {0.8, 0.5, 0.5, 0.5}, u[60 * 4];
  assert_int_equal(bcs_lhs(60, 4, 13, 20, u, NULL, &e), 0);
  d.n = d.nf = 0;
  for (int i = 0; i < 60; i++) {
    double g[4], r2 = 0;
    for (int j = 0; j < 4; j++) {
      g[j] = s.p[j].lo + u[i * 4 + j] * (s.p[j].hi - s.p[j].lo);
      r2 += (u[i * 4 + j] - ustar[j]) * (u[i * 4 + j] - ustar[j]);
    }
    if (u[i * 4] > 0.6) {
      memcpy(d.gf[d.nf++], g, sizeof g);
      continue;
    }
    memcpy(d.g[d.n], g, sizeof g);
    for (int k = 0; k < 3; k++) d.y[d.n][k] = s.t[k].mean + 0.3 * r2;
    d.misfit[d.n] = bcs_cal_misfit(&s, d.y[d.n]);
    d.n++;
  }
  bcs_cal_model m;
  assert_int_equal(bcs_cal_model_fit(&s, &d, 1, &m, &e), 0);
  assert_true(m.have_feas);
  double gb[4];
  bcs_cal_model_minimise(&m, 5000, 3, gb);
  double u0 = (gb[0] - s.p[0].lo) / (s.p[0].hi - s.p[0].lo), pf = bcs_cal_model_pfeas(&m, gb);
  print_message("constrained optimum u0 = %.3f, P(feasible) = %.2f\n", u0, pf);
  assert_true(pf >= 0.5 && u0 <= 0.65 && u0 >= 0.45);
  double deep[4];
  for (int j = 0; j < 4; j++) deep[j] = s.p[j].lo + (j ? 0.5 : 0.95) * (s.p[j].hi - s.p[j].lo);
  double z[64 * 3];
  for (int i = 0; i < 64 * 3; i++) z[i] = sin(12.9898 * (i + 1)) * 1.7;
  double best = INFINITY;
  for (int i = 0; i < d.n; i++) best = fmin(best, d.misfit[i]);
  print_message("P(feasible) deep in the failing region %.3f, EI there %.3g\n", bcs_cal_model_pfeas(&m, deep),
                bcs_cal_model_ei(&m, deep, best, z, 64));
  assert_true(bcs_cal_model_pfeas(&m, deep) < 0.1);
  bcs_cal_model_free(&m);
}

static void test_write_set(void **st) {
  (void)st;
  char dir[256], path[512], path2[512];
  snprintf(dir, sizeof dir, "/tmp/bcs_test_calibrate_%d", (int)getpid());
  mkdir(dir, 0755);
  snprintf(path, sizeof path, "%s/cal-s1.json", dir);
  snprintf(path2, sizeof path2, "%s/cal-s2.json", dir);
  static bcs_cal_stage s1, s2;
  bcs_err e;
  assert_int_equal(bcs_cal_stage_init(1, &s1, &e), 0);
  assert_int_equal(bcs_cal_stage_init(2, &s2, &e), 0);
  bcs_cal_opts o;
  memset(&o, 0, sizeof o);
  o.stage = 1;
  snprintf(o.base, sizeof o.base, "harbin2023");
  snprintf(o.name, sizeof o.name, "cal-s1");
  snprintf(o.fidelity, sizeof o.fidelity, "quick");
  double g1[4] = {0.02, log10(800.0), log10(2e-8), log10(9e-8)};
  int rc = bcs_cal_write_set(&o, &s1, g1, "{\"runs\": 3}", path, &e);
  if (rc) fail_msg("%s", e.msg);
  static bcs_paramset ps;
  assert_int_equal(bcs_paramset_resolve(path, NULL, 0, &ps, &e), 0);
  assert_true(fabs(bcs_paramset_get(&ps, "p_rho_c") - 0.02) < 1e-15);
  assert_true(fabs(bcs_paramset_get(&ps, "d_rho_phi") - 800.0) < 1e-9);
  assert_true(fabs(bcs_paramset_get(&ps, "t_rho") - 2.33548e-7) < 1e-18); /* from harbin2023 */
  /* stage 2 on the stage-1 file: keeps stage 1's values, adds its own, t_rho_c as a ratio */
  o.stage = 2;
  snprintf(o.base, sizeof o.base, "%s", path);
  snprintf(o.name, sizeof o.name, "cal-s2");
  double g2[4] = {3e-7, 2.5, 0.3, log10(0.02)};
  rc = bcs_cal_write_set(&o, &s2, g2, "{\"runs\": 4}", path2, &e);
  if (rc) fail_msg("%s", e.msg);
  assert_int_equal(bcs_paramset_resolve(path2, NULL, 0, &ps, &e), 0);
  assert_true(fabs(bcs_paramset_get(&ps, "d_rho_phi") - 800.0) < 1e-9);
  assert_true(fabs(bcs_paramset_get(&ps, "t_rho") - 3e-7) < 1e-18);
  assert_true(fabs(bcs_paramset_get(&ps, "t_rho_c") - 7.5e-7) < 1e-18);
  assert_true(fabs(bcs_paramset_get(&ps, "tau_lp") - 0.02) < 1e-15);
  json_object *o2 = json_object_from_file(path2), *prov, *s1p;
  assert_true(json_object_object_get_ex(o2, "provenance", &prov));
  assert_true(json_object_object_get_ex(prov, "stage1", &s1p));
  assert_true(json_object_object_get_ex(prov, "stage2", &s1p));
  json_object_put(o2);
  char cmd[600];
  snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
  assert_int_equal(system(cmd), 0);
}

/* Sensitivity wiring on a synthetic round0 cohort over the stage-2 parameters: V/V0 at 4 weeks
 * depends on K_t and t_rho, the dent depth on K_t alone (S_K_t = 1, the others 0). */
static void test_sensitivity(void **st) {
  (void)st;
  char dir[256], rd[512], path[700];
  snprintf(dir, sizeof dir, "/tmp/bcs_test_calsens_%d", (int)getpid());
  snprintf(rd, sizeof rd, "%s/round0", dir);
  mkdir(dir, 0755), mkdir(rd, 0755);
  snprintf(path, sizeof path, "%s/rows", rd);
  mkdir(path, 0755);
  double u[24 * 4];
  bcs_err e;
  assert_int_equal(bcs_lhs(24, 4, 9, 10, u, NULL, &e), 0);
  FILE *fd, *fc;
  snprintf(path, sizeof path, "%s/design.json", rd);
  fd = fopen(path, "w");
  snprintf(path, sizeof path, "%s/cohort.csv", rd);
  fc = fopen(path, "w");
  fprintf(fd, "{\"kind\": \"table\", \"fixed\": {\"until\": 672}, \"rows\": [");
  fprintf(fc, "row,folder,t_rho,t_rho_c,K_t,tau_lp,status,t_end_h,vv0_672h,dent_depth_mm\n");
  for (int i = 0; i < 24; i++) {
    double tr = 1.5e-7 + 2.5e-7 * u[4 * i], rc = tr * (1 + 4 * u[4 * i + 1]), kt = 0.1 + 0.4 * u[4 * i + 2],
           tl = 0.005 + 0.2 * u[4 * i + 3];
    double v = 0.5 - 0.4 * kt - 2e5 * tr * 0.2, dent = 4 + 10 * kt * kt;
    fprintf(fd, "%s{\"t_rho\": %.9g, \"t_rho_c\": %.9g, \"K_t\": %.9g, \"tau_lp\": %.9g}", i ? ", " : "", tr, rc, kt, tl);
    fprintf(fc, "%d,rows/%04d,%.9g,%.9g,%.9g,%.9g,complete,672,%.10g,%.10g\n", i, i, tr, rc, kt, tl, v, dent);
    snprintf(path, sizeof path, "%s/rows/%04d", rd, i);
    mkdir(path, 0755);
    snprintf(path, sizeof path, "%s/rows/%04d/curves.csv", rd, i);
    FILE *f = fopen(path, "w");
    fprintf(f, "time_h,cavity_volume_fraction\n");
    for (int t = 0; t <= 672; t += 24) fprintf(f, "%d,%.10g\n", t, 1 - (1 - v) * t / 672.0);
    fclose(f);
  }
  fprintf(fd, "]}\n");
  fclose(fd), fclose(fc);
  bcs_cal_opts o;
  memset(&o, 0, sizeof o);
  o.stage = 2, o.seed = 1;
  snprintf(o.out, sizeof o.out, "%s", dir);
  int rc = bcs_cal_sensitivity(&o, 1, "harbin2023", &e);
  if (rc) fail_msg("%s", e.msg);
  const char *files[] = {"surrogate.json", "sobol_vv0_672h.png", "sobol_dent_depth_mm.png", "maps_vv0_672h.png"};
  for (int k = 0; k < 4; k++) {
    snprintf(path, sizeof path, "%s/%s", dir, files[k]);
    assert_int_equal(access(path, F_OK), 0);
  }
  snprintf(path, sizeof path, "%s/sobol_dent_depth_mm.json", dir);
  json_object *j = json_object_from_file(path), *ind;
  assert_non_null(j);
  assert_true(json_object_object_get_ex(j, "indices", &ind));
  for (int q = 0; q < 4; q++) {
    json_object *iq = json_object_array_get_idx(ind, q), *S, *nm;
    assert_true(json_object_object_get_ex(iq, "S", &S) && json_object_object_get_ex(iq, "input", &nm));
    double want = !strcmp(json_object_get_string(nm), "K_t") ? 1.0 : 0.0;
    print_message("dent depth Sobol S(%s) = %.3f (want %.0f)\n", json_object_get_string(nm), json_object_get_double(S), want);
    assert_true(fabs(json_object_get_double(S) - want) < 0.05);
  }
  json_object_put(j);
  char cmd[400];
  snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
  assert_int_equal(system(cmd), 0);
}

/* The calibrated set after the confirmation run: the GP optimum's run when it fits best; an
 * earlier run when that fits strictly better or when the confirmation failed. */
static void test_settle(void **st) {
  (void)st;
  static bcs_cal_data d, conf;
  memset(&d, 0, sizeof d);
  d.n = 3;
  double mis[3] = {0.05, 0.0163, 0.03};
  for (int i = 0; i < 3; i++) {
    d.misfit[i] = mis[i], d.round[i] = i;
    for (int j = 0; j < 4; j++) d.g[i][j] = 10 * i + j;
    for (int k = 0; k < 3; k++) d.y[i][k] = 0.1 * i + k;
  }
  /* the confirmation fits better: kept */
  memset(&conf, 0, sizeof conf);
  conf.n = 1, conf.misfit[0] = 0.01, conf.g[0][0] = -1, conf.round[0] = -1;
  assert_int_equal(bcs_cal_settle(&d, 4, &conf), -1);
  assert_true(conf.g[0][0] == -1 && conf.misfit[0] == 0.01 && !conf.gp_run);
  /* equal misfit: kept (the GP optimum is not replaced by a tie) */
  conf.misfit[0] = 0.0163;
  assert_int_equal(bcs_cal_settle(&d, 4, &conf), -1);
  /* fits worse (the stage-2 case: 0.033 against a 0.0163 run): the best run, the GP run kept */
  conf.misfit[0] = 0.033, conf.y[0][1] = 0.26;
  assert_int_equal(bcs_cal_settle(&d, 4, &conf), 1);
  assert_true(conf.n == 1 && conf.gp_run == 1 && conf.round[0] == 1);
  assert_true(conf.misfit[0] == 0.0163 && conf.g[0][2] == 12 && conf.y[0][1] == 1.1);
  assert_true(conf.misfit[1] == 0.033 && conf.g[1][0] == -1 && conf.y[1][1] == 0.26);
  /* the confirmation failed: the best run, no GP run to keep */
  memset(&conf, 0, sizeof conf);
  assert_int_equal(bcs_cal_settle(&d, 4, &conf), 1);
  assert_true(conf.n == 1 && !conf.gp_run && conf.misfit[0] == 0.0163);
  /* failed and nothing completed */
  memset(&conf, 0, sizeof conf);
  d.n = 0;
  assert_int_equal(bcs_cal_settle(&d, 4, &conf), -2);
}

/* calibration.json and the set's provenance after a converged check that moved the point: the
 * set's misfit and targets_met are the converged run's, and the calibration-fidelity
 * confirmation is labelled as the point before the correction. */
static void test_report_converged(void **st) {
  (void)st;
  static bcs_cal_stage s;
  static bcs_cal_data d, conf;
  static bcs_cal_conv cv;
  bcs_err e;
  assert_int_equal(bcs_cal_stage_init(2, &s, &e), 0);
  memset(&d, 0, sizeof d), memset(&conf, 0, sizeof conf), memset(&cv, 0, sizeof cv);
  double g0[4], g1[4];
  for (int j = 0; j < 4; j++) {
    g0[j] = s.p[j].lo + 0.4 * (s.p[j].hi - s.p[j].lo);
    g1[j] = s.p[j].lo + 0.5 * (s.p[j].hi - s.p[j].lo);
  }
  d.n = 1;
  memcpy(d.g[0], g0, sizeof g0);
  for (int k = 0; k < 3; k++) d.y[0][k] = s.t[k].mean + 0.01; /* met at the cheap level */
  d.misfit[0] = bcs_cal_misfit(&s, d.y[0]);
  conf = d;
  cv.n = 2, cv.chosen = 1;
  memcpy(cv.g[0], g0, sizeof g0), memcpy(cv.g[1], g1, sizeof g1);
  cv.done[0] = cv.done[1] = 1;
  for (int k = 0; k < 3; k++) {
    cv.y[0][k] = s.t[k].mean + 0.08;
    cv.y[1][k] = s.t[k].mean + (k == 2 ? -0.045 : 0.01); /* 4.5 points off at 4 weeks */
  }
  cv.misfit[0] = bcs_cal_misfit(&s, cv.y[0]), cv.misfit[1] = bcs_cal_misfit(&s, cv.y[1]);
  bcs_cal_opts o;
  memset(&o, 0, sizeof o);
  o.stage = 2, o.samples = 16, o.seed = 1;
  snprintf(o.base, sizeof o.base, "harbin2023");
  snprintf(o.fidelity, sizeof o.fidelity, "quick-p2");
  snprintf(o.converged, sizeof o.converged, "standard-p2");
  snprintf(o.out, sizeof o.out, "/tmp/bcs_test_calrep_%d", (int)getpid());
  mkdir(o.out, 0755);
  char path[4400], prov[16384];
  snprintf(path, sizeof path, "%s/calibration.json", o.out);
  double pred[3] = {0}, sd[3] = {0};
  assert_int_equal(bcs_cal_write_report(&o, &s, &d, g1, 0.01, pred, sd, &conf, &cv, path, prov,
                                        sizeof prov, &e), 0);
  json_object *p = json_tokener_parse(prov), *v;
  assert_non_null(p);
  assert_true(json_object_object_get_ex(p, "targets_met", &v));
  assert_false(json_object_get_boolean(v));
  assert_true(json_object_object_get_ex(p, "targets_met_at", &v));
  assert_string_equal(json_object_get_string(v), "standard-p2");
  assert_true(json_object_object_get_ex(p, "fe_misfit", &v));
  assert_true(fabs(json_object_get_double(v) - cv.misfit[1]) < 1e-6);
  assert_true(json_object_object_get_ex(p, "confirmation_before_correction", &v));
  assert_false(json_object_object_get_ex(p, "confirmation", &v));
  json_object_put(p);
  json_object *r = json_object_from_file(path), *c;
  assert_non_null(r);
  assert_true(json_object_object_get_ex(r, "converged", &c));
  assert_true(json_object_object_get_ex(c, "set_is_run", &v));
  assert_int_equal(json_object_get_int(v), 1);
  assert_true(json_object_object_get_ex(c, "all_met", &v));
  assert_false(json_object_get_boolean(v));
  json_object_put(r);
  char cmd[4500];
  snprintf(cmd, sizeof cmd, "rm -rf %s", o.out);
  assert_int_equal(system(cmd), 0);
}

/* Every calibrated set shipped in the data folder (a file with "provenance") resolves, and its
 * calibrated values lie in the published ranges (t_rho_c as a ratio). */
static void test_shipped_sets(void **st) {
  (void)st;
  char cmd[600];
  snprintf(cmd, sizeof cmd, "grep -l '\"provenance\"' %s/params/*.json 2>/dev/null", bcs_data_dir());
  FILE *p = popen(cmd, "r");
  assert_non_null(p);
  char line[1024];
  int n = 0;
  while (fgets(line, sizeof line, p)) {
    line[strcspn(line, "\n")] = 0;
    static bcs_paramset ps;
    bcs_err e;
    int rc = bcs_paramset_resolve(line, NULL, 0, &ps, &e);
    if (rc) fail_msg("%s: %s", line, e.msg);
    for (int stg = 1; stg <= 2; stg++) {
      static bcs_cal_stage s;
      assert_int_equal(bcs_cal_stage_init(stg, &s, &e), 0);
      for (int j = 0; j < s.np; j++) {
        double v = bcs_paramset_get(&ps, s.p[j].name);
        if (s.p[j].ratio_of >= 0) v /= bcs_paramset_get(&ps, s.p[s.p[j].ratio_of].name);
        print_message("%s: %s = %g in [%g, %g]\n", line, s.p[j].name, v, s.p[j].raw_lo, s.p[j].raw_hi);
        assert_true(v >= s.p[j].raw_lo * (1 - 1e-9) && v <= s.p[j].raw_hi * (1 + 1e-9));
      }
    }
    n++;
  }
  pclose(p);
  print_message("%d calibrated set(s) shipped\n", n);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_stages),
      cmocka_unit_test(test_search),
      cmocka_unit_test(test_write_set),
      cmocka_unit_test(test_feasibility),
      cmocka_unit_test(test_sensitivity),
      cmocka_unit_test(test_settle),
      cmocka_unit_test(test_report_converged),
      cmocka_unit_test(test_shipped_sets),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
