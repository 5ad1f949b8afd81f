/* test_surrogate.c - the multi-output surrogate on a synthetic cohort folder whose curves and
 * metrics are analytic functions of the inputs (no FE run): training, held-out accuracy and
 * 95 % coverage, the model file round trip (bitwise-equal predictions), merge, and the
 * `bcsplan surrogate train|propose` / `bcsplan whatif` commands (results, refusals). */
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

#include "bcs_cohort.h"
#include "bcs_surrogate.h"
#include "test_run_util.h"

/* The analytic "model": V/V0(t) = 1 - A (1 - exp(-t / tau)), location shifts A. */
static double amp(double c, double f, int loc) { return 0.25 + 0.04 * c - 0.002 * f + 0.05 * loc; }
static double tau(double f) { return 80.0 + 2.0 * f; }
static double vv0(double t, double c, double f, int loc) { return 1 - amp(c, f, loc) * (1 - exp(-t / tau(f))); }
static double dent(double c, double f, int loc) { return 0.5 * c + 1e-3 * f * f + 0.3 * loc; }
static const char *LOC[2] = {"LIQ", "UOQ"};

static void write_file(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
}

/* A cohort folder of n LHS rows over cbvp [2, 12], fibroglandular [10, 90] (and location). */
static void make_cohort(const char *dir, int n, unsigned long seed, int with_loc) {
  char path[4300];
  mkdir(dir, 0755);
  snprintf(path, sizeof path, "%s/rows", dir);
  mkdir(path, 0755);
  double u[400 * 3];
  bcs_err e;
  assert_int_equal(bcs_lhs(n, 3, seed, 10, u, NULL, &e), 0);
  char *design = malloc(200000), *csv = malloc(200000);
  int dl = snprintf(design, 200000, "{\"kind\": \"table\", \"fixed\": {\"until\": 672, "
                    "\"fidelity\": \"quick\"}, \"rows\": [");
  int cl = snprintf(csv, 200000, "row,folder,cbvp,fibroglandular%s,status,error,wall_s,attempts,"
                    "t_end_h,vv0_168h,vv0_384h,vv0_672h,vv0_2688h,dent_depth_mm\n",
                    with_loc ? ",location" : "");
  for (int i = 0; i < n; i++) {
    double c = 2 + 10 * u[3 * i], f = 10 + 80 * u[3 * i + 1];
    int loc = with_loc ? u[3 * i + 2] > 0.5 : 0;
    dl += snprintf(design + dl, 200000 - dl, "%s{\"cbvp\": %.6g, \"fibroglandular\": %.6g%s%s%s}",
                   i ? ", " : "", c, f, with_loc ? ", \"location\": \"" : "",
                   with_loc ? LOC[loc] : "", with_loc ? "\"" : "");
    cl += snprintf(csv + cl, 200000 - cl, "%d,rows/%04d,%.6g,%.6g%s%s,complete,,1,1,672,%.10g,%.10g,"
                   "%.10g,,%.10g\n", i, i, c, f, with_loc ? "," : "", with_loc ? LOC[loc] : "",
                   vv0(168, c, f, loc), vv0(384, c, f, loc), vv0(672, c, f, loc), dent(c, f, loc));
    char rd[4000], cur[8192];
    snprintf(rd, sizeof rd, "%s/rows/%04d", dir, i);
    mkdir(rd, 0755);
    int k = snprintf(cur, sizeof cur, "time_h,cavity_volume_fraction\n");
    for (double t = 0; t <= 672; t += 12)
      k += snprintf(cur + k, sizeof cur - k, "%g,%.10g\n", t, vv0(t, c, f, loc));
    snprintf(path, sizeof path, "%s/curves.csv", rd);
    write_file(path, cur);
  }
  snprintf(design + dl, 200000 - dl, "]}\n");
  snprintf(path, sizeof path, "%s/design.json", dir);
  write_file(path, design);
  snprintf(path, sizeof path, "%s/cohort.csv", dir);
  write_file(path, csv);
  free(design), free(csv);
}

static char DIR_TRAIN[4200], DIR_LOC[4200], DIR_A[4200], DIR_B[4200];

static int setup(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  snprintf(TMP, sizeof TMP, "/tmp/bcs_test_surrogate_%d", (int)getpid());
  mkdir(TMP, 0755);
  snprintf(DIR_TRAIN, sizeof DIR_TRAIN, "%s/train", TMP);
  snprintf(DIR_LOC, sizeof DIR_LOC, "%s/loc", TMP);
  snprintf(DIR_A, sizeof DIR_A, "%s/a", TMP);
  snprintf(DIR_B, sizeof DIR_B, "%s/b", TMP);
  make_cohort(DIR_TRAIN, 20, 1, 0);
  make_cohort(DIR_LOC, 30, 2, 1);
  make_cohort(DIR_A, 10, 3, 0);
  make_cohort(DIR_B, 10, 4, 0);
  return 0;
}

static int teardown(void **st) {
  (void)st;
  char cmd[4300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", TMP);
  return system(cmd) == 0 ? 0 : -1;
}

/* Held-out accuracy on 200 points: the V/V0 curve within 0.5 point RMS and the dent depth
 * within 2 % of its range (a smooth 2-input function with 20 runs: the GP must do at least
 * this well for the surrogate to stand in for the FE model), 95 % bands covering >= 85 %. */
static void test_train_heldout(void **st) {
  (void)st;
  bcs_surrogate s;
  bcs_err e;
  int rc = bcs_sur_train_cohort(DIR_TRAIN, BCS_GP_MATERN52, 4, 1, &s, &e);
  if (rc) fail_msg("%s", e.msg);
  assert_int_equal(s.n, 20);
  assert_int_equal(s.d, 2);
  assert_int_equal(s.nt, 15); /* the curve times up to 672 h */
  assert_true(s.k >= 1 && s.k <= 5);
  int kd = bcs_sur_metric_index(&s, "dent_depth_mm"), k672 = bcs_sur_metric_index(&s, "vv0_672h");
  assert_true(kd >= 0 && k672 >= 0);
  assert_int_equal(bcs_sur_metric_index(&s, "vv0_2688h"), -1); /* empty column: not a metric */
  double u[400], se = 0, sed = 0, dmin = INFINITY, dmax = -INFINITY;
  int cov = 0, covd = 0, ncov = 0;
  assert_int_equal(bcs_lhs(200, 2, 77, 1, u, NULL, &e), 0);
  for (int i = 0; i < 200; i++) {
    double c = 2.5 + 9 * u[2 * i], f = 14 + 72 * u[2 * i + 1], x[2] = {c, f};
    bcs_sur_pred p;
    bcs_sur_predict(&s, x, &p);
    assert_true(p.in_box);
    for (int t = 0; t < s.nt; t++) {
      double d = p.curve[t] - vv0(s.t[t], c, f, 0);
      se += d * d, ncov++;
      cov += fabs(d) <= 1.96 * p.curve_sd[t];
    }
    double dd = p.metric[kd] - dent(c, f, 0);
    sed += dd * dd;
    covd += fabs(dd) <= 1.96 * p.metric_sd[kd];
    dmin = fmin(dmin, dent(c, f, 0)), dmax = fmax(dmax, dent(c, f, 0));
  }
  double rms = sqrt(se / ncov), rmsd = sqrt(sed / 200);
  print_message("held-out: curve RMS %.4g (coverage %.3f), dent RMS %.4g of range %.3g "
                "(coverage %.3f); %d components, energy %.6f\n", rms, (double)cov / ncov, rmsd,
                dmax - dmin, covd / 200.0, s.k, s.energy);
  assert_true(rms < 0.005);
  assert_true(rmsd < 0.02 * (dmax - dmin));
  assert_true((double)cov / ncov >= 0.85);
  assert_true(covd / 200.0 >= 0.85);
  /* leave-one-out agrees in size with the held-out error */
  double lc[20 * 64], lcs[20 * 64], lm[20 * 16], lms[20 * 16];
  assert_int_equal(bcs_sur_loo(&s, lc, lcs, lm, lms, &e), 0);
  double sel = 0;
  for (int i = 0; i < 20; i++)
    for (int t = 0; t < s.nt; t++) {
      double d = lc[i * s.nt + t] - s.ycurve[i * s.nt + t];
      sel += d * d;
    }
  print_message("LOO curve RMS %.4g\n", sqrt(sel / (20 * s.nt)));
  assert_true(sqrt(sel / (20 * s.nt)) < 0.01);
  bcs_sur_free(&s);
}

/* The model file: a loaded model predicts bit for bit what the trained one did. */
static void test_save_load(void **st) {
  (void)st;
  bcs_surrogate s, r;
  bcs_err e;
  char path[4300];
  snprintf(path, sizeof path, "%s/model.json", TMP);
  assert_int_equal(bcs_sur_train_cohort(DIR_LOC, BCS_GP_MATERN52, 3, 2, &s, &e), 0);
  assert_int_equal(s.d, 3);
  assert_int_equal(s.in[2].nlev, 2);
  assert_string_equal(s.in[2].lev[0], "LIQ");
  assert_int_equal(bcs_sur_save(&s, path, &e), 0);
  int rc = bcs_sur_load(path, &r, &e);
  if (rc) fail_msg("%s", e.msg);
  for (int q = 0; q < 5; q++) {
    double x[3] = {3 + q, 20 + 10 * q, q % 2};
    bcs_sur_pred a, b;
    bcs_sur_predict(&s, x, &a);
    bcs_sur_predict(&r, x, &b);
    assert_memory_equal(a.curve, b.curve, sizeof(double) * s.nt);
    assert_memory_equal(a.curve_sd, b.curve_sd, sizeof(double) * s.nt);
    assert_memory_equal(a.metric, b.metric, sizeof(double) * s.nm);
  }
  /* categorical: a level the cohort did not contain is refused */
  double v;
  assert_int_equal(bcs_sur_encode(&r.in[2], "UIQ", &v, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "trained on LIQ, UOQ"));
  /* the location effect is learnt: UOQ contracts more (A + 0.05) */
  double xl[3] = {6, 50, 0}, xu[3] = {6, 50, 1};
  bcs_sur_pred pl, pu;
  bcs_sur_predict(&r, xl, &pl), bcs_sur_predict(&r, xu, &pu);
  int k672 = bcs_sur_metric_index(&r, "vv0_672h");
  double want = vv0(672, 6, 50, 1) - vv0(672, 6, 50, 0);
  assert_true(fabs((pu.metric[k672] - pl.metric[k672]) - want) < 0.01);
  bcs_sur_free(&s), bcs_sur_free(&r);
  /* damaged model files are refused, not crashed on */
  write_file(path, "{\"format\": \"bcsplan-surrogate\", \"version\": 1, \"inputs\": []}");
  assert_int_equal(bcs_sur_load(path, &r, &e), BCS_EINPUT);
  write_file(path, "not json");
  assert_int_equal(bcs_sur_load(path, &r, &e), BCS_EINPUT);
}

/* merge(A, B) then fit = the data of both: 20 runs, predictions as good as one cohort of 20. */
static void test_merge(void **st) {
  (void)st;
  bcs_surrogate a, b;
  bcs_err e;
  assert_int_equal(bcs_sur_read_cohort(DIR_A, &a, &e), 0);
  assert_int_equal(bcs_sur_read_cohort(DIR_B, &b, &e), 0);
  assert_int_equal(bcs_sur_merge(&a, &b, &e), 0);
  assert_int_equal(a.n, 20);
  a.kernel = BCS_GP_MATERN52, a.nstarts = 3, a.seed = 1;
  assert_int_equal(bcs_sur_fit(&a, &e), 0);
  double x[2] = {7, 45};
  bcs_sur_pred p;
  bcs_sur_predict(&a, x, &p);
  int k672 = bcs_sur_metric_index(&a, "vv0_672h");
  assert_true(fabs(p.metric[k672] - vv0(672, 7, 45, 0)) < 0.005);
  bcs_sur_free(&a), bcs_sur_free(&b);
}

static void test_cli(void **st) {
  (void)st;
  if (!BIN) skip();
  char model[4300], js[4300], des[4300];
  snprintf(model, sizeof model, "%s/cli_model.json", TMP);
  snprintf(js, sizeof js, "%s/whatif.json", TMP);
  snprintf(des, sizeof des, "%s/next.json", TMP);
  const char *tr[] = {"surrogate", "train", DIR_TRAIN, "--out", model, NULL};
  assert_int_equal(run(tr), 0);
  assert_non_null(strstr(OUT, "leave-one-out over 20 runs"));
  const char *wi[] = {"whatif", model, "--cbvp", "5", "--fibroglandular", "40", "--json", js, NULL};
  int rc = run(wi);
  if (rc) fail_msg("whatif: %s", ERR);
  assert_non_null(strstr(OUT, "predicted in"));
  /* the JSON holds the library's prediction */
  json_object *o = json_object_from_file(js), *m, *v, *mean;
  assert_non_null(o);
  assert_true(json_object_object_get_ex(o, "metrics", &m));
  assert_true(json_object_object_get_ex(m, "dent_depth_mm", &v));
  assert_true(json_object_object_get_ex(v, "mean", &mean));
  assert_true(fabs(json_object_get_double(mean) - dent(5, 40, 0)) < 0.05);
  json_object *risk, *dr, *cat;
  assert_true(json_object_object_get_ex(o, "risk", &risk));
  assert_true(json_object_object_get_ex(risk, "dent_depth_mm", &dr));
  assert_true(json_object_object_get_ex(dr, "category", &cat));
  assert_string_equal(json_object_get_string(cat), dent(5, 40, 0) >= 5 ? "high" : "moderate");
  json_object_put(o);
  /* refusals: outside the box, a missing input, an unknown one */
  const char *out[] = {"whatif", model, "--cbvp", "20", "--fibroglandular", "40", NULL};
  assert_int_equal(run(out), 2);
  assert_non_null(strstr(ERR, "cbvp = 20 outside [2"));
  const char *ext[] = {"whatif", model, "--cbvp", "20", "--fibroglandular", "40", "--extrapolate", NULL};
  assert_int_equal(run(ext), 0);
  assert_non_null(strstr(OUT, "WARNING: outside the training box"));
  const char *mis[] = {"whatif", model, "--cbvp", "5", NULL};
  assert_int_equal(run(mis), 2);
  assert_non_null(strstr(ERR, "give --fibroglandular"));
  const char *unk[] = {"whatif", model, "--cbvp", "5", "--fibroglandular", "40", "--t_rho", "1", NULL};
  assert_int_equal(run(unk), 2);
  assert_non_null(strstr(ERR, "not an input of this surrogate"));
  /* active learning: 3 proposals, a loadable design, inside the box, distinct */
  const char *pr[] = {"surrogate", "propose", model, "--n", "3", "--out", des, "--candidates", "500", NULL};
  rc = run(pr);
  if (rc) fail_msg("propose: %s", ERR);
  bcs_design d;
  bcs_err e;
  rc = bcs_design_load(des, NULL, &d, &e);
  if (rc) fail_msg("%s", e.msg);
  assert_int_equal(d.nrows, 3);
  assert_int_equal(d.nvars, 2);
  for (int i = 0; i < 3; i++) {
    double c = atof(d.row_val[i * 2]), f = atof(d.row_val[i * 2 + 1]);
    assert_true(c >= 2 - 1e-6 && c <= 12 + 1e-6 && f >= 10 - 1e-6 && f <= 90 + 1e-6);
    for (int j = 0; j < i; j++) assert_true(strcmp(d.row_val[i * 2], d.row_val[j * 2]) ||
                                            strcmp(d.row_val[i * 2 + 1], d.row_val[j * 2 + 1]));
  }
  bcs_design_free(&d);
  /* stop criterion: a tolerance above the largest half-width proposes nothing */
  unlink(des);
  const char *cv[] = {"surrogate", "propose", model, "--n", "3", "--out", des, "--tol", "10", NULL};
  assert_int_equal(run(cv), 0);
  assert_non_null(strstr(OUT, "converged"));
  assert_int_equal(access(des, F_OK), -1);
  /* Sobol indices of the additive dent depth 0.5 c + 1e-3 f^2 over the box: analytic
   * S = ST = Var_i / (Var_c + Var_f) with c, f uniform on the model's box */
  char sj[4300], png[4300];
  snprintf(sj, sizeof sj, "%s/sobol.json", TMP);
  snprintf(png, sizeof png, "%s/maps.png", TMP);
  const char *so[] = {"surrogate", "sobol", model, "--metric", "dent_depth_mm", "--N", "32768", "--json", sj, NULL};
  rc = run(so);
  if (rc) fail_msg("sobol: %s", ERR);
  bcs_surrogate ms;
  assert_int_equal(bcs_sur_load(model, &ms, &e), 0);
  double a = ms.in[0].lo, b = ms.in[0].hi, fa = ms.in[1].lo, fb = ms.in[1].hi;
  double vc = 0.25 * (b - a) * (b - a) / 12;
  double m2 = (fb * fb * fb - fa * fa * fa) / (3 * (fb - fa)), m4 = (pow(fb, 5) - pow(fa, 5)) / (5 * (fb - fa));
  double vf = 1e-6 * (m4 - m2 * m2), sc = vc / (vc + vf);
  bcs_sur_free(&ms);
  json_object *sob = json_object_from_file(sj), *ind;
  assert_non_null(sob);
  assert_true(json_object_object_get_ex(sob, "indices", &ind));
  for (int j = 0; j < 2; j++) {
    json_object *ij = json_object_array_get_idx(ind, j), *S, *ST;
    assert_true(json_object_object_get_ex(ij, "S", &S) && json_object_object_get_ex(ij, "ST", &ST));
    double want = j == 0 ? sc : 1 - sc;
    print_message("Sobol %d: S %.4f ST %.4f analytic %.4f\n", j, json_object_get_double(S),
                  json_object_get_double(ST), want);
    assert_true(fabs(json_object_get_double(S) - want) < 0.03);
    assert_true(fabs(json_object_get_double(ST) - want) < 0.03);
  }
  json_object_put(sob);
  const char *mp[] = {"surrogate", "maps", model, "--metric", "vv0_672h", "--out", png, NULL};
  rc = run(mp);
  if (rc) fail_msg("maps: %s", ERR);
  assert_int_equal(access(png, F_OK), 0);
  /* a base point outside the box the runs span (a calibrated value on its range's bound):
   * the maps are drawn at the nearest point of the box, and say so */
  const char *mo[] = {"surrogate", "maps", model, "--metric", "vv0_672h", "--out", png, "--at",
                      "cbvp=20", NULL};
  rc = run(mo);
  if (rc) fail_msg("maps outside: %s", ERR);
  assert_non_null(strstr(OUT, "outside the training box"));
  assert_non_null(strstr(OUT, "nearest point of the box"));
  const char *mb[] = {"surrogate", "maps", model, "--metric", "nosuch", "--out", png, NULL};
  assert_int_equal(run(mb), 2);
  assert_non_null(strstr(ERR, "not a metric"));
  /* train refuses a folder that is not a cohort */
  const char *bad[] = {"surrogate", "train", TMP, "--out", model, NULL};
  assert_int_equal(run(bad), 2);
  assert_non_null(strstr(ERR, "not a cohort folder"));
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_train_heldout),
      cmocka_unit_test(test_save_load),
      cmocka_unit_test(test_merge),
      cmocka_unit_test(test_cli),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
