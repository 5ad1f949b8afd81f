/* results.c - fields.h5 / fields.xdmf writer and the checkpoint file (layouts in
 * bcs_solver.h and bcs_results.h).
 *
 * Determinism: object time tracking is off on every group and dataset (H5Pset_obj_track_times),
 * so two identical runs write files whose datasets are bitwise equal.
 */
#include "bcs_results.h"

#include <errno.h>
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_h5.h"

struct bcs_results {
  char dir[4096];
  char tmp[4200];
  char final[4200];
  const bcs_mesh *m;
  hid_t f;
  int nsaved, cap;
  double *times;
  int has_intact;
};

/* ------------------------------------------------------------------ HDF5 helpers */

/* Read a double dataset of exactly n values. Returns 0, -1 (missing/unreadable), -2 (size). */
static int h5_read_doubles(hid_t loc, const char *name, double *out, int64_t n, int64_t *got) {
  if (H5Lexists(loc, name, H5P_DEFAULT) <= 0) return -1;
  hid_t ds = H5Dopen2(loc, name, H5P_DEFAULT);
  if (ds < 0) return -1;
  hid_t sp = H5Dget_space(ds);
  hssize_t np = H5Sget_simple_extent_npoints(sp);
  H5Sclose(sp);
  if (got) *got = (int64_t)np;
  if (np != n) {
    H5Dclose(ds);
    return -2;
  }
  herr_t st = n > 0 ? H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) : 0;
  H5Dclose(ds);
  return st < 0 ? -1 : 0;
}

static int h5_copy(hid_t src, const char *sname, hid_t dst, const char *dname) {
  hid_t ocpl = H5Pcreate(H5P_OBJECT_COPY);
  herr_t st = H5Ocopy(src, sname, dst, dname, ocpl, H5P_DEFAULT);
  H5Pclose(ocpl);
  return st < 0 ? -1 : 0;
}

/* ------------------------------------------------------------------ results */

int bcs_results_create(bcs_results **Rout, const char *dir, const bcs_mesh *m, bcs_err *e) {
  *Rout = NULL;
  bcs_results *R = calloc(1, sizeof *R);
  if (!R) return bcs_fail(e, BCS_ENOMEM, "out of memory creating the results writer");
  snprintf(R->dir, sizeof R->dir, "%s", dir);
  snprintf(R->tmp, sizeof R->tmp, "%s/fields.h5.tmp", dir);
  snprintf(R->final, sizeof R->final, "%s/fields.h5", dir);
  R->m = m;
  /* Built in memory and written out by bcs_results_commit (bcs_h5.h): a write that fails
   * (disk full, file-size limit) is an I/O error naming the file, never an H5Fclose that
   * crashes at exit, and a killed run leaves no fields.h5.tmp behind.  Costs the file's size
   * in memory (coarse 16 weeks ~6 MB, standard ~40 MB). */
  R->f = bcs_h5_create_mem();
  if (R->f < 0) {
    free(R);
    return bcs_fail(e, BCS_EIO, "cannot create the fields of '%s/fields.h5' in memory", dir);
  }
  hid_t g = bcs_h5_group(R->f, "mesh");
  int bad = g < 0;
  if (!bad) {
    bad |= bcs_h5_write(g, "nodes", H5T_NATIVE_DOUBLE, 2, (hsize_t)m->nnodes, 3, m->x);
    bad |= bcs_h5_write(g, "cells", H5T_NATIVE_INT64, 2, (hsize_t)m->nelem, (hsize_t)m->npe,
                    m->cells);
    bad |= bcs_h5_write(g, "region", H5T_NATIVE_INT, 1, (hsize_t)m->nelem, 0, m->region);
    H5Gclose(g);
  }
  if (bad) {
    H5Fclose(R->f);
    free(R);
    return bcs_fail(e, BCS_EIO, "writing the mesh into the fields of '%s/fields.h5' failed", dir);
  }
  *Rout = R;
  return BCS_OK;
}

int bcs_results_write_intact(bcs_results *R, const double *u, bcs_err *e) {
  hid_t g = bcs_h5_group(R->f, "intact");
  int bad = g < 0;
  if (!bad) {
    bad |= bcs_h5_write(g, "u", H5T_NATIVE_DOUBLE, 2, (hsize_t)R->m->nnodes, 3, u);
    H5Gclose(g);
  }
  if (bad) return bcs_fail(e, BCS_EIO, "writing /intact/u into '%s' failed", R->tmp);
  R->has_intact = 1;
  return BCS_OK;
}

static int push_time(bcs_results *R, double t) {
  if (R->nsaved >= R->cap) {
    int nc = R->cap ? 2 * R->cap : 32;
    double *nt = realloc(R->times, (size_t)nc * sizeof(double));
    if (!nt) return -1;
    R->times = nt;
    R->cap = nc;
  }
  R->times[R->nsaved++] = t;
  return 0;
}

int bcs_results_write_step(bcs_results *R, double t_h, const bcs_result_fields *fl, bcs_err *e) {
  char name[32];
  snprintf(name, sizeof name, "step_%06d", R->nsaved);
  hsize_t N = (hsize_t)R->m->nnodes, E = (hsize_t)R->m->nelem;
  hid_t g = bcs_h5_group(R->f, name);
  int bad = g < 0;
  if (!bad) {
    bad |= bcs_h5_attr_double(g, "time_h", t_h);
    bad |= bcs_h5_write(g, "u", H5T_NATIVE_DOUBLE, 2, N, 3, fl->u);
    bad |= bcs_h5_write(g, "rho", H5T_NATIVE_DOUBLE, 1, N, 0, fl->rho);
    bad |= bcs_h5_write(g, "c", H5T_NATIVE_DOUBLE, 1, N, 0, fl->c);
    bad |= bcs_h5_write(g, "phi", H5T_NATIVE_DOUBLE, 1, E, 0, fl->phi);
    bad |= bcs_h5_write(g, "kappa", H5T_NATIVE_DOUBLE, 1, E, 0, fl->kappa);
    bad |= bcs_h5_write(g, "Jp", H5T_NATIVE_DOUBLE, 1, E, 0, fl->Jp);
    bad |= bcs_h5_write(g, "Je", H5T_NATIVE_DOUBLE, 1, E, 0, fl->Je);
    bad |= bcs_h5_write(g, "a0", H5T_NATIVE_DOUBLE, 2, E, 3, fl->a0);
    H5Gclose(g);
  }
  if (bad || push_time(R, t_h))
    return bcs_fail(e, BCS_EIO, "writing %s (t = %g h) into '%s' failed (disk full?)", name, t_h,
                    R->tmp);
  return BCS_OK;
}

int bcs_results_nsaved(const bcs_results *R) { return R->nsaved; }
double bcs_results_time(const bcs_results *R, int k) { return R->times[k]; }

static void xdmf_item(FILE *x, const char *h5, const char *path, const char *dims, int is_int) {
  fprintf(x,
          "          <DataItem Dimensions=\"%s\" NumberType=\"%s\" Precision=\"8\" "
          "Format=\"HDF\">%s:%s</DataItem>\n",
          dims, is_int ? "Int" : "Float", h5, path);
}

static void xdmf_attr(FILE *x, const char *h5, const char *name, const char *type,
                      const char *center, const char *path, const char *dims) {
  fprintf(x, "        <Attribute Name=\"%s\" AttributeType=\"%s\" Center=\"%s\">\n", name, type,
          center);
  xdmf_item(x, h5, path, dims, 0);
  fprintf(x, "        </Attribute>\n");
}

int bcs_results_write_xdmf(const char *xdmf_path, const char *h5, const bcs_mesh *m,
                           const double *times, int nsaved, int has_intact, bcs_err *e) {
  bcs_atomic a;
  BCS_TRY(bcs_atomic_open(&a, xdmf_path, e));
  FILE *x = a.f;
  char dN3[64], dN[64], dE[64], dE3[64], dC[64];
  snprintf(dN3, sizeof dN3, "%lld 3", (long long)m->nnodes);
  snprintf(dN, sizeof dN, "%lld", (long long)m->nnodes);
  snprintf(dE, sizeof dE, "%lld", (long long)m->nelem);
  snprintf(dE3, sizeof dE3, "%lld 3", (long long)m->nelem);
  snprintf(dC, sizeof dC, "%lld %d", (long long)m->nelem, m->npe);
  fprintf(x, "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n  <Domain>\n");
  fprintf(x, "    <Grid Name=\"healing\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
  for (int k = 0; k < nsaved; k++) {
    char grp[64], p[128];
    snprintf(grp, sizeof grp, "/step_%06d", k);
    fprintf(x, "      <Grid Name=\"step_%06d\" GridType=\"Uniform\">\n", k);
    fprintf(x, "        <Time Value=\"%.17g\"/>\n", times[k]);
    fprintf(x, "        <Topology TopologyType=\"%s\" NumberOfElements=\"%lld\">\n",
            m->npe == 10 ? "Tetrahedron_10" : "Tetrahedron", (long long)m->nelem);
    xdmf_item(x, h5, "/mesh/cells", dC, 1);
    fprintf(x, "        </Topology>\n        <Geometry GeometryType=\"XYZ\">\n");
    xdmf_item(x, h5, "/mesh/nodes", dN3, 0);
    fprintf(x, "        </Geometry>\n");
    fprintf(x, "        <Attribute Name=\"region\" AttributeType=\"Scalar\" Center=\"Cell\">\n");
    fprintf(x,
            "          <DataItem Dimensions=\"%s\" NumberType=\"Int\" Precision=\"4\" "
            "Format=\"HDF\">%s:/mesh/region</DataItem>\n        </Attribute>\n",
            dE, h5);
    static const char *nodal[] = {"rho", "c"};
    static const char *cell[] = {"phi", "kappa", "Jp", "Je"};
    snprintf(p, sizeof p, "%s/u", grp);
    xdmf_attr(x, h5, "u", "Vector", "Node", p, dN3);
    if (has_intact) xdmf_attr(x, h5, "u_intact", "Vector", "Node", "/intact/u", dN3);
    for (int i = 0; i < 2; i++) {
      snprintf(p, sizeof p, "%s/%s", grp, nodal[i]);
      xdmf_attr(x, h5, nodal[i], "Scalar", "Node", p, dN);
    }
    for (int i = 0; i < 4; i++) {
      snprintf(p, sizeof p, "%s/%s", grp, cell[i]);
      xdmf_attr(x, h5, cell[i], "Scalar", "Cell", p, dE);
    }
    snprintf(p, sizeof p, "%s/a0", grp);
    xdmf_attr(x, h5, "a0", "Vector", "Cell", p, dE3);
    fprintf(x, "      </Grid>\n");
  }
  fprintf(x, "    </Grid>\n  </Domain>\n</Xdmf>\n");
  return bcs_atomic_commit(&a, e);
}

int bcs_results_commit(bcs_results *R, bcs_err *e) {
  if (R->f >= 0) {
    int bad = bcs_h5_write(R->f, "times", H5T_NATIVE_DOUBLE, 1, (hsize_t)R->nsaved, 0, R->times);
    if (bad) {
      H5Fclose(R->f);
      R->f = -1;
      return bcs_fail(e, BCS_EIO, "finishing the fields of '%s' failed", R->final);
    }
    int rc = bcs_h5_save_mem(R->f, R->tmp); /* closes R->f on every path */
    R->f = -1;
    if (rc) return bcs_fail(e, BCS_EIO, "writing '%s' failed: %s (disk full or a file-size "
                            "limit?); nothing was replaced", R->tmp, strerror(errno));
  }
  char xp[4200];
  snprintf(xp, sizeof xp, "%s/fields.xdmf", R->dir);
  BCS_TRY(bcs_results_write_xdmf(xp, "fields.h5", R->m, R->times, R->nsaved, R->has_intact, e));
  return bcs_commit_file(R->tmp, R->final, e);
}

void bcs_results_destroy(bcs_results *R) {
  if (!R) return;
  if (R->f >= 0) H5Fclose(R->f);
  free(R->times);
  free(R);
}

/* ------------------------------------------------------------------ checkpoint */

int bcs_checkpoint_write(const char *dir, const bcs_ckpt_var *v, int nv, const char *curves,
                         bcs_results *R, bcs_err *e) {
  char path[4200], tmp[4200];
  snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
  snprintf(tmp, sizeof tmp, "%s/checkpoint.h5.tmp", dir);
  /* Built in memory and written with stdio to the .tmp name (bcs_h5.h): a failed write (disk
   * full, file-size limit) never reaches H5Fclose, which in HDF5 1.10 would leave an id that
   * crashes at exit. */
  hid_t f = bcs_h5_create_mem();
  if (f < 0) return bcs_fail(e, BCS_EIO, "cannot create HDF5 file for '%s'", path);
  int bad = 0;
  hid_t g = bcs_h5_group(f, "state");
  bad |= g < 0;
  for (int i = 0; i < nv && !bad; i++)
    bad |= bcs_h5_write(g, v[i].name, H5T_NATIVE_DOUBLE, 1, (hsize_t)v[i].n, 0, v[i].data);
  if (g >= 0) H5Gclose(g);
  size_t nc = curves ? strlen(curves) : 0;
  if (!bad) bad |= bcs_h5_write(f, "curves", H5T_NATIVE_CHAR, 1, (hsize_t)nc, 0, curves);
  if (!bad && R) {
    hid_t gf = bcs_h5_group(f, "fields");
    bad |= gf < 0;
    if (!bad) {
      bad |= bcs_h5_write(gf, "times", H5T_NATIVE_DOUBLE, 1, (hsize_t)R->nsaved, 0, R->times);
      for (int k = 0; k < R->nsaved && !bad; k++) {
        char name[32];
        snprintf(name, sizeof name, "step_%06d", k);
        bad |= h5_copy(R->f, name, gf, name);
      }
      if (!bad && R->has_intact) bad |= h5_copy(R->f, "intact", gf, "intact");
      H5Gclose(gf);
    }
  }
  if (bad) {
    H5Fclose(f); /* in memory: nothing to flush, cannot fail half-way */
    return bcs_fail(e, BCS_EIO, "building the HDF5 image of the checkpoint '%s' failed", path);
  }
  if (bcs_h5_save_mem(f, tmp) < 0) /* closes f and removes tmp on failure */
    return bcs_fail(e, BCS_EIO, "writing the checkpoint '%s' failed: %s", tmp, strerror(errno));
  return bcs_commit_file(tmp, path, e);
}

int bcs_checkpoint_read(const char *dir, const bcs_ckpt_var *v, int nv, char **curves,
                        bcs_results *R, bcs_err *e) {
  char path[4200];
  snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
  *curves = NULL;
  if (!bcs_exists(path))
    return bcs_fail(e, BCS_ESTATE, "cannot resume: '%s' does not exist (run `bcsplan solve %s` "
                    "without --resume to start from t = 0)", path, dir);
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return bcs_fail(e, BCS_ESTATE, "cannot open the checkpoint '%s' (corrupt?)", path);
  int rc = BCS_OK;
  hid_t g = H5Gopen2(f, "state", H5P_DEFAULT);
  if (g < 0) rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s' has no /state group", path);
  for (int i = 0; i < nv && !rc; i++) {
    int64_t got = 0;
    int s = h5_read_doubles(g, v[i].name, v[i].data, v[i].n, &got);
    if (s == -2)
      rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s': /state/%s has %lld values, expected %lld "
                    "(was the mesh or the fidelity changed since? start again without --resume)",
                    path, v[i].name, (long long)got, (long long)v[i].n);
    else if (s)
      rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s': cannot read /state/%s", path, v[i].name);
  }
  if (g >= 0) H5Gclose(g);
  if (!rc) {
    hid_t ds = H5Dopen2(f, "curves", H5P_DEFAULT);
    if (ds < 0) {
      rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s' has no /curves", path);
    } else {
      hid_t sp = H5Dget_space(ds);
      hssize_t n = H5Sget_simple_extent_npoints(sp);
      H5Sclose(sp);
      char *buf = malloc((size_t)n + 1);
      if (!buf) rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading the checkpoint");
      else if (n > 0 && H5Dread(ds, H5T_NATIVE_CHAR, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0)
        rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s': cannot read /curves", path);
      if (buf) buf[n] = '\0';
      H5Dclose(ds);
      if (rc) free(buf);
      else *curves = buf;
    }
  }
  if (!rc && R) {
    hid_t gf = H5Gopen2(f, "fields", H5P_DEFAULT);
    if (gf < 0) rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s' has no /fields", path);
    int64_t K = 0;
    if (!rc) {
      hid_t ds = H5Dopen2(gf, "times", H5P_DEFAULT);
      if (ds >= 0) {
        hid_t sp = H5Dget_space(ds);
        K = (int64_t)H5Sget_simple_extent_npoints(sp);
        H5Sclose(sp);
        H5Dclose(ds);
      }
      double *t = malloc((size_t)(K + 1) * sizeof(double));
      if (!t || h5_read_doubles(gf, "times", t, K, NULL))
        rc = bcs_fail(e, BCS_ESTATE, "checkpoint '%s': cannot read /fields/times", path);
      for (int64_t k = 0; k < K && !rc; k++) {
        char name[32];
        snprintf(name, sizeof name, "step_%06d", (int)k);
        if (h5_copy(gf, name, R->f, name) || push_time(R, t[k]))
          rc = bcs_fail(e, BCS_EIO, "restoring %s from the checkpoint into '%s' failed", name,
                        R->tmp);
      }
      free(t);
      if (!rc && H5Lexists(gf, "intact", H5P_DEFAULT) > 0) {
        if (h5_copy(gf, "intact", R->f, "intact"))
          rc = bcs_fail(e, BCS_EIO, "restoring /intact from the checkpoint failed");
        else
          R->has_intact = 1;
      }
    }
    if (gf >= 0) H5Gclose(gf);
  }
  H5Fclose(f);
  if (rc) {
    free(*curves);
    *curves = NULL;
  }
  return rc;
}
