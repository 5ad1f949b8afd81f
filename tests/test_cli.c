/* test_cli.c - the real `bcsplan` binary ($BCSPLAN): bad inputs exit with status 2, print
 * "bcsplan: error: <msg naming the field>" and create no run folder; --help/--version; the
 * mesh command writes patient.json (the resolved reference patient) and the mesh; a
 * different patient in the same folder removes the stale stage outputs.  Parameter sets
 * (issue 8): every class of bad parameter input exits with status 2 naming the parameter and
 * leaves no run folder; `bcsplan mesh` writes DIR/params.json (warnings recorded, overrides
 * listed), patient.json records the set, an override changes the input hash but not the
 * geometry hash (the cached mesh is reused), --params cbm2023-code fixes k0/k1.  A failed mesh
 * stage removes what the run wrote (test_failed_run_cleanup); a failed HDF5 write (mesh.h5 over
 * a file-size limit) is an I/O error naming the file, not a crash at exit (test_failed_h5_write;
 * stiffness.h5 under `bcsplan stiffness DIR`: test_failed_stiffness_h5_write).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <fcntl.h>
#include <json-c/json.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"

extern char **environ;

#include "test_run_util.h"

static void test_bad_inputs_no_folder(void **state) {
  (void)state;
  char dir[4200], bad_json[4200], bad_key[4200];
  snprintf(dir, sizeof dir, "%s/run_should_not_exist", TMP);
  snprintf(bad_json, sizeof bad_json, "%s/bad.json", TMP);
  snprintf(bad_key, sizeof bad_key, "%s/badkey.json", TMP);
  bcs_err e;
  assert_int_equal(bcs_write_text(bad_json, "{\n  \"cbvp\": 12,,\n}\n", &e), BCS_OK);
  assert_int_equal(bcs_write_text(bad_key, "{\"cbvp\": 12, \"colour\": 1}", &e), BCS_OK);
  struct {
    const char *args[12];
    const char *want;
  } B[] = {
      {{"plan", "--cbvp", "45", "--out", dir}, "--cbvp"},
      {{"plan", "--cbvp", "abc", "--out", dir}, "--cbvp"},
      {{"plan", "--cbvp", "--out", dir}, "--cbvp"},
      {{"mesh", "--fibroglandular", "120", "--out", dir}, "--fibroglandular"},
      {{"plan", "--density", "A", "--fibroglandular", "20", "--out", dir}, "--density"},
      {{"plan", "--location", "UOQ", "--clock", "10:30", "--out", dir}, "--clock"},
      {{"plan", "--breast-volume", "5000", "--out", dir}, "--breast-volume"},
      {{"plan", "--axes", "1:2:3", "--out", dir}, "--axes"},
      {{"plan", "--until", "0", "--out", dir}, "--until"},
      {{"plan", "--wibble", "--out", dir}, "--wibble"},
      {{"mesh", bad_json, "--out", dir}, "bad.json:2:"},
      {{"mesh", bad_key, "--out", dir}, "colour"},
      {{"plan", "--cbvp", "5"}, "--out"},
      {{"solve", dir}, dir},
      {{"report", dir}, dir},
      {{"solve"}, "run folder"},
      {{"frobnicate"}, "frobnicate"},
      {{NULL}, "no command"},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    int st = run(B[i].args);
    const char *a0 = B[i].args[0] ? B[i].args[0] : "";
    if (st == 0 || st == -1) fail_msg("case %zu (%s): exit status %d", i, a0, st);
    /* input errors are status 2; solve/report on a missing folder are run-folder errors */
    int want_status = (!strcmp(a0, "solve") || !strcmp(a0, "report")) && B[i].args[1]
                          ? BCS_ESTATE : BCS_EINPUT;
    if (st != want_status) fail_msg("case %zu (%s): status %d, expected %d; stderr: %s", i, a0,
                                    st, want_status, ERR);
    if (strncmp(ERR, "bcsplan: error: ", 16) != 0)
      fail_msg("case %zu: stderr does not start with 'bcsplan: error: ': %s", i, ERR);
    if (!strstr(ERR, B[i].want)) fail_msg("case %zu: stderr '%s' does not name '%s'", i, ERR,
                                          B[i].want);
    if (bcs_exists(dir)) fail_msg("case %zu (%s): run folder %s was created", i, a0, dir);
  }
}

static void test_help_version(void **state) {
  (void)state;
  const char *h[] = {"--help", NULL};
  assert_int_equal(run(h), 0);
  assert_non_null(strstr(OUT, "usage:"));
  assert_non_null(strstr(OUT, "bcsplan plan"));
  const char *h2[] = {"plan", "--help", NULL};
  assert_int_equal(run(h2), 0);
  assert_non_null(strstr(OUT, "usage:"));
  const char *v[] = {"--version", NULL};
  assert_int_equal(run(v), 0);
  assert_non_null(strstr(OUT, "bcsplan " BCS_VERSION));
}

/* `bcsplan mesh` on the reference patient at coarse fidelity (a few seconds). */
static void test_mesh_command(void **state) {
  (void)state;
  char dir[4200], cache[4200], pj[4300], msh[4300], stale[4300];
  snprintf(dir, sizeof dir, "%s/run_mesh", TMP);
  snprintf(cache, sizeof cache, "%s/cache", TMP);
  setenv("BCS_CACHE_DIR", cache, 1);
  snprintf(pj, sizeof pj, "%s/patient.json", dir);
  snprintf(msh, sizeof msh, "%s/mesh.msh", dir);
  snprintf(stale, sizeof stale, "%s/report.html", dir);
  remove(pj);
  const char *a[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  int st = run(a);
  if (st != 0) fail_msg("bcsplan mesh failed (%d): %s", st, ERR);
  bcs_patient p, ref;
  bcs_err e;
  if (bcs_patient_read_json(&p, pj, &e)) fail_msg("%s", e.msg);
  bcs_patient_reference(&ref);
  assert_true(p.centre_mm[0] == ref.centre_mm[0] && p.centre_mm[1] == ref.centre_mm[1] &&
              p.centre_mm[2] == ref.centre_mm[2]);
  assert_true(p.semi_axes_mm[0] == ref.semi_axes_mm[0] && p.cbvp_pct == ref.cbvp_pct);
  assert_string_equal(p.fidelity, "coarse");
  assert_true(bcs_exists(msh));
  assert_non_null(strstr(OUT, "bcsplan: patient:"));
  assert_non_null(strstr(OUT, "bcsplan: mesh:"));
  /* same patient again: stage outputs are kept */
  assert_int_equal(bcs_write_text(stale, "old", &e), BCS_OK);
  assert_int_equal(run(a), 0);
  assert_true(bcs_exists(stale));
  /* a different patient: the old report is stale and removed, the mesh is rebuilt */
  const char *b[] = {"mesh", "--fidelity", "coarse", "--cbvp", "5", "--out", dir, NULL};
  st = run(b);
  if (st != 0) fail_msg("bcsplan mesh --cbvp 5 failed (%d): %s", st, ERR);
  assert_false(bcs_exists(stale));
  assert_true(bcs_exists(msh));
  if (bcs_patient_read_json(&p, pj, &e)) fail_msg("%s", e.msg);
  assert_true(p.cbvp_pct == 5);
  /* an input error on an existing folder leaves it untouched */
  const char *c[] = {"mesh", "--cbvp", "77", "--out", dir, NULL};
  assert_int_equal(run(c), BCS_EINPUT);
  if (bcs_patient_read_json(&p, pj, &e)) fail_msg("%s", e.msg);
  assert_true(p.cbvp_pct == 5);
}

/* run() under a file-size limit of `limit` bytes, SIGXFSZ ignored (writes past it fail with
 * EFBIG instead of killing the process); the limit and the signal are restored afterwards. */
static int run_fsize_limited(const char *const *args, rlim_t limit) {
  struct rlimit old, lim;
  assert_int_equal(getrlimit(RLIMIT_FSIZE, &old), 0);
  lim = old;
  lim.rlim_cur = limit;
  void (*prev)(int) = signal(SIGXFSZ, SIG_IGN);
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &lim), 0);
  int st = run(args);
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
  signal(SIGXFSZ, prev);
  return st;
}

/* A mesh stage that fails leaves no half-written run folder: what plan/mesh created in this
 * invocation is removed again, anything that was there before stays.  The failure is forced
 * by a directory in the way of gmsh's temporary mesh file (DIR/mesh.tmp.msh); a fresh,
 * nested folder whose first write fails (a 4 kB file-size limit: params.json is ~8.5 kB) must
 * disappear with the folders mkdir -p made. */
static void test_failed_run_cleanup(void **state) {
  (void)state;
  char dir[4200], f[4300];
  bcs_err e;
  snprintf(dir, sizeof dir, "%s/run_fail", TMP);
  const char *gone[] = {"patient.json", "mesh.msh", "mesh.h5", "mesh.xdmf", "mesh.json",
                        "params.json.tmp", "patient.json.tmp", "mesh.h5.tmp"};
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    remove(bcs_path(f, sizeof f, dir, gone[i]));
  snprintf(f, sizeof f, "%s/mesh.tmp.msh", dir);
  assert_int_equal(bcs_mkdirs(f, &e), BCS_OK);
  snprintf(f, sizeof f, "%s/mesh.tmp.msh/inner.txt", dir);
  assert_int_equal(bcs_write_text(f, "in the way\n", &e), BCS_OK);
  assert_int_equal(bcs_write_text(bcs_path(f, sizeof f, dir, "user.txt"), "mine\n", &e), BCS_OK);
  assert_int_equal(bcs_write_text(bcs_path(f, sizeof f, dir, "params.json"), "{}\n", &e), BCS_OK);
  setenv("BCS_CACHE_DIR", "off", 1);
  const char *a[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  int st = run(a);
  if (st == 0 || st == -1 || st == BCS_EINPUT)
    fail_msg("mesh with %s/mesh.tmp.msh in the way: status %d; stderr: %s", dir, st, ERR);
  assert_non_null(strstr(ERR, "mesh stage"));
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    if (bcs_exists(bcs_path(f, sizeof f, dir, gone[i])))
      fail_msg("failed mesh stage left %s in the existing folder %s", gone[i], dir);
  /* the user's files and the file that existed before (params.json, now rewritten) stay */
  assert_true(bcs_exists(bcs_path(f, sizeof f, dir, "user.txt")));
  assert_true(bcs_exists(bcs_path(f, sizeof f, dir, "params.json")));
  snprintf(f, sizeof f, "%s/mesh.tmp.msh/inner.txt", dir);
  assert_true(bcs_exists(f));

  /* a fresh nested folder: everything this run made is removed, the folders included */
  char top[4200], fresh[4300];
  snprintf(top, sizeof top, "%s/fresh_parent", TMP);
  snprintf(fresh, sizeof fresh, "%s/run", top);
  remove(bcs_path(f, sizeof f, fresh, "params.json"));
  remove(bcs_path(f, sizeof f, fresh, "params.json.tmp"));
  rmdir(fresh);
  rmdir(top);
  assert_false(bcs_exists(top));
  const char *b[] = {"mesh", "--fidelity", "coarse", "--out", fresh, NULL};
  st = run_fsize_limited(b, (rlim_t)4096);
  if (st == 0 || st == -1) fail_msg("mesh under a 4 kB file-size limit: status %d", st);
  if (bcs_exists(fresh) || bcs_exists(top))
    fail_msg("failed run left the folder it created (%s); stderr: %s", top, ERR);
}

/* A failed HDF5 write (mesh.h5 under a file-size limit between the sizes of mesh.msh, written
 * before it, and mesh.h5): the driver reports the file and exits with the I/O error status
 * instead of HDF5 crashing at exit on the id a failed H5Fclose left behind; no mesh.h5 or
 * mesh.h5.tmp stays in the folder. */
static void test_failed_h5_write(void **state) {
  (void)state;
  char ok[4200], dir[4200], f[4300];
  bcs_err e;
  setenv("BCS_CACHE_DIR", "off", 1);
  snprintf(ok, sizeof ok, "%s/run_h5_ok", TMP);
  const char *a[] = {"mesh", "--fidelity", "coarse", "--out", ok, NULL};
  int st = run(a);
  if (st != 0) fail_msg("bcsplan mesh failed (%d): %s", st, ERR);
  struct stat sm, sh;
  assert_int_equal(stat(bcs_path(f, sizeof f, ok, "mesh.msh"), &sm), 0);
  assert_int_equal(stat(bcs_path(f, sizeof f, ok, "mesh.h5"), &sh), 0);
  if (sm.st_size + 8192 >= sh.st_size)
    fail_msg("mesh.msh (%lld B) is not smaller than mesh.h5 (%lld B): pick another limit",
             (long long)sm.st_size, (long long)sh.st_size);

  snprintf(dir, sizeof dir, "%s/run_h5_fail", TMP);
  const char *gone[] = {"mesh.h5", "mesh.h5.tmp"};
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    remove(bcs_path(f, sizeof f, dir, gone[i]));
  assert_int_equal(bcs_mkdirs(dir, &e), BCS_OK);
  assert_int_equal(bcs_write_text(bcs_path(f, sizeof f, dir, "user.txt"), "mine\n", &e), BCS_OK);
  const char *b[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  st = run_fsize_limited(b, (rlim_t)(sm.st_size + sh.st_size) / 2);
  if (st != BCS_EIO)
    fail_msg("mesh with mesh.h5 over the file-size limit: status %d (-1: killed by a signal), "
             "expected %d; stderr: %s", st, BCS_EIO, ERR);
  if (!strstr(ERR, "bcsplan: error: ") || !strstr(ERR, "mesh.h5"))
    fail_msg("the error does not name mesh.h5: %s", ERR);
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    if (bcs_exists(bcs_path(f, sizeof f, dir, gone[i])))
      fail_msg("failed HDF5 write left %s in %s", gone[i], dir);
  assert_true(bcs_exists(bcs_path(f, sizeof f, dir, "user.txt")));
}

/* A failed stiffness.h5 write: the mesh files are larger than stiffness.h5, so a good coarse
 * `bcsplan mesh` runs first without a limit, then `bcsplan stiffness DIR` re-runs the stage
 * alone under a file-size limit of half the measured stiffness.h5 size (SIGXFSZ ignored).  The
 * driver reports stiffness.h5 and exits with the I/O error status instead of HDF5 crashing at
 * exit; no stiffness.h5 or stiffness.h5.tmp stays in the folder. */
static void test_failed_stiffness_h5_write(void **state) {
  (void)state;
  char dir[4200], f[4300];
  setenv("BCS_CACHE_DIR", "off", 1);
  snprintf(dir, sizeof dir, "%s/run_stiff_h5_fail", TMP);
  const char *a[] = {"mesh", "--fidelity", "coarse", "--out", dir, NULL};
  int st = run(a);
  if (st != 0) fail_msg("bcsplan mesh failed (%d): %s", st, ERR);
  struct stat ss;
  assert_int_equal(stat(bcs_path(f, sizeof f, dir, "stiffness.h5"), &ss), 0);
  if (ss.st_size < 16384)
    fail_msg("stiffness.h5 (%lld B) too small for a limit inside it", (long long)ss.st_size);

  const char *gone[] = {"stiffness.h5", "stiffness.h5.tmp"};
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    remove(bcs_path(f, sizeof f, dir, gone[i]));
  const char *b[] = {"stiffness", dir, NULL};
  st = run_fsize_limited(b, (rlim_t)ss.st_size / 2);
  if (st != BCS_EIO)
    fail_msg("stiffness with stiffness.h5 over the file-size limit: status %d (-1: killed by a "
             "signal), expected %d; stderr: %s", st, BCS_EIO, ERR);
  if (!strstr(ERR, "bcsplan: error: ") || !strstr(ERR, "stiffness.h5"))
    fail_msg("the error does not name stiffness.h5: %s", ERR);
  for (size_t i = 0; i < sizeof gone / sizeof gone[0]; i++)
    if (bcs_exists(bcs_path(f, sizeof f, dir, gone[i])))
      fail_msg("failed HDF5 write left %s in %s", gone[i], dir);
  assert_true(bcs_exists(bcs_path(f, sizeof f, dir, "mesh.h5")));
}

/* Bad parameter inputs (command line, parameter files, patient file) and the size floors of
 * the other inputs: status 2, the parameter or option named, no run folder. */
static void test_bad_params_no_folder(void **state) {
  (void)state;
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/run_params_should_not_exist", TMP);
  char f[8][4200];
  static const char *text[8] = {
      "{\"extends\": \"harbin2023\", \"parameters\": {\"K_phi_rho\": {\"derived\": \"tau_omega * 2\"}}}",
      "{\"extends\": \"harbin2023\",\n \"parameters\": {\"d_c\": 0.1,,}}",
      "{\"extends\": \"harbin2023\", \"parameters\": {\"K_c_c\": 0}}",
      "{\"cbvp\": 5, \"set\": {\"t_rho\": \"fast\"}}",
      "{\"cbvp\": 5, \"set\": {\"p_rh\": 1}}",
      "{\"cbvp\": 5, \"params\": \"harbin2099\"}",
      "{\"cbvp\": 5, \"set\": {\"tau_kappa\": 0}}",
      "{\"extends\": \"harbin2023\", \"parameters\": {\"d_rho\": -1e-4}}"};
  static const char *names[8] = {"cycle_params.json", "bad_params.json", "zero_sat.json",
                                 "p_nonnum.json", "p_unknown.json", "p_set.json",
                                 "p_tau.json", "neg_rate.json"};
  bcs_err e;
  for (int i = 0; i < 8; i++) {
    snprintf(f[i], sizeof f[i], "%s/%s", TMP, names[i]);
    assert_int_equal(bcs_write_text(f[i], text[i], &e), BCS_OK);
  }
  struct {
    const char *args[12];
    const char *want[2];
  } B[] = {
      {{"mesh", "--set", "p_rh=1", "--out", dir}, {"p_rh", "did you mean p_rho"}},
      {{"mesh", "--set", "t_rho=abc", "--out", dir}, {"t_rho", "not a number"}},
      {{"mesh", "--set", "p_rho=-1", "--out", dir}, {"p_rho", ">= 0"}},
      {{"mesh", "--set", "K_rho_c=0", "--out", dir}, {"K_rho_c", "> 0"}},
      {{"mesh", "--set", "tau_lp=0", "--out", dir}, {"tau_lp", "> 0"}},
      {{"plan", "--set", "Delta=1", "--out", dir}, {"Delta", "not implemented"}},
      {{"plan", "--params", "harbin2099", "--out", dir}, {"--params", "harbin2023"}},
      {{"mesh", "--params", f[0], "--out", dir}, {"K_phi_rho", "cycle"}},
      {{"mesh", "--params", f[1], "--out", dir}, {"bad_params.json:2:", "malformed JSON"}},
      {{"mesh", "--params", f[2], "--out", dir}, {"K_c_c", "> 0"}},
      {{"mesh", "--params", f[7], "--out", dir}, {"d_rho", ">= 0"}},
      {{"mesh", f[3], "--out", dir}, {"t_rho", "not a number"}},
      {{"mesh", f[4], "--out", dir}, {"p_rh", "did you mean p_rho"}},
      {{"mesh", f[5], "--out", dir}, {"\"params\" (patient file)", "harbin2099"}},
      {{"mesh", f[6], "--out", dir}, {"tau_kappa", "> 0"}},
      /* a bad file value is reported even when the command line overrides another value */
      {{"mesh", f[6], "--set", "t_rho=3e-7", "--out", dir}, {"tau_kappa", NULL}},
      /* inputs the later stages could not take */
      {{"plan", "--cbvp", "1e-300", "--out", dir}, {"--cbvp", "0.1"}},
      {{"plan", "--max-dt", "1e-300", "--out", dir}, {"--max-dt", "0.01"}},
      {{"plan", "--until", "1e-300", "--out", dir}, {"--until", NULL}},
      {{"plan", "--cavity", "ellipsoid", "--axes", "1e-300:1:1", "--out", dir}, {"--axes", "10:1"}},
      {{"plan", "--cavity", "ellipsoid", "--axes", "10:10:1", "--cbvp", "0.2", "--breast-volume",
        "100", "--out", dir}, {"--cbvp", "semi-axis"}},
  };
  for (size_t i = 0; i < sizeof B / sizeof B[0]; i++) {
    int st = run(B[i].args);
    if (st != BCS_EINPUT) fail_msg("case %zu: status %d, expected %d; stderr: %s", i, st, BCS_EINPUT, ERR);
    if (strncmp(ERR, "bcsplan: error: ", 16) != 0)
      fail_msg("case %zu: stderr does not start with 'bcsplan: error: ': %s", i, ERR);
    for (int k = 0; k < 2; k++)
      if (B[i].want[k] && !strstr(ERR, B[i].want[k]))
        fail_msg("case %zu: stderr '%s' does not name '%s'", i, ERR, B[i].want[k]);
    if (bcs_exists(dir)) fail_msg("case %zu: run folder %s was created", i, dir);
  }
}

static void read_patient(const char *dir, bcs_patient *p) {
  char path[4300];
  bcs_err e;
  if (bcs_patient_read_json(p, bcs_path(path, sizeof path, dir, "patient.json"), &e))
    fail_msg("%s", e.msg);
}

static bcs_paramset PS;

static void read_params(const char *dir) {
  char path[4300];
  bcs_err e;
  if (bcs_paramset_read_json(bcs_path(path, sizeof path, dir, "params.json"), &PS, &e))
    fail_msg("%s", e.msg);
}

/* `bcsplan mesh` writes the resolved set; an override enters the input hash, not the mesh. */
static void test_params_mesh(void **state) {
  (void)state;
  char cache[4200], a[4200], b[4200], c[4200];
  snprintf(cache, sizeof cache, "%s/cache", TMP);
  setenv("BCS_CACHE_DIR", cache, 1);
  snprintf(a, sizeof a, "%s/run_params_default", TMP);
  snprintf(b, sizeof b, "%s/run_params_override", TMP);
  snprintf(c, sizeof c, "%s/run_params_cbm", TMP);
  /* default: harbin2023 */
  const char *aa[] = {"mesh", "--fidelity", "coarse", "--out", a, NULL};
  int st = run(aa);
  if (st != 0) fail_msg("bcsplan mesh failed (%d): %s", st, ERR);
  assert_non_null(strstr(OUT, "bcsplan: parameters: harbin2023"));
  read_params(a);
  assert_string_equal(PS.name, "harbin2023");
  assert_int_equal(PS.noverrides, 0);
  assert_int_equal(PS.nwarnings, 0);
  bcs_patient pa, pb, pc;
  read_patient(a, &pa);
  assert_string_equal(pa.params_name, "harbin2023");
  assert_true(pa.params_hash == PS.hash);
  unsigned long long ha = PS.hash;
  /* an override outside the calibration range: allowed, warned, recorded */
  const char *bb[] = {"mesh", "--fidelity", "coarse", "--set", "t_rho=6e-7", "--out", b, NULL};
  st = run(bb);
  if (st != 0) fail_msg("bcsplan mesh --set failed (%d): %s", st, ERR);
  assert_non_null(strstr(ERR, "bcsplan: warning: t_rho = 6e-07"));
  assert_non_null(strstr(OUT, "overrides: t_rho = 6e-07 (--set)"));
  assert_non_null(strstr(OUT, "cached,")); /* the mesh is shared between sets */
  read_params(b);
  assert_int_equal(PS.noverrides, 1);
  assert_string_equal(PS.ov[0].name, "t_rho");
  assert_string_equal(PS.ov[0].origin, "--set");
  assert_true(PS.ov[0].value == 6e-7);
  assert_int_equal(PS.nwarnings, 1);
  assert_non_null(strstr(PS.warnings[0], "calibration range"));
  assert_true(PS.hash != ha);
  read_patient(b, &pb);
  assert_true(pb.params_hash == PS.hash);
  assert_true(bcs_patient_input_hash(&pa) != bcs_patient_input_hash(&pb));
  assert_true(bcs_patient_geometry_hash(&pa) == bcs_patient_geometry_hash(&pb));
  /* the 2023 snapshot set: fixed moduli in patient.json and the stiffness map */
  const char *cc[] = {"mesh", "--fidelity", "coarse", "--params", "cbm2023-code", "--out", c, NULL};
  st = run(cc);
  if (st != 0) fail_msg("bcsplan mesh --params cbm2023-code failed (%d): %s", st, ERR);
  read_params(c);
  assert_string_equal(PS.name, "cbm2023-code");
  assert_int_equal(PS.rule.fixed, 1);
  read_patient(c, &pc);
  assert_true(pc.k0_MPa == 0.006375 && pc.k1_MPa == 0.31666667);
  char path[4300];
  json_object *o = json_object_from_file(bcs_path(path, sizeof path, c, "stiffness.json")), *r, *v;
  assert_non_null(o);
  assert_true(json_object_object_get_ex(o, "regions", &r) &&
              json_object_object_get_ex(r, "breast", &r) &&
              json_object_object_get_ex(r, "k0_MPa", &v));
  assert_true(json_object_get_double(v) == 0.006375);
  json_object_put(o);
  assert_true(bcs_patient_geometry_hash(&pa) == bcs_patient_geometry_hash(&pc));
}

int main(void) {
  BIN = getenv("BCSPLAN");
  if (!BIN) {
    fprintf(stderr, "BCSPLAN (path of the bcsplan binary) is not set\n");
    return 1;
  }
  const char *bin = getenv("BCS_BINARY_DIR");
  snprintf(TMP, sizeof TMP, "%s/test_cli_tmp", bin ? bin : ".");
  bcs_err e;
  if (bcs_mkdirs(TMP, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return 1;
  }
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_bad_inputs_no_folder),
      cmocka_unit_test(test_help_version),
      cmocka_unit_test(test_mesh_command),
      cmocka_unit_test(test_bad_params_no_folder),
      cmocka_unit_test(test_params_mesh),
      cmocka_unit_test(test_failed_run_cleanup),
      cmocka_unit_test(test_failed_h5_write),
      cmocka_unit_test(test_failed_stiffness_h5_write),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
