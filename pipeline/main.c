/* main.c - the `bcsplan` driver: parse and validate every input first (bcs_inputs_parse,
 * which also resolves the model parameter set), then chain the stages on the run folder:
 *   plan : mkdir DIR -> DIR/params.json, patient.json -> mesh -> stiffness map -> solve -> report
 *   mesh : mkdir DIR -> DIR/params.json, patient.json -> mesh -> stiffness map
 *   solve DIR / report DIR : one stage on an existing run folder.
 *   surrogate train|validate|propose ..., whatif MODEL.json ...: Gaussian-process surrogates
 *   trained on cohorts (surrogate/bcs_surrogate.h);
 *   cohort ...: a study of many run folders (cohorts/bcs_cohort.h), which runs the stages as
 *          child processes of this binary.
 * If plan/mesh fail before the mesh stage has finished, the files and folders they created
 * are removed again (run_undo); later stages leave a meshed folder that can be re-run.
 * This is the only place that ends the process; errors print "bcsplan: error: <msg>" on
 * stderr and the exit status is the bcs_status code (2 = input error, 6 = numerical failure,
 * 8 = run folder error, including a run folder in use by another bcsplan; 9 = stopped by
 * SIGINT/SIGTERM during the solve after saving the checkpoint: `bcsplan solve --resume DIR`).
 * Every command that writes into a run folder holds its lock (bcs_runlock.h) until it ends.
 */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#include "bcs_cohort.h"
#include "bcs_calibrate.h"
#include "bcs_surrogate.h"
#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "bcs_pipeline.h"
#include "bcs_report.h"
#include "bcs_runlock.h"
#include "bcs_radial.h"
#include "bcs_solver.h"
#include "bcs_surface.h"

/* Run-folder files written by the stages after patient.json; removed when patient.json is
 * replaced by a different patient so that no stale result survives a failed re-run. */
static const char *STAGE_FILES[] = {
    "mesh.msh", "mesh.h5", "mesh.xdmf", "mesh.json", "stiffness.h5", "stiffness.xdmf",
    "stiffness.json", "fields.h5", "fields.xdmf", "curves.csv",
    "solve.json", "checkpoint.h5", "report.json", "metrics.csv", "report.html"};

/* What plan/mesh add to the run folder up to the end of the mesh stage: the folders that
 * mkdir -p creates and the files of UNDO_FILES that were absent.  If writing the inputs or the
 * mesh stage fails, exactly those are removed again, so a failed run leaves no half-written
 * folder; a pre-existing folder keeps everything it held before (a file this run replaced,
 * e.g. patient.json, stays replaced). */
static const char *UNDO_FILES[] = {
    "params.json", "params.json.tmp", "patient.json", "patient.json.tmp", "mesh.tmp.msh",
    "mesh.msh",    "mesh.h5",         "mesh.h5.tmp",  "mesh.xdmf",        "mesh.xdmf.tmp",
    "mesh.json",   "mesh.json.tmp",   BCS_RUNLOCK_FILE};
#define N_UNDO_FILES (sizeof UNDO_FILES / sizeof UNDO_FILES[0])
#define MAX_UNDO_DIRS 64
typedef struct run_undo {
  size_t dir_len[MAX_UNDO_DIRS]; /* prefixes of the folder path that did not exist */
  int ndirs;
  int existed[N_UNDO_FILES];
} run_undo;

static void undo_begin(run_undo *u, const char *dir) {
  char buf[4096];
  size_t n = strlen(dir);
  memset(u, 0, sizeof *u);
  if (n == 0 || n >= sizeof buf) return;
  memcpy(buf, dir, n + 1);
  for (size_t i = 1; i <= n && u->ndirs < MAX_UNDO_DIRS; i++)
    if (buf[i] == '/' || buf[i] == '\0') {
      char c = buf[i];
      buf[i] = '\0';
      if (!bcs_exists(buf)) u->dir_len[u->ndirs++] = i;
      buf[i] = c;
    }
  for (size_t i = 0; i < N_UNDO_FILES; i++) {
    char f[4200];
    u->existed[i] = bcs_exists(bcs_path(f, sizeof f, dir, UNDO_FILES[i]));
  }
}

static void undo_run(const run_undo *u, const char *dir) {
  int removed = 0, rmdirs = 0;
  for (size_t i = 0; i < N_UNDO_FILES; i++) {
    char f[4200];
    bcs_path(f, sizeof f, dir, UNDO_FILES[i]);
    if (!u->existed[i] && bcs_exists(f) && remove(f) == 0) removed++;
  }
  for (int k = u->ndirs - 1; k >= 0; k--) { /* deepest first; rmdir keeps non-empty ones */
    char buf[4096];
    snprintf(buf, sizeof buf, "%.*s", (int)u->dir_len[k], dir);
    if (rmdir(buf) == 0) rmdirs++;
  }
  if (removed)
    fprintf(stderr, "bcsplan: removed the %d file(s) this run had written to %s%s\n", removed,
            dir, rmdirs ? " and the folder it had created" : "");
  else if (rmdirs)
    fprintf(stderr, "bcsplan: removed the folder %s this run had created\n", dir);
}

static int fail(const bcs_err *e, int rc) {
  fprintf(stderr, "bcsplan: error: %s\n", e->msg[0] ? e->msg : bcs_status_name(rc));
  return rc;
}

/* Write DIR/patient.json; if a different patient was there, drop the old stage outputs. */
static int write_patient(const bcs_patient *p, const char *dir, bcs_err *e) {
  char path[4200];
  bcs_path(path, sizeof path, dir, "patient.json");
  int changed = 0;
  if (bcs_exists(path)) {
    bcs_patient old;
    bcs_err ignore;
    bcs_err_clear(&ignore);
    changed = bcs_patient_read_json(&old, path, &ignore) != BCS_OK ||
              bcs_patient_input_hash(&old) != bcs_patient_input_hash(p);
  }
  BCS_TRY(bcs_patient_write_json(p, path, e));
  if (changed) {
    int removed = 0;
    for (size_t i = 0; i < sizeof STAGE_FILES / sizeof STAGE_FILES[0]; i++) {
      char f[4200];
      bcs_path(f, sizeof f, dir, STAGE_FILES[i]);
      if (bcs_exists(f) && remove(f) == 0) removed++;
    }
    if (removed)
      printf("bcsplan: %s held another patient: removed %d stale stage file(s)\n", dir, removed);
  }
  return BCS_OK;
}

/* DIR/params.json, a line on stdout, and each calibration-range warning on stderr. */
static int write_params(const bcs_paramset *ps, const char *dir, bcs_err *e) {
  char path[4200];
  BCS_TRY(bcs_paramset_write_json(ps, bcs_path(path, sizeof path, dir, "params.json"), e));
  char ov[1024] = "";
  size_t k = 0;
  for (int i = 0; i < ps->noverrides && k < sizeof ov - 200; i++)
    k += (size_t)snprintf(ov + k, sizeof ov - k, "%s%s = %.6g (%s)", i ? ", " : "",
                          ps->ov[i].name, ps->ov[i].value, ps->ov[i].origin);
  printf("bcsplan: parameters: %s%s%s (hash %016llx)%s%s -> %s/params.json\n", ps->name,
         strcmp(ps->name, ps->base) ? " extending " : "", strcmp(ps->name, ps->base) ? ps->base : "",
         ps->hash, k ? ", overrides: " : "", ov, dir);
  for (int i = 0; i < ps->nwarnings; i++) fprintf(stderr, "bcsplan: warning: %s\n", ps->warnings[i]);
  return BCS_OK;
}

static void print_patient(const bcs_patient *p, const char *dir) {
  int hh = (int)p->clock_h, mm = (int)(60.0 * (p->clock_h - hh) + 0.5);
  if (mm == 60) hh++, mm = 0;
  if (hh == 0) hh = 12;
  char rot[160] = "";
  if (p->cavity_rot_deg != 0.0)
    snprintf(rot, sizeof rot, " rotated %.4g deg about (%.4f, %.4f, %.4f)", p->cavity_rot_deg,
             p->cavity_rot_axis[0], p->cavity_rot_axis[1], p->cavity_rot_axis[2]);
  printf("bcsplan: patient: %s breast %.0f cm^3 (R %.3f mm), CBVP %.3g %%, cavity %s %.4g x "
         "%.4g x %.4g mm%s (%.1f cm^3) at %s (%d:%02d), centre (%.3f, %.3f, %.3f) mm, "
         "fibroglandular %.1f %% (BI-RADS %c), E %.1f kPa, fidelity %s%s -> %s/patient.json\n",
         p->side == BCS_SIDE_LEFT ? "left" : "right", p->breast_volume_mm3 / 1000.0,
         p->breast_radius_mm, p->cbvp_pct,
         p->cavity_shape == BCS_CAVITY_ELLIPSOID ? "ellipsoid" : "sphere", p->semi_axes_mm[0],
         p->semi_axes_mm[1], p->semi_axes_mm[2], rot, p->cavity_volume_mm3 / 1000.0, p->location,
         hh, mm, p->centre_mm[0], p->centre_mm[1], p->centre_mm[2], 100.0 * p->fibro_frac,
         p->birads, 1000.0 * p->E_MPa, p->fidelity, p->intact ? ", intact (no cavity)" : "",
         dir);
}

/* An imported breast's cavity location (clock, distance from the nipple axis, height above
 * the chest wall, depth) in its chest-wall frame (report/bcs_report.h bcs_chest_frame, the
 * frame the report uses), not in the file's coordinates; centre_mm stays in the file's. */
static void location_in_chest_frame(const bcs_mesh *m, bcs_patient *p) {
  if (p->intact || !(p->cavity_volume_mm3 > 0)) return;
  bcs_skin sk;
  bcs_err e2;
  bcs_err_clear(&e2);
  if (bcs_skin_extract(m, BCS_FACE_SKIN, &sk, &e2) != BCS_OK) return;
  double o[3], Q[9];
  int found = bcs_chest_frame(m, &sk, o, Q);
  bcs_skin_free(&sk);
  if (!found) return;
  double d[3], c[3];
  for (int r = 0; r < 3; r++) d[r] = p->centre_mm[r] - o[r];
  for (int r = 0; r < 3; r++) c[r] = Q[r] * d[0] + Q[3 + r] * d[1] + Q[6 + r] * d[2];
  double h = atan2(c[0], c[1]) * 6.0 / M_PI;
  p->clock_h = h < 0 ? h + 12.0 : h >= 12.0 ? h - 12.0 : h;
  p->distance_mm = hypot(c[0], c[1]);
  p->height_mm = c[2];
  p->depth_mm = p->breast_radius_mm - sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
}

/* --mesh FILE: read and validate the mesh and put its geometry into p (nothing written). */
static int import_mesh(const bcs_cli *cli, bcs_patient *p, bcs_mesh *m, bcs_err *e) {
  bcs_import_opts o;
  memset(&o, 0, sizeof o);
  o.scale = cli->imp.units_scale;
  snprintf(o.units, sizeof o.units, "%s", cli->imp.units);
  memcpy(o.region_tag, cli->imp.region_tag, sizeof o.region_tag);
  o.clamp_tag = cli->imp.clamp_tag;
  o.nplanes = cli->imp.nplanes;
  memcpy(o.plane, cli->imp.plane, sizeof o.plane);
  o.intact = p->intact;
  memcpy(o.nextra, cli->imp.region_nextra, sizeof o.nextra);
  memcpy(o.extra_tag, cli->imp.region_extra, sizeof o.extra_tag);
  o.fixed_tag = cli->imp.fixed_tag;
  snprintf(o.fixed_name, sizeof o.fixed_name, "%s", cli->imp.fixed_name);
  o.remesh = cli->imp.remesh;
  bcs_import_info ii;
  BCS_TRY(bcs_mesh_import(cli->imp.mesh_file, &o, m, &ii, e));
  int rc = bcs_mesh_patient_geometry(m, cli->imp.mesh_file, p, e);
  /* recorded absolute: the run folder's patient.json names the file wherever it is read */
  if (rc == BCS_OK) rc = bcs_path_absolute(cli->imp.mesh_file, p->mesh_file, sizeof p->mesh_file, e);
  size_t n = strlen(p->fidelity);
  int p2 = n > 3 && strcmp(p->fidelity + n - 3, "-p2") == 0;
  if (rc == BCS_OK && m->order == 1 && p2)
    rc = bcs_fail(e, BCS_EINPUT, "--fidelity %s asks for tet10 but %s holds tet4 elements: drop "
                  "-p2 (an imported mesh keeps its element order)", p->fidelity, cli->imp.mesh_file);
  if (rc == BCS_OK && m->order == 2 && !p2 && n + 3 < sizeof p->fidelity)
    memcpy(p->fidelity + n, "-p2", 4);
  bcs_mesh_info info;
  memset(&info, 0, sizeof info);
  if (rc == BCS_OK) rc = bcs_mesher_check(p, m, &info, e);
  if (rc) {
    bcs_mesh_free(m);
    return bcs_err_context(e, "--mesh %s", cli->imp.mesh_file);
  }
  location_in_chest_frame(m, p);
  printf("bcsplan: imported %s: %lld nodes, %lld %s; groups %s; units: breast %.1f mm across%s; "
         "Dirichlet faces: %s\n", cli->imp.mesh_file, (long long)m->nnodes, (long long)m->nelem,
         m->order == 2 ? "tet10" : "tet4", ii.groups, ii.extent_mm,
         cli->imp.units[0] ? " (converted with --units)" : "", ii.clamp_rule);
  return BCS_OK;
}

/* --surface FILE: close and mesh the breast surface (mesher/bcs_surface.h), put the geometry
 * into p as for an imported mesh (CBVP computed from the meshed volumes; an ellipsoidal
 * cavity keeps its centre, semi-axes and rotation); nothing written. */
static int import_surface(const bcs_cli *cli, const bcs_trisurf *input, bcs_patient *p,
                          bcs_mesh *m, bcs_err *e) {
  static bcs_surface_opts o;
  memset(&o, 0, sizeof o);
  const char *file = input ? cli->imp.mesh_file : cli->imp.surface_file;
  snprintf(o.file, sizeof o.file, "%s", file);
  o.input = input;
  if (input) snprintf(o.input_what, sizeof o.input_what, "--mesh %s (its skin)", file);
  snprintf(o.cavity_file, sizeof o.cavity_file, "%s", cli->imp.cavity_surface);
  o.have_chest = cli->imp.have_chest_point && cli->imp.have_chest_normal;
  memcpy(o.chest_point, cli->imp.chest_point, sizeof o.chest_point);
  memcpy(o.chest_normal, cli->imp.chest_normal, sizeof o.chest_normal);
  o.have_cavity = cli->imp.have_cavity_centre && cli->imp.have_cavity_axes;
  memcpy(o.cavity_centre, cli->imp.cavity_centre, sizeof o.cavity_centre);
  memcpy(o.cavity_semi_axes, cli->imp.cavity_axes, sizeof o.cavity_semi_axes);
  memcpy(o.rot_axis, cli->cavity_rot_axis, sizeof o.rot_axis);
  o.rot_deg = cli->cavity_rot_deg;
  o.scale = cli->imp.units_scale;
  snprintf(o.units, sizeof o.units, "%s", cli->imp.units);
  snprintf(o.fidelity, sizeof o.fidelity, "%s", p->fidelity);
  o.verbose = cli->verbose;
  o.remesh = cli->imp.remesh;
  p->intact = !o.have_cavity && !o.cavity_file[0];
  bcs_surface_info si;
  BCS_TRY(bcs_surface_mesh(&o, m, &si, e));
  int rc = bcs_mesh_patient_geometry(m, file, p, e);
  if (rc == BCS_OK) rc = bcs_path_absolute(file, p->mesh_file, sizeof p->mesh_file, e);
  if (rc == BCS_OK && o.have_cavity) {
    double sc = o.scale > 0 ? o.scale : 1.0, *s = p->semi_axes_mm;
    for (int k = 0; k < 3; k++) s[k] = o.cavity_semi_axes[k] * sc, p->centre_mm[k] = o.cavity_centre[k] * sc;
    int sphere = s[0] == s[1] && s[1] == s[2];
    p->cavity_shape = sphere ? BCS_CAVITY_SPHERE : BCS_CAVITY_ELLIPSOID;
    double smin = fmin(s[0], fmin(s[1], s[2]));
    for (int k = 0; k < 3; k++) p->axes_ratio[k] = s[k] / smin;
    /* the given ellipsoid's volume (patient.json keeps volume and semi-axes consistent) over
     * the meshed breast's */
    p->cavity_volume_mm3 = 4.0 / 3.0 * M_PI * s[0] * s[1] * s[2];
    p->cbvp_pct = 100.0 * p->cavity_volume_mm3 / p->breast_volume_mm3;
    if (!sphere && o.rot_deg != 0.0) {
      double l = sqrt(o.rot_axis[0] * o.rot_axis[0] + o.rot_axis[1] * o.rot_axis[1] + o.rot_axis[2] * o.rot_axis[2]);
      for (int k = 0; k < 3; k++) p->cavity_rot_axis[k] = o.rot_axis[k] / l;
      p->cavity_rot_deg = o.rot_deg;
    }
  }
  bcs_mesh_info info;
  memset(&info, 0, sizeof info);
  if (rc == BCS_OK) rc = bcs_mesher_check(p, m, &info, e);
  if (rc) {
    bcs_mesh_free(m);
    return bcs_err_context(e, "%s %s", input ? "--mesh" : "--surface", file);
  }
  location_in_chest_frame(m, p);
  char fit[64] = "";
  if (si.plane_fitted) snprintf(fit, sizeof fit, ", boundary within %.2f mm of it", si.fit_max_mm);
  printf("bcsplan: surface %s: %lld vertices, %lld triangles%s; chest-wall plane %s (%.2f, "
         "%.2f, %.2f) normal (%.4f, %.4f, %.4f)%s; %lld triangles cut behind it, %lld rim "
         "points moved onto it; enclosed %.1f cm^3 -> %lld nodes, %lld %s (h %.2f / %.2f / "
         "%.2f mm at cavity / skin / far, %.1f s); breast %.1f cm^3, cavity %.2f cm^3, CBVP "
         "%.3g %%\n", input ? o.input_what : file, si.nv_in, si.nt_in,
         si.closed_input ? " (closed)" : "", si.plane_fitted ? "fitted" : "given", si.plane[0],
         si.plane[1], si.plane[2], si.plane[3], si.plane[4], si.plane[5], fit, si.nclipped,
         si.nsnapped, si.breast_volume_surface_mm3 / 1000.0, (long long)m->nnodes,
         (long long)m->nelem, m->order == 2 ? "tet10" : "tet4", si.h_cavity_mm, si.h_skin_mm,
         si.h_far_mm, si.t_mesh_s, info.breast_volume_fe_mm3 / 1000.0,
         info.cavity_volume_fe_mm3 / 1000.0, p->intact ? 0.0 : p->cbvp_pct);
  if (!p->intact)
    printf("bcsplan: cavity %s: least tissue %.2f mm to the skin, %.2f mm to the chest wall\n",
           o.cavity_file[0] ? o.cavity_file : "ellipsoid", si.min_skin_mm, si.min_chest_mm);
  return BCS_OK;
}

/* --mesh FILE with --cavity-centre/--cavity-surface: the imported (intact) breast's skin is
 * taken as a surface, closed by the chest-wall plane and remeshed with the cavity embedded
 * (the imported chest wall is replaced by the slab of a --surface breast). */
static int import_mesh_cavity(const bcs_cli *cli, bcs_patient *p, bcs_mesh *m, bcs_err *e) {
  bcs_import_opts o;
  memset(&o, 0, sizeof o);
  o.scale = cli->imp.units_scale;
  snprintf(o.units, sizeof o.units, "%s", cli->imp.units);
  memcpy(o.region_tag, cli->imp.region_tag, sizeof o.region_tag);
  o.intact = 1;
  bcs_mesh in;
  int rc = bcs_mesh_import(cli->imp.mesh_file, &o, &in, NULL, e);
  if (rc && strstr(e->msg, "has a cavity region"))
    rc = bcs_fail(e, BCS_EINPUT, "--mesh %s already has a cavity region: a cavity given by "
                  "--cavity-centre / --cavity-surface is embedded into an intact breast mesh "
                  "(drop those options to use the mesh's own cavity)", cli->imp.mesh_file);
  if (rc) return rc;
  bcs_trisurf skin;
  memset(&skin, 0, sizeof skin);
  long long *map = malloc(sizeof *map * (size_t)(in.nnodes + 1));
  skin.x = malloc(sizeof *skin.x * 3 * (size_t)(in.nnodes + 1));
  skin.t = malloc(sizeof *skin.t * 3 * (size_t)(in.ntri + 1));
  if (!map || !skin.x || !skin.t) rc = bcs_fail(e, BCS_ENOMEM, "out of memory");
  for (int64_t i = 0; rc == BCS_OK && i < in.nnodes; i++) map[i] = -1;
  for (int64_t t = 0; rc == BCS_OK && t < in.ntri; t++) {
    if (in.tri_tag[t] != BCS_FACE_SKIN) continue;
    for (int a = 0; a < 3; a++) {
      int64_t v = in.tris[(size_t)t * in.tri_npe + a];
      if (map[v] < 0) {
        map[v] = skin.nv;
        memcpy(skin.x + 3 * skin.nv++, in.x + 3 * v, 3 * sizeof *skin.x);
      }
      skin.t[3 * skin.nt + a] = map[v];
    }
    skin.nt++;
  }
  free(map);
  bcs_mesh_free(&in);
  if (rc == BCS_OK) rc = import_surface(cli, &skin, p, m, e);
  bcs_trisurf_free(&skin);
  return rc;
}

static int run_mesh(const bcs_patient *p, const bcs_cli *cli, const bcs_mesh *imported,
                    bcs_err *e) {
  bcs_mesh_info info;
  memset(&info, 0, sizeof info);
  int rc = imported ? bcs_mesher_run_imported(p, imported, cli->dir, &info, e)
                    : bcs_mesher_run(p, cli->dir, cli->verbose, &info, e);
  if (rc) return bcs_err_context(e, "mesh stage");
  char line[1024];
  printf("bcsplan: mesh: %s\n", bcs_mesh_info_line(&info, line, sizeof line));
  if (cli->export_mphtxt[0]) { /* the run's mesh as the solver sees it (DIR/mesh.h5) */
    bcs_mesh m;
    char h5[4200];
    rc = bcs_mesh_read_h5(&m, bcs_path(h5, sizeof h5, cli->dir, "mesh.h5"), e);
    if (rc == BCS_OK) {
      rc = bcs_mesh_write_mphtxt(&m, cli->export_mphtxt, e);
      bcs_mesh_free(&m);
    }
    if (rc) return bcs_err_context(e, "--export-mphtxt %s", cli->export_mphtxt);
    printf("bcsplan: mesh exported as a COMSOL text mesh -> %s\n", cli->export_mphtxt);
  }
  return BCS_OK;
}

/* SIGINT/SIGTERM during the solve: the time loop checkpoints at its next boundary and ends
 * with BCS_ESTOPPED (bcs_solver_request_stop).  SA_RESETHAND: a second signal ends the
 * process at once (the last checkpoint written stays valid). */
static void on_stop_signal(int sig) { bcs_solver_request_stop(sig); }

static int run_solve(const bcs_cli *cli, bcs_err *e) {
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  if (cli->has_until) o.until_h = cli->until_h;
  if (cli->has_max_dt) o.max_dt_h = cli->max_dt_h;
  if (cli->has_time_order) o.time_order = cli->time_order;
  if (cli->has_fidelity) o.fidelity = cli->fidelity;
  o.resume = cli->resume;
  o.progress = isatty(2);
  o.verbose = cli->verbose;
  double t0 = bcs_wtime();
  struct sigaction sa, old_int, old_term;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  int rc = bcs_solver_run(cli->dir, &o, e);
  sigaction(SIGINT, &old_int, NULL);
  sigaction(SIGTERM, &old_term, NULL);
  if (rc) return bcs_err_context(e, "solve stage");
  printf("bcsplan: solve: done in %.1f s -> %s/fields.xdmf, curves.csv\n", bcs_wtime() - t0,
         cli->dir);
  return BCS_OK;
}

static int run_stiffness(const bcs_cli *cli, bcs_err *e) {
  int rc = bcs_stiffness_run(cli->dir, e);
  if (rc) return bcs_err_context(e, "stiffness stage");
  printf("bcsplan: stiffness: the parameter set's stiffness rule -> %s/stiffness.json, "
         "stiffness.xdmf\n", cli->dir);
  return BCS_OK;
}

static int run_report(const bcs_cli *cli, bcs_err *e) {
  bcs_report_summary s;
  memset(&s, 0, sizeof s);
  int rc = bcs_report_run_summary(cli->dir, &s, e);
  if (rc) return bcs_err_context(e, "report stage");
  printf("bcsplan: report: risk %s%s%s -> %s/report.html\n", s.risk,
         s.partial ? ", PARTIAL: " : "", s.partial ? s.reasons : "", cli->dir);
  return BCS_OK;
}

/* --fidelity radial: the radial reduced model writes curves.csv, solve.json, metrics.csv and
 * report.json itself (solver/bcs_radial.h); nothing of the mechanics is computed. */
static int run_radial(const bcs_cli *cli, double until_h, bcs_err *e) {
  double t0 = bcs_wtime();
  int rc = bcs_radial_run_folder(cli->dir, until_h, 1, e);
  if (rc) return bcs_err_context(e, "radial stage");
  printf("bcsplan: radial: done in %.1f s -> %s/curves.csv, metrics.csv, report.json (centre "
         "biology only: no mechanics, contraction or surface deformation)\n", bcs_wtime() - t0,
         cli->dir);
  return BCS_OK;
}

/* 1 if DIR/patient.json asks for the radial fidelity level. */
static int radial_folder(const char *dir) {
  char path[4200];
  bcs_patient p;
  bcs_err ignore;
  if (bcs_patient_read_json(&p, bcs_path(path, sizeof path, dir, "patient.json"), &ignore)) return 0;
  return strcmp(p.fidelity, "radial") == 0;
}

/* 1 if DIR/solve.json says the solver stopped with status partial (its last good state). */
static int solve_partial(const char *dir) {
  char path[4200], *text = NULL;
  size_t n = 0;
  bcs_err ignore;
  if (bcs_read_text(bcs_path(path, sizeof path, dir, "solve.json"), &text, &n, &ignore)) return 0;
  int partial = strstr(text, "\"status\": \"partial\"") != NULL;
  free(text);
  return partial;
}

/* solve/report need a run folder made by plan or mesh. */
static int check_run_folder(const char *dir, bcs_err *e) {
  char path[4200];
  bcs_path(path, sizeof path, dir, "patient.json");
  if (!bcs_exists(dir))
    return bcs_fail(e, BCS_ESTATE, "run folder '%s' does not exist: create it with `bcsplan "
                    "plan ... --out %s` or `bcsplan mesh ... --out %s`", dir, dir, dir);
  bcs_patient p;
  return bcs_patient_read_json(&p, path, e);
}

/* The command line as one string (quoted by a refused second process), at most n - 1 chars. */
static void command_line(int argc, char **argv, char *out, size_t n) {
  size_t k = 0;
  out[0] = '\0';
  for (int i = 0; i < argc && k + 1 < n; i++)
    k += (size_t)snprintf(out + k, n - k, "%s%s", i ? " " : "", i ? argv[i] : "bcsplan");
}

int main(int argc, char **argv) {
  static bcs_cli cli; /* holds the resolved parameter set (~70 kB) */
  bcs_runlock lock = {-1};
  char cmdline[400];
  command_line(argc, argv, cmdline, sizeof cmdline);
  bcs_patient p;
  bcs_mesh imported;
  memset(&imported, 0, sizeof imported);
  bcs_err e;
  bcs_err_clear(&e);
  if (argc >= 2 && !strcmp(argv[1], "cohort")) { /* cohorts/bcs_cohort.h */
    int crc = bcs_cohort_main(argc, argv, &e);
    return crc ? fail(&e, crc) : 0;
  }
  if (argc >= 2 && !strcmp(argv[1], "surrogate")) { /* surrogate/bcs_surrogate.h */
    int src = bcs_surrogate_main(argc, argv, &e);
    return src ? fail(&e, src) : 0;
  }
  if (argc >= 2 && !strcmp(argv[1], "calibrate")) {
    int krc = bcs_calibrate_main(argc, argv, &e);
    return krc ? fail(&e, krc) : 0;
  }
  if (argc >= 2 && !strcmp(argv[1], "band")) {
    int brc = bcs_band_main(argc, argv, &e);
    return brc ? fail(&e, brc) : 0;
  }
  if (argc >= 2 && !strcmp(argv[1], "whatif")) {
    int wrc = bcs_whatif_main(argc, argv, &e);
    return wrc ? fail(&e, wrc) : 0;
  }
  int rc = bcs_inputs_parse(argc, argv, &cli, &p, &e);
  if (rc) return fail(&e, rc);
  switch (cli.command) {
    case BCS_CMD_HELP:
      fputs(bcs_usage(), stdout);
      return 0;
    case BCS_CMD_VERSION:
      printf("bcsplan %s\n", BCS_VERSION);
      return 0;
    case BCS_CMD_PLAN:
    case BCS_CMD_MESH:
      if (!strcmp(p.fidelity, "radial") && (cli.imp.mesh_file[0] || cli.imp.surface_file[0])) {
        bcs_fail(&e, BCS_EINPUT, "fidelity radial with %s: the radial reduced model builds its "
                 "own sphere from the CBVP and the breast volume and takes no imported geometry "
                 "(use a 3-D level, e.g. --fidelity quick-p2)", cli.imp.mesh_file[0] ? "--mesh" : "--surface");
        return fail(&e, BCS_EINPUT);
      }
      if (cli.imp.mesh_file[0] && !cli.imp.have_cavity_centre && !cli.imp.cavity_surface[0])
        rc = import_mesh(&cli, &p, &imported, &e);
      else if (cli.imp.mesh_file[0])
        rc = import_mesh_cavity(&cli, &p, &imported, &e);
      else if (cli.imp.surface_file[0])
        rc = import_surface(&cli, NULL, &p, &imported, &e);
      if (rc) { /* a geometry named by the patient file: say where it was named */
        unsigned fb = cli.imp.from_file & (BCS_IMP_MESH | BCS_IMP_SURFACE | BCS_IMP_CAVITY_SURFACE);
        if (fb)
          bcs_err_context(&e, "%s (%s)", (fb & BCS_IMP_MESH) ? "\"mesh\"" : (fb & BCS_IMP_SURFACE) ?
                          "\"surface\"" : "\"cavity_surface\"", cli.imp.where);
        return fail(&e, rc);
      }
      /* every input is valid here: only now is anything written */
      run_undo undo;
      undo_begin(&undo, cli.dir);
      if ((rc = bcs_mkdirs(cli.dir, &e)) == BCS_OK &&
          (rc = bcs_runlock_acquire(&lock, cli.dir, cmdline, &e)) == BCS_OK &&
          (rc = write_params(&cli.params, cli.dir, &e)) == BCS_OK &&
          (rc = write_patient(&p, cli.dir, &e)) == BCS_OK) {
        print_patient(&p, cli.dir);
        fflush(stdout);
        if (!strcmp(p.fidelity, "radial")) { /* the reduced model: no mesh, no mechanics */
          bcs_mesh_free(&imported);
          if (cli.command == BCS_CMD_MESH) return 0;
          rc = run_radial(&cli, 0.0, &e);
          return rc ? fail(&e, rc) : 0;
        }
        rc = run_mesh(&p, &cli, cli.imp.mesh_file[0] || cli.imp.surface_file[0] ? &imported : NULL, &e);
      }
      bcs_mesh_free(&imported);
      if (rc) {
        fflush(stdout);
        undo_run(&undo, cli.dir);
        return fail(&e, rc);
      }
      if ((rc = run_stiffness(&cli, &e))) return fail(&e, rc);
      if (cli.command == BCS_CMD_MESH) return 0;
      cli.has_until = cli.has_max_dt = cli.has_fidelity = cli.has_time_order = 0; /* patient.json holds them */
      fflush(stdout);
      if ((rc = run_solve(&cli, &e))) {
        /* a numerical failure keeps the last good state (solve.json "partial"): report it,
         * marked partial, and still end with the solver's status */
        if (rc != BCS_ENUM || !solve_partial(cli.dir)) return fail(&e, rc);
        fail(&e, rc);
        fflush(stderr);
        bcs_err e2;
        bcs_err_clear(&e2);
        int rr = run_report(&cli, &e2);
        if (rr) fail(&e2, rr);
        return rc;
      }
      fflush(stdout);
      if ((rc = run_report(&cli, &e))) return fail(&e, rc);
      return 0;
    case BCS_CMD_SOLVE:
      if ((rc = check_run_folder(cli.dir, &e))) return fail(&e, rc);
      if ((rc = bcs_runlock_acquire(&lock, cli.dir, cmdline, &e))) return fail(&e, rc);
      if (radial_folder(cli.dir)) {
        rc = run_radial(&cli, cli.has_until ? cli.until_h : 0.0, &e);
        return rc ? fail(&e, rc) : 0;
      }
      if ((rc = run_solve(&cli, &e))) return fail(&e, rc);
      return 0;
    case BCS_CMD_STIFFNESS:
      if ((rc = check_run_folder(cli.dir, &e))) return fail(&e, rc);
      if ((rc = bcs_runlock_acquire(&lock, cli.dir, cmdline, &e))) return fail(&e, rc);
      if ((rc = run_stiffness(&cli, &e))) return fail(&e, rc);
      return 0;
    case BCS_CMD_REPORT:
      if ((rc = check_run_folder(cli.dir, &e))) return fail(&e, rc);
      if ((rc = bcs_runlock_acquire(&lock, cli.dir, cmdline, &e))) return fail(&e, rc);
      if (radial_folder(cli.dir)) { /* its report comes with the run (cheap): run it again */
        rc = run_radial(&cli, 0.0, &e);
        return rc ? fail(&e, rc) : 0;
      }
      if ((rc = run_report(&cli, &e))) return fail(&e, rc);
      return 0;
    default:
      bcs_fail(&e, BCS_EINPUT, "no command (see bcsplan --help)");
      return fail(&e, BCS_EINPUT);
  }
}
