/* bcs_mesh.c - allocation, HDF5 I/O, structured box meshes and tet10 promotion. */
#include "bcs_mesh.h"

#include <errno.h>
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_h5.h"

static const int tet10_edges[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
static const int tri6_edges[3][2] = {{0, 1}, {1, 2}, {2, 0}};

int bcs_mesh_alloc(bcs_mesh *m, int order, int64_t nnodes, int64_t nelem, int64_t ntri,
                   bcs_err *e) {
  memset(m, 0, sizeof *m);
  if (order != 1 && order != 2) return bcs_fail(e, BCS_EINPUT, "mesh order must be 1 or 2, got %d", order);
  m->order = order;
  m->npe = order == 1 ? 4 : 10;
  m->tri_npe = order == 1 ? 3 : 6;
  m->nnodes = nnodes;
  m->nelem = nelem;
  m->ntri = ntri;
  m->x = calloc((size_t)(3 * nnodes + 1), sizeof(double));
  m->cells = calloc((size_t)(m->npe * nelem + 1), sizeof(int64_t));
  m->region = calloc((size_t)(nelem + 1), sizeof(int));
  m->tris = calloc((size_t)(m->tri_npe * ntri + 1), sizeof(int64_t));
  m->tri_tag = calloc((size_t)(ntri + 1), sizeof(int));
  if (!m->x || !m->cells || !m->region || !m->tris || !m->tri_tag) {
    bcs_mesh_free(m);
    return bcs_fail(e, BCS_ENOMEM, "out of memory allocating a mesh of %lld nodes, %lld elements",
                    (long long)nnodes, (long long)nelem);
  }
  return BCS_OK;
}

void bcs_mesh_free(bcs_mesh *m) {
  if (!m) return;
  free(m->x);
  free(m->cells);
  free(m->region);
  free(m->tris);
  free(m->tri_tag);
  memset(m, 0, sizeof *m);
}

/* ---------------------------------------------------------------- HDF5 */

int bcs_mesh_write_h5(const bcs_mesh *m, const char *path, bcs_err *e) {
  char tmp[4200];
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  /* Built in memory and written with stdio: a failed write (disk full, file-size limit) never
   * reaches H5Fclose, which in HDF5 1.10 would leave an id that crashes at exit. */
  hid_t f = bcs_h5_create_mem();
  if (f < 0) return bcs_fail(e, BCS_EIO, "cannot create HDF5 file for '%s'", path);
  int bad = 0;
  bad |= bcs_h5_write(f, "nodes", H5T_NATIVE_DOUBLE, 2, (hsize_t)m->nnodes, 3, m->x);
  bad |= bcs_h5_write(f, "cells", H5T_NATIVE_INT64, 2, (hsize_t)m->nelem, (hsize_t)m->npe, m->cells);
  bad |= bcs_h5_write(f, "region", H5T_NATIVE_INT, 1, (hsize_t)m->nelem, 0, m->region);
  bad |= bcs_h5_write(f, "tris", H5T_NATIVE_INT64, 2, (hsize_t)m->ntri, (hsize_t)m->tri_npe, m->tris);
  bad |= bcs_h5_write(f, "tri_tag", H5T_NATIVE_INT, 1, (hsize_t)m->ntri, 0, m->tri_tag);
  bad |= bcs_h5_attr_int(f, "order", m->order);
  bad |= bcs_h5_attr_int(f, "npe", m->npe);
  if (bad) {
    H5Fclose(f); /* in memory: nothing to flush, cannot fail half-way */
    return bcs_fail(e, BCS_EIO, "building the HDF5 image of mesh '%s' failed", path);
  }
  if (bcs_h5_save_mem(f, tmp) < 0) /* closes f and removes tmp on failure */
    return bcs_fail(e, BCS_EIO, "writing mesh to '%s' failed: %s", tmp, strerror(errno));
  return bcs_commit_file(tmp, path, e);
}

static int h5_read(hid_t f, const char *name, hid_t type, int64_t *d0, int64_t *d1, void **data) {
  hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  if (ds < 0) return -1;
  hid_t sp = H5Dget_space(ds);
  hsize_t dims[2] = {0, 1};
  int rank = H5Sget_simple_extent_ndims(sp);
  if (rank < 1 || rank > 2) {
    H5Sclose(sp);
    H5Dclose(ds);
    return -1;
  }
  H5Sget_simple_extent_dims(sp, dims, NULL);
  if (rank == 1) dims[1] = 1;
  size_t sz = H5Tget_size(type);
  void *buf = malloc(sz * (size_t)(dims[0] * dims[1] + 1));
  herr_t st = buf ? (dims[0] ? H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) : 0) : -1;
  H5Sclose(sp);
  H5Dclose(ds);
  if (st < 0) {
    free(buf);
    return -1;
  }
  *d0 = (int64_t)dims[0];
  if (d1) *d1 = (int64_t)dims[1];
  *data = buf;
  return 0;
}

int bcs_mesh_read_h5(bcs_mesh *m, const char *path, bcs_err *e) {
  memset(m, 0, sizeof *m);
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  if (!bcs_exists(path)) return bcs_fail(e, BCS_EIO, "mesh file '%s' not found (run 'bcsplan mesh' first)", path);
  hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return bcs_fail(e, BCS_EIO, "cannot open HDF5 mesh '%s'", path);
  int64_t nn = 0, c3 = 0, ne = 0, npe = 0, nr = 0, nt = 0, tnpe = 0, ntt = 0;
  void *x = NULL, *cells = NULL, *region = NULL, *tris = NULL, *tag = NULL;
  int bad = 0;
  bad |= h5_read(f, "nodes", H5T_NATIVE_DOUBLE, &nn, &c3, &x);
  bad |= h5_read(f, "cells", H5T_NATIVE_INT64, &ne, &npe, &cells);
  bad |= h5_read(f, "region", H5T_NATIVE_INT, &nr, NULL, &region);
  bad |= h5_read(f, "tris", H5T_NATIVE_INT64, &nt, &tnpe, &tris);
  bad |= h5_read(f, "tri_tag", H5T_NATIVE_INT, &ntt, NULL, &tag);
  H5Fclose(f);
  if (!bad && (c3 != 3 || (npe != 4 && npe != 10) || nr != ne || ntt != nt ||
               (nt > 0 && tnpe != (npe == 4 ? 3 : 6))))
    bad = 1;
  if (!bad) {
    for (int64_t i = 0; i < ne * npe && !bad; i++)
      if (((int64_t *)cells)[i] < 0 || ((int64_t *)cells)[i] >= nn) bad = 1;
    for (int64_t i = 0; i < nt * tnpe && !bad; i++)
      if (((int64_t *)tris)[i] < 0 || ((int64_t *)tris)[i] >= nn) bad = 1;
  }
  if (bad) {
    free(x);
    free(cells);
    free(region);
    free(tris);
    free(tag);
    return bcs_fail(e, BCS_EIO, "mesh file '%s' is malformed (missing datasets or bad indices)", path);
  }
  m->order = npe == 4 ? 1 : 2;
  m->npe = (int)npe;
  m->tri_npe = npe == 4 ? 3 : 6;
  m->nnodes = nn;
  m->nelem = ne;
  m->ntri = nt;
  m->x = x;
  m->cells = cells;
  m->region = region;
  m->tris = tris;
  m->tri_tag = tag;
  return BCS_OK;
}

double bcs_mesh_tet_volume(const bcs_mesh *m, int64_t k) {
  const int64_t *c = m->cells + (size_t)m->npe * k;
  const double *a = m->x + 3 * c[0], *b = m->x + 3 * c[1], *cc = m->x + 3 * c[2], *d = m->x + 3 * c[3];
  double u[3], v[3], w[3];
  for (int i = 0; i < 3; i++) {
    u[i] = b[i] - a[i];
    v[i] = cc[i] - a[i];
    w[i] = d[i] - a[i];
  }
  return (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
          u[2] * (v[0] * w[1] - v[1] * w[0])) / 6.0;
}

/* ---------------------------------------------------------------- box */

typedef struct face_rec {
  int64_t key[3]; /* sorted */
  int64_t v[3];   /* oriented */
} face_rec;

static int cmp_face(const void *a, const void *b) {
  const face_rec *x = a, *y = b;
  for (int i = 0; i < 3; i++) {
    if (x->key[i] < y->key[i]) return -1;
    if (x->key[i] > y->key[i]) return 1;
  }
  return 0;
}

static void sort3(int64_t *k) {
  int64_t t;
  if (k[0] > k[1]) { t = k[0]; k[0] = k[1]; k[1] = t; }
  if (k[1] > k[2]) { t = k[1]; k[1] = k[2]; k[2] = t; }
  if (k[0] > k[1]) { t = k[0]; k[0] = k[1]; k[1] = t; }
}

int bcs_mesh_box(bcs_mesh *m, const double lo[3], const double hi[3], const int n[3], int order,
                 bcs_err *e) {
  if (n[0] < 1 || n[1] < 1 || n[2] < 1)
    return bcs_fail(e, BCS_EINPUT, "box mesh needs at least one cell per direction");
  int64_t nx = n[0] + 1, ny = n[1] + 1, nz = n[2] + 1;
  int64_t nn = nx * ny * nz, ne = 6LL * n[0] * n[1] * n[2];
  bcs_mesh b;
  /* boundary triangles: 2 per boundary square */
  int64_t nt = 4LL * (n[0] * n[1] + n[1] * n[2] + n[0] * n[2]);
  BCS_TRY(bcs_mesh_alloc(&b, 1, nn, ne, nt, e));
#define NID(i, j, k) ((i) + nx * ((j) + ny * (k)))
  for (int64_t k = 0; k < nz; k++)
    for (int64_t j = 0; j < ny; j++)
      for (int64_t i = 0; i < nx; i++) {
        double *p = b.x + 3 * NID(i, j, k);
        p[0] = lo[0] + (hi[0] - lo[0]) * (double)i / n[0];
        p[1] = lo[1] + (hi[1] - lo[1]) * (double)j / n[1];
        p[2] = lo[2] + (hi[2] - lo[2]) * (double)k / n[2];
      }
  /* Kuhn split: 6 tets per cube along the (0,0,0)-(1,1,1) diagonal (conforming). */
  static const int perm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  int64_t el = 0;
  for (int64_t k = 0; k < n[2]; k++)
    for (int64_t j = 0; j < n[1]; j++)
      for (int64_t i = 0; i < n[0]; i++)
        for (int t = 0; t < 6; t++) {
          int64_t idx[3] = {i, j, k};
          int64_t *c = b.cells + 4 * el;
          c[0] = NID(idx[0], idx[1], idx[2]);
          for (int s = 0; s < 3; s++) {
            idx[perm[t][s]]++;
            c[s + 1] = NID(idx[0], idx[1], idx[2]);
          }
          b.region[el] = BCS_REGION_BREAST;
          if (bcs_mesh_tet_volume(&b, el) < 0) {
            int64_t tmp = c[1];
            c[1] = c[2];
            c[2] = tmp;
          }
          el++;
        }
#undef NID
  /* boundary faces: faces that occur once */
  face_rec *fr = malloc(sizeof(face_rec) * (size_t)(4 * ne));
  if (!fr) {
    bcs_mesh_free(&b);
    return bcs_fail(e, BCS_ENOMEM, "out of memory building box mesh");
  }
  static const int fv[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}}; /* outward */
  for (int64_t k = 0; k < ne; k++)
    for (int f = 0; f < 4; f++) {
      face_rec *r = fr + 4 * k + f;
      for (int s = 0; s < 3; s++) r->v[s] = r->key[s] = b.cells[4 * k + fv[f][s]];
      sort3(r->key);
    }
  qsort(fr, (size_t)(4 * ne), sizeof *fr, cmp_face);
  int64_t t = 0;
  for (int64_t a = 0; a < 4 * ne;) {
    int64_t z = a + 1;
    while (z < 4 * ne && cmp_face(fr + a, fr + z) == 0) z++;
    if (z - a == 1 && t < nt) {
      for (int s = 0; s < 3; s++) b.tris[3 * t + s] = fr[a].v[s];
      double zc = 0;
      for (int s = 0; s < 3; s++) zc += b.x[3 * fr[a].v[s] + 2] / 3.0;
      b.tri_tag[t] = (zc < lo[2] + 1e-9 * (hi[2] - lo[2] + 1)) ? BCS_FACE_CLAMP : BCS_FACE_SKIN;
      t++;
    }
    a = z;
  }
  free(fr);
  if (t != nt) {
    bcs_mesh_free(&b);
    return bcs_fail(e, BCS_EMESH, "box mesh boundary has %lld faces, expected %lld", (long long)t,
                    (long long)nt);
  }
  if (order == 1) {
    *m = b;
    return BCS_OK;
  }
  int s = bcs_mesh_to_order2(&b, m, e);
  bcs_mesh_free(&b);
  return s;
}

/* ---------------------------------------------------------------- order 2 */

typedef struct edge_rec {
  int64_t a, b;
} edge_rec;

static int cmp_edge(const void *x, const void *y) {
  const edge_rec *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return 0;
}

static int64_t find_edge(const edge_rec *E, int64_t ne, int64_t a, int64_t b) {
  edge_rec k = {a < b ? a : b, a < b ? b : a};
  int64_t lo = 0, hi = ne - 1;
  while (lo <= hi) {
    int64_t mid = (lo + hi) / 2;
    int c = cmp_edge(E + mid, &k);
    if (c == 0) return mid;
    if (c < 0) lo = mid + 1;
    else hi = mid - 1;
  }
  return -1;
}

int bcs_mesh_to_order2(const bcs_mesh *in, bcs_mesh *out, bcs_err *e) {
  if (in->order != 1) return bcs_fail(e, BCS_EINPUT, "bcs_mesh_to_order2 needs a tet4 mesh");
  int64_t n6 = 6 * in->nelem;
  edge_rec *E = malloc(sizeof(edge_rec) * (size_t)(n6 + 1));
  if (!E) return bcs_fail(e, BCS_ENOMEM, "out of memory promoting mesh to order 2");
  for (int64_t k = 0; k < in->nelem; k++)
    for (int j = 0; j < 6; j++) {
      int64_t a = in->cells[4 * k + tet10_edges[j][0]], b = in->cells[4 * k + tet10_edges[j][1]];
      E[6 * k + j].a = a < b ? a : b;
      E[6 * k + j].b = a < b ? b : a;
    }
  qsort(E, (size_t)n6, sizeof *E, cmp_edge);
  int64_t ne = 0;
  for (int64_t i = 0; i < n6; i++)
    if (ne == 0 || cmp_edge(E + ne - 1, E + i) != 0) E[ne++] = E[i];
  int st = bcs_mesh_alloc(out, 2, in->nnodes + ne, in->nelem, in->ntri, e);
  if (st) {
    free(E);
    return st;
  }
  memcpy(out->x, in->x, sizeof(double) * 3 * (size_t)in->nnodes);
  for (int64_t i = 0; i < ne; i++)
    for (int d = 0; d < 3; d++)
      out->x[3 * (in->nnodes + i) + d] = 0.5 * (in->x[3 * E[i].a + d] + in->x[3 * E[i].b + d]);
  for (int64_t k = 0; k < in->nelem; k++) {
    for (int j = 0; j < 4; j++) out->cells[10 * k + j] = in->cells[4 * k + j];
    for (int j = 0; j < 6; j++)
      out->cells[10 * k + 4 + j] =
          in->nnodes + find_edge(E, ne, in->cells[4 * k + tet10_edges[j][0]],
                                 in->cells[4 * k + tet10_edges[j][1]]);
    out->region[k] = in->region[k];
  }
  for (int64_t t = 0; t < in->ntri; t++) {
    for (int j = 0; j < 3; j++) out->tris[6 * t + j] = in->tris[3 * t + j];
    for (int j = 0; j < 3; j++) {
      int64_t id = find_edge(E, ne, in->tris[3 * t + tri6_edges[j][0]], in->tris[3 * t + tri6_edges[j][1]]);
      if (id < 0) {
        free(E);
        bcs_mesh_free(out);
        return bcs_fail(e, BCS_EMESH, "boundary triangle %lld has an edge that belongs to no tetrahedron",
                        (long long)t);
      }
      out->tris[6 * t + 3 + j] = in->nnodes + id;
    }
    out->tri_tag[t] = in->tri_tag[t];
  }
  free(E);
  return BCS_OK;
}

int bcs_mesh_node_in_region(const bcs_mesh *m, int region, unsigned char **flag, bcs_err *e) {
  unsigned char *f = calloc((size_t)m->nnodes + 1, 1);
  if (!f) return bcs_fail(e, BCS_ENOMEM, "out of memory");
  for (int64_t k = 0; k < m->nelem; k++)
    if (m->region[k] == region)
      for (int j = 0; j < m->npe; j++) f[m->cells[(size_t)m->npe * k + j]] = 1;
  *flag = f;
  return BCS_OK;
}
