/* test_cavity_rotation.c - rotated ellipsoidal cavities (issue 13, part A).
 *
 * - bcs_rotation_matrix is a proper rotation (orthonormal, det 1, fixes its axis, 90 degrees
 *   about z takes x to y);
 * - bcs_cavity_clearance_rotated (exact) agrees with dense sampling of the rotated surface
 *   (sampling can only find a larger clearance, and not by more than its resolution);
 * - inputs: --cavity-rotation / "cavity_rotation" (object and string forms) resolve to a unit
 *   axis and the angle; DEG 0 gives the axis-aligned patient (equal geometry and input
 *   hashes, patient.json without the key); zero axis, |DEG| > 180, a sphere, malformed text
 *   and malformed file values are refused naming the field and the accepted range; the fit
 *   test uses the rotated shape (a flat cavity that fits near the chest wall no longer fits
 *   when turned on its edge); patient.json round trip keeps the rotation;
 * - mesher (standard fidelity, where the polyhedral cavity deficit is about 0.5 %): the
 *   meshed cavity of a 2:1.4:1 ellipsoid rotated 63 degrees about (1, 2, 0.5) has a volume
 *   within 1 % of 4/3 pi a b c, its cavity-surface nodes lie on the rotated ellipsoid, and the
 *   principal axes of its second moment of volume (LAPACKE dsyev) are the rotated axes within
 *   3 degrees; the geometry hash (mesh cache key) changes with the rotation;
 * - three angles (SEQ:A:B:C, scipy's from_euler convention): all 24 sequences against the
 *   product of elementary matrices; xyz (0, 63, 0) gives the same patient.json and the same
 *   mesh as axis (0, 1, 0) at 63 degrees, on the command line and in the file
 *   ({"sequence", "angles_deg"}); a composed XYZ rotation's cavity frame is Rx Ry Rz; bad
 *   sequences, counts and angles refused naming the field.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "bcs_pipeline.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static char TMP[4096];

static void matvec(const double Q[9], const double x[3], double y[3]) {
  for (int i = 0; i < 3; i++) y[i] = Q[3 * i] * x[0] + Q[3 * i + 1] * x[1] + Q[3 * i + 2] * x[2];
}

static void test_rotation_matrix(void **st) {
  (void)st;
  double Q[9], ax[3] = {1, 2, 0.5};
  bcs_rotation_matrix(ax, 63.0, Q);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double d = 0;
      for (int k = 0; k < 3; k++) d += Q[3 * k + i] * Q[3 * k + j];
      assert_true(fabs(d - (i == j)) < 1e-14);
    }
  double det = Q[0] * (Q[4] * Q[8] - Q[5] * Q[7]) - Q[1] * (Q[3] * Q[8] - Q[5] * Q[6]) +
               Q[2] * (Q[3] * Q[7] - Q[4] * Q[6]);
  assert_true(fabs(det - 1) < 1e-14);
  double y[3];
  matvec(Q, ax, y);
  for (int i = 0; i < 3; i++) assert_true(fabs(y[i] - ax[i]) < 1e-13);
  double z[3] = {0, 0, 1}, x[3] = {1, 0, 0};
  bcs_rotation_matrix(z, 90.0, Q);
  matvec(Q, x, y);
  assert_true(fabs(y[0]) < 1e-15 && fabs(y[1] - 1) < 1e-15 && fabs(y[2]) < 1e-15);
  bcs_rotation_matrix(z, 0.0, Q);
  for (int i = 0; i < 9; i++) assert_true(Q[i] == (i % 4 == 0 ? 1.0 : 0.0));
}

static void test_clearance_vs_samples(void **st) {
  (void)st;
  srand(7);
  const double R = 85.824;
  for (int it = 0; it < 40; it++) {
    double ax[3], c[3], s[3], Q[9];
    for (int i = 0; i < 3; i++) ax[i] = rand() / (double)RAND_MAX - 0.5;
    double deg = 360.0 * (rand() / (double)RAND_MAX) - 180.0;
    bcs_rotation_matrix(ax, deg, Q);
    for (int i = 0; i < 3; i++) s[i] = 5 + 20 * (rand() / (double)RAND_MAX);
    c[0] = 30 * (rand() / (double)RAND_MAX - 0.5);
    c[1] = 30 * (rand() / (double)RAND_MAX - 0.5);
    c[2] = 25 + 10 * (rand() / (double)RAND_MAX);
    double exact = bcs_cavity_clearance_rotated(R, c, s, Q), sampled = INFINITY;
    const int nt = 200, np = 400;
    for (int i = 0; i <= nt; i++)
      for (int j = 0; j < np; j++) {
        double th = M_PI * i / nt, ph = 2 * M_PI * j / np;
        double l[3] = {s[0] * sin(th) * cos(ph), s[1] * sin(th) * sin(ph), s[2] * cos(th)}, q[3];
        matvec(Q, l, q);
        for (int k = 0; k < 3; k++) q[k] += c[k];
        double m = fmin(R - sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), q[2]);
        if (m < sampled) sampled = m;
      }
    /* samples are surface points: they never beat the exact minimum; resolution ~0.05 mm */
    assert_true(sampled >= exact - 1e-9);
    assert_true(sampled - exact < 0.1);
  }
  /* identity frame: the axis-aligned function */
  double Id[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, c[3] = {-17.5, 22.5, 35.5}, s[3] = {30, 20, 10};
  assert_true(fabs(bcs_cavity_clearance_rotated(R, c, s, Id) - bcs_cavity_clearance(R, c, s)) <
              1e-12);
}

/* An ellipsoid patient input 2:1.4:1, CBVP cbvp, with an optional rotation. */
static void ell_input(bcs_patient_input *in, double cbvp, const double *rot) {
  bcs_patient_input_init(in);
  in->set = BCS_IN_CBVP | BCS_IN_CAVITY | BCS_IN_AXES | BCS_IN_FIDELITY;
  in->cbvp_pct = cbvp;
  in->cavity_shape = BCS_CAVITY_ELLIPSOID;
  in->axes[0] = 2, in->axes[1] = 1.4, in->axes[2] = 1;
  snprintf(in->fidelity, sizeof in->fidelity, "standard");
  if (rot) {
    in->set |= BCS_IN_ROTATION;
    memcpy(in->rot_axis, rot, 3 * sizeof *rot);
    in->rot_deg = rot[3];
  }
}

static int parse_args(const char *const *args, bcs_patient *p, bcs_err *e) {
  static bcs_cli cli;
  char *argv[32];
  int n = 0;
  argv[n++] = "bcsplan";
  argv[n++] = "mesh";
  for (; args[n - 2]; n++) argv[n] = (char *)args[n - 2];
  argv[n++] = "--out";
  argv[n++] = TMP;
  return bcs_inputs_parse(n, argv, &cli, p, e);
}

static void test_inputs_rotation(void **st) {
  (void)st;
  bcs_patient_input in;
  bcs_patient p0, p1, p;
  bcs_err e;
  ell_input(&in, 6, NULL);
  assert_int_equal(bcs_inputs_resolve(&in, &p0, &e), BCS_OK);
  double zero[4] = {0, 0, 1, 0};
  ell_input(&in, 6, zero);
  assert_int_equal(bcs_inputs_resolve(&in, &p1, &e), BCS_OK);
  assert_true(bcs_patient_geometry_hash(&p0) == bcs_patient_geometry_hash(&p1));
  assert_true(bcs_patient_input_hash(&p0) == bcs_patient_input_hash(&p1));
  assert_true(p1.cavity_rot_deg == 0 && p1.cavity_rot_axis[2] == 0);
  double r63[4] = {1, 2, 0.5, 63};
  ell_input(&in, 6, r63);
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_OK);
  double n = sqrt(1 + 4 + 0.25);
  assert_true(fabs(p.cavity_rot_axis[0] - 1 / n) < 1e-15 && fabs(p.cavity_rot_axis[1] - 2 / n) < 1e-15);
  assert_true(p.cavity_rot_deg == 63);
  assert_true(bcs_patient_geometry_hash(&p) != bcs_patient_geometry_hash(&p0));
  double Q[9];
  bcs_patient_cavity_frame(&p, Q);
  assert_true(bcs_cavity_clearance_rotated(p.breast_radius_mm, p.centre_mm, p.semi_axes_mm, Q) >=
              BCS_TISSUE_MARGIN_MM - 1e-9);
  /* patient.json round trip; the axis-aligned file has no cavity_rotation key */
  char path[4200], *text = NULL;
  size_t len;
  bcs_path(path, sizeof path, TMP, "patient.json");
  assert_int_equal(bcs_patient_write_json(&p, path, &e), BCS_OK);
  bcs_patient back;
  assert_int_equal(bcs_patient_read_json(&back, path, &e), BCS_OK);
  assert_true(memcmp(back.cavity_rot_axis, p.cavity_rot_axis, sizeof p.cavity_rot_axis) == 0);
  assert_true(back.cavity_rot_deg == 63);
  assert_true(bcs_patient_input_hash(&back) == bcs_patient_input_hash(&p));
  assert_int_equal(bcs_patient_write_json(&p1, path, &e), BCS_OK);
  assert_int_equal(bcs_read_text(path, &text, &len, &e), BCS_OK);
  assert_null(strstr(text, "cavity_rotation"));
  free(text);

  /* fit uses the rotated shape: a flat 4:4:1 cavity at a fixed low centre */
  bcs_patient_input f;
  bcs_patient_input_init(&f);
  f.set = BCS_IN_CBVP | BCS_IN_CAVITY | BCS_IN_AXES | BCS_IN_DISTANCE | BCS_IN_DEPTH;
  f.cbvp_pct = 1.5;
  f.cavity_shape = BCS_CAVITY_ELLIPSOID;
  f.axes[0] = 4, f.axes[1] = 4, f.axes[2] = 1;
  f.distance_mm = 0;
  f.depth_mm = 85.824 - 12;
  assert_int_equal(bcs_inputs_resolve(&f, &p, &e), BCS_OK);
  f.set |= BCS_IN_ROTATION;
  f.rot_axis[0] = 1, f.rot_deg = 90;
  assert_int_equal(bcs_inputs_resolve(&f, &p, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "does not fit"));

  /* refused values, named with the accepted range */
  struct {
    const char *args[10];
    const char *want[3];
  } bad[] = {
      {{"--cavity", "ellipsoid", "--axes", "2:1:1", "--cavity-rotation", "0:0:0:30", NULL},
       {"--cavity-rotation", "axis", "zero"}},
      {{"--cavity", "ellipsoid", "--axes", "2:1:1", "--cavity-rotation", "1:0:0:200", NULL},
       {"--cavity-rotation", "-180..180", "-160"}},
      {{"--cavity", "ellipsoid", "--axes", "2:1:1", "--cavity-rotation", "1:0:0", NULL},
       {"--cavity-rotation", "X:Y:Z:DEG", NULL}},
      {{"--cavity", "ellipsoid", "--axes", "2:1:1", "--cavity-rotation", "1:0:0:nan", NULL},
       {"--cavity-rotation", "X:Y:Z:DEG", NULL}},
      {{"--cavity-rotation", "1:0:0:20", NULL}, {"--cavity-rotation", "ellipsoid", NULL}},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    bcs_err_clear(&e);
    int rc = parse_args(bad[i].args, &p, &e);
    if (rc != BCS_EINPUT) fail_msg("case %zu accepted", i);
    for (int k = 0; k < 3 && bad[i].want[k]; k++)
      if (!strstr(e.msg, bad[i].want[k]))
        fail_msg("case %zu: '%s' not in: %s", i, bad[i].want[k], e.msg);
  }
  const char *ok[] = {"--cavity", "ellipsoid", "--axes", "2:1.4:1", "--cbvp", "6",
                      "--cavity-rotation", "1:2:0.5:63", NULL};
  assert_int_equal(parse_args(ok, &p1, &e), BCS_OK);

  /* patient file: object and string forms; malformed values refused naming the key */
  struct {
    const char *json;
    int rc;
  } files[] = {
      {"{\"cbvp\": 6, \"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": "
       "{\"axis\": [1, 2, 0.5], \"deg\": 63}}", BCS_OK},
      {"{\"cbvp\": 6, \"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": "
       "\"1:2:0.5:63\"}", BCS_OK},
      {"{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": {\"axis\": [1, 2], "
       "\"deg\": 63}}", BCS_EINPUT},
      {"{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": {\"axis\": [1, 0, 0], "
       "\"deg\": 63, \"x\": 1}}", BCS_EINPUT},
      {"{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": {\"axis\": [1, 0, 0], "
       "\"deg\": -181}}", BCS_EINPUT},
      {"{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], \"cavity_rotation\": 63}", BCS_EINPUT},
  };
  bcs_path(path, sizeof path, TMP, "rot.json");
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
    assert_int_equal(bcs_write_text(path, files[i].json, &e), BCS_OK);
    bcs_err_clear(&e);
    int rc = bcs_patient_input_read_file(path, &in, &e);
    if (rc == BCS_OK) rc = bcs_inputs_resolve(&in, &p, &e);
    if (rc != files[i].rc) fail_msg("file case %zu: rc %d (%s)", i, rc, e.msg);
    if (rc) {
      if (!strstr(e.msg, "\"cavity_rotation\"")) fail_msg("file case %zu: %s", i, e.msg);
    } else {
      assert_true(p.cavity_rot_deg == 63);
      assert_true(bcs_patient_geometry_hash(&p) == bcs_patient_geometry_hash(&p1));
    }
  }
}

/* ---- three-angle form (SEQ:A:B:C) ---- */

/* Elementary right-handed rotation about axis k (0 x, 1 y, 2 z), row-major. */
static void elem(int k, double deg, double R[9]) {
  double c = cos(deg * M_PI / 180), s = sin(deg * M_PI / 180);
  int i = (k + 1) % 3, j = (k + 2) % 3;
  memset(R, 0, 9 * sizeof *R);
  R[4 * k] = 1;
  R[3 * i + i] = c, R[3 * i + j] = -s;
  R[3 * j + i] = s, R[3 * j + j] = c;
}
static void matmul(const double A[9], const double B[9], double C[9]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}
/* The rotation of a sequence by matrix products, independently of the quaternion code:
 * extrinsic R = R3 R2 R1, intrinsic R = R1 R2 R3. */
static void euler_matrix(const char *seq, const double a[3], double R[9]) {
  double E[3][9], T[9];
  int up = seq[0] >= 'A' && seq[0] <= 'Z';
  for (int i = 0; i < 3; i++) elem((up ? seq[i] - 'X' : seq[i] - 'x'), a[i], E[i]);
  if (up) matmul(E[0], E[1], T), matmul(T, E[2], R);
  else matmul(E[2], E[1], T), matmul(T, E[0], R);
}
static double maxdiff9(const double A[9], const double B[9]) {
  double d = 0;
  for (int i = 0; i < 9; i++) d = fmax(d, fabs(A[i] - B[i]));
  return d;
}

static void test_euler_to_axis_angle(void **st) {
  (void)st;
  /* all 12 sequences (6 Tait-Bryan, 6 proper Euler), extrinsic and intrinsic, against the
   * matrix product; angles up to +-360 (the composite then has an angle in 0..180) */
  const char *seqs[] = {"xyz", "xzy", "yxz", "yzx", "zxy", "zyx",
                        "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"};
  const double angs[][3] = {{10, 20, 30}, {-75, 140, 200}, {359, -359, 90}, {0, 63, 0},
                            {180, 0, 0}, {90, 90, 90}, {0, 0, 0}};
  double worst = 0;
  for (size_t q = 0; q < 12; q++)
    for (int up = 0; up < 2; up++) {
      char seq[4];
      for (int i = 0; i < 3; i++) seq[i] = (char)(seqs[q][i] - (up ? 32 : 0));
      seq[3] = '\0';
      for (size_t k = 0; k < sizeof angs / sizeof angs[0]; k++) {
        double ax[3], deg, Q[9], R[9];
        assert_int_equal(bcs_euler_to_axis_angle(seq, angs[k], ax, &deg), 1);
        assert_true(deg >= 0 && deg <= 180);
        assert_true(fabs(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2] - 1) < 1e-14);
        bcs_rotation_matrix(ax, deg, Q);
        euler_matrix(seq, angs[k], R);
        double d = maxdiff9(Q, R);
        if (d > 1e-9) fail_msg("%s (%g, %g, %g): axis-angle matrix off the product by %g", seq,
                               angs[k][0], angs[k][1], angs[k][2], d);
        worst = fmax(worst, d);
      }
    }
  /* the 1e-9 degree rounding of the angle is the only inexact step: 1.7e-11 rad */
  printf("three angles: 168 rotations, largest matrix difference %.2e\n", worst);
  /* extrinsic xyz (a, b, c) is intrinsic ZYX (c, b, a) */
  double a[3] = {12.5, -40, 77}, r[3] = {77, -40, 12.5}, ax1[3], ax2[3], d1, d2;
  bcs_euler_to_axis_angle("xyz", a, ax1, &d1);
  bcs_euler_to_axis_angle("ZYX", r, ax2, &d2);
  for (int i = 0; i < 3; i++) assert_true(fabs(ax1[i] - ax2[i]) < 1e-14);
  assert_true(fabs(d1 - d2) < 1e-12);
  /* one angle: exactly that axis and angle */
  double y63[3] = {0, 63, 0};
  bcs_euler_to_axis_angle("xyz", y63, ax1, &d1);
  assert_true(ax1[0] == 0 && ax1[1] == 1 && ax1[2] == 0 && d1 == 63);
  /* invalid sequences */
  const char *badseq[] = {"xxy", "xyy", "Xyz", "abc", "xy", "xyzx", "", "x1z"};
  for (size_t i = 0; i < sizeof badseq / sizeof badseq[0]; i++) {
    assert_int_equal(bcs_euler_sequence_valid(badseq[i]), 0);
    assert_int_equal(bcs_euler_to_axis_angle(badseq[i], a, ax1, &d1), 0);
  }
}

/* Write patient.json of p into DIR/name and return its text. */
static char *patient_text(const bcs_patient *p, const char *name) {
  char path[4200], *text = NULL;
  size_t len;
  bcs_err e;
  bcs_path(path, sizeof path, TMP, name);
  assert_int_equal(bcs_patient_write_json(p, path, &e), BCS_OK);
  assert_int_equal(bcs_read_text(path, &text, &len, &e), BCS_OK);
  return text;
}

static void test_inputs_angles(void **st) {
  (void)st;
  bcs_patient pa, pe, pf, p;
  bcs_err e;
  /* (0, 63, 0) about x, y, z is the follow-up's 63 degrees about y: the same patient.json and
   * the same mesh as the axis-angle form */
  const char *axis_args[] = {"--cavity", "ellipsoid", "--axes", "2:1.4:1", "--cbvp", "4",
                             "--fidelity", "quick", "--cavity-rotation", "0:1:0:63", NULL};
  const char *ang_args[] = {"--cavity", "ellipsoid", "--axes", "2:1.4:1", "--cbvp", "4",
                            "--fidelity", "quick", "--cavity-rotation", "xyz:0:63:0", NULL};
  assert_int_equal(parse_args(axis_args, &pa, &e), BCS_OK);
  assert_int_equal(parse_args(ang_args, &pe, &e), BCS_OK);
  char path[4200];
  bcs_path(path, sizeof path, TMP, "angles.json");
  assert_int_equal(bcs_write_text(path, "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], "
                                  "\"cbvp\": 4, \"fidelity\": \"quick\", \"cavity_rotation\": "
                                  "{\"sequence\": \"xyz\", \"angles_deg\": [0, 63, 0]}}", &e),
                   BCS_OK);
  bcs_patient_input in;
  assert_int_equal(bcs_patient_input_read_file(path, &in, &e), BCS_OK);
  assert_int_equal(bcs_inputs_resolve(&in, &pf, &e), BCS_OK);
  char *ta = patient_text(&pa, "pa.json"), *te = patient_text(&pe, "pe.json"),
       *tf = patient_text(&pf, "pf.json");
  assert_string_equal(ta, te);
  assert_string_equal(ta, tf);
  assert_non_null(strstr(ta, "cavity_rotation"));
  free(ta), free(te), free(tf);
  assert_true(bcs_patient_geometry_hash(&pa) == bcs_patient_geometry_hash(&pe));
  bcs_mesh ma, me;
  bcs_mesh_info ia, ie;
  int rc = bcs_mesher_mesh(&pa, 0, NULL, &ma, &ia, &e);
  if (rc) fail_msg("%s", e.msg);
  rc = bcs_mesher_mesh(&pe, 0, NULL, &me, &ie, &e);
  if (rc) fail_msg("%s", e.msg);
  assert_true(ma.nnodes == me.nnodes && ma.nelem == me.nelem && ma.nelem > 0);
  assert_memory_equal(ma.x, me.x, (size_t)ma.nnodes * 3 * sizeof *ma.x);
  assert_memory_equal(ma.cells, me.cells, (size_t)ma.nelem * ma.npe * sizeof *ma.cells);
  printf("three angles: xyz (0, 63, 0) and axis (0, 1, 0) 63 deg: identical patient.json and "
         "mesh (%lld nodes)\n", (long long)ma.nnodes);
  bcs_mesh_free(&ma);
  bcs_mesh_free(&me);

  /* a composed rotation, command line and file: the cavity frame is the matrix product */
  const char *gen[] = {"--cavity", "ellipsoid", "--axes", "2:1.4:1", "--cbvp", "4",
                       "--cavity-rotation", "XYZ:10:-20:30", NULL};
  assert_int_equal(parse_args(gen, &p, &e), BCS_OK);
  assert_int_equal(bcs_write_text(path, "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1.4, 1], "
                                  "\"cbvp\": 4, \"cavity_rotation\": \"XYZ:10:-20:30\"}", &e),
                   BCS_OK);
  assert_int_equal(bcs_patient_input_read_file(path, &in, &e), BCS_OK);
  assert_int_equal(bcs_inputs_resolve(&in, &pf, &e), BCS_OK);
  double Q[9], Qf[9], R[9], abc[3] = {10, -20, 30};
  bcs_patient_cavity_frame(&p, Q);
  bcs_patient_cavity_frame(&pf, Qf);
  euler_matrix("XYZ", abc, R);
  assert_true(maxdiff9(Q, R) < 1e-9);
  assert_true(maxdiff9(Q, Qf) == 0);

  /* refused, naming the field, the accepted forms or range */
  struct {
    const char *val, *want[2];
  } bad[] = {
      {"xxy:1:2:3", {"sequence 'xxy'", "no axis twice in a row"}},
      {"Xyz:1:2:3", {"sequence 'Xyz'", "all lower case"}},
      {"xyz:1:2", {"SEQ:A:B:C", NULL}},
      {"xyz:1:2:3:4", {"SEQ:A:B:C", NULL}},
      {"xyz:400:0:0", {"-360..360", "about x"}},
      {"xyz:0:nan:0", {"SEQ:A:B:C", NULL}},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    const char *args[] = {"--cavity", "ellipsoid", "--axes", "2:1:1", "--cavity-rotation",
                          bad[i].val, NULL};
    bcs_err_clear(&e);
    if (parse_args(args, &p, &e) != BCS_EINPUT) fail_msg("'%s' accepted", bad[i].val);
    if (!strstr(e.msg, "--cavity-rotation")) fail_msg("'%s': %s", bad[i].val, e.msg);
    for (int k = 0; k < 2 && bad[i].want[k]; k++)
      if (!strstr(e.msg, bad[i].want[k]))
        fail_msg("'%s': '%s' not in: %s", bad[i].val, bad[i].want[k], e.msg);
  }
  const char *badfile[] = {
      "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1], \"cavity_rotation\": {\"sequence\": 5, "
      "\"angles_deg\": [1, 2, 3]}}",
      "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1], \"cavity_rotation\": {\"sequence\": "
      "\"xyz\", \"angles_deg\": [1, 2]}}",
      "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1], \"cavity_rotation\": {\"sequence\": "
      "\"abc\", \"angles_deg\": [1, 2, 3]}}",
      "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1], \"cavity_rotation\": {\"sequence\": "
      "\"\", \"angles_deg\": [1, 2, 3]}}",
      "{\"cavity\": \"ellipsoid\", \"axes\": [2, 1, 1], \"cavity_rotation\": {\"sequence\": "
      "\"xyz\", \"angles_deg\": [1, \"2\", 3]}}",
  };
  for (size_t i = 0; i < sizeof badfile / sizeof badfile[0]; i++) {
    assert_int_equal(bcs_write_text(path, badfile[i], &e), BCS_OK);
    bcs_err_clear(&e);
    rc = bcs_patient_input_read_file(path, &in, &e);
    if (rc == BCS_OK) rc = bcs_inputs_resolve(&in, &p, &e);
    if (rc != BCS_EINPUT) fail_msg("file case %zu accepted", i);
    if (!strstr(e.msg, "\"cavity_rotation\"")) fail_msg("file case %zu: %s", i, e.msg);
  }
}

/* Volume, centroid and second moment about the centroid of the elements of one region. */
static void region_moments(const bcs_mesh *m, int region, double *V, double c[3], double M[9]) {
  double S1[3] = {0}, S2[9] = {0}, v = 0;
  for (int64_t k = 0; k < m->nelem; k++) {
    if (m->region[k] != region) continue;
    const int64_t *cl = m->cells + (size_t)k * m->npe;
    double vk = fabs(bcs_mesh_tet_volume(m, k)), sum[3] = {0};
    for (int a = 0; a < 4; a++)
      for (int i = 0; i < 3; i++) sum[i] += m->x[3 * cl[a] + i];
    for (int i = 0; i < 3; i++) S1[i] += vk * sum[i] / 4;
    /* int x_i x_j over a tet = V/20 (sum_a x_ai x_aj + sum_i sum_j) */
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        double q = sum[i] * sum[j];
        for (int a = 0; a < 4; a++) q += m->x[3 * cl[a] + i] * m->x[3 * cl[a] + j];
        S2[3 * i + j] += vk / 20 * q;
      }
    v += vk;
  }
  *V = v;
  for (int i = 0; i < 3; i++) c[i] = S1[i] / v;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) M[3 * i + j] = S2[3 * i + j] - v * c[i] * c[j];
}

static void test_rotated_mesh_standard(void **st) {
  (void)st;
  bcs_patient_input in;
  bcs_patient p;
  bcs_err e;
  double r63[4] = {1, 2, 0.5, 63};
  ell_input(&in, 6, r63);
  assert_int_equal(bcs_inputs_resolve(&in, &p, &e), BCS_OK);
  bcs_mesh m;
  bcs_mesh_info info;
  int rc = bcs_mesher_mesh(&p, 0, NULL, &m, &info, &e);
  if (rc) fail_msg("%s", e.msg);
  const double *s = p.semi_axes_mm;
  double Vex = 4.0 / 3.0 * M_PI * s[0] * s[1] * s[2], V, c[3], M[9], Q[9];
  region_moments(&m, BCS_REGION_CAVITY, &V, c, M);
  printf("rotated cavity: FE volume %.1f / %.1f mm^3 (%+.3f %%), CGAL %+.3f %%, centroid "
         "(%.3f, %.3f, %.3f) vs (%.3f, %.3f, %.3f)\n", V, Vex, 100 * (V / Vex - 1),
         100 * (info.cavity_volume_mesh_mm3 / Vex - 1), c[0], c[1], c[2], p.centre_mm[0],
         p.centre_mm[1], p.centre_mm[2]);
  assert_true(fabs(V / Vex - 1) < 0.01);
  assert_true(fabs(info.cavity_volume_mesh_mm3 / Vex - 1) < 0.01);
  for (int i = 0; i < 3; i++) assert_true(fabs(c[i] - p.centre_mm[i]) < 0.1);
  /* cavity-surface nodes on the rotated ellipsoid: |Q^T (x - c) / s| = 1 */
  bcs_patient_cavity_frame(&p, Q);
  double worst = 0;
  for (int64_t t = 0; t < m.ntri; t++) {
    if (m.tri_tag[t] != BCS_FACE_CAVITY) continue;
    for (int a = 0; a < 3; a++) {
      const double *x = m.x + 3 * m.tris[(size_t)t * m.tri_npe + a];
      double k = 0;
      for (int i = 0; i < 3; i++) {
        double l = 0;
        for (int j = 0; j < 3; j++) l += Q[3 * j + i] * (x[j] - p.centre_mm[j]);
        k += (l / s[i]) * (l / s[i]);
      }
      worst = fmax(worst, fabs(sqrt(k) - 1));
    }
  }
  printf("rotated cavity: surface nodes within %.2e of the rotated ellipsoid\n", worst);
  assert_true(worst < 1e-3);
  /* principal axes: eigenvalues ascending, so column 2 <-> largest semi-axis s[0] */
  double w[3];
  assert_int_equal(LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'V', 'U', 3, M, 3, w), 0);
  for (int k = 0; k < 3; k++) {
    int col = 2 - k; /* semi-axis k (s0 > s1 > s2) */
    double d = 0;
    for (int i = 0; i < 3; i++) d += M[3 * i + col] * Q[3 * i + k];
    double ang = acos(fmin(1.0, fabs(d))) * 180 / M_PI;
    printf("rotated cavity: principal axis %d off the rotated axis by %.2f deg (eigenvalue "
           "%.1f, ellipsoid %.1f)\n", k, ang, w[col], V * s[k] * s[k] / 5);
    assert_true(ang < 3.0);
    assert_true(fabs(w[col] / (V * s[k] * s[k] / 5) - 1) < 0.03);
  }
  bcs_mesh_free(&m);
}

int main(void) {
  const char *tmpdir = getenv("TMPDIR");
  snprintf(TMP, sizeof TMP, "%s/geo13_rot_XXXXXX", tmpdir && *tmpdir ? tmpdir : "/tmp");
  if (!mkdtemp(TMP)) return 1;
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_rotation_matrix),
      cmocka_unit_test(test_clearance_vs_samples),
      cmocka_unit_test(test_inputs_rotation),
      cmocka_unit_test(test_euler_to_axis_angle),
      cmocka_unit_test(test_inputs_angles),
      cmocka_unit_test(test_rotated_mesh_standard),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMP);
  if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", TMP);
  return rc;
}
