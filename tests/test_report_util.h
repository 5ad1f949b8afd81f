/* test_report_util.h - synthetic run folders for the report tests: a hemisphere tet mesh
 * (box mesh mapped onto a half ball), patient.json, mesh.h5, fields.h5, curves.csv and
 * solve.json written in the documented layouts (common/bcs_mesh.h, solver/bcs_solver.h). */
#ifndef TEST_REPORT_UTIL_H
#define TEST_REPORT_UTIL_H

#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "bcs_fs.h"
#include "bcs_mesh.h"
#include "bcs_patient.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define SYN_FN static __attribute__((unused))
#define SYN_R 85.824
#define SYN_WEEK 168.0

/* Hemisphere of radius R on z = 0: the half cube [-1,1]^2 x [0,1] split into n x n x n/2
 * cubes, each point p mapped to R p |p|_inf / |p|_2 (the cube surface goes onto the sphere,
 * the base stays on z = 0).  Skin = the mapped faces x = +-1, y = +-1, z = 1; clamp = base.
 * Elements with centroid inside the sphere (c, rc) get region 2 (cavity) when rc > 0. */
SYN_FN int syn_hemisphere(bcs_mesh *m, double R, int n, int order, const double c[3], double rc) {
  bcs_err e;
  double lo[3] = {-1, -1, 0}, hi[3] = {1, 1, 1};
  int nc[3] = {n, n, n / 2};
  if (bcs_mesh_box(m, lo, hi, nc, order, &e)) {
    fprintf(stderr, "bcs_mesh_box: %s\n", e.msg);
    return -1;
  }
  for (int64_t i = 0; i < m->nnodes; i++) {
    double *p = m->x + 3 * i;
    double inf = fmax(fabs(p[0]), fmax(fabs(p[1]), fabs(p[2]))), l2 = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    double s = l2 > 0 ? R * inf / l2 : R;
    for (int d = 0; d < 3; d++) p[d] *= s;
  }
  if (rc > 0)
    for (int64_t k = 0; k < m->nelem; k++) {
      double g[3] = {0, 0, 0};
      for (int j = 0; j < 4; j++)
        for (int d = 0; d < 3; d++) g[d] += 0.25 * m->x[3 * m->cells[(size_t)m->npe * k + j] + d];
      double r2 = 0;
      for (int d = 0; d < 3; d++) r2 += (g[d] - c[d]) * (g[d] - c[d]);
      if (r2 < rc * rc) m->region[k] = BCS_REGION_CAVITY;
    }
  return 0;
}

SYN_FN int syn_h5_write(hid_t loc, const char *name, int rank, hsize_t d0, hsize_t d1, const double *v) {
  hsize_t dims[2] = {d0, d1};
  hid_t sp = H5Screate_simple(rank, dims, NULL);
  hid_t ds = H5Dcreate2(loc, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  herr_t st = H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
  H5Dclose(ds);
  H5Sclose(sp);
  return st < 0 ? -1 : 0;
}

/* fields.h5 with the intact field ui (NULL: no /intact) and nt steps: u[k] (3N), Jp[k] (E) */
SYN_FN int syn_write_fields(const char *path, const bcs_mesh *m, const double *ui, int nt, const double *times,
                            double *const *u, double *const *jp) {
  hid_t f = H5Fcreate(path, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (f < 0) return -1;
  hsize_t N = (hsize_t)m->nnodes, E = (hsize_t)m->nelem;
  syn_h5_write(f, "times", 1, (hsize_t)nt, 1, times);
  if (ui) {
    hid_t g = H5Gcreate2(f, "intact", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    syn_h5_write(g, "u", 2, N, 3, ui);
    H5Gclose(g);
  }
  double *nod = calloc(N, sizeof(double)), *el = calloc(3 * E, sizeof(double));
  for (int k = 0; k < nt; k++) {
    char name[32];
    snprintf(name, sizeof name, "step_%06d", k);
    hid_t g = H5Gcreate2(f, name, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    hid_t sp = H5Screate(H5S_SCALAR);
    hid_t a = H5Acreate2(g, "time_h", H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, H5T_NATIVE_DOUBLE, &times[k]);
    H5Aclose(a);
    H5Sclose(sp);
    syn_h5_write(g, "u", 2, N, 3, u[k]);
    for (hsize_t i = 0; i < N; i++) nod[i] = 55051.26;
    syn_h5_write(g, "rho", 1, N, 1, nod);
    syn_h5_write(g, "c", 1, N, 1, nod);
    for (hsize_t i = 0; i < E; i++) el[i] = 1.0;
    syn_h5_write(g, "phi", 1, E, 1, el);
    syn_h5_write(g, "kappa", 1, E, 1, el);
    syn_h5_write(g, "Je", 1, E, 1, el);
    syn_h5_write(g, "Jp", 1, E, 1, jp[k]);
    for (hsize_t i = 0; i < 3 * E; i++) el[i] = i % 3 == 0;
    syn_h5_write(g, "a0", 2, E, 3, el);
    H5Gclose(g);
  }
  free(nod);
  free(el);
  return H5Fclose(f) < 0 ? -1 : 0;
}

SYN_FN int syn_write_text(const char *dir, const char *name, const char *text) {
  char path[4096];
  if (snprintf(path, sizeof path, "%s/%s", dir, name) >= (int)sizeof path) return -1;
  FILE *f = fopen(path, "w");
  if (!f) return -1;
  fputs(text, f);
  return fclose(f);
}

/* patient.json of the reference patient (right breast, UOQ, CBVP 8.7 %) through the shared
 * writer (so that the driver's validating reader accepts it); R overrides the radius only
 * when it differs from the reference one (then the file carries no input hash). */
SYN_FN int syn_write_patient(const char *dir, double R) {
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "coarse");
  if (fabs(R - p.breast_radius_mm) > 1e-12) return -1;
  char path[4096];
  if (snprintf(path, sizeof path, "%s/patient.json", dir) >= (int)sizeof path) return -1;
  bcs_err e;
  if (bcs_patient_write_json(&p, path, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return -1;
  }
  return 0;
}

/* the synthetic history: V/V0 dips to 0.2 at 2.3 weeks and recovers to 0.35 */
SYN_FN double syn_vf(double t) { return 1 - 0.8 * (1 - exp(-t / 120.0)) + 0.15 * (1 - exp(-t / 900.0)) * (t / (t + 300)); }
SYN_FN double syn_rho(double t) { return 55051.26 * 6 * t / (t + 400.0); }
SYN_FN double syn_phi(double t) { return 0.01 + 2.0 * t / (t + 1500.0); }

/* curves.csv rows at t = 1, 2, 4, ... h (doubling, capped at 24 h steps) up to until_h; like
 * the solver, a step never crosses a calibration target time (168, 384, 672 h): each of them
 * that is reached has its own row */
SYN_FN int syn_write_curves(const char *dir, double until_h, int truncate_last) {
  char path[4096];
  snprintf(path, sizeof path, "%s/curves.csv", dir);
  FILE *f = fopen(path, "w");
  if (!f) return -1;
  fprintf(f, "time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,c_centre,phi_centre,"
             "jp_cavity_mean,newton_iterations,stagger_iterations,extra_column\n");
  double t = 0, dt = 1;
  while (t < until_h - 1e-9) {
    double tn = fmin(t + dt, until_h);
    static const double targets[3] = {168, 384, 672};
    for (int k = 0; k < 3; k++)
      if (t < targets[k] - 1e-9 && tn > targets[k] + 1e-9) tn = targets[k];
    fprintf(f, "%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%d,%d,%d\n", tn, tn - t, syn_vf(tn), 0.995,
            syn_rho(tn), 1e-4 * exp(-tn / 100), syn_phi(tn), 1 - 0.5 * tn / 2688, 3, 2, 7);
    t = tn;
    dt = fmin(2 * dt, 24);
  }
  if (truncate_last) fprintf(f, "%.10g,1,0.5", t + 1); /* interrupted write: no newline, short */
  return fclose(f);
}

/* DIR/params.json in the layout of solver/bcs_paramset.h: set name, base, hash, nov overrides
 * (ov_name[i] = ov_value[i], origin ov_origin[i]; t_rho has the unit MPa mm^3/cell) and nw
 * warnings; a few parameters (with each override's final value). */
SYN_FN int syn_write_params(const char *dir, const char *name, const char *base, int nov, const char *const *ov_name,
                            const double *ov_value, const char *const *ov_origin, int nw, const char *const *warn) {
  char path[4096];
  if (snprintf(path, sizeof path, "%s/params.json", dir) >= (int)sizeof path) return -1;
  FILE *f = fopen(path, "w");
  if (!f) return -1;
  fprintf(f, "{\n  \"name\": \"%s\",\n  \"base\": \"%s\",\n  \"hash\": \"0123456789abcdef\",\n  \"overrides\": [", name,
          base);
  for (int i = 0; i < nov; i++)
    fprintf(f, "%s{\"name\": \"%s\", \"value\": %.17g, \"origin\": \"%s\"}", i ? ", " : "", ov_name[i], ov_value[i],
            ov_origin[i]);
  fprintf(f, "],\n  \"warnings\": [");
  for (int i = 0; i < nw; i++) fprintf(f, "%s\"%s\"", i ? ", " : "", warn[i]);
  double t_rho = 2.33548e-7, tau_lp = 0.05;
  const char *t_rho_o = base, *tau_lp_o = base;
  for (int i = 0; i < nov; i++) {
    if (strcmp(ov_name[i], "t_rho") == 0) t_rho = ov_value[i], t_rho_o = ov_origin[i];
    if (strcmp(ov_name[i], "tau_lp") == 0) tau_lp = ov_value[i], tau_lp_o = ov_origin[i];
  }
  fprintf(f, "],\n  \"parameters\": {\n"
             "    \"t_rho\": {\"value\": %.17g, \"unit\": \"MPa mm^3/cell\", \"origin\": \"%s\", \"source\": \"MODEL.md 5a\"},\n"
             "    \"tau_lp\": {\"value\": %.17g, \"unit\": \"1\", \"origin\": \"%s\", \"source\": \"MODEL.md 5a\"},\n"
             "    \"d_rho\": {\"value\": 8.10608e-4, \"unit\": \"1/h\", \"origin\": \"derived\", \"source\": \"MODEL.md 5a\", "
             "\"formula\": \"0.9 p_rho\"}\n  }\n}\n",
          t_rho, t_rho_o, tau_lp, tau_lp_o);
  return fclose(f);
}

SYN_FN int syn_write_solve(const char *dir, const char *status, double t_reached, double until) {
  char t[1024];
  snprintf(t, sizeof t,
           "{\"status\": \"%s\", \"t_reached_h\": %g, \"until_h\": %g, \"steps\": 130, \"rejected_steps\": 2, "
           "\"newton_iterations\": 400, \"wall_s\": 12.5, \"fidelity\": \"coarse\", \"nnodes\": 1, \"nelem\": 1, "
           "\"an_extra_key\": [1, 2]}\n",
           status, t_reached, until);
  return syn_write_text(dir, "solve.json", t);
}

/* Synthetic deformation: intact = uniform contraction by 0.2 % (the pre-stress); at time t,
 * on top of it, a radial Gaussian dent of depth a(t) = 4 mm * (1 - exp(-t/300)) centred on
 * the skin point above the cavity (sigma 18 mm), decaying with depth. */
SYN_FN void syn_u(const bcs_mesh *m, double t, double *ui, double *u) {
  const double c[3] = {-17.5, 22.5, 35.5};
  double l = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), s[3];
  for (int d = 0; d < 3; d++) s[d] = c[d] / l * SYN_R;
  double a = 4.0 * (1 - exp(-t / 300.0)), sig = 18.0;
  for (int64_t i = 0; i < m->nnodes; i++) {
    const double *X = m->x + 3 * i;
    double r = sqrt(X[0] * X[0] + X[1] * X[1] + X[2] * X[2]), d2 = 0;
    for (int d = 0; d < 3; d++) d2 += (X[d] / (r > 0 ? r : 1) * SYN_R - s[d]) * (X[d] / (r > 0 ? r : 1) * SYN_R - s[d]);
    double g = exp(-d2 / (2 * sig * sig)) * (r / SYN_R) * (r / SYN_R);
    for (int d = 0; d < 3; d++) {
      ui[3 * i + d] = -0.002 * X[d];
      u[3 * i + d] = ui[3 * i + d] - a * g * (r > 0 ? X[d] / r : 0) * 0.998;
    }
  }
}

/* A complete synthetic run folder in dir (created): hemisphere mesh n of the given order,
 * saved weeks 1,2,4,8,16 (those before until_h) and until_h. */
SYN_FN int syn_run_folder_order(const char *dir, int n, int order, double until_h) {
  bcs_err e;
  if (bcs_mkdirs(dir, &e)) return -1;
  bcs_mesh m;
  const double c[3] = {-17.5, 22.5, 35.5};
  if (syn_hemisphere(&m, SYN_R, n, order, c, 30.21096)) return -1;
  char path[4200];
  snprintf(path, sizeof path, "%s/mesh.h5", dir);
  if (bcs_mesh_write_h5(&m, path, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return -1;
  }
  double times[5];
  int nt = 0;
  const double wk[5] = {1, 2, 4, 8, 16};
  for (int k = 0; k < 5; k++)
    if (wk[k] * SYN_WEEK <= until_h + 1e-9) times[nt++] = wk[k] * SYN_WEEK;
  if (nt == 0 || times[nt - 1] < until_h - 1e-9) times[nt++] = until_h;
  double *ui = malloc(sizeof(double) * 3 * (size_t)m.nnodes), *u[6], *jp[6];
  for (int k = 0; k < nt; k++) {
    u[k] = malloc(sizeof(double) * 3 * (size_t)m.nnodes);
    jp[k] = malloc(sizeof(double) * (size_t)m.nelem);
    syn_u(&m, times[k], ui, u[k]);
    for (int64_t j = 0; j < m.nelem; j++)
      jp[k][j] = m.region[j] == BCS_REGION_CAVITY ? 1 - 0.6 * times[k] / 2688 : 1 - 0.02 * times[k] / 2688;
  }
  snprintf(path, sizeof path, "%s/fields.h5", dir);
  int rc = syn_write_fields(path, &m, ui, nt, times, u, jp);
  for (int k = 0; k < nt; k++) free(u[k]), free(jp[k]);
  free(ui);
  bcs_mesh_free(&m);
  if (rc) return rc;
  if (syn_write_patient(dir, SYN_R)) return -1;
  if (syn_write_curves(dir, until_h, 0)) return -1;
  if (syn_write_solve(dir, "complete", until_h, until_h)) return -1;
  return syn_write_text(dir, "mesh.json", "{\"nnodes\": 0, \"quality_min\": 0.31, \"t_mesh_s\": 0.5}\n");
}

SYN_FN int syn_run_folder(const char *dir, int n, double until_h) { return syn_run_folder_order(dir, n, 1, until_h); }

#endif
