/* test_paramset.c - parameter sets as data (solver/bcs_paramset.h, issue 8): the named sets
 * give MODEL.md section 5's values (derived ones against their formulas), the 2023 snapshot
 * set gives the old hard-coded constants, user files extending a set, overrides (later wins,
 * derived values follow), the formula evaluator, every class of bad file and value refused
 * with the parameter named, calibration-range warnings, params.json exact round trip and
 * hash check, the run-folder fallback for folders without params.json.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_paramset.h"

static char TMP[4096];
static bcs_paramset PS, PS2; /* large: not on the stack */

static const char *tmpfile_with(const char *name, const char *text) {
  static char path[8][4200];
  static int k = 0;
  char *p = path[k++ % 8];
  snprintf(p, 4200, "%s/%s", TMP, name);
  bcs_err e;
  if (bcs_write_text(p, text, &e)) fail_msg("%s", e.msg);
  return p;
}

static void resolve_ok(const char *spec, const bcs_param_override *ov, int nov, bcs_paramset *ps) {
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_paramset_resolve(spec, ov, nov, ps, &e))
    fail_msg("resolve %s: %s", spec ? spec : "(default)", e.msg);
}

static const bcs_ps_value *get(const bcs_paramset *ps, const char *name) {
  const bcs_ps_value *v = bcs_paramset_find(ps, name);
  if (!v) fail_msg("parameter %s missing from %s", name, ps->name);
  return v;
}

/* value equal (bits) and origin */
static void check(const bcs_paramset *ps, const char *name, double want, const char *origin) {
  const bcs_ps_value *v = get(ps, name);
  if (!(v->value == want)) fail_msg("%s: %s = %.17g, expected %.17g", ps->name, name, v->value, want);
  if (origin && strcmp(v->origin, origin) != 0)
    fail_msg("%s: %s origin '%s', expected '%s'", ps->name, name, v->origin, origin);
}

static bcs_param_override ovr(const char *name, double v, const char *origin) {
  bcs_param_override o;
  bcs_err e;
  if (bcs_param_override_make(name, v, origin, &o, &e)) fail_msg("%s", e.msg);
  return o;
}

/* ---- the named sets ---- */

static void test_harbin2023(void **st) {
  (void)st;
  resolve_ok("harbin2023", NULL, 0, &PS);
  assert_string_equal(PS.name, "harbin2023");
  assert_string_equal(PS.base, "harbin2023");
  assert_int_equal(PS.noverrides, 0);
  assert_int_equal(PS.nwarnings, 0); /* every calibrated value lies in its range */
  assert_int_equal(PS.rule.fixed, 0);
  /* MODEL.md 5a */
  check(&PS, "t_rho", 2.33548e-7, "harbin2023");
  check(&PS, "K_t", 0.2, "harbin2023");
  check(&PS, "d_rho_phi", 1582.3, "harbin2023");
  check(&PS, "p_rho_c", 0.015314, "harbin2023");
  check(&PS, "p_phi", 1.4e-8, "harbin2023");
  check(&PS, "p_phi_c", 7.0e-8, "harbin2023");
  check(&PS, "d_phi", 3.7413e-4, "harbin2023");
  check(&PS, "d_phi_c", 8.80997e-6, "harbin2023");
  check(&PS, "d_c", 0.005, "harbin2023");
  check(&PS, "tau_lp", 0.05, "harbin2023");
  check(&PS, "rho_wound", 1000, "harbin2023");
  check(&PS, "phi_wound", 0.01, "harbin2023");
  check(&PS, "rho_phys", 55051.26, "harbin2023");
  check(&PS, "c_max", 1e-4, "harbin2023");
  check(&PS, "d_rho_cyt", 0, "harbin2023");
  check(&PS, "Delta", 0, "harbin2023");
  check(&PS, "D_rho_chemo", 0, "harbin2023");
  check(&PS, "v_poly_1", 118.9, NULL);
  check(&PS, "v_poly_2", -521.57, NULL);
  check(&PS, "v_poly_3", 875.66, NULL);
  check(&PS, "v_poly_4", -655, NULL);
  check(&PS, "v_poly_5", 182.01, NULL);
  check(&PS, "D_sw_k", 500, NULL);
  check(&PS, "D_sw_phi", 1, NULL);
  check(&PS, "lp_lo", 0.95, NULL);
  check(&PS, "lp_hi", 1.05, NULL);
  check(&PS, "E_fat", 0.010, NULL);
  check(&PS, "E_fibro", 0.040, NULL);
  check(&PS, "nu", 0.49, NULL);
  assert_null(bcs_paramset_find(&PS, "k0")); /* mixture rule: k0, k1 per patient */
  /* derived values against their formulas (same operation order: bit-equal) */
  double rp = 55051.26, pphi = 1.4e-8, dphi = 3.7413e-4, prho = 9.00676e-4;
  double K = rp * pphi / dphi - 1.0;
  check(&PS, "K_phi_rho", K, "derived");
  assert_true(fabs(K - 1.0600) < 5e-5); /* MODEL.md: 1.0600 */
  check(&PS, "tau_omega", 10.0 / (K + 1.0), "derived");
  check(&PS, "tau_kappa", 1.0 / (K + 1.0), "derived");
  check(&PS, "d_rho", 0.9 * prho, "derived");
  assert_true(fabs(0.9 * prho - 8.10608e-4) < 1e-9);
  check(&PS, "t_rho_c", 3.28571 * 2.33548e-7, "derived");
  check(&PS, "p_rho_e", prho / 2, "derived");
  check(&PS, "p_phi_e", pphi, "derived");
  assert_string_equal(get(&PS, "K_phi_rho")->formula, "rho_phys * p_phi / d_phi - 1");
  assert_int_equal(get(&PS, "t_rho")->formula[0], '\0');
  assert_string_equal(get(&PS, "t_rho")->unit, "MPa mm^3/cell");
  assert_non_null(strstr(get(&PS, "t_rho")->source, "Harbin et al. 2023 Table 1"));
  /* stiffness rule (MODEL.md section 5 examples) */
  double E, nu, k0, k1;
  bcs_paramset_stiffness(&PS, 0.30, &E, &nu, &k0, &k1);
  assert_true(fabs(E - 0.019) < 1e-15 && nu == 0.49);
  assert_true(fabs(k0 - 0.019 / 2.98) < 1e-15 && fabs(k1 - 0.019 / 0.06) < 1e-13);
  bcs_paramset_stiffness(&PS, 0.85, &E, NULL, NULL, NULL);
  assert_true(fabs(E - 0.0355) < 1e-15);
  /* into bcs_params */
  bcs_params p;
  bcs_err e;
  assert_int_equal(bcs_paramset_to_params(&PS, 0.30, &p, &e), 0);
  assert_true(p.t_rho == 2.33548e-7 && p.K_phi_rho == K && p.v_poly[4] == 182.01 &&
              p.rho_wound == 1000 && p.k0 == k0 && p.k1 == k1);
}

static void test_harbin2025(void **st) {
  (void)st;
  resolve_ok("harbin2023", NULL, 0, &PS2);
  resolve_ok("harbin2025", NULL, 0, &PS);
  assert_string_equal(PS.name, "harbin2025");
  assert_string_equal(PS.base, "harbin2025");
  assert_int_equal(PS.noverrides, 0);
  check(&PS, "d_rho_cyt", 0.00612, "harbin2025");
  check(&PS, "K_rho_cyt", 1e-5, "harbin2025");
  check(&PS, "t_rho", 2.33548e-7, "harbin2023");
  check(&PS, "K_phi_rho", get(&PS2, "K_phi_rho")->value, "derived");
  assert_true(PS.hash != PS2.hash);
  /* the same model reached by overrides has the same hash (the hash is over values only) */
  bcs_param_override o = ovr("d_rho_cyt", 0.00612, "--set");
  resolve_ok("harbin2023", &o, 1, &PS2);
  assert_true(PS.hash == PS2.hash);
  assert_int_equal(PS2.noverrides, 1);
}

/* The constants bcs_params_reference hard-coded before parameter sets (the 2023 snapshot). */
static void test_cbm2023_old_constants(void **st) {
  (void)st;
  resolve_ok("cbm2023-code", NULL, 0, &PS);
  assert_string_equal(PS.base, "cbm2023-code");
  assert_int_equal(PS.rule.fixed, 1);
  assert_true(fabs(get(&PS, "K_phi_rho")->value - 1.061856) < 1e-6); /* MODEL.md 5c */
  check(&PS, "k0", 0.006375, "cbm2023-code");
  check(&PS, "k1", 0.31666667, "cbm2023-code");
  bcs_params p;
  bcs_err e;
  assert_int_equal(bcs_params_named("cbm2023-code", &p, &e), 0);
  /* old bcs_params_reference, value by value (same literals and operation order) */
  assert_true(p.rho_phys == 55051.26 && p.c_max == 1.0e-4);
  assert_true(p.kf == 0.015 && p.k2 == 0.048);
  assert_true(p.t_rho == 2.33548e-7 && p.t_rho_c == 3.28571 * p.t_rho);
  assert_true(p.K_t == 0.2 && p.K_t_c == 1.0e-5);
  assert_true(p.d_rho_phi == 1582.3 && p.d_rho_0 == 6.12e-5 && p.D_c == 0.01208);
  assert_true(p.d_rho_cyt == 0.0 && p.K_rho_cyt == 1.0e-5);
  static const double vp[5] = {118.9, -521.57, 875.66, -655.0, 182.01};
  for (int i = 0; i < 5; i++) assert_true(p.v_poly[i] == vp[i]);
  assert_true(p.D_sw_k == 500.0 && p.D_sw_phi == 1.0);
  assert_true(p.p_rho == 9.00676e-4 && p.p_rho_c == 0.015314 && p.p_rho_e == p.p_rho / 2.0);
  assert_true(p.K_rho_c == 1.0e-5 && p.K_rho_rho == 550512.6 && p.d_rho == 0.9 * p.p_rho);
  assert_true(p.theta_e == 2.0 && p.gamma_c == 5.0);
  assert_true(p.p_c_rho == 1.63484e-18 && p.p_c_e == 5.44947e-18 && p.K_c_c == 1.0);
  assert_true(p.d_c == 0.01);
  assert_true(p.p_phi == 3.63298e-8 && p.p_phi_c == 3.63298e-8 && p.p_phi_e == 3.63298e-8);
  assert_true(p.K_phi_c == 1.0e-4 && p.d_phi == 9.70e-4 && p.d_phi_c == 8.80997e-5);
  assert_true(p.K_phi_rho == p.rho_phys * p.p_phi / p.d_phi - 1.0);
  assert_true(p.tau_omega == 10.0 / (p.K_phi_rho + 1.0));
  assert_true(p.tau_kappa == 1.0 / (p.K_phi_rho + 1.0));
  assert_true(p.gamma_kappa == 5.0 && p.tau_lp == 0.05 && p.lp_lo == 0.95 && p.lp_hi == 1.05);
  assert_true(p.rho_wound == 0.0 && p.phi_wound == 0.01);
  /* stiffness: fixed for every patient (the old code computed 0.019/2.98 = 0.0063758;
   * MODEL.md 5c and the snapshot give 0.006375) */
  assert_true(p.k0 == 0.006375 && p.k1 == 0.31666667);
  double k0;
  bcs_paramset_stiffness(&PS, 0.85, NULL, NULL, &k0, NULL);
  assert_true(k0 == 0.006375);
}

/* ---- user files and overrides ---- */

static void test_user_file(void **st) {
  (void)st;
  const char *f = tmpfile_with("mine.json",
      "{\"extends\": \"harbin2023\", \"parameters\": {\n"
      "  \"t_rho\": 3e-7,\n"
      "  \"p_rho\": {\"value\": 1e-3, \"unit\": \"1/h\", \"source\": \"my lab\"},\n"
      "  \"p_phi\": {\"value\": 2e-8},\n"
      "  \"tau_kappa\": {\"derived\": \"2 / (K_phi_rho + 1)\"}\n}}\n");
  resolve_ok(f, NULL, 0, &PS);
  assert_string_equal(PS.name, "mine.json");
  assert_string_equal(PS.base, "harbin2023");
  check(&PS, "t_rho", 3e-7, "mine.json");
  check(&PS, "p_rho", 1e-3, "mine.json");
  assert_string_equal(get(&PS, "p_rho")->source, "my lab");
  assert_string_equal(get(&PS, "t_rho")->unit, "MPa mm^3/cell"); /* inherited */
  /* derived values follow the changed inputs */
  double K = 55051.26 * 2e-8 / 3.7413e-4 - 1.0;
  check(&PS, "K_phi_rho", K, "derived");
  check(&PS, "tau_omega", 10.0 / (K + 1.0), "derived");
  check(&PS, "tau_kappa", 2.0 / (K + 1.0), "derived");
  check(&PS, "d_rho", 0.9 * 1e-3, "derived");
  check(&PS, "t_rho_c", 3.28571 * 3e-7, "derived");
  check(&PS, "d_c", 0.005, "harbin2023");
  /* every value changed after the named set is an override, with its origin */
  assert_int_equal(PS.noverrides, 4);
  int seen = 0;
  for (int k = 0; k < PS.noverrides; k++) {
    assert_string_equal(PS.ov[k].origin, "mine.json");
    if (!strcmp(PS.ov[k].name, "t_rho")) seen++, assert_true(PS.ov[k].value == 3e-7);
    if (!strcmp(PS.ov[k].name, "tau_kappa")) seen++, assert_true(PS.ov[k].value == 2.0 / (K + 1.0));
  }
  assert_int_equal(seen, 2);
  /* a user file extending the snapshot set; then --set on top of it */
  const char *g = tmpfile_with("snap.json",
      "{\"extends\": \"cbm2023-code\", \"parameters\": {\"k0\": 0.007}}");
  bcs_param_override o = ovr("k1", 0.4, "--set");
  resolve_ok(g, &o, 1, &PS);
  assert_string_equal(PS.base, "cbm2023-code");
  assert_int_equal(PS.rule.fixed, 1);
  check(&PS, "k0", 0.007, "snap.json");
  check(&PS, "k1", 0.4, "--set");
  check(&PS, "rho_wound", 0, "cbm2023-code");
  /* a user file may switch harbin2023 to fixed moduli */
  const char *h = tmpfile_with("fixed.json",
      "{\"extends\": \"harbin2023\", \"stiffness\": {\"rule\": \"fixed\"}, \"parameters\": "
      "{\"k0\": 0.005, \"k1\": 0.25}}");
  resolve_ok(h, NULL, 0, &PS);
  double k0, k1;
  bcs_paramset_stiffness(&PS, 0.9, NULL, NULL, &k0, &k1);
  assert_true(k0 == 0.005 && k1 == 0.25);
}

static void test_overrides(void **st) {
  (void)st;
  resolve_ok("harbin2023", NULL, 0, &PS2);
  bcs_param_override o[4];
  bcs_err e;
  assert_int_equal(bcs_param_override_parse("t_rho=3e-7", "--set", &o[0], &e), 0);
  o[1] = ovr("K_phi_rho", 1.2, "patient file");
  assert_int_equal(bcs_param_override_parse("t_rho = 4e-7", "--set", &o[2], &e), 0);
  o[3] = ovr("d_c", 0.007, "patient file");
  resolve_ok(NULL, o, 4, &PS); /* NULL = the default set */
  assert_string_equal(PS.name, "harbin2023");
  check(&PS, "t_rho", 4e-7, "--set");              /* later wins */
  check(&PS, "t_rho_c", 3.28571 * 4e-7, "derived"); /* follows t_rho */
  check(&PS, "K_phi_rho", 1.2, "patient file");     /* explicit now: not derived */
  assert_int_equal(get(&PS, "K_phi_rho")->derived, 0);
  check(&PS, "tau_omega", 10.0 / 2.2, "derived");   /* from the explicit K_phi_rho */
  check(&PS, "d_c", 0.007, "patient file");
  assert_int_equal(PS.noverrides, 3); /* each parameter once, with its final value */
  assert_true(PS.hash != PS2.hash);
  /* the same values give the same hash, whatever their origin */
  bcs_param_override o2[3] = {ovr("d_c", 0.007, "--set"), ovr("K_phi_rho", 1.2, "x.json"),
                              ovr("t_rho", 4e-7, "--set")};
  resolve_ok("harbin2023", o2, 3, &PS2);
  assert_true(PS.hash == PS2.hash);
  /* E_fat under the fixed rule: allowed, but a warning says it has no effect */
  bcs_param_override o3 = ovr("E_fat", 0.02, "--set");
  resolve_ok("cbm2023-code", &o3, 1, &PS);
  assert_int_equal(PS.nwarnings, 1);
  assert_non_null(strstr(PS.warnings[0], "E_fat"));
  assert_non_null(strstr(PS.warnings[0], "no effect"));
}

static void test_evaluator(void **st) {
  (void)st;
  resolve_ok("harbin2023", NULL, 0, &PS);
  struct {
    const char *f;
    double v;
  } G[] = {{"2^3^2", 512},       {"-2^2", -4},       {"2*-3", -6},          {"(1 + 2) * 3", 9},
           {"1e-3 * 1000", 1},   {"7 - 2 - 1", 4},   {"8 / 2 / 2", 2},      {"2^-1", 0.5},
           {".5 + 1.5E1", 15.5}, {"--3", 3},         {"+4", 4},             {"p_rho / 2", 9.00676e-4 / 2},
           {"10 / (K_phi_rho + 1)", get(&PS, "tau_omega")->value}};
  for (size_t i = 0; i < sizeof G / sizeof G[0]; i++) {
    double v;
    bcs_err e;
    if (bcs_paramset_eval(&PS, G[i].f, &v, &e)) fail_msg("'%s': %s", G[i].f, e.msg);
    if (v != G[i].v) fail_msg("'%s' = %.17g, expected %.17g", G[i].f, v, G[i].v);
  }
  const char *B[] = {"1 +", "(1", "2 3", "foo", "1 ** 2", "", "p_rho(2)", "1e", "0x10", "nan"};
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    double v;
    bcs_err e;
    bcs_err_clear(&e);
    if (bcs_paramset_eval(&PS, B[i], &v, &e) != BCS_EINPUT)
      fail_msg("'%s' accepted (= %g)", B[i], v);
  }
}

/* ---- bad files and values ---- */

static void test_bad(void **st) {
  (void)st;
  struct {
    const char *file, *text;
    const char *want[2];
  } B[] = {
      {"cycle.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"K_phi_rho\": {\"derived\": "
                     "\"tau_omega * 2\"}}}", {"K_phi_rho", "cycle"}},
      {"selfref.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"d_c\": {\"derived\": "
                       "\"d_c + 1\"}}}", {"d_c", "cycle"}},
      {"unkf.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"d_c\": {\"derived\": "
                    "\"0.5 * d_phy\"}}}", {"d_phy", "did you mean d_phi"}},
      {"syntax.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"d_c\": {\"derived\": "
                      "\"0.5 * (d_phi\"}}}", {"d_c", "')'"}},
      {"badjson.json", "{\"extends\": \"harbin2023\",\n \"parameters\": {\"d_c\": 0.1,,}}",
       {"badjson.json:2:", "malformed JSON"}},
      {"unk.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"t_roh\": 1}}",
       {"t_roh", "did you mean t_rho"}},
      {"str.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"t_rho\": \"fast\"}}",
       {"t_rho", "not a number"}},
      {"strv.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"t_rho\": {\"value\": true}}}",
       {"t_rho", "must be a number"}},
      {"neg.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"p_c_rho\": -1e-18}}",
       {"p_c_rho", "cannot be negative"}},
      {"sat.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"K_phi_c\": 0}}",
       {"K_phi_c", "> 0"}},
      {"tau.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"tau_kappa\": -0.1}}",
       {"tau_kappa", "> 0"}},
      {"taud.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"tau_omega\": {\"derived\": "
                    "\"1 - 2\"}}}", {"tau_omega", "derived"}},
      {"div0.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"tau_omega\": {\"derived\": "
                    "\"1 / (K_phi_rho - K_phi_rho)\"}}}", {"tau_omega", "division by zero"}},
      {"unit.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"E_fat\": {\"value\": 10, "
                    "\"unit\": \"kPa\"}}}", {"E_fat", "MPa"}},
      {"both.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"d_rho\": {\"value\": 1, "
                    "\"derived\": \"p_rho\"}}}", {"d_rho", "both"}},
      {"key.json", "{\"extends\": \"harbin2023\", \"paramters\": {}}", {"paramters", "unknown key"}},
      {"ekey.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"d_c\": {\"valeu\": 1}}}",
       {"d_c", "valeu"}},
      {"ext.json", "{\"extends\": \"harbin2099\", \"parameters\": {}}", {"harbin2099", "harbin2023"}},
      {"incomplete.json", "{\"stiffness\": {\"rule\": \"mixture\"}, \"parameters\": {\"t_rho\": "
                          "{\"value\": 1e-7, \"unit\": \"MPa\"}}}", {"missing", "extends"}},
      {"k0mix.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"k0\": 0.01}}",
       {"k0", "rule of mixtures"}},
      {"fixnok.json", "{\"extends\": \"harbin2023\", \"stiffness\": {\"rule\": \"fixed\"}}",
       {"k0", "fixed"}},
      {"rule.json", "{\"extends\": \"harbin2023\", \"stiffness\": {\"rule\": \"soft\"}}",
       {"stiffness", "mixture"}},
      {"top.json", "[1, 2]", {"top level", NULL}},
      {"chemo.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"D_rho_chemo\": 1}}",
       {"D_rho_chemo", "not implemented"}},
      {"nu.json", "{\"extends\": \"harbin2023\", \"parameters\": {\"nu\": 0.7}}",
       {"nu", "0 < nu < 0.5"}},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    const char *f = tmpfile_with(B[i].file, B[i].text);
    bcs_err e;
    bcs_err_clear(&e);
    int rc = bcs_paramset_resolve(f, NULL, 0, &PS, &e);
    if (rc != BCS_EINPUT) fail_msg("%s: status %d, expected BCS_EINPUT (%s)", B[i].file, rc, e.msg);
    for (int k = 0; k < 2; k++)
      if (B[i].want[k] && !strstr(e.msg, B[i].want[k]))
        fail_msg("%s: message '%s' does not name '%s'", B[i].file, e.msg, B[i].want[k]);
  }
  /* overrides: syntax, names, numbers */
  struct {
    const char *text;
    const char *want[2];
  } O[] = {{"t_rho", {"--set", "NAME=VALUE"}},       {"t_rho=", {"t_rho", "not a number"}},
           {"t_rho=1x", {"t_rho", "not a number"}},  {"t_rho=inf", {"t_rho", "not a number"}},
           {"t_rho=1e400", {"t_rho", "finite"}},     {"trho=1", {"trho", "t_rho"}},
           {"zzzzzzzzzzzz=1", {"zzzzzzzzzzzz", "harbin2023.json"}}};
  for (size_t i = 0; i < sizeof O / sizeof O[0]; i++) {
    bcs_param_override o;
    bcs_err e;
    bcs_err_clear(&e);
    if (bcs_param_override_parse(O[i].text, "--set", &o, &e) != BCS_EINPUT)
      fail_msg("'%s' accepted", O[i].text);
    for (int k = 0; k < 2; k++)
      if (O[i].want[k] && !strstr(e.msg, O[i].want[k]))
        fail_msg("'%s': message '%s' does not name '%s'", O[i].text, e.msg, O[i].want[k]);
  }
  /* names: unknown set, not a name, missing file */
  const char *S[] = {"harbin1999", "a b", "", "/nonexistent/p.json"};
  for (size_t i = 0; i < sizeof S / sizeof S[0]; i++) {
    bcs_err e;
    int rc = bcs_paramset_resolve(S[i], NULL, 0, &PS, &e);
    if (i == 2) assert_int_equal(rc, 0); /* "" = the default set */
    else if (rc != BCS_EINPUT) fail_msg("'%s': status %d (%s)", S[i], rc, e.msg);
  }
}

/* ---- warnings, params.json ---- */

static void test_warnings(void **st) {
  (void)st;
  bcs_param_override o[3] = {ovr("t_rho", 6e-7, "--set"), ovr("t_rho_c", 6e-7 * 5.5, "--set"),
                             ovr("K_t", 0.3, "--set")};
  resolve_ok("harbin2023", o, 3, &PS);
  assert_int_equal(PS.nwarnings, 2);
  assert_non_null(strstr(PS.warnings[0], "t_rho = 6e-07"));
  assert_non_null(strstr(PS.warnings[0], "calibration range [9.08244e-08, 5.44947e-07]"));
  assert_non_null(strstr(PS.warnings[1], "t_rho_c"));
  assert_non_null(strstr(PS.warnings[1], "5.5 x t_rho"));
  /* the ratio is what counts: t_rho_c = 3 t_rho at a different t_rho is fine */
  bcs_param_override o2[2] = {ovr("t_rho", 1e-7, "--set"), ovr("t_rho_c", 3e-7, "--set")};
  resolve_ok("harbin2023", o2, 2, &PS);
  assert_int_equal(PS.nwarnings, 0);
  /* lower bound, inclusive bounds */
  bcs_param_override o3[2] = {ovr("tau_lp", 0.00485, "--set"), ovr("p_phi_c", 1e-9, "--set")};
  resolve_ok("harbin2023", o3, 2, &PS);
  assert_int_equal(PS.nwarnings, 1);
  assert_non_null(strstr(PS.warnings[0], "p_phi_c"));
}

static void test_json_roundtrip(void **st) {
  (void)st;
  const char *f = tmpfile_with("rt.json",
      "{\"extends\": \"harbin2025\", \"parameters\": {\"p_phi\": 1.234567890123e-8, "
      "\"d_c\": {\"derived\": \"d_phi * 13.37\"}}}");
  bcs_param_override o[2] = {ovr("t_rho", 6.1e-7, "--set"), ovr("d_rho_0", 1.0 / 3.0, "patient file")};
  resolve_ok(f, o, 2, &PS);
  assert_true(PS.nwarnings >= 1);
  char path[4200];
  snprintf(path, sizeof path, "%s/params.json", TMP);
  bcs_err e;
  assert_int_equal(bcs_paramset_write_json(&PS, path, &e), 0);
  char tmp[4300];
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  assert_false(bcs_exists(tmp)); /* written through a temporary file and renamed */
  if (bcs_paramset_read_json(path, &PS2, &e)) fail_msg("%s", e.msg);
  assert_string_equal(PS2.name, "rt.json");
  assert_string_equal(PS2.base, "harbin2025");
  assert_true(PS2.hash == PS.hash);
  assert_int_equal(PS2.rule.fixed, PS.rule.fixed);
  assert_true(PS2.rule.E_fat == PS.rule.E_fat && PS2.rule.nu == PS.rule.nu);
  assert_int_equal(PS2.n, PS.n);
  for (int i = 0; i < PS.n; i++) {
    const bcs_ps_value *a = &PS.v[i], *b = &PS2.v[i];
    assert_string_equal(a->name, b->name);
    if (!(a->value == b->value)) fail_msg("%s: %.17g read back as %.17g", a->name, a->value, b->value);
    assert_string_equal(a->unit, b->unit);
    assert_string_equal(a->origin, b->origin);
    assert_string_equal(a->source, b->source);
    assert_string_equal(a->formula, b->formula);
    assert_int_equal(a->derived, b->derived);
  }
  assert_int_equal(PS2.noverrides, PS.noverrides);
  for (int k = 0; k < PS.noverrides; k++) {
    assert_string_equal(PS.ov[k].name, PS2.ov[k].name);
    assert_true(PS.ov[k].value == PS2.ov[k].value);
    assert_string_equal(PS.ov[k].origin, PS2.ov[k].origin);
  }
  assert_int_equal(PS2.nwarnings, PS.nwarnings);
  for (int k = 0; k < PS.nwarnings; k++) assert_string_equal(PS.warnings[k], PS2.warnings[k]);
  check(&PS2, "d_c", 3.7413e-4 * 13.37, "derived");
  check(&PS2, "d_rho_0", 1.0 / 3.0, "patient file");
  /* the layout the report relies on */
  char *text = NULL;
  assert_int_equal(bcs_read_text(path, &text, NULL, &e), 0);
  assert_non_null(strstr(text, "\"overrides\": ["));
  assert_non_null(strstr(text, "{\"name\": \"t_rho\", \"value\": 6.0999999999999998e-07, \"origin\": \"--set\"}"));
  assert_non_null(strstr(text, "\"formula\": \"rho_phys * p_phi / d_phi - 1\""));
  /* an edited value is detected by the hash */
  char *q = strstr(text, "\"d_rho_cyt\": {\"value\": 0.0061");
  assert_non_null(q);
  q[strlen("\"d_rho_cyt\": {\"value\": 0.00")] = '7';
  assert_int_equal(bcs_write_text(path, text, &e), 0);
  free(text);
  assert_int_equal(bcs_paramset_read_json(path, &PS2, &e), BCS_ESTATE);
  assert_non_null(strstr(e.msg, "hash"));
}

static void test_for_run(void **st) {
  (void)st;
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/oldrun", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(dir, &e), 0);
  char path[4300];
  remove(bcs_path(path, sizeof path, dir, "params.json"));
  int from = -1;
  /* no params.json: the default set */
  assert_int_equal(bcs_paramset_for_run(dir, 0, 0, &PS, &from, &e), 0);
  assert_int_equal(from, 0);
  assert_string_equal(PS.name, BCS_PARAMS_DEFAULT);
  unsigned long long h = PS.hash;
  assert_int_equal(bcs_paramset_for_run(dir, h, 0, &PS, &from, &e), 0);
  assert_int_equal(bcs_paramset_for_run(dir, h ^ 1, 0, &PS, &from, &e), BCS_ESTATE);
  /* with params.json */
  resolve_ok("cbm2023-code", NULL, 0, &PS2);
  assert_int_equal(bcs_paramset_write_json(&PS2, path, &e), 0);
  assert_int_equal(bcs_paramset_for_run(dir, PS2.hash, 0, &PS, &from, &e), 0);
  assert_int_equal(from, 1);
  assert_string_equal(PS.name, "cbm2023-code");
  assert_int_equal(bcs_paramset_for_run(dir, h, 0, &PS, &from, &e), BCS_ESTATE);
  assert_non_null(strstr(e.msg, "patient.json"));
}

int main(void) {
  const char *bin = getenv("BCS_BINARY_DIR");
  snprintf(TMP, sizeof TMP, "%s/test_paramset_tmp", bin ? bin : ".");
  bcs_err e;
  if (bcs_mkdirs(TMP, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_harbin2023),     cmocka_unit_test(test_harbin2025),
      cmocka_unit_test(test_cbm2023_old_constants), cmocka_unit_test(test_user_file),
      cmocka_unit_test(test_overrides),      cmocka_unit_test(test_evaluator),
      cmocka_unit_test(test_bad),            cmocka_unit_test(test_warnings),
      cmocka_unit_test(test_json_roundtrip), cmocka_unit_test(test_for_run),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
