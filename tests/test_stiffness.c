/* Stiffness-map stage: rule of mixtures against MODEL.md section 5's worked examples, per
 * element output on a small mesh with all three regions, and the error path. */
#include <hdf5.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <cmocka.h>

#include "bcs_fs.h"
#include "bcs_mesh.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"
#include "bcs_solver.h"

static bcs_paramset PS; /* large: not on the stack */

/* MODEL.md section 5 under harbin2023 (the rule of mixtures): f = 0.15 -> 14.5 kPa, 0.30 -> 19,
 * 0.50 -> 25, 0.85 -> 35.5; reference k0 = 0.006375 (printed truncated), k1 = 0.31666667 at
 * nu = 0.49.  cbm2023-code: k0, k1 fixed for every f. */
static void test_rule(void **st) {
  (void)st;
  bcs_err e;
  assert_int_equal(bcs_paramset_resolve("harbin2023", NULL, 0, &PS, &e), 0);
  assert_int_equal(PS.rule.fixed, 0);
  const double f[4] = {0.15, 0.30, 0.50, 0.85}, E_kpa[4] = {14.5, 19.0, 25.0, 35.5};
  for (int i = 0; i < 4; i++) {
    double E;
    bcs_paramset_stiffness(&PS, f[i], &E, NULL, NULL, NULL);
    assert_true(fabs(E * 1e3 - E_kpa[i]) < 1e-12);
  }
  double E, nu, k0, k1;
  bcs_paramset_stiffness(&PS, 0.30, &E, &nu, &k0, &k1);
  assert_true(nu == 0.49);
  assert_true(fabs(k0 - 0.006375) < 1e-6);
  assert_true(fabs(k1 - 0.31666667) < 1e-8);
  assert_int_equal(bcs_paramset_resolve("cbm2023-code", NULL, 0, &PS, &e), 0);
  assert_int_equal(PS.rule.fixed, 1);
  for (int i = 0; i < 4; i++) {
    bcs_paramset_stiffness(&PS, f[i], &E, &nu, &k0, &k1);
    assert_true(k0 == 0.006375 && k1 == 0.31666667);
    assert_true(fabs(E - 0.019) < 1e-5 && fabs(nu - 0.49) < 1e-5);
  }
}

static double read_first(const char *path, const char *ds, int64_t k) {
  hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  assert_true(f >= 0);
  hid_t d = H5Dopen2(f, ds, H5P_DEFAULT);
  assert_true(d >= 0);
  hid_t sp = H5Dget_space(d);
  hsize_t n;
  H5Sget_simple_extent_dims(sp, &n, NULL);
  double *v = malloc(sizeof(double) * n);
  H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
  double r = v[k];
  free(v);
  H5Sclose(sp);
  H5Dclose(d);
  H5Fclose(f);
  return r;
}

static void test_stage(void **st) {
  (void)st;
  bcs_err e;
  const char *dir = "test_stiffness_run";
  char path[4096];
  bcs_mkdirs(dir, &e);
  remove(bcs_path(path, sizeof path, dir, "stiffness.json"));
  remove(bcs_path(path, sizeof path, dir, "mesh.h5"));
  bcs_patient p;
  bcs_patient_reference(&p);
  assert_int_equal(bcs_paramset_resolve("harbin2023", NULL, 0, &PS, &e), 0);
  bcs_patient_set_material(&p, 0.85, &PS.rule);
  assert_int_equal(bcs_patient_write_json(&p, bcs_path(path, sizeof path, dir, "patient.json"), &e), 0);
  /* no mesh yet: clear error, nothing written */
  assert_int_not_equal(bcs_stiffness_run(dir, &e), 0);
  assert_non_null(strstr(e.msg, "mesh.h5"));
  assert_false(bcs_exists(bcs_path(path, sizeof path, dir, "stiffness.json")));
  bcs_mesh m;
  double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  int n[3] = {2, 2, 2};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 1, &e), 0);
  for (int64_t k = 0; k < m.nelem; k++) m.region[k] = 1 + (int)(k % 3);
  assert_int_equal(bcs_mesh_write_h5(&m, bcs_path(path, sizeof path, dir, "mesh.h5"), &e), 0);
  assert_int_equal(bcs_stiffness_run(dir, &e), 0);
  bcs_path(path, sizeof path, dir, "stiffness.h5");
  assert_true(fabs(read_first(path, "E_MPa", 0) - 0.0355) < 1e-15);
  assert_true(fabs(read_first(path, "E_t0_MPa", 1) - 0.01 * 0.0355) < 1e-15); /* cavity */
  assert_true(fabs(read_first(path, "E_t0_MPa", 2) - 0.0355) < 1e-15);        /* chest wall */
  double k0[3], k1[3];
  int found = 0;
  assert_int_equal(bcs_stiffness_read(dir, k0, k1, &found, &e), 0);
  assert_int_equal(found, 1);
  for (int r = 0; r < 3; r++) {
    assert_true(fabs(k0[r] - 0.0355 / 2.98) < 1e-15);
    assert_true(fabs(k1[r] - 0.0355 / 0.06) < 1e-12);
  }
  assert_true(bcs_exists(bcs_path(path, sizeof path, dir, "stiffness.xdmf")));
  /* a damaged stiffness.json is an error, not silently ignored */
  assert_int_equal(bcs_write_text(bcs_path(path, sizeof path, dir, "stiffness.json"), "{ nope", &e), 0);
  assert_int_not_equal(bcs_stiffness_read(dir, k0, k1, &found, &e), 0);
  bcs_mesh_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_rule), cmocka_unit_test(test_stage)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
