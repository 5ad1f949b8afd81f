/* test_healing_util.h - run folders for the healing tests: a box "breast" (z >= 0) on a
 * "chest-wall slab" (region 3, z < 0) clamped at its bottom face, with a spherical (or
 * ellipsoidal) cavity made of the elements whose centroid lies inside, plus reading back
 * curves.csv and fields.h5. */
#ifndef TEST_HEALING_UTIL_H
#define TEST_HEALING_UTIL_H

#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "bcs_fs.h"
#include "bcs_mesh.h"
#include "bcs_patient.h"
#include "bcs_solver.h"

typedef struct box_case {
  double lo[3], hi[3];
  int n[3];
  int order;
  double centre[3];
  double semi[3]; /* cavity semi-axes; 0 = no cavity (intact) */
  double fibro;   /* fibroglandular fraction */
} box_case;

static inline void box_case_default(box_case *b) {
  memset(b, 0, sizeof *b);
  b->lo[0] = -20; b->lo[1] = -20; b->lo[2] = -10;
  b->hi[0] = 20;  b->hi[1] = 20;  b->hi[2] = 30;
  b->n[0] = 6; b->n[1] = 6; b->n[2] = 6;
  b->order = 1;
  b->centre[0] = 0; b->centre[1] = 0; b->centre[2] = 15;
  b->semi[0] = b->semi[1] = b->semi[2] = 8;
  b->fibro = 0.30;
}

/* Create dir (fresh) with mesh.h5 and patient.json for the case. */
static inline int box_run_folder(const char *dir, const box_case *b) {
  char cmd[4400], path[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  if (system(cmd) != 0) return -1;
  bcs_err e;
  if (bcs_mkdirs(dir, &e)) return -1;
  bcs_mesh m;
  if (bcs_mesh_box(&m, b->lo, b->hi, b->n, b->order, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return -1;
  }
  int ncav = 0;
  if (b->semi[0] > 0) {
    for (int64_t k = 0; k < m.nelem; k++) {
      double x[3] = {0, 0, 0};
      for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++) x[i] += 0.25 * m.x[3 * m.cells[k * m.npe + a] + i];
      double r = 0;
      for (int i = 0; i < 3; i++) r += pow((x[i] - b->centre[i]) / b->semi[i], 2);
      if (r < 1.0) {
        m.region[k] = BCS_REGION_CAVITY;
        ncav++;
      }
    }
  }
  for (int64_t k = 0; k < m.nelem; k++) {
    double z = 0;
    for (int a = 0; a < 4; a++) z += 0.25 * m.x[3 * m.cells[k * m.npe + a] + 2];
    if (z < 0) m.region[k] = BCS_REGION_CHEST;
  }
  bcs_path(path, sizeof path, dir, "mesh.h5");
  int rc = bcs_mesh_write_h5(&m, path, &e);
  bcs_mesh_free(&m);
  if (rc) return -1;
  bcs_patient p;
  bcs_patient_reference(&p);
  memcpy(p.centre_mm, b->centre, sizeof p.centre_mm);
  p.intact = b->semi[0] > 0 ? 0 : 1;
  if (!p.intact) memcpy(p.semi_axes_mm, b->semi, sizeof p.semi_axes_mm);
  p.cavity_volume_mm3 = 4.0 / 3.0 * 3.14159265358979323846 * p.semi_axes_mm[0] * p.semi_axes_mm[1] * p.semi_axes_mm[2];
  if (b->semi[0] != b->semi[1] || b->semi[1] != b->semi[2]) {
    p.cavity_shape = BCS_CAVITY_ELLIPSOID;
    for (int i = 0; i < 3; i++) p.axes_ratio[i] = b->semi[i] / b->semi[0];
  }
  p.fibro_frac = b->fibro;
  p.E_MPa = (1.0 - b->fibro) * 0.010 + b->fibro * 0.040;
  p.nu = 0.49;
  p.k0_MPa = p.E_MPa / (2.0 * (1.0 + p.nu));
  p.k1_MPa = p.E_MPa / (3.0 * (1.0 - 2.0 * p.nu));
  p.birads = b->fibro < 0.25 ? 'A' : b->fibro <= 0.5 ? 'B' : b->fibro <= 0.75 ? 'C' : 'D';
  snprintf(p.fidelity, sizeof p.fidelity, "coarse");
  bcs_path(path, sizeof path, dir, "patient.json");
  if (bcs_patient_write_json(&p, path, &e)) {
    fprintf(stderr, "%s\n", e.msg);
    return -1;
  }
  return ncav;
}

/* curves.csv as rows of 10 doubles (header skipped).  Returns the row count, -1 on error. */
static inline int read_curves(const char *dir, double (**rows)[10]) {
  char path[4400];
  snprintf(path, sizeof path, "%s/curves.csv", dir);
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  char line[1024];
  int n = 0, cap = 256;
  double(*r)[10] = malloc(sizeof(double[10]) * (size_t)cap);
  if (!fgets(line, sizeof line, f)) {
    fclose(f);
    free(r);
    return -1;
  }
  while (fgets(line, sizeof line, f)) {
    if (n == cap) {
      cap *= 2;
      r = realloc(r, sizeof(double[10]) * (size_t)cap);
    }
    double *v = r[n];
    if (sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3],
               &v[4], &v[5], &v[6], &v[7], &v[8], &v[9]) == 10)
      n++;
  }
  fclose(f);
  *rows = r;
  return n;
}

/* Read dataset name of fields.h5 (n doubles, malloc'd); returns the count or -1. */
static inline int64_t read_h5_doubles(const char *file, const char *name, double **out) {
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t f = H5Fopen(file, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return -1;
  hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  if (ds < 0) {
    H5Fclose(f);
    return -1;
  }
  hid_t sp = H5Dget_space(ds);
  hssize_t n = H5Sget_simple_extent_npoints(sp);
  H5Sclose(sp);
  double *b = malloc(sizeof(double) * (size_t)(n + 1));
  herr_t st = H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, b);
  H5Dclose(ds);
  H5Fclose(f);
  if (st < 0) {
    free(b);
    return -1;
  }
  *out = b;
  return (int64_t)n;
}

static inline const char *test_tmpdir(char *buf, size_t n, const char *name) {
  const char *bin = getenv("BCS_BINARY_DIR");
  snprintf(buf, n, "%s/test_runs/%s", bin ? bin : "/tmp", name);
  return buf;
}

#endif
