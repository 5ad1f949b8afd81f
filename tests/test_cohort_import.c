/* test_cohort_import.c - the geometry-import options as patient-file keys, and cohorts on
 * imported geometry (issue 13):
 * - every import key parses to the same inputs as the equivalent command line (the merged
 *   import options field by field, the resolved patient.json byte for byte, the --surface
 *   cavity rotation);
 * - the command line overrides the file per option (the mesh/surface and the cavity kinds as
 *   pairs, --region per name);
 * - relative paths resolve against the patient file's folder; bcs_path_absolute;
 * - each bad key value (and each refused combination, and a missing file) through the real
 *   binary: exit 2, the message names the key and the patient file, no run folder;
 * - `bcsplan mesh p.json` with "mesh" gives the same patient.json and mesh.h5 as --mesh, with
 *   the file recorded absolute; a grid cohort on that mesh (fibroglandular 20, 60 %): identical
 *   meshes, E = 16 and 28 kPa (the harbin2023 rule of mixtures, (1 - f) 10 + f 40 kPa);
 * - a table cohort on a --surface breast (an open polyhedral hemisphere of radius 60 mm
 *   written by the test) with an embedded ellipsoidal cavity, varying fibroglandular and the
 *   cavity semi-axes: every row complete, rows differing only in f share the mesh (same
 *   mesh_hash, byte-identical mesh.h5) with different E and V/V0, the computed CBVP in
 *   cohort.csv is 4/3 pi abc over the meshed breast volume (which is at most 2 % below the
 *   polyhedron's volume: the coarse skin's chords), resume runs nothing, and a changed surface file (same path) makes
 *   the rows stale: the row re-runs on the new geometry.
 * Rows are coarse and short (--until 4 h / 24 h). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_pipeline.h"
#include "test_run_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static int same_file(const char *a, const char *b) {
  FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
  int same = fa && fb;
  while (same) {
    int ca = fgetc(fa), cb = fgetc(fb);
    if (ca != cb) same = 0;
    if (ca == EOF || cb == EOF) break;
  }
  if (fa) fclose(fa);
  if (fb) fclose(fb);
  return same;
}

static int setup(void **st) {
  (void)st;
  return tmp_setup("bcs_cohort_import");
}

static int teardown(void **st) {
  (void)st;
  return tmp_teardown();
}

/* Split a space-separated command line (after "bcsplan") and parse it in-process. */
static int parse(const char *line, bcs_cli *cli, bcs_patient *p, bcs_err *e) {
  static char buf[20000];
  char *argv[64];
  int argc = 0;
  snprintf(buf, sizeof buf, "%s", line);
  argv[argc++] = "bcsplan";
  for (char *t = strtok(buf, " "); t && argc < 63; t = strtok(NULL, " ")) argv[argc++] = t;
  argv[argc] = NULL;
  bcs_err_clear(e);
  return bcs_inputs_parse(argc, argv, cli, p, e);
}

/* The import options of a and b are the same (every field; not where they came from). */
static void assert_imp_equal(const bcs_import_input *a, const bcs_import_input *b) {
#define SAME(f)                                                                  \
  if (memcmp(&a->f, &b->f, sizeof a->f) != 0) fail_msg("import field %s differs", #f)
  SAME(set);
  SAME(mesh_file);
  SAME(region_tag);
  SAME(clamp_tag);
  SAME(region_nextra);
  SAME(region_extra);
  SAME(units_scale);
  SAME(units);
  SAME(nplanes);
  SAME(plane);
  SAME(fixed_tag);
  SAME(fixed_name);
  SAME(remesh);
  SAME(surface_file);
  SAME(cavity_surface);
  SAME(have_chest_point);
  SAME(have_chest_normal);
  SAME(have_cavity_centre);
  SAME(have_cavity_axes);
  SAME(chest_point);
  SAME(chest_normal);
  SAME(cavity_centre);
  SAME(cavity_axes);
#undef SAME
}

/* cli line and patient-file text (written to TMP/keys/p.json, geometry files named relative
 * to it) give the same inputs. */
static void check_same(const char *cli_line, const char *file_text, unsigned expect_set) {
  char dir[4200], pf[4300], line[20000];
  snprintf(dir, sizeof dir, "%s/keys", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(dir, &e), BCS_OK);
  snprintf(pf, sizeof pf, "%s/p.json", dir);
  put(pf, file_text);
  static bcs_cli a, b;
  bcs_patient pa, pb;
  snprintf(line, sizeof line, "mesh %s --out %s/o", cli_line, TMP);
  if (parse(line, &a, &pa, &e)) fail_msg("'%s': %s", line, e.msg);
  snprintf(line, sizeof line, "mesh %s --out %s/o", pf, TMP);
  if (parse(line, &b, &pb, &e)) fail_msg("%s: %s", file_text, e.msg);
  assert_int_equal(a.imp.set, expect_set);
  assert_int_equal(a.imp.from_file, 0);
  assert_int_equal(b.imp.from_file, expect_set);
  assert_imp_equal(&a.imp, &b.imp);
  assert_memory_equal(a.cavity_rot_axis, b.cavity_rot_axis, sizeof a.cavity_rot_axis);
  assert_true(a.cavity_rot_deg == b.cavity_rot_deg);
  char ja[4300], jb[4300];
  snprintf(ja, sizeof ja, "%s/pa.json", dir);
  snprintf(jb, sizeof jb, "%s/pb.json", dir);
  assert_int_equal(bcs_patient_write_json(&pa, ja, &e), BCS_OK);
  assert_int_equal(bcs_patient_write_json(&pb, jb, &e), BCS_OK);
  assert_true(same_file(ja, jb));
}

static void test_keys_equal_command_line(void **st) {
  (void)st;
  char l[9000];
  /* an imported volume mesh with every mesh option */
  snprintf(l, sizeof l, "--mesh %s/keys/m.msh --region breast=5,6 --region chest=7 --region "
           "clamp=3 --units cm --clamp-plane 0:0:-20:0:0:1:0.01 --clamp-plane "
           "0:0:0:1:0:0:0.5 --fixed-region contra --remesh --density C --fidelity coarse", TMP);
  check_same(l, "{\"mesh\": \"m.msh\", \"region\": {\"breast\": [5, 6], \"chest_wall\": 7, "
                "\"clamp\": 3}, \"units\": \"cm\", \"clamp_plane\": [\"0:0:-20:0:0:1:0.01\", "
                "[0, 0, 0, 1, 0, 0, 0.5]], \"fixed_region\": \"contra\", \"remesh\": true, "
                "\"density\": \"C\", \"fidelity\": \"coarse\"}",
             BCS_IMP_MESH | BCS_IMP_REGION_BREAST | BCS_IMP_REGION_CHEST | BCS_IMP_REGION_CLAMP |
                 BCS_IMP_UNITS | BCS_IMP_CLAMP_PLANE | BCS_IMP_FIXED_REGION | BCS_IMP_REMESH);
  /* a held domain by number, one plane as 7 numbers */
  snprintf(l, sizeof l, "--mesh %s/keys/model.mphtxt --fixed-region 4 --clamp-plane "
           "1:2:3:0:1:0:0 --fibroglandular 55", TMP);
  check_same(l, "{\"mesh\": \"model.mphtxt\", \"fixed_region\": 4, \"clamp_plane\": [1, 2, 3, "
                "0, 1, 0, 0], \"fibroglandular\": 55}",
             BCS_IMP_MESH | BCS_IMP_FIXED_REGION | BCS_IMP_CLAMP_PLANE);
  /* a surface with the chest plane and a rotated ellipsoidal cavity */
  snprintf(l, sizeof l, "--surface %s/keys/scan.stl --chest-point 0:0:-5 --chest-normal "
           "0:-0.5:0.866 --cavity-centre 5:-11:25 --cavity-semi-axes 18:11:8 --cavity-rotation "
           "0:1:0:63 --units mm --fidelity coarse", TMP);
  check_same(l, "{\"surface\": \"scan.stl\", \"chest_point\": [0, 0, -5], \"chest_normal\": "
                "\"0:-0.5:0.866\", \"cavity_centre\": [5, -11, 25], \"cavity_semi_axes\": [18, "
                "11, 8], \"cavity_rotation\": {\"axis\": [0, 1, 0], \"deg\": 63}, \"units\": "
                "\"mm\", \"fidelity\": \"coarse\"}",
             BCS_IMP_SURFACE | BCS_IMP_CHEST_POINT | BCS_IMP_CHEST_NORMAL |
                 BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES | BCS_IMP_UNITS);
  /* a cavity surface, a spherical cavity radius as one number, a cavity in a --mesh breast */
  snprintf(l, sizeof l, "--surface %s/keys/scan.stl --cavity-surface %s/keys/cav.stl", TMP, TMP);
  check_same(l, "{\"surface\": \"scan.stl\", \"cavity_surface\": \"cav.stl\"}",
             BCS_IMP_SURFACE | BCS_IMP_CAVITY_SURFACE);
  snprintf(l, sizeof l, "--mesh %s/keys/intact.msh --cavity-centre 0,0,30 --cavity-semi-axes 9 "
           "--region breast=2", TMP);
  check_same(l, "{\"mesh\": \"intact.msh\", \"cavity_centre\": \"0,0,30\", \"cavity_semi_axes\": "
                "9, \"region\": {\"breast\": 2}}",
             BCS_IMP_MESH | BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES |
                 BCS_IMP_REGION_BREAST);
}

static void test_command_line_overrides_file(void **st) {
  (void)st;
  char dir[4200], pf[4300], line[20000];
  snprintf(dir, sizeof dir, "%s/ovr", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(dir, &e), BCS_OK);
  snprintf(pf, sizeof pf, "%s/p.json", dir);
  put(pf, "{\"mesh\": \"m.msh\", \"units\": \"cm\", \"region\": {\"breast\": 5, \"chest\": 7}, "
          "\"clamp_plane\": [\"0:0:-20:0:0:1:0.01\", \"0:0:-20:1:0:0:0.01\"]}");
  static bcs_cli c;
  bcs_patient p;
  snprintf(line, sizeof line, "mesh %s --units m --region breast=9 --clamp-plane 0:0:-7:0:0:1:0 "
           "--out %s/o", pf, TMP);
  if (parse(line, &c, &p, &e)) fail_msg("%s", e.msg);
  char want[4300];
  snprintf(want, sizeof want, "%s/m.msh", dir);
  assert_string_equal(c.imp.mesh_file, want);
  assert_string_equal(c.imp.units, "m");
  assert_true(c.imp.units_scale == 1000);
  assert_int_equal(c.imp.region_tag[1], 9); /* the command line's */
  assert_int_equal(c.imp.region_tag[3], 7); /* the file's, kept */
  assert_int_equal(c.imp.nplanes, 1);       /* the command line's planes replace the file's */
  assert_true(c.imp.plane[0][2] == -7);
  assert_int_equal(c.imp.from_file, BCS_IMP_MESH | BCS_IMP_REGION_CHEST);
  /* --surface replaces the file's "mesh"; --cavity-surface the file's ellipsoid */
  put(pf, "{\"mesh\": \"m.msh\", \"cavity_centre\": [0, 0, 20], \"cavity_semi_axes\": 8}");
  snprintf(line, sizeof line, "mesh %s --surface %s/s.stl --cavity-surface %s/c.stl --out %s/o",
           pf, dir, dir, TMP);
  if (parse(line, &c, &p, &e)) fail_msg("%s", e.msg);
  assert_string_equal(c.imp.mesh_file, "");
  assert_false(c.imp.have_cavity_centre || c.imp.have_cavity_axes);
  assert_int_equal(c.imp.set, BCS_IMP_SURFACE | BCS_IMP_CAVITY_SURFACE);
  /* within the ellipsoid each key overrides its own: the file's centre stays */
  put(pf, "{\"surface\": \"s.stl\", \"cavity_centre\": [0, 0, 20], \"cavity_semi_axes\": 8}");
  snprintf(line, sizeof line, "mesh %s --cavity-semi-axes 9:8:7 --out %s/o", pf, TMP);
  if (parse(line, &c, &p, &e)) fail_msg("%s", e.msg);
  assert_true(c.imp.have_cavity_centre && c.imp.cavity_centre[2] == 20);
  assert_true(c.imp.cavity_axes[0] == 9 && c.imp.cavity_axes[2] == 7);
  assert_int_equal(c.imp.from_file, BCS_IMP_SURFACE | BCS_IMP_CAVITY_CENTRE);
  /* and --mesh the file's "surface" */
  put(pf, "{\"surface\": \"s.stl\", \"intact\": true}");
  snprintf(line, sizeof line, "mesh %s --mesh %s/m.msh --out %s/o", pf, dir, TMP);
  if (parse(line, &c, &p, &e)) fail_msg("%s", e.msg);
  assert_string_equal(c.imp.surface_file, "");
  assert_string_equal(c.imp.mesh_file, want);
}

static void test_relative_paths(void **st) {
  (void)st;
  char dir[4200], pf[4300], line[20000], want[4300];
  snprintf(dir, sizeof dir, "%s/rel/patients", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(dir, &e), BCS_OK);
  snprintf(pf, sizeof pf, "%s/p.json", dir);
  put(pf, "{\"surface\": \"../scans/s.stl\", \"cavity_surface\": \"/data/cav.stl\"}");
  static bcs_cli c;
  bcs_patient p;
  snprintf(line, sizeof line, "mesh %s --out %s/o", pf, TMP);
  if (parse(line, &c, &p, &e)) fail_msg("%s", e.msg);
  snprintf(want, sizeof want, "%s/../scans/s.stl", dir);
  assert_string_equal(c.imp.surface_file, want);
  assert_string_equal(c.imp.cavity_surface, "/data/cav.stl"); /* absolute: as given */
  /* bcs_path_absolute: the working folder prepended, "." and repeated slashes dropped */
  char cwd[4096], out[4200], exp[4300];
  assert_non_null(getcwd(cwd, sizeof cwd));
  assert_int_equal(bcs_path_absolute("a/./b//c.msh", out, sizeof out, &e), BCS_OK);
  snprintf(exp, sizeof exp, "%s/a/b/c.msh", cwd);
  assert_string_equal(out, exp);
  assert_int_equal(bcs_path_absolute("/x/./y//z/", out, sizeof out, &e), BCS_OK);
  assert_string_equal(out, "/x/y/z");
  assert_int_equal(bcs_path_absolute("/x/y", out, 4, &e), BCS_EINPUT); /* too long: refused */
}

/* Every bad key value (and refused combination) through the real binary. */
static void test_bad_keys_write_nothing(void **st) {
  (void)st;
  static const struct {
    const char *json, *key, *why;
  } C[] = {
      {"{\"mesh\": 5}", "\"mesh\"", "must be a string"},
      {"{\"mesh\": \"\"}", "\"mesh\"", "empty path"},
      {"{\"mesh\": \"m.msh\", \"region\": {\"breast\": 0}}", "\"region\".\"breast\"", "positive integer"},
      {"{\"mesh\": \"m.msh\", \"region\": {\"lung\": 1}}", "\"region\"", "unknown region \"lung\""},
      {"{\"mesh\": \"m.msh\", \"region\": [1, 2]}", "\"region\"", "must be an object"},
      {"{\"mesh\": \"m.msh\", \"units\": \"km\"}", "\"units\"", "accepted m, cm or mm"},
      {"{\"mesh\": \"m.msh\", \"units\": 10}", "\"units\"", "must be a string"},
      {"{\"mesh\": \"m.msh\", \"clamp_plane\": \"0:0:1\"}", "\"clamp_plane\"", "PX:PY:PZ:NX:NY:NZ:TOL"},
      {"{\"mesh\": \"m.msh\", \"clamp_plane\": [0, 0, 0, 0, 0, 0, 1]}", "\"clamp_plane\"", "normal must be non-zero"},
      {"{\"mesh\": \"m.msh\", \"clamp_plane\": {\"p\": 1}}", "\"clamp_plane\"", "list of at most 6"},
      {"{\"mesh\": \"m.msh\", \"fixed_region\": 0}", "\"fixed_region\"", "positive integer"},
      {"{\"mesh\": \"m.msh\", \"fixed_region\": [4]}", "\"fixed_region\"", "name (string) or tag"},
      {"{\"mesh\": \"m.msh\", \"remesh\": \"yes\"}", "\"remesh\"", "true or false"},
      {"{\"surface\": \"s.stl\", \"chest_point\": [0, 0], \"chest_normal\": [0, 0, 1]}", "\"chest_point\"", "[x, y, z]"},
      {"{\"surface\": \"s.stl\", \"chest_point\": [0, 0, 0], \"chest_normal\": [0, 0, 0]}", "\"chest_normal\"", "non-zero vector"},
      {"{\"surface\": \"s.stl\", \"cavity_centre\": \"1:2:x\", \"cavity_semi_axes\": 5}", "\"cavity_centre\"", "three numbers"},
      {"{\"surface\": \"s.stl\", \"cavity_centre\": [0, 0, 20], \"cavity_semi_axes\": [5, 500, 5]}", "\"cavity_semi_axes\"", "1-100 mm"},
      {"{\"surface\": \"s.stl\", \"cavity_surface\": 3}", "\"cavity_surface\"", "must be a string"},
      /* combinations */
      {"{\"fixed_region\": 4}", "\"fixed_region\"", "describe an imported mesh"},
      {"{\"cavity_centre\": [0, 0, 30], \"cavity_semi_axes\": 9}", "\"cavity_centre\"", "describes an imported breast"},
      {"{\"mesh\": \"m.msh\", \"cbvp\": 5}", "\"cbvp\"", "does not apply with \"mesh\""},
      {"{\"surface\": \"s.stl\", \"mesh\": \"m.msh\", \"intact\": true}", "\"surface\"", "both give the geometry"},
      {"{\"surface\": \"s.stl\", \"region\": {\"breast\": 1}, \"intact\": true}", "\"region\".\"breast\"", "applies to --mesh"},
      {"{\"surface\": \"s.stl\", \"chest_point\": [0, 0, 0]}", "\"chest_point\"", "give both --chest-point and --chest-normal"},
      {"{\"surface\": \"s.stl\"}", "\"surface\"", "give the cavity"},
      /* the file the key names does not exist */
      {"{\"mesh\": \"absent.msh\"}", "\"mesh\"", "absent.msh"},
      {"{\"surface\": \"absent.stl\", \"intact\": true}", "\"surface\"", "absent.stl"},
      {"{\"meshes\": \"m.msh\"}", "unknown key \"meshes\"", "cavity_semi_axes"},
  };
  char dir[4200], pf[4300], out[4300];
  snprintf(dir, sizeof dir, "%s/bad", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(dir, &e), BCS_OK);
  snprintf(pf, sizeof pf, "%s/bad_patient.json", dir);
  snprintf(out, sizeof out, "%s/bad_run", TMP);
  for (size_t i = 0; i < sizeof C / sizeof C[0]; i++) {
    put(pf, C[i].json);
    const char *a[] = {"mesh", pf, "--fidelity", "coarse", "--out", out, NULL};
    int rc = run(a);
    if (rc != 2 || !strstr(ERR, C[i].key) || !strstr(ERR, "bad_patient.json") ||
        !strstr(ERR, C[i].why) || bcs_exists(out))
      fail_msg("case %zu %s: exit %d (want 2), run folder %s, message: %s", i, C[i].json, rc,
               bcs_exists(out) ? "written" : "absent", ERR);
  }
}

/* An open polyhedral hemisphere of radius R (z >= 0, the rim in z = 0) as ASCII STL, nr rings
 * of ns segments; returns the volume it closes with the plane z = 0 (divergence theorem with
 * the origin in the base: the base contributes nothing). */
static double write_hemisphere(const char *path, double R, int nr, int ns) {
  int nv = 1 + nr * ns;
  double *x = malloc(sizeof *x * 3 * (size_t)nv);
  x[0] = 0, x[1] = 0, x[2] = R;
  for (int k = 1; k <= nr; k++)
    for (int j = 0; j < ns; j++) {
      double th = k * M_PI / 2 / nr, ph = 2 * M_PI * j / ns;
      double *p = x + 3 * (1 + (k - 1) * ns + j);
      p[0] = R * sin(th) * cos(ph), p[1] = R * sin(th) * sin(ph), p[2] = k < nr ? R * cos(th) : 0;
    }
#define VID(k, j) (1 + ((k) - 1) * ns + ((j) % ns))
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fprintf(f, "solid hemisphere\n");
  double V = 0;
  for (int k = 0; k < nr; k++)
    for (int j = 0; j < ns; j++)
      for (int h = 0; h < (k ? 2 : 1); h++) {
        int t[3];
        if (k == 0) t[0] = 0, t[1] = VID(1, j), t[2] = VID(1, j + 1);
        else if (h == 0) t[0] = VID(k, j), t[1] = VID(k + 1, j), t[2] = VID(k + 1, j + 1);
        else t[0] = VID(k, j), t[1] = VID(k + 1, j + 1), t[2] = VID(k, j + 1);
        const double *a = x + 3 * t[0], *b = x + 3 * t[1], *c = x + 3 * t[2];
        V += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
        fprintf(f, " facet normal 0 0 0\n  outer loop\n");
        for (int q = 0; q < 3; q++)
          fprintf(f, "   vertex %.9g %.9g %.9g\n", x[3 * t[q]], x[3 * t[q] + 1], x[3 * t[q] + 2]);
        fprintf(f, "  endloop\n endfacet\n");
      }
#undef VID
  fprintf(f, "endsolid hemisphere\n");
  fclose(f);
  free(x);
  return fabs(V);
}

/* cohort.csv parsed; the cell of row r (0-based) in column name. */
static const char *cell(const bcs_csv_table *t, int r, const char *name) {
  for (int j = 0; j < t->ncols; j++)
    if (!strcmp(bcs_csv_get(t, 0, j), name)) return bcs_csv_get(t, r + 1, j);
  fail_msg("cohort.csv has no column %s", name);
  return NULL;
}

static void read_csv(const char *study, bcs_csv_table *t) {
  char path[4300];
  snprintf(path, sizeof path, "%s/cohort.csv", study);
  char *text = slurp(path);
  assert_non_null(text);
  bcs_err e;
  if (bcs_csv_parse(text, path, t, &e)) fail_msg("%s", e.msg);
  free(text);
}

static bcs_patient row_patient(const char *study, int r) {
  char path[4300];
  snprintf(path, sizeof path, "%s/rows/%04d/patient.json", study, r);
  bcs_patient p;
  bcs_err e;
  if (bcs_patient_read_json(&p, path, &e)) fail_msg("%s", e.msg);
  return p;
}

static void row_file(const char *study, int r, const char *name, char *out, size_t n) {
  snprintf(out, n, "%s/rows/%04d/%s", study, r, name);
}

/* "mesh" in a patient file = --mesh; a cohort varying the density on that mesh. */
static void test_mesh_key_and_cohort(void **st) {
  (void)st;
  char gen[4200], geo[4200], msh[4300], a[4300], b[4300], pf[4300], path[9000], path2[9000];
  snprintf(gen, sizeof gen, "%s/gen", TMP);
  snprintf(geo, sizeof geo, "%s/geo", TMP);
  const char *g[] = {"mesh", "--fidelity", "coarse", "--out", gen, NULL};
  if (run(g)) fail_msg("mesh: %s", ERR);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(geo, &e), BCS_OK);
  snprintf(msh, sizeof msh, "%s/breast.msh", geo);
  char *text = slurp(bcs_path(path, sizeof path, gen, "mesh.msh"));
  assert_non_null(text);
  put(msh, text);
  free(text);
  snprintf(a, sizeof a, "%s/via_option", TMP);
  snprintf(b, sizeof b, "%s/via_key", TMP);
  const char *ra[] = {"mesh", "--mesh", msh, "--density", "C", "--fidelity", "coarse", "--out", a, NULL};
  if (run(ra)) fail_msg("--mesh: %s", ERR);
  snprintf(pf, sizeof pf, "%s/p.json", geo);
  put(pf, "{\"mesh\": \"breast.msh\", \"density\": \"C\", \"fidelity\": \"coarse\"}");
  const char *rb[] = {"mesh", pf, "--out", b, NULL};
  if (run(rb)) fail_msg("\"mesh\": %s", ERR);
  static const char *same[] = {"patient.json", "mesh.h5", "stiffness.h5"}; /* (mesh.json: timings) */
  for (size_t i = 0; i < 3; i++)
    if (!same_file(bcs_path(path, sizeof path, a, same[i]), bcs_path(path2, sizeof path2, b, same[i])))
      fail_msg("%s differs between --mesh and \"mesh\"", same[i]);
  bcs_patient p;
  assert_int_equal(bcs_patient_read_json(&p, bcs_path(path, sizeof path, b, "patient.json"), &e), BCS_OK);
  assert_string_equal(p.mesh_file, msh); /* absolute */
  /* the cohort: the design next to the mesh, "mesh" relative to it */
  char des[4300], study[4300];
  snprintf(des, sizeof des, "%s/mesh_design.json", geo);
  put(des, "{\"kind\": \"grid\", \"name\": \"density on an imported mesh\", \"fixed\": {\"mesh\": "
           "\"breast.msh\", \"fidelity\": \"coarse\", \"until\": 4}, \"vary\": {\"fibroglandular\": "
           "[20, 60]}}");
  snprintf(study, sizeof study, "%s/mesh_study", TMP);
  const char *rc[] = {"cohort", des, "--out", study, "--jobs", "1", NULL};
  int st2 = run(rc);
  if (st2) fail_msg("cohort: exit %d: %s %s", st2, OUT, ERR);
  bcs_csv_table t;
  read_csv(study, &t);
  assert_int_equal(t.nrows, 2);
  for (int r = 0; r < 2; r++) assert_string_equal(cell(&t, r, "status"), "complete");
  /* harbin2023: E = (1 - f) 10 kPa + f 40 kPa */
  assert_true(fabs(strtod(cell(&t, 0, "E_kPa"), NULL) - 16) < 1e-9);
  assert_true(fabs(strtod(cell(&t, 1, "E_kPa"), NULL) - 28) < 1e-9);
  assert_string_equal(cell(&t, 0, "mesh_hash"), cell(&t, 1, "mesh_hash"));
  assert_true(fabs(strtod(cell(&t, 0, "cbvp_pct"), NULL) - p.cbvp_pct) < 1e-8 * p.cbvp_pct);
  row_file(study, 0, "mesh.h5", path, sizeof path);
  row_file(study, 1, "mesh.h5", path2, sizeof path2);
  assert_true(same_file(path, path2));
  row_file(study, 0, "stiffness.h5", path, sizeof path);
  row_file(study, 1, "stiffness.h5", path2, sizeof path2);
  assert_false(same_file(path, path2));
  bcs_csv_free(&t);
  /* the row's input names the mesh absolute (rows run from their own folders) */
  row_file(study, 0, "input.json", path, sizeof path);
  char *in = slurp(path);
  char q[4400];
  snprintf(q, sizeof q, "\"mesh\": \"%s\"", msh);
  assert_non_null(strstr(in, q));
  free(in);
}

/* A cohort on a --surface breast with an embedded ellipsoidal cavity; a changed surface file
 * invalidates the rows. */
static void test_surface_cohort(void **st) {
  (void)st;
  char geo[4200], stl[4300], des[4300], study[4300], path[9000], path2[9000];
  snprintf(geo, sizeof geo, "%s/scan", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(geo, &e), BCS_OK);
  snprintf(stl, sizeof stl, "%s/hemi.stl", geo);
  double Vpoly = write_hemisphere(stl, 60, 16, 48);
  snprintf(des, sizeof des, "%s/design.json", geo);
  put(des, "{\"kind\": \"table\", \"name\": \"surface study\",\n"
           " \"fixed\": {\"surface\": \"hemi.stl\", \"cavity_centre\": [10, 10, 25], "
           "\"fidelity\": \"coarse\", \"until\": 24},\n"
           " \"rows\": [{\"fibroglandular\": 20, \"cavity_semi_axes\": [12, 9, 7]},\n"
           "          {\"fibroglandular\": 60, \"cavity_semi_axes\": [12, 9, 7]},\n"
           "          {\"fibroglandular\": 20, \"cavity_semi_axes\": [14, 10, 8]}]}\n");
  snprintf(study, sizeof study, "%s/surface_study", TMP);
  const char *rc[] = {"cohort", des, "--out", study, "--jobs", "1", NULL};
  int s = run(rc);
  if (s) fail_msg("cohort: exit %d: %s %s", s, OUT, ERR);
  bcs_csv_table t;
  read_csv(study, &t);
  assert_int_equal(t.nrows, 3);
  for (int r = 0; r < 3; r++) assert_string_equal(cell(&t, r, "status"), "complete");
  /* rows 0 and 1 differ only in f: the same mesh, other stiffness and contraction */
  assert_string_equal(cell(&t, 0, "mesh_hash"), cell(&t, 1, "mesh_hash"));
  assert_true(strcmp(cell(&t, 0, "mesh_hash"), cell(&t, 2, "mesh_hash")) != 0);
  row_file(study, 0, "mesh.h5", path, sizeof path);
  row_file(study, 1, "mesh.h5", path2, sizeof path2);
  assert_true(same_file(path, path2));
  assert_true(fabs(strtod(cell(&t, 0, "E_kPa"), NULL) - 16) < 1e-9);
  assert_true(fabs(strtod(cell(&t, 1, "E_kPa"), NULL) - 28) < 1e-9);
  double v0 = strtod(cell(&t, 0, "vv0_min"), NULL), v1 = strtod(cell(&t, 1, "vv0_min"), NULL);
  printf("V/V0 at 24 h: f 20 %% %.6f, f 60 %% %.6f\n", v0, v1);
  assert_true(v0 < 1 && v1 < 1 && fabs(v0 - v1) > 1e-4);
  /* the computed CBVP: the ellipsoid's 4/3 pi abc over the meshed breast */
  for (int r = 0; r < 3; r++) {
    bcs_patient p = row_patient(study, r);
    const double *ax = r < 2 ? (const double[]){12, 9, 7} : (const double[]){14, 10, 8};
    double Vc = 4.0 / 3.0 * M_PI * ax[0] * ax[1] * ax[2];
    double cb = strtod(cell(&t, r, "cbvp_pct"), NULL);
    double vb = strtod(cell(&t, r, "breast_volume_cm3"), NULL);
    printf("row %d: breast %.3f cm^3 (polyhedron %.3f), CBVP %.5f %%\n", r, vb, Vpoly / 1000, cb);
    assert_true(fabs(cb - 100 * Vc / p.breast_volume_mm3) < 1e-8);
    /* gmsh re-meshes the skin with the coarse level's triangles, whose chords cut inside the
     * polyhedron: a little less volume, -1.1 to -1.2 % for coarse surface meshes
     * (test_surface_import, README); 2 % allows for that, an extra or missing cavity or
     * slab piece would be far off */
    assert_true(vb * 1000 < Vpoly && vb * 1000 / Vpoly - 1 > -0.02);
    assert_true(fabs(strtod(cell(&t, r, "cavity_volume_cm3"), NULL) - Vc / 1000) < 1e-8);
    assert_string_equal(p.mesh_file, stl);
  }
  bcs_csv_free(&t);
  /* geometry.txt records the file's content hash */
  row_file(study, 0, "geometry.txt", path, sizeof path);
  char *gt = slurp(path);
  assert_non_null(gt);
  char q[4400];
  snprintf(q, sizeof q, "surface %s ", stl);
  assert_non_null(strstr(gt, q));
  free(gt);
  /* resume: nothing to run */
  s = run(rc);
  if (s || !strstr(OUT, "3 complete") || !strstr(OUT, "0 to run"))
    fail_msg("re-run: exit %d: %s", s, OUT);
  /* the same path, other content (radius 58 mm): row 0 re-runs on it, the others go stale */
  double Vpoly2 = write_hemisphere(stl, 58, 16, 48);
  const char *r0[] = {"cohort", des, "--out", study, "--row", "0", NULL};
  s = run(r0);
  if (s) fail_msg("--row 0: exit %d: %s %s", s, OUT, ERR);
  row_file(study, 0, "run.log", path, sizeof path);
  char *log = slurp(path);
  assert_non_null(strstr(log, "changed: re-running from scratch"));
  free(log);
  bcs_patient p0 = row_patient(study, 0);
  printf("after the change: breast %.3f cm^3 (polyhedron %.3f)\n", p0.breast_volume_mm3 / 1000,
         Vpoly2 / 1000);
  assert_true(p0.breast_volume_mm3 < Vpoly2 && p0.breast_volume_mm3 / Vpoly2 - 1 > -0.02);
  const char *col[] = {"cohort", "--collect", study, NULL};
  s = run(col);
  if (s) fail_msg("--collect: exit %d: %s", s, ERR);
  read_csv(study, &t);
  assert_string_equal(cell(&t, 0, "status"), "complete");
  assert_string_equal(cell(&t, 1, "status"), "pending");
  assert_string_equal(cell(&t, 2, "status"), "pending");
  bcs_csv_free(&t);
}

/* --remesh / "remesh" with --surface: gmsh 4.8 (Debian 12) leaves one sliver (gamma 0.0195)
 * in the coarse volume of a 62 mm hemisphere with this cavity; without remesh that is refused
 * (exit 2, offering --remesh), with "remesh": true in the patient file it is re-meshed inside
 * the same boundary triangles: every element above the floor, breast volume unchanged. */
static void test_surface_remesh(void **st) {
  (void)st;
  char geo[4200], stl[4300], pf[4300], a[4300], b[4300], path[9000];
  snprintf(geo, sizeof geo, "%s/sliver", TMP);
  bcs_err e;
  assert_int_equal(bcs_mkdirs(geo, &e), BCS_OK);
  snprintf(stl, sizeof stl, "%s/h62.stl", geo);
  write_hemisphere(stl, 62, 16, 48);
  snprintf(a, sizeof a, "%s/sliver_plain", TMP);
  snprintf(b, sizeof b, "%s/sliver_remeshed", TMP);
  const char *ra[] = {"mesh", "--surface", stl, "--cavity-centre", "10:10:25", "--cavity-semi-axes",
                      "12:9:7", "--fidelity", "coarse", "--out", a, NULL};
  int rc = run(ra);
  if (rc != 2 || !strstr(ERR, "below the solver's floor") || !strstr(ERR, "--remesh") || bcs_exists(a))
    fail_msg("without remesh: exit %d: %s", rc, ERR);
  snprintf(pf, sizeof pf, "%s/p.json", geo);
  put(pf, "{\"surface\": \"h62.stl\", \"cavity_centre\": [10, 10, 25], \"cavity_semi_axes\": "
          "[12, 9, 7], \"remesh\": true, \"fidelity\": \"coarse\"}");
  const char *rb[] = {"mesh", pf, "--out", b, NULL};
  if ((rc = run(rb))) fail_msg("\"remesh\": true: exit %d: %s", rc, ERR);
  char *mj = slurp(bcs_path(path, sizeof path, b, "mesh.json"));
  assert_non_null(mj);
  const char *q = strstr(mj, "\"quality_min\"");
  assert_non_null(q);
  double qmin = strtod(strchr(q, ':') + 1, NULL);
  printf("re-meshed: quality min %.4f\n", qmin);
  assert_true(qmin >= 0.05);
  free(mj);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_keys_equal_command_line),
      cmocka_unit_test(test_command_line_overrides_file),
      cmocka_unit_test(test_relative_paths),
      cmocka_unit_test(test_bad_keys_write_nothing),
      cmocka_unit_test(test_mesh_key_and_cohort),
      cmocka_unit_test(test_surface_cohort),
      cmocka_unit_test(test_surface_remesh),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
