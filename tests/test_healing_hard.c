/* test_healing_hard.c - hard cases of issue 4 on box "breasts" (40 x 40 x 30 mm on a 10 mm
 * chest-wall slab clamped at its bottom, free elsewhere): each must reach its end time with every saved field finite, no
 * inverted element (Je > 0), and rho, c, phi >= 0.  They run to 400 h, through the
 * cytokine-driven proliferation (under harbin2023 c decays with d_c = 0.005 /h, so by 400 h
 * the cavity's c is down to about e^-2 = 14 % of c_max; under the old cbm2023-code constants,
 * d_c = 0.01 /h, it was below 2 %), except the 48 h-step case, which runs the whole 16 weeks.
 *
 * Parameter set: every case runs the calibrated default harbin2023 (issue 8: the hard cases
 * must hold under the model the product runs).  The run folders have no params.json, so
 * bcs_solver_run takes the default set (checked: solve.json "params" is harbin2023); the fast
 * case passes harbin2023 with its three changes through the solver's test hook.  These box
 * runs are cheap (the two halves take 8-12 s each, ~25 s on a loaded machine), so nothing
 * needs the old set here.
 *
 * Box analogues of the patient cases (tests/test_hard_patient.c runs the same cases on the
 * real coarse patient meshes):
 *   cbvp20_skin : cavity volume 20 % of the box, 3 mm below the top (skin) face
 *   chest_wall  : cavity 3 mm above the clamped chest-wall face
 *   flat        : flattened ellipsoid 12 x 12 x 4 mm
 *   soft        : 5 % fibroglandular (E = 11.5 kPa)
 *   fast        : t_rho at the top of its range (5.44947e-7) with tau_lp at the bottom (0.00485)
 *   maxdt48     : user step cap 48 h, 2688 h
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "bcs_kernels.h"
#include "test_healing_util.h"
#include "bcs_paramset.h"

static void check_run(const char *dir, double until, int default_set) {
  char h5[4200], path[4200], *js = NULL;
  bcs_err e;
  bcs_path(path, sizeof path, dir, "solve.json");
  assert_int_equal(bcs_read_text(path, &js, NULL, &e), 0);
  assert_non_null(strstr(js, "\"status\": \"complete\""));
  if (default_set) assert_non_null(strstr(js, "\"params\": \"harbin2023\""));
  fprintf(stderr, "%s", js);
  free(js);
  bcs_path(h5, sizeof h5, dir, "fields.h5");
  double *t = NULL;
  int64_t K = read_h5_doubles(h5, "/times", &t);
  assert_true(K >= 2);
  assert_true(fabs(t[K - 1] - until) < 1e-9);
  for (int64_t k = 0; k < K; k++) {
    static const char *nonneg[] = {"rho", "c", "phi", "kappa", "Jp"};
    char nm[64];
    for (int i = 0; i < 5; i++) {
      double *x = NULL;
      snprintf(nm, sizeof nm, "/step_%06d/%s", (int)k, nonneg[i]);
      int64_t n = read_h5_doubles(h5, nm, &x);
      assert_true(n > 0);
      for (int64_t j = 0; j < n; j++) {
        if (!(isfinite(x[j]) && x[j] >= 0))
          fprintf(stderr, "%s[%lld] = %g at t = %g h\n", nonneg[i], (long long)j, x[j], t[k]);
        assert_true(isfinite(x[j]) && x[j] >= 0);
      }
      free(x);
    }
    double *je = NULL, *u = NULL;
    snprintf(nm, sizeof nm, "/step_%06d/Je", (int)k);
    int64_t n = read_h5_doubles(h5, nm, &je);
    for (int64_t j = 0; j < n; j++) assert_true(isfinite(je[j]) && je[j] > 0);
    snprintf(nm, sizeof nm, "/step_%06d/u", (int)k);
    n = read_h5_doubles(h5, nm, &u);
    for (int64_t j = 0; j < n; j++) assert_true(isfinite(u[j]));
    free(je);
    free(u);
  }
  double(*rows)[10] = NULL;
  int nr = read_curves(dir, &rows);
  assert_true(nr >= 2);
  for (int i = 0; i < nr; i++) {
    assert_true(rows[i][2] > 0 && rows[i][3] > 0); /* volumes stay positive */
    for (int j = 4; j < 8; j++) assert_true(isfinite(rows[i][j]) && rows[i][j] >= 0);
  }
  double vmin = INFINITY, jpmin = INFINITY;
  for (int i = 0; i < nr; i++) {
    vmin = fmin(vmin, rows[i][2]);
    jpmin = fmin(jpmin, rows[i][7]);
  }
  fprintf(stderr, "%s: %d steps, V/V0 at the end %.4f (min %.4f), breast %.4f, cavity J^p mean "
          "min %.4f\n", dir, nr - 1, rows[nr - 1][2], vmin, rows[nr - 1][3], jpmin);
  /* The calibrated model's contraction is really exercised: measured smallest V/V0 under
   * harbin2023 0.17 (fast) to 0.42 (flat) on these boxes; the old cbm2023-code constants
   * barely contract (V/V0 ~0.98, issue 8).  0.6 leaves room for solver changes. */
  assert_true(vmin < 0.6);
  free(rows);
  free(t);
}

static void run_case(const char *name, const box_case *b, const bcs_params *par, double until,
                     double max_dt) {
  char dir[4200];
  test_tmpdir(dir, sizeof dir, name);
  assert_true(box_run_folder(dir, b) > 0);
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = until;
  o.max_dt_h = max_dt;
  o.params = par;
  o.verbose = getenv("BCS_TEST_VERBOSE") ? 1 : 0;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_solver_run(dir, &o, &e);
  if (rc) fprintf(stderr, "%s: %s\n", name, e.msg);
  assert_int_equal(rc, 0);
  check_run(dir, until, par == NULL);
}

static void base(box_case *b) {
  box_case_default(b); /* 40 x 40 x 30 mm breast on a 10 mm slab, 6 x 6 x 6 cubes */
}

static void test_cbvp20_near_skin(void **s) {
  (void)s;
  box_case b;
  base(&b);
  b.hi[2] = 40;
  b.n[2] = 8;
  double V = 40.0 * 40.0 * 40.0, r = cbrt(0.20 * V * 3.0 / (4.0 * 3.14159265358979));
  b.semi[0] = b.semi[1] = b.semi[2] = r; /* 14.5 mm */
  b.centre[2] = 40.0 - 3.0 - r;          /* 3 mm below the skin */
  run_case("hard_cbvp20_skin", &b, NULL, 400, 0);
}

static void test_chest_wall(void **s) {
  (void)s;
  box_case b;
  base(&b);
  b.centre[2] = 3.0 + b.semi[2];
  run_case("hard_chest_wall", &b, NULL, 400, 0);
}

static void test_flattened(void **s) {
  (void)s;
  box_case b;
  base(&b);
  b.semi[0] = b.semi[1] = 12;
  b.semi[2] = 4;
  run_case("hard_flat", &b, NULL, 400, 0);
}

static void test_soft(void **s) {
  (void)s;
  box_case b;
  base(&b);
  b.fibro = 0.05;
  run_case("hard_soft", &b, NULL, 400, 0);
}

static void test_fast_traction_plasticity(void **s) {
  (void)s;
  box_case b;
  base(&b);
  bcs_params p;
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_params_named("harbin2023", &p, &e), 0);
  double E = 0.7 * 0.010 + 0.3 * 0.040;
  bcs_params_set_stiffness(&p, E, 0.49);
  double ratio = p.t_rho_c / p.t_rho;
  p.t_rho = 5.44947e-7;
  p.t_rho_c = ratio * p.t_rho;
  p.tau_lp = 0.00485;
  run_case("hard_fast", &b, &p, 400, 0);
}

static void test_max_dt_48(void **s) {
  (void)s;
  box_case b;
  base(&b);
  run_case("hard_maxdt48", &b, NULL, 2688, 48);
}

int main(int argc, char **argv) {
  const struct CMUnitTest all[] = {
      cmocka_unit_test(test_cbvp20_near_skin), cmocka_unit_test(test_chest_wall),
      cmocka_unit_test(test_flattened),        cmocka_unit_test(test_soft),
      cmocka_unit_test(test_fast_traction_plasticity), cmocka_unit_test(test_max_dt_48),
  };
  /* argv[1] = "a" or "b" runs one half (two CTest entries, so ctest -j2 runs them in
   * parallel); no argument runs all. */
  if (argc > 1 && !strcmp(argv[1], "a"))
    return _cmocka_run_group_tests("hard_a", all, 3, NULL, NULL);
  if (argc > 1 && !strcmp(argv[1], "b"))
    return _cmocka_run_group_tests("hard_b", all + 3, 3, NULL, NULL);
  return cmocka_run_group_tests(all, NULL, NULL);
}
