/* test_hard_patient.c - the hard cases of issue 4 on REAL patient geometry (hemisphere breast +
 * chest-wall slab + cavity from the gmsh mesher, coarse fidelity), through the real pipeline:
 * bcs_inputs_parse on an argv array (as `bcsplan mesh` would see it) -> DIR/patient.json ->
 * bcs_mesher_run -> bcs_stiffness_run -> bcs_solver_run, all in-process.  The box analogues
 * are in test_healing_hard.c.
 *
 * Cases (issue 4):
 *   cbvp20_skin : --cbvp 20 --location UOQ; a 20 % cavity (r = 39.8 mm in an 85.8 mm
 *                 hemisphere) fits only in a small cap around the axis, so --depth r + 3 mm
 *                 and --distance 2 put it ~3 mm under the skin (and ~3.1 mm above the wall)
 *   chest_wall  : --cbvp 3 --clock 9:00 --distance 30 --depth chosen so that the centre
 *                 height is r + 3 mm (cavity ~3 mm above the chest wall)
 *   flat        : --cavity ellipsoid --axes 2:2:0.6 (reference volume, nearest fitting point)
 *   soft        : --fibroglandular 5 (E = 11.5 kPa)
 *   fast        : reference patient, opts.params with t_rho = 5.44947e-7 MPa (top of its
 *                 range), t_rho_c = 3.28571 t_rho, tau_lp = 0.00485 (bottom of its range)
 *   maxdt48     : reference patient, --max-dt 48, the full 16 weeks (2688 h)
 * The first five run to 500 h: past the early dynamics (c decays with d_c = 0.01 /h, so at
 * 500 h it is below 1 % of its peak, and the proliferation peak is before 384 h).
 *
 * Every case must finish (solve.json status complete, t_reached_h == until) with, at every
 * saved step of fields.h5: u, rho, c, phi, Jp, Je finite; rho, c, phi >= 0; Jp, Je > 0; the
 * deformed volume of every element (all regions) positive (coarse meshes are tet4, so
 * det F = deformed / reference corner volume is exact); and in curves.csv every value finite
 * and 0 < cavity_volume_fraction < 1.2.  The thresholds are the physical admissibility
 * bounds themselves (no tolerance): any NaN, negative concentration or inverted element fails.
 *
 * argv[1] = a | b | c runs one third (three CTest entries for ctest -j2); no argument runs all.
 * env BCS_TEST_VERBOSE=1 prints one line per solver step.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <json-c/json.h>

#include "bcs_kernels.h"
#include "bcs_mesher.h"
#include "bcs_pipeline.h"
#include "test_healing_util.h"
#include "test_params_util.h"

#define PI 3.14159265358979323846
#define UNTIL_SHORT_H 500.0

/* One line per case, printed at the end of each group (the figures of the report). */
static char g_summary[16][256];
static int g_nsummary;
static const char *g_group = "all";

/* Signed volume of the tetrahedron of corners a, b, c, d. */
static double tet_vol(const double *a, const double *b, const double *c, const double *d) {
  double u[3], v[3], w[3];
  for (int i = 0; i < 3; i++) {
    u[i] = b[i] - a[i];
    v[i] = c[i] - a[i];
    w[i] = d[i] - a[i];
  }
  return (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
          u[2] * (v[0] * w[1] - v[1] * w[0])) / 6.0;
}

/* Read a dataset that must exist with exactly n values. */
static double *need(const char *h5, const char *name, int64_t n) {
  double *x = NULL;
  int64_t got = read_h5_doubles(h5, name, &x);
  if (got != n) fprintf(stderr, "%s: %s has %lld values, expected %lld\n", h5, name,
                        (long long)got, (long long)n);
  assert_true(got == n);
  return x;
}

/* Check every saved step of fields.h5; returns the smallest det F (deformed / reference
 * volume) of any element at any step. */
static double check_fields(const char *dir, double until) {
  char h5[4300], mp[4300];
  bcs_err e;
  bcs_err_clear(&e);
  bcs_path(h5, sizeof h5, dir, "fields.h5");
  bcs_path(mp, sizeof mp, dir, "mesh.h5");
  bcs_mesh m;
  int rc = bcs_mesh_read_h5(&m, mp, &e);
  if (rc) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(rc, 0);
  const int64_t N = m.nnodes, E = m.nelem;
  double *v0 = malloc(sizeof(double) * (size_t)E), *xd = malloc(sizeof(double) * 3 * (size_t)N);
  for (int64_t k = 0; k < E; k++) {
    const int64_t *c = m.cells + k * m.npe;
    v0[k] = tet_vol(m.x + 3 * c[0], m.x + 3 * c[1], m.x + 3 * c[2], m.x + 3 * c[3]);
    assert_true(v0[k] > 0);
  }
  double *t = NULL;
  int64_t K = read_h5_doubles(h5, "/times", &t);
  assert_true(K >= 2);
  if (fabs(t[K - 1] - until) > 1e-9) fprintf(stderr, "%s: last saved time %.9g h, expected %g\n",
                                             dir, t[K - 1], until);
  assert_true(fabs(t[K - 1] - until) <= 1e-9);
  double detmin = INFINITY;
  long long nbad = 0;
  for (int64_t s = 0; s < K; s++) {
    char nm[80];
#define FIELD(var, name, n)                                          \
    snprintf(nm, sizeof nm, "/step_%06lld/%s", (long long)s, name); \
    double *var = need(h5, nm, n)
    FIELD(u, "u", 3 * N);
    FIELD(rho, "rho", N);
    FIELD(c, "c", N);
    FIELD(phi, "phi", E);
    FIELD(jp, "Jp", E);
    FIELD(je, "Je", E);
#undef FIELD
    for (int64_t a = 0; a < N; a++) {
      int ok = isfinite(u[3 * a]) && isfinite(u[3 * a + 1]) && isfinite(u[3 * a + 2]) &&
               isfinite(rho[a]) && rho[a] >= 0 && isfinite(c[a]) && c[a] >= 0;
      if (!ok && nbad++ < 10)
        fprintf(stderr, "%s t = %g h node %lld: u (%g %g %g) rho %g c %g\n", dir, t[s],
                (long long)a, u[3 * a], u[3 * a + 1], u[3 * a + 2], rho[a], c[a]);
      for (int i = 0; i < 3; i++) xd[3 * a + i] = m.x[3 * a + i] + u[3 * a + i];
    }
    for (int64_t k = 0; k < E; k++) {
      const int64_t *cc = m.cells + k * m.npe;
      double J = tet_vol(xd + 3 * cc[0], xd + 3 * cc[1], xd + 3 * cc[2], xd + 3 * cc[3]) / v0[k];
      if (J < detmin) detmin = J;
      int ok = isfinite(phi[k]) && phi[k] >= 0 && isfinite(jp[k]) && jp[k] > 0 &&
               isfinite(je[k]) && je[k] > 0 && isfinite(J) && J > 0;
      if (!ok && nbad++ < 10)
        fprintf(stderr, "%s t = %g h element %lld (region %d): phi %g Jp %g Je %g det F %g\n",
                dir, t[s], (long long)k, (int)m.region[k], phi[k], jp[k], je[k], J);
    }
    free(u);
    free(rho);
    free(c);
    free(phi);
    free(jp);
    free(je);
  }
  if (nbad) fprintf(stderr, "%s: %lld inadmissible values\n", dir, nbad);
  assert_true(nbad == 0);
  free(t);
  free(v0);
  free(xd);
  bcs_mesh_free(&m);
  return detmin;
}

/* curves.csv: every value finite, 0 < cavity_volume_fraction < 1.2; returns the rows; *vmin
 * receives the smallest cavity volume fraction. */
static int check_curves(const char *dir, double until, double *vmin, double *vend) {
  char path[4300], line[2048];
  bcs_path(path, sizeof path, dir, "curves.csv");
  FILE *f = fopen(path, "r");
  assert_non_null(f);
  assert_non_null(fgets(line, sizeof line, f));
  assert_true(!strncmp(line, "time_h,dt_h,cavity_volume_fraction,", 35));
  int n = 0;
  double tlast = -1;
  *vmin = INFINITY;
  while (fgets(line, sizeof line, f)) {
    double v[10];
    int got = sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2],
                     &v[3], &v[4], &v[5], &v[6], &v[7], &v[8], &v[9]);
    if (got != 10) fprintf(stderr, "%s row %d: %d fields: %s", path, n + 1, got, line);
    assert_int_equal(got, 10);
    int ok = 1;
    for (int j = 0; j < 10; j++) ok = ok && isfinite(v[j]);
    ok = ok && v[2] > 0 && v[2] < 1.2 && v[3] > 0;
    if (!ok) fprintf(stderr, "%s row %d inadmissible: %s", path, n + 1, line);
    assert_true(ok);
    if (v[2] < *vmin) *vmin = v[2];
    *vend = v[2];
    tlast = v[0];
    n++;
  }
  fclose(f);
  assert_true(n >= 2);
  assert_true(fabs(tlast - until) <= 1e-9);
  return n;
}

static void check_solve_json(const char *dir, double until, double *wall, int *steps) {
  char path[4300];
  bcs_err e;
  bcs_err_clear(&e);
  bcs_path(path, sizeof path, dir, "solve.json");
  void *vo = NULL;
  int rc = bcs_json_read_file(path, BCS_EIO, &vo, &e);
  if (rc) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(rc, 0);
  json_object *o = vo, *v;
  assert_true(json_object_object_get_ex(o, "status", &v));
  if (strcmp(json_object_get_string(v), "complete"))
    fprintf(stderr, "%s: status %s\n", path, json_object_get_string(v));
  assert_string_equal(json_object_get_string(v), "complete");
  assert_true(json_object_object_get_ex(o, "t_reached_h", &v));
  double tr = json_object_get_double(v);
  if (fabs(tr - until) > 1e-9) fprintf(stderr, "%s: t_reached_h %.12g, until %g\n", path, tr, until);
  assert_true(fabs(tr - until) <= 1e-9);
  *wall = json_object_object_get_ex(o, "wall_s", &v) ? json_object_get_double(v) : NAN;
  *steps = json_object_object_get_ex(o, "steps", &v) ? json_object_get_int(v) : -1;
  json_object_put(o);
}

typedef struct hard_case {
  const char *name;
  const char *opts[16]; /* options after `bcsplan mesh --out DIR --fidelity coarse` */
  double until_h, max_dt_h;
  int fast_params;
} hard_case;

/* Parse the case with the real command-line parser and write DIR/patient.json. */
static void make_patient(const hard_case *hc, const char *dir, bcs_patient *p) {
  char until[32];
  snprintf(until, sizeof until, "%g", hc->until_h);
  char *argv[40];
  int argc = 0;
  argv[argc++] = "bcsplan";
  argv[argc++] = "mesh";
  argv[argc++] = "--out";
  argv[argc++] = (char *)dir;
  argv[argc++] = "--fidelity";
  argv[argc++] = "coarse";
  argv[argc++] = "--until";
  argv[argc++] = until;
  for (int i = 0; hc->opts[i]; i++) argv[argc++] = (char *)hc->opts[i];
  argv[argc] = NULL;
  bcs_cli cli;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_inputs_parse(argc, argv, &cli, p, &e);
  if (rc) fprintf(stderr, "%s: bcs_inputs_parse: %s\n", hc->name, e.msg);
  assert_int_equal(rc, 0);
  assert_int_equal(cli.command, BCS_CMD_MESH);
  char cmd[4400], path[4300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  assert_int_equal(system(cmd), 0);
  assert_int_equal(bcs_mkdirs(dir, &e), 0);
  bcs_path(path, sizeof path, dir, "patient.json");
  rc = bcs_patient_write_json(p, path, &e);
  if (rc) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(rc, 0);
  fprintf(stderr,
          "[%s] cbvp %.3f %%, %s, centre (%.2f %.2f %.2f) mm, semi-axes (%.2f %.2f %.2f) mm, "
          "clearance %.3f mm (skin), %.3f mm (chest wall), f %.2f, E %.2f kPa, until %g h, "
          "max_dt %g h\n",
          hc->name, p->cbvp_pct, p->location, p->centre_mm[0], p->centre_mm[1], p->centre_mm[2],
          p->semi_axes_mm[0], p->semi_axes_mm[1], p->semi_axes_mm[2],
          p->breast_radius_mm - bcs_ellipsoid_max_distance(p->centre_mm, p->semi_axes_mm),
          p->centre_mm[2] - p->semi_axes_mm[2], p->fibro_frac, 1e3 * p->E_MPa, p->until_h,
          p->max_dt_h);
}

static void run_case(const hard_case *hc, void (*check_patient)(const bcs_patient *)) {
  char dir[4200], cache[4200];
  test_tmpdir(dir, sizeof dir, hc->name);
  /* One mesh cache per CTest entry (the entries run concurrently; soft, fast and maxdt48 share
   * the reference geometry). */
  char cname[64];
  snprintf(cname, sizeof cname, "hard_patient_mesh_cache_%s", g_group);
  test_tmpdir(cache, sizeof cache, cname);
  setenv("BCS_CACHE_DIR", cache, 1);
  double w0 = bcs_wtime();
  bcs_patient p;
  make_patient(hc, dir, &p);
  if (check_patient) check_patient(&p);
  bcs_err e;
  bcs_err_clear(&e);
  bcs_mesh_info info;
  int rc = bcs_mesher_run(&p, dir, 0, &info, &e);
  if (rc) fprintf(stderr, "%s: bcs_mesher_run: %s\n", hc->name, e.msg);
  assert_int_equal(rc, 0);
  rc = bcs_stiffness_run(dir, &e);
  if (rc) fprintf(stderr, "%s: bcs_stiffness_run: %s\n", hc->name, e.msg);
  assert_int_equal(rc, 0);
  double w1 = bcs_wtime();

  bcs_params par;
  if (hc->fast_params) {
    test_params_cbm2023(&par);
    bcs_params_set_stiffness(&par, p.E_MPa, p.nu);
    par.t_rho = 5.44947e-7;
    par.t_rho_c = 3.28571 * par.t_rho;
    par.tau_lp = 0.00485;
  }
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = hc->until_h;
  o.max_dt_h = hc->max_dt_h;
  o.params = hc->fast_params ? &par : NULL;
  o.nthreads = 1; /* two CTest entries share the two cores */
  o.verbose = getenv("BCS_TEST_VERBOSE") ? 1 : 0;
  rc = bcs_solver_run(dir, &o, &e);
  if (rc) fprintf(stderr, "%s: bcs_solver_run: %s\n", hc->name, e.msg);
  assert_int_equal(rc, 0);
  double w2 = bcs_wtime();

  double wall;
  int steps;
  check_solve_json(dir, hc->until_h, &wall, &steps);
  double vmin, vend = NAN;
  int rows = check_curves(dir, hc->until_h, &vmin, &vend);
  double detmin = check_fields(dir, hc->until_h);
  snprintf(g_summary[g_nsummary++ % 16], sizeof g_summary[0],
           "%-12s %5lld nodes %5lld tets%s | mesh %5.1f s solve %6.1f s | %4d steps (%d rows) "
           "to %g h | V/V0 min %.4f end %.4f | det F min %.4f",
           hc->name, info.nnodes, info.nelem, info.cached ? " (cached)" : "", w1 - w0, w2 - w1,
           steps, rows, hc->until_h, vmin, vend, detmin);
  fprintf(stderr, "%s\n", g_summary[(g_nsummary - 1) % 16]);
}

/* ---- case 1: CBVP 20 % near the skin ---- */
static char g_depth1[32];
static void check_skin(const bcs_patient *p) {
  double skin = p->breast_radius_mm - bcs_ellipsoid_max_distance(p->centre_mm, p->semi_axes_mm);
  assert_true(fabs(p->cbvp_pct - 20.0) < 1e-9);
  assert_true(skin >= 3.0 && skin < 3.1); /* "3 mm near the skin" */
}
static void test_cbvp20_near_skin(void **s) {
  (void)s;
  /* sphere r = R (cbvp/200)^(1/3); skin clearance = depth - r; 0.02 mm above the 3 mm margin
   * so that rounding of the fit test cannot reject it. */
  double r = BCS_REF_BREAST_RADIUS_MM * cbrt(20.0 / 200.0);
  snprintf(g_depth1, sizeof g_depth1, "%.4f", r + 3.02);
  hard_case hc = {"hp_cbvp20_skin",
                  {"--cbvp", "20", "--location", "UOQ", "--depth", g_depth1, "--distance", "2",
                   NULL},
                  UNTIL_SHORT_H, 0, 0};
  run_case(&hc, check_skin);
}

/* ---- case 2: cavity 3 mm above the chest wall ---- */
static char g_depth2[32];
static void check_wall(const bcs_patient *p) {
  double wall = p->centre_mm[2] - p->semi_axes_mm[2];
  assert_true(wall >= 3.0 && wall < 3.1);
  assert_true(fabs(p->clock_h - 9.0) < 1e-9);
}
static void test_chest_wall(void **s) {
  (void)s;
  /* height h = r + 3.02 at distance D = 30 from the axis: depth = R - sqrt(D^2 + h^2). */
  double R = BCS_REF_BREAST_RADIUS_MM, r = R * cbrt(3.0 / 200.0), h = r + 3.02, D = 30.0;
  snprintf(g_depth2, sizeof g_depth2, "%.4f", R - sqrt(D * D + h * h));
  hard_case hc = {"hp_chest_wall",
                  {"--cbvp", "3", "--clock", "9:00", "--distance", "30", "--depth", g_depth2,
                   NULL},
                  UNTIL_SHORT_H, 0, 0};
  run_case(&hc, check_wall);
}

/* ---- case 3: flattened ellipsoid ---- */
static void check_flat(const bcs_patient *p) {
  assert_int_equal(p->cavity_shape, BCS_CAVITY_ELLIPSOID);
  assert_true(p->semi_axes_mm[2] < 0.35 * p->semi_axes_mm[0]);
}
static void test_flattened(void **s) {
  (void)s;
  hard_case hc = {"hp_flat", {"--cavity", "ellipsoid", "--axes", "2:2:0.6", NULL},
                  UNTIL_SHORT_H, 0, 0};
  run_case(&hc, check_flat);
}

/* ---- case 4: very soft breast ---- */
static void check_soft(const bcs_patient *p) {
  assert_true(fabs(p->fibro_frac - 0.05) < 1e-12);
  assert_true(fabs(p->E_MPa - 0.0115) < 1e-12); /* 0.95 x 10 kPa + 0.05 x 40 kPa */
}
static void test_soft(void **s) {
  (void)s;
  hard_case hc = {"hp_soft", {"--fibroglandular", "5", NULL}, UNTIL_SHORT_H, 0, 0};
  run_case(&hc, check_soft);
}

/* ---- case 5: fast traction, fast plastic relaxation ---- */
static void test_fast(void **s) {
  (void)s;
  hard_case hc = {"hp_fast", {NULL}, UNTIL_SHORT_H, 0, 1};
  run_case(&hc, NULL);
}

/* ---- case 6: user maximum step 48 h over 16 weeks ---- */
static void check_maxdt(const bcs_patient *p) { assert_true(p->max_dt_h == 48.0); }
static void test_max_dt_48(void **s) {
  (void)s;
  hard_case hc = {"hp_maxdt48", {"--max-dt", "48", NULL}, 2688.0, 48.0, 0};
  run_case(&hc, check_maxdt);
}

static int print_summary(void **s) {
  (void)s;
  for (int i = 0; i < g_nsummary && i < 16; i++) fprintf(stderr, "SUMMARY %s\n", g_summary[i]);
  return 0;
}

int main(int argc, char **argv) {
  /* Groups balanced for two cores: a = 16-week 48 h-cap run, b = the two located cavities,
   * c = the three reference-location cases (shared cached mesh for soft and fast). */
  const struct CMUnitTest a[] = {cmocka_unit_test(test_max_dt_48)};
  const struct CMUnitTest b[] = {cmocka_unit_test(test_cbvp20_near_skin),
                                 cmocka_unit_test(test_chest_wall)};
  const struct CMUnitTest c[] = {cmocka_unit_test(test_flattened), cmocka_unit_test(test_soft),
                                 cmocka_unit_test(test_fast)};
  const char *g = argc > 1 ? argv[1] : "";
  if (*g) g_group = g;
  int rc = 0;
  if (!*g || !strcmp(g, "a")) rc |= _cmocka_run_group_tests("hard_patient_a", a, 1, NULL, print_summary);
  if (!*g || !strcmp(g, "b")) rc |= _cmocka_run_group_tests("hard_patient_b", b, 2, NULL, print_summary);
  if (!*g || !strcmp(g, "c")) rc |= _cmocka_run_group_tests("hard_patient_c", c, 3, NULL, print_summary);
  return rc;
}
