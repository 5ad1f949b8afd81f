/* test_healing.c - the coupled healing simulation on small box meshes (issue 4):
 *   - results writer and checkpoint round trip (layout of bcs_solver.h);
 *   - intact tissue stays healthy for 16 weeks;
 *   - save times are hit exactly and outputs are complete;
 *   - checkpoint/resume repeats an uninterrupted run; two runs are identical;
 *   - tet4 F-bar patches remove the volumetric locking of the coupled t = 0+ equilibrium.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "bcs_kernels.h"
#include "bcs_results.h"
#include "test_healing_util.h"
#include "test_params_util.h"

static int file_equal(const char *a, const char *b) {
  char *ta = NULL, *tb = NULL;
  size_t na = 0, nb = 0;
  bcs_err e;
  if (bcs_read_text(a, &ta, &na, &e) || bcs_read_text(b, &tb, &nb, &e)) {
    free(ta);
    free(tb);
    return 0;
  }
  int eq = na == nb && memcmp(ta, tb, na) == 0;
  free(ta);
  free(tb);
  return eq;
}

static double json_number(const char *dir, const char *key) {
  char path[4200], *t = NULL;
  bcs_err e;
  snprintf(path, sizeof path, "%s/solve.json", dir);
  if (bcs_read_text(path, &t, NULL, &e)) return NAN;
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  char *s = strstr(t, pat);
  double v = s ? atof(s + strlen(pat)) : NAN;
  free(t);
  return v;
}

static int json_has(const char *dir, const char *text) {
  char path[4200], *t = NULL;
  bcs_err e;
  snprintf(path, sizeof path, "%s/solve.json", dir);
  if (bcs_read_text(path, &t, NULL, &e)) return 0;
  int r = strstr(t, text) != NULL;
  free(t);
  return r;
}

/* ---------------------------------------------------------------- writer round trip */

static void test_results_checkpoint_roundtrip(void **state) {
  (void)state;
  char dir[4200];
  test_tmpdir(dir, sizeof dir, "healing_roundtrip");
  box_case b;
  box_case_default(&b);
  b.n[0] = b.n[1] = b.n[2] = 2;
  assert_true(box_run_folder(dir, &b) >= 0);
  bcs_mesh m;
  bcs_err e;
  char path[4200];
  assert_int_equal(bcs_mesh_read_h5(&m, bcs_path(path, sizeof path, dir, "mesh.h5"), &e), 0);
  int64_t N = m.nnodes, E = m.nelem;
  double *u = calloc(3 * N, sizeof(double)), *r = calloc(N, sizeof(double)),
         *c = calloc(N, sizeof(double)), *ph = calloc(E, sizeof(double)),
         *a0 = calloc(3 * E, sizeof(double));
  for (int64_t i = 0; i < 3 * N; i++) u[i] = 0.001 * (double)i;
  for (int64_t i = 0; i < N; i++) r[i] = (double)i;
  for (int64_t i = 0; i < E; i++) ph[i] = 1.0 / (1.0 + (double)i);
  for (int64_t i = 0; i < E; i++) a0[3 * i] = 1.0;
  bcs_results *R;
  assert_int_equal(bcs_results_create(&R, dir, &m, &e), 0);
  assert_int_equal(bcs_results_write_intact(R, u, &e), 0);
  bcs_result_fields f = {u, r, c, ph, ph, ph, ph, a0};
  assert_int_equal(bcs_results_write_step(R, 0.0, &f, &e), 0);
  assert_int_equal(bcs_results_write_step(R, 168.0, &f, &e), 0);
  double sc[3] = {1.5, 2.5, 3.5};
  bcs_ckpt_var v[] = {{"scalars", sc, 3}, {"u", u, 3 * N}};
  assert_int_equal(bcs_checkpoint_write(dir, v, 2, "time_h\n0\n", R, &e), 0);
  bcs_results_destroy(R); /* as if killed: fields.h5.tmp stays, no fields.h5 */
  assert_false(bcs_exists(bcs_path(path, sizeof path, dir, "fields.h5")));
  /* resume: a fresh writer gets the saved steps back from the checkpoint */
  double sc2[3] = {0, 0, 0};
  double *u2 = calloc(3 * N, sizeof(double));
  bcs_ckpt_var v2[] = {{"scalars", sc2, 3}, {"u", u2, 3 * N}};
  char *curves = NULL;
  assert_int_equal(bcs_results_create(&R, dir, &m, &e), 0);
  assert_int_equal(bcs_checkpoint_read(dir, v2, 2, &curves, R, &e), 0);
  assert_string_equal(curves, "time_h\n0\n");
  assert_memory_equal(sc, sc2, sizeof sc);
  assert_memory_equal(u, u2, 3 * N * sizeof(double));
  assert_int_equal(bcs_results_nsaved(R), 2);
  /* a size mismatch is a clear error */
  free(curves);
  curves = NULL;
  bcs_ckpt_var v3[] = {{"scalars", sc2, 4}};
  assert_int_equal(bcs_checkpoint_read(dir, v3, 1, &curves, NULL, &e), BCS_ESTATE);
  assert_non_null(strstr(e.msg, "scalars"));
  assert_int_equal(bcs_results_write_step(R, 336.0, &f, &e), 0);
  assert_int_equal(bcs_results_commit(R, &e), 0);
  bcs_results_destroy(R);
  /* layout of bcs_solver.h */
  char h5[4200];
  bcs_path(h5, sizeof h5, dir, "fields.h5");
  double *t = NULL, *x = NULL;
  assert_int_equal(read_h5_doubles(h5, "/times", &t), 3);
  assert_true(t[0] == 0.0 && t[1] == 168.0 && t[2] == 336.0);
  assert_int_equal(read_h5_doubles(h5, "/step_000001/rho", &x), N);
  assert_memory_equal(x, r, N * sizeof(double));
  free(x);
  assert_int_equal(read_h5_doubles(h5, "/intact/u", &x), 3 * N);
  free(x);
  assert_int_equal(read_h5_doubles(h5, "/step_000002/a0", &x), 3 * E);
  free(x);
  assert_int_equal(read_h5_doubles(h5, "/mesh/nodes", &x), 3 * N);
  free(x);
  char *xd = NULL;
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, dir, "fields.xdmf"), &xd, NULL, &e), 0);
  assert_non_null(strstr(xd, "CollectionType=\"Temporal\""));
  assert_non_null(strstr(xd, "<Time Value=\"336\"/>"));
  assert_non_null(strstr(xd, "fields.h5:/step_000002/phi"));
  free(xd);
  free(t);
  free(curves);
  free(u);
  free(u2);
  free(r);
  free(c);
  free(ph);
  free(a0);
  bcs_mesh_free(&m);
}

/* ---------------------------------------------------------------- runs */

static int g_time_order = 0; /* bcs_solve_opts.time_order of run() (0: the default) */

static int run(const char *dir, double until, double max_dt, int stop_after, int resume) {
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.time_order = g_time_order;
  o.until_h = until;
  o.max_dt_h = max_dt;
  o.stop_after_steps = stop_after;
  o.resume = resume;
  o.checkpoint_every = 5;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_solver_run(dir, &o, &e);
  if (rc && !(stop_after && rc == BCS_ESTATE)) fprintf(stderr, "run %s: %s\n", dir, e.msg);
  return rc;
}

/* Intact tissue (no cavity): after the t = 0+ equilibration nothing may drift beyond what the
 * mechanosensing switch H(Je) explains.  The healthy state is steady only at H = 0; at Je <= 1,
 * H <= H(1) = 1/(1 + e^5) = 6.7e-3, which drives (r = rho/rho_phys):
 *   rho: dr/dt = p_rho r [(1 + H/2)(1 - r/10) - 0.9] ~ 0.45 p_rho H = 2.7e-6 /h at r = 1, so at
 *        most 0.73 % in 2688 h (the steady state r = 1.03 is far slower to reach): bound 1 %;
 *   phi: steady shift (H + dr)/(1 + 1/(K_phi_rho + 1)) <= (0.0067 + 0.0073)/1.485 = 0.94 %
 *        (relaxation time 1/(1.485 d_phi) = 690 h, so it is nearly reached): bound 1 %;
 *   c:   production p_c_e H rho/K_c_c = 2.0e-15 g/mm^3/h against decay d_c: steady
 *        c/c_max = 2.0e-9: bound 5e-9.
 * A real coupling error (wrong sign, unbalanced source, the cavity state leaking in) gives
 * drifts orders of magnitude above these. */
static void test_intact_16_weeks(void **state) {
  (void)state;
  char dir[4200], h5[4200];
  test_tmpdir(dir, sizeof dir, "healing_intact");
  box_case b;
  box_case_default(&b);
  b.semi[0] = b.semi[1] = b.semi[2] = 0;
  b.n[0] = b.n[1] = 4;
  b.n[2] = 3;
  assert_true(box_run_folder(dir, &b) >= 0);
  assert_int_equal(run(dir, 2688, 0, 0, 0), 0);
  assert_true(json_has(dir, "\"status\": \"complete\""));
  bcs_path(h5, sizeof h5, dir, "fields.h5");
  double *t = NULL;
  int64_t K = read_h5_doubles(h5, "/times", &t);
  assert_true(K >= 17);
  assert_true(fabs(t[K - 1] - 2688.0) < 1e-9);
  char name[64];
  snprintf(name, sizeof name, "/step_%06d/rho", (int)(K - 1));
  double *rho = NULL, *c = NULL, *phi = NULL;
  int64_t N = read_h5_doubles(h5, name, &rho);
  snprintf(name, sizeof name, "/step_%06d/c", (int)(K - 1));
  assert_int_equal(read_h5_doubles(h5, name, &c), N);
  snprintf(name, sizeof name, "/step_%06d/phi", (int)(K - 1));
  int64_t E = read_h5_doubles(h5, name, &phi);
  assert_true(N > 0 && E > 0);
  bcs_params p;
  test_params_cbm2023(&p);
  double drho = 0, dc = 0, dphi = 0;
  for (int64_t i = 0; i < N; i++) {
    drho = fmax(drho, fabs(rho[i] / p.rho_phys - 1.0));
    dc = fmax(dc, fabs(c[i]) / p.c_max);
  }
  for (int64_t k = 0; k < E; k++) dphi = fmax(dphi, fabs(phi[k] - 1.0));
  fprintf(stderr, "intact 16 weeks: max |rho/rho_phys - 1| = %.3e, max c/c_max = %.3e, "
          "max |phi - 1| = %.3e\n", drho, dc, dphi);
  assert_true(drho < 0.01);
  assert_true(dc < 5e-9);
  assert_true(dphi < 0.01);
  /* the healthy breast's volume after equilibration stays put (no remodelling drive) */
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_true(n > 2);
  fprintf(stderr, "intact: breast V/V0 at 0+ %.6f, at 16 weeks %.6f, %d rows\n", rows[0][3],
          rows[n - 1][3], n);
  assert_true(fabs(rows[n - 1][3] - rows[0][3]) < 0.01);
  assert_true(isnan(rows[0][2])); /* no cavity */
  free(rows);
  free(t);
  free(rho);
  free(c);
  free(phi);
}

/* Save times: every 168 h and 384 h are hit exactly, the curve has one row per accepted
 * step, solve.json is consistent. */
static void test_save_times_and_outputs(void **state) {
  (void)state;
  char dir[4200], h5[4200];
  test_tmpdir(dir, sizeof dir, "healing_save");
  box_case b;
  box_case_default(&b);
  assert_true(box_run_folder(dir, &b) > 0);
  assert_int_equal(run(dir, 400, 0, 0, 0), 0);
  bcs_path(h5, sizeof h5, dir, "fields.h5");
  double *t = NULL;
  int64_t K = read_h5_doubles(h5, "/times", &t);
  assert_int_equal(K, 5); /* 0, 168, 336, 384, 400 */
  assert_true(t[0] == 0.0 && t[1] == 168.0 && t[2] == 336.0 && t[3] == 384.0 && t[4] == 400.0);
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_int_equal(n, (int)json_number(dir, "steps") + 1);
  int hit168 = 0, hit384 = 0;
  for (int i = 0; i < n; i++) {
    if (rows[i][0] == 168.0) hit168 = 1;
    if (rows[i][0] == 384.0) hit384 = 1;
    if (i) assert_true(rows[i][0] > rows[i - 1][0]);
    if (i) assert_true(fabs(rows[i][0] - rows[i - 1][0] - rows[i][1]) < 1e-9);
    assert_true(rows[i][2] > 0 && rows[i][3] > 0);
    assert_true(rows[i][4] >= 0 && rows[i][5] >= 0 && rows[i][6] >= 0);
  }
  assert_true(hit168 && hit384);
  /* the chest-wall slab does not remodel: its microstructure is exactly the initial one */
  double *reg = NULL, *phi = NULL, *kap = NULL, *jp = NULL;
  int64_t E = read_h5_doubles(h5, "/mesh/region", &reg);
  assert_int_equal(read_h5_doubles(h5, "/step_000004/phi", &phi), E);
  assert_int_equal(read_h5_doubles(h5, "/step_000004/kappa", &kap), E);
  assert_int_equal(read_h5_doubles(h5, "/step_000004/Jp", &jp), E);
  int nslab = 0;
  for (int64_t k = 0; k < E; k++)
    if (reg[k] == BCS_REGION_CHEST) {
      nslab++;
      /* element averages of identical point values: equal up to the rounding of the
       * weighted mean */
      assert_true(fabs(phi[k] - 1.0) < 1e-14 && fabs(kap[k] - 1.0 / 3.0) < 1e-14 &&
                  fabs(jp[k] - 1.0) < 1e-14);
    }
  assert_true(nslab > 0);
  free(reg);
  free(phi);
  free(kap);
  free(jp);
  assert_true(json_has(dir, "\"status\": \"complete\""));
  assert_true(fabs(json_number(dir, "t_reached_h") - 400) < 1e-9);
  /* no temporary files left */
  char path[4200];
  assert_false(bcs_exists(bcs_path(path, sizeof path, dir, "fields.h5.tmp")));
  assert_false(bcs_exists(bcs_path(path, sizeof path, dir, "curves.csv.tmp")));
  free(rows);
  free(t);
}

/* Checkpoint/resume: a run stopped after 10 steps and resumed ends with the same curves.csv
 * (byte for byte) and the same final fields (bitwise) as an uninterrupted one; and two
 * uninterrupted runs are identical (determinism). */
static void test_resume_and_determinism(void **state) {
  (void)state;
  char d1[4200], d2[4200], d3[4200], a[4300], bb[4300];
  test_tmpdir(d1, sizeof d1, "healing_full");
  test_tmpdir(d2, sizeof d2, "healing_resumed");
  test_tmpdir(d3, sizeof d3, "healing_full2");
  box_case b;
  box_case_default(&b);
  const double until = 200;
  assert_true(box_run_folder(d1, &b) > 0);
  assert_true(box_run_folder(d2, &b) > 0);
  assert_true(box_run_folder(d3, &b) > 0);
  assert_int_equal(run(d1, until, 0, 0, 0), 0);
  assert_int_equal(run(d3, until, 0, 0, 0), 0);
  snprintf(a, sizeof a, "%s/curves.csv", d1);
  snprintf(bb, sizeof bb, "%s/curves.csv", d3);
  assert_true(file_equal(a, bb));
  int steps = (int)json_number(d1, "steps");
  assert_true(steps >= 12);
  /* stop after 10 steps (a checkpoint boundary), leaving no final files */
  assert_int_equal(run(d2, until, 0, 10, 0), BCS_ESTATE);
  char path[4200];
  assert_true(bcs_exists(bcs_path(path, sizeof path, d2, "checkpoint.h5")));
  assert_false(bcs_exists(bcs_path(path, sizeof path, d2, "fields.h5")));
  assert_false(bcs_exists(bcs_path(path, sizeof path, d2, "curves.csv")));
  assert_int_equal(run(d2, until, 0, 0, 1), 0);
  snprintf(bb, sizeof bb, "%s/curves.csv", d2);
  assert_true(file_equal(a, bb));
  assert_int_equal(json_number(d2, "steps"), steps);
  char h1[4200], h2[4200];
  bcs_path(h1, sizeof h1, d1, "fields.h5");
  bcs_path(h2, sizeof h2, d2, "fields.h5");
  double *t1 = NULL, *t2 = NULL;
  int64_t K = read_h5_doubles(h1, "/times", &t1);
  assert_int_equal(read_h5_doubles(h2, "/times", &t2), K);
  static const char *names[] = {"u", "rho", "c", "phi", "kappa", "Jp", "Je", "a0"};
  for (int64_t k = 0; k < K; k++)
    for (int i = 0; i < 8; i++) {
      char nm[64];
      double *x1, *x2;
      snprintf(nm, sizeof nm, "/step_%06d/%s", (int)k, names[i]);
      int64_t n1 = read_h5_doubles(h1, nm, &x1);
      assert_true(n1 > 0);
      assert_int_equal(read_h5_doubles(h2, nm, &x2), n1);
      assert_memory_equal(x1, x2, (size_t)n1 * sizeof(double));
      free(x1);
      free(x2);
    }
  free(t1);
  free(t2);
}

/* The thread count does not change the results: the per-point loops are split statically
 * and write only their own points, the assembly goes colour by colour (one contribution per
 * matrix entry and colour), reductions run in index order on the caller; so 1, 2 and 3
 * threads give byte-identical curves.csv and fields.  (Fails if any loop's result depended
 * on its split, e.g. a reduction summed per thread.) */
static void test_threads_identical(void **state) {
  (void)state;
  char d[3][4200], a[4300], bb[4300];
  static const char *nm[3] = {"healing_thr1", "healing_thr2", "healing_thr3"};
  box_case b;
  box_case_default(&b);
  for (int t = 0; t < 3; t++) {
    test_tmpdir(d[t], sizeof d[t], nm[t]);
    assert_true(box_run_folder(d[t], &b) > 0);
    bcs_solve_opts o;
    bcs_solve_opts_default(&o);
    o.until_h = 120;
    o.nthreads = t + 1;
    bcs_err e;
    bcs_err_clear(&e);
    int rc = bcs_solver_run(d[t], &o, &e);
    if (rc) fprintf(stderr, "threads %d: %s\n", t + 1, e.msg);
    assert_int_equal(rc, 0);
    assert_int_equal((int)json_number(d[t], "nthreads"), t + 1);
  }
  assert_true(json_number(d[0], "nelem") >= 256); /* else every loop runs serially */
  snprintf(a, sizeof a, "%s/curves.csv", d[0]);
  for (int t = 1; t < 3; t++) {
    snprintf(bb, sizeof bb, "%s/curves.csv", d[t]);
    assert_true(file_equal(a, bb));
    char h1[4200], h2[4200];
    bcs_path(h1, sizeof h1, d[0], "fields.h5");
    bcs_path(h2, sizeof h2, d[t], "fields.h5");
    double *x1, *x2;
    int64_t n1 = read_h5_doubles(h1, "/step_000001/u", &x1);
    assert_true(n1 > 0);
    assert_int_equal(read_h5_doubles(h2, "/step_000001/u", &x2), n1);
    assert_memory_equal(x1, x2, (size_t)n1 * sizeof(double));
    free(x1);
    free(x2);
  }
}

/* Time-step control converges: the cytokine at the cavity centre at 150 h (smooth, decaying
 * like exp(-d_c t) with diffusion: the most time-resolved quantity of a short run) with the
 * step tolerances scaled by 1 and 1/4 against a reference at 1/16.  Backward Euler with a
 * per-step error of order dt^2 held at tol gives dt ~ sqrt(tol) and a global error ~ sqrt(tol):
 * quartering the tolerance should halve the error; the test asks for a reduction of at least
 * 1/0.7 (margin for the stagger and Newton tolerances, 1e-4 and below, and the step-size
 * pattern forced by the save times). */
static double c_centre_at(const char *name, double tol_scale, double until) {
  char dir[4200];
  test_tmpdir(dir, sizeof dir, name);
  box_case b;
  box_case_default(&b);
  b.n[0] = b.n[1] = 4;
  b.n[2] = 4;
  assert_true(box_run_folder(dir, &b) > 0);
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = until;
  o.tol_scale = tol_scale;
  bcs_err e;
  assert_int_equal(bcs_solver_run(dir, &o, &e), 0);
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_true(n > 1 && fabs(rows[n - 1][0] - until) < 1e-9);
  double v = rows[n - 1][5];
  fprintf(stderr, "tol x%g: %d steps, c_centre(%g h) = %.10e\n", tol_scale, n - 1, until, v);
  free(rows);
  return v;
}

static void test_time_step_convergence(void **state) {
  (void)state;
  double c1 = c_centre_at("healing_tol1", 1.0, 150);
  double c4 = c_centre_at("healing_tol4", 0.25, 150);
  double cr = c_centre_at("healing_tol16", 0.0625, 150);
  double e1 = fabs(c1 - cr), e4 = fabs(c4 - cr);
  fprintf(stderr, "errors against tol x1/16: x1 %.3e, x1/4 %.3e (ratio %.2f)\n", e1, e4,
          e4 > 0 ? e1 / e4 : INFINITY);
  assert_true(e1 > 0);
  assert_true(e4 < 0.7 * e1);
}

/* Fixed steps (error control and change bounds off: tol_scale 1e3, --max-dt h; the first
 * steps ramp 0.25, 0.5, ... up to h, the same for every h >= 8) of the 4x4x4 box to 96 h:
 * the observed order of V/V0 and c_centre at 96 h from h = 8, 4, 2 (ratio of successive
 * differences, 2^p), for backward Euler and BDF2.  Backward Euler must show order 1 (ratio in
 * [1.5, 2.6]; measured 2.00 and 1.81), BDF2 order 2 (ratio above 3, i.e. order > 1.58;
 * measured 4.05 and 3.52: the fibre frame and the u-q splitting, still first order, do not
 * show at these steps), and BDF2 must be at least 1.5x more accurate than backward Euler at
 * every h against the BDF2 run at h = 1 (measured 20-40x). */
static double box_fixed(int order, double h, int col) {
  char dir[4200], name[64];
  snprintf(name, sizeof name, "healing_fixed_o%d_h%g", order, h);
  test_tmpdir(dir, sizeof dir, name);
  box_case b;
  box_case_default(&b);
  b.n[0] = b.n[1] = b.n[2] = 4;
  assert_true(box_run_folder(dir, &b) > 0);
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = 96;
  o.max_dt_h = h;
  o.tol_scale = 1e3;
  o.time_order = order;
  bcs_err e;
  int rc = bcs_solver_run(dir, &o, &e);
  if (rc) fprintf(stderr, "%s: %s\n", name, e.msg);
  assert_int_equal(rc, 0);
  assert_true(json_has(dir, order == 2 ? "\"time_order\": 2" : "\"time_order\": 1"));
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_true(n > 1 && fabs(rows[n - 1][0] - 96.0) < 1e-9);
  double v = rows[n - 1][col];
  free(rows);
  return v;
}

static void test_time_order(void **state) {
  (void)state;
  static const double hs[3] = {8, 4, 2};
  const int cols[2] = {2, 5}; /* V/V0, c_centre */
  static const char *cn[2] = {"V/V0", "c_centre"};
  double x[2][2][3], ref[2];
  for (int c = 0; c < 2; c++) {
    for (int o = 0; o < 2; o++)
      for (int i = 0; i < 3; i++) x[c][o][i] = box_fixed(o + 1, hs[i], cols[c]);
    ref[c] = box_fixed(2, 1, cols[c]);
  }
  for (int c = 0; c < 2; c++) {
    double rb = (x[c][0][0] - x[c][0][1]) / (x[c][0][1] - x[c][0][2]);
    double r2 = (x[c][1][0] - x[c][1][1]) / (x[c][1][1] - x[c][1][2]);
    fprintf(stderr, "%s at 96 h, h = 8/4/2: BE %.8g %.8g %.8g (ratio %.2f), BDF2 %.8g %.8g "
            "%.8g (ratio %.2f), BDF2 h = 1: %.8g\n", cn[c], x[c][0][0], x[c][0][1], x[c][0][2],
            rb, x[c][1][0], x[c][1][1], x[c][1][2], r2, ref[c]);
    assert_true(rb >= 1.5 && rb <= 2.6);
    assert_true(r2 > 3.0);
    for (int i = 0; i < 3; i++)
      assert_true(fabs(x[c][1][i] - ref[c]) * 1.5 < fabs(x[c][0][i] - ref[c]));
  }
}

/* Checkpoint/resume and determinism with BDF2: its extra history (the state before the
 * previous one) is in the checkpoint, so the resumed run is again bitwise the uninterrupted
 * one; an order-1 resume of an order-2 checkpoint is refused naming the order. */
static void test_resume_bdf2(void **state) {
  g_time_order = 2;
  test_resume_and_determinism(state);
  char d[4200];
  test_tmpdir(d, sizeof d, "healing_resumed");
  g_time_order = 1;
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = 200;
  o.resume = 1;
  o.time_order = 1;
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_solver_run(d, &o, &e), BCS_ESTATE);
  fprintf(stderr, "order-1 resume of an order-2 checkpoint: %s\n", e.msg);
  assert_non_null(strstr(e.msg, "time order 2"));
  /* and a BDF2 resume of a backward-Euler checkpoint, naming the order */
  char d1[4200];
  test_tmpdir(d1, sizeof d1, "healing_be_ckpt");
  box_case b;
  box_case_default(&b);
  assert_true(box_run_folder(d1, &b) > 0);
  g_time_order = 1;
  assert_int_equal(run(d1, 100, 0, 6, 0), BCS_ESTATE); /* stopped after 6 steps */
  o.time_order = 2;
  bcs_err_clear(&e);
  assert_int_equal(bcs_solver_run(d1, &o, &e), BCS_ESTATE);
  fprintf(stderr, "order-2 resume of an order-1 checkpoint: %s\n", e.msg);
  assert_non_null(strstr(e.msg, "time order 1"));
  g_time_order = 0;
}

/* tet10 meshes run through the same loop (4-point rule shared by mechanics and transport),
 * and fields.xdmf declares the quadratic topology. */
static void test_tet10(void **state) {
  (void)state;
  char dir[4200], path[4200];
  test_tmpdir(dir, sizeof dir, "healing_tet10");
  box_case b;
  box_case_default(&b);
  b.n[0] = b.n[1] = b.n[2] = 3;
  b.order = 2;
  assert_true(box_run_folder(dir, &b) > 0);
  assert_int_equal(run(dir, 200, 0, 0, 0), 0);
  assert_true(json_has(dir, "\"status\": \"complete\""));
  assert_true(json_has(dir, "\"order\": 2"));
  char *xd = NULL;
  bcs_err e;
  assert_int_equal(bcs_read_text(bcs_path(path, sizeof path, dir, "fields.xdmf"), &xd, NULL, &e), 0);
  assert_non_null(strstr(xd, "Tetrahedron_10"));
  free(xd);
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_true(n > 2);
  for (int i = 0; i < n; i++) assert_true(rows[i][2] > 0.5 && rows[i][2] < 1.5);
  free(rows);
}

/* Volumetric locking at the coupled level.  The t = 0+ cavity volume fraction of the default
 * 6x6x6 box (k1/k0 = 50, radius-8 mm cavity) from tet4 without and with F-bar patches and from
 * tet10 on the same mesh (tet10 does not lock at k1/k0 = 50: test_mech_sphere).  Measured
 * (fidelity from patient.json): plain tet4 0.98614, F-bar 0.96806, tet10 0.97176, i.e. plain
 * tet4 contracts the cavity by half as much as tet10 (locked: too stiff), F-bar is 3.7e-3 from
 * tet10, plain 1.44e-2 (ratio 0.26; on the 8x8x8 box 0.0036 vs 0.0083, ratio 0.43, with tet10
 * itself moving by 1.6e-3 between the two meshes).  The test asks for F-bar to be closer than
 * half the plain-tet4 distance and for plain tet4 to contract less than tet10 (the sign of
 * locking); a no-op F-bar (ratio 1) or a wrong patch volume (large excess contraction)
 * fails.  solve.json must record the setting, and fbar = 1 is ignored for tet10. */
static double v0plus(const char *name, int order, int fbar) {
  char dir[4200];
  test_tmpdir(dir, sizeof dir, name);
  box_case b;
  box_case_default(&b);
  b.order = order;
  assert_true(box_run_folder(dir, &b) > 0);
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = 1;
  o.fbar = fbar;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_solver_run(dir, &o, &e);
  if (rc) fprintf(stderr, "run %s: %s\n", dir, e.msg);
  assert_int_equal(rc, 0);
  assert_true(json_has(dir, order == 1 && fbar ? "\"fbar\": true" : "\"fbar\": false"));
  double(*rows)[10] = NULL;
  int n = read_curves(dir, &rows);
  assert_true(n > 1 && rows[0][0] == 0.0);
  double v = rows[0][2];
  free(rows);
  return v;
}

static void test_fbar_locking(void **state) {
  (void)state;
  double vp = v0plus("healing_fbar_off", 1, 0), vf = v0plus("healing_fbar_on", 1, 1),
         v10 = v0plus("healing_fbar_tet10", 2, 1);
  fprintf(stderr, "t = 0+ cavity V/V0: tet4 %.6f, tet4 F-bar %.6f, tet10 %.6f; |F-bar - tet10| "
          "= %.3e, |tet4 - tet10| = %.3e\n", vp, vf, v10, fabs(vf - v10), fabs(vp - v10));
  assert_true(vp > v10);
  assert_true(fabs(vf - v10) < 0.5 * fabs(vp - v10));
}

/* A checkpoint written with F-bar on cannot be resumed with it off (the state belongs to the
 * other discretisation): clear BCS_ESTATE naming the setting. */
static void test_fbar_resume_mismatch(void **state) {
  (void)state;
  char dir[4200];
  test_tmpdir(dir, sizeof dir, "healing_fbar_resume");
  box_case b;
  box_case_default(&b);
  b.n[0] = b.n[1] = b.n[2] = 4;
  assert_true(box_run_folder(dir, &b) > 0);
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = 200;
  o.checkpoint_every = 5;
  o.fbar = 1;
  o.stop_after_steps = 5;
  bcs_err e;
  bcs_err_clear(&e);
  assert_int_equal(bcs_solver_run(dir, &o, &e), BCS_ESTATE);
  o.stop_after_steps = 0;
  o.resume = 1;
  o.fbar = 0;
  bcs_err_clear(&e);
  assert_int_equal(bcs_solver_run(dir, &o, &e), BCS_ESTATE);
  fprintf(stderr, "resume with F-bar off: %s\n", e.msg);
  assert_non_null(strstr(e.msg, "F-bar on"));
  o.fbar = 1; /* the same setting resumes */
  bcs_err_clear(&e);
  assert_int_equal(bcs_solver_run(dir, &o, &e), 0);
  assert_true(json_has(dir, "\"fbar\": true"));
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_results_checkpoint_roundtrip),
      cmocka_unit_test(test_save_times_and_outputs),
      cmocka_unit_test(test_resume_and_determinism),
      cmocka_unit_test(test_threads_identical),
      cmocka_unit_test(test_intact_16_weeks),
      cmocka_unit_test(test_time_step_convergence),
      cmocka_unit_test(test_time_order),
      cmocka_unit_test(test_resume_bdf2),
      cmocka_unit_test(test_tet10),
      cmocka_unit_test(test_fbar_locking),
      cmocka_unit_test(test_fbar_resume_mismatch),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
