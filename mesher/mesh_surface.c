/* mesh_surface.c - --surface FILE (issue 13): a breast surface read (STL / .msh), validated,
 * closed by the chest-wall plane and meshed by gmsh into breast / cavity / chest wall, with an
 * optional ellipsoidal or surface cavity embedded.  The rules are stated in bcs_surface.h.
 */
#include <errno.h>
#include <gmshc.h>
#include <lapacke.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "bcs_surface.h"
#include "mesher_internal.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define EXTENT_MIN_MM 30.0 /* as the --mesh importer: a breast is 30-500 mm across */
#define EXTENT_MAX_MM 500.0
#define BASE_FLAT_MM 0.1    /* a closed input's base triangles lie this close to the plane */
#define CLIP_EPS_MM 0.01    /* vertices this close to the plane are put on it (no slivers) */
#define SLAB_DEPTH_MM 20.0  /* as the parametric chest wall */
#define SLAB_RIM_MM 15.0
#define GROWTH 0.3          /* mm per mm, as mesher.c */
#define ICO_LEVEL 5         /* cavity ellipsoid triangulation: 20 * 4^5 triangles */

void bcs_trisurf_free(bcs_trisurf *s) {
  free(s->x);
  free(s->t);
  free(s->src);
  memset(s, 0, sizeof *s);
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void sub3(const double *a, const double *b, double *c) {
  for (int i = 0; i < 3; i++) c[i] = a[i] - b[i];
}
static void cross3(const double *a, const double *b, double *c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
static double norm3(const double *a) { return sqrt(dot3(a, a)); }

/* ---------- reading ---------- */

/* Raw triangle soup: 9 coordinates per triangle. */
typedef struct soup {
  double *c;
  long long n, cap;
} soup;

static int soup_push(soup *s, const double *v9) {
  if (s->n == s->cap) {
    long long cap = s->cap ? 2 * s->cap : 1024;
    double *c = realloc(s->c, sizeof *c * 9 * (size_t)cap);
    if (!c) return BCS_ENOMEM;
    s->c = c;
    s->cap = cap;
  }
  memcpy(s->c + 9 * s->n++, v9, 9 * sizeof *v9);
  return BCS_OK;
}

typedef struct vkey {
  double x[3];
  long long i;
} vkey;

static int vkey_cmp(const void *a, const void *b) {
  const vkey *p = a, *q = b;
  for (int d = 0; d < 3; d++)
    if (p->x[d] != q->x[d]) return p->x[d] < q->x[d] ? -1 : 1;
  return p->i < q->i ? -1 : p->i > q->i;
}

/* Merge the soup's corners with identical coordinates into vertices (numbered in order of
 * first appearance, so the result does not depend on the sort). */
static int soup_to_surf(const soup *sp, double scale, bcs_trisurf *s, const char *path,
                        bcs_err *e) {
  long long nc = 3 * sp->n;
  vkey *k = malloc(sizeof *k * (size_t)(nc + 1));
  long long *id = malloc(sizeof *id * (size_t)(nc + 1)), *first = NULL;
  s->t = malloc(sizeof *s->t * (size_t)(nc + 1));
  s->src = malloc(sizeof *s->src * (size_t)(sp->n + 1));
  s->x = malloc(sizeof *s->x * 3 * (size_t)(nc + 1));
  first = malloc(sizeof *first * (size_t)(nc + 1));
  if (!k || !id || !s->t || !s->src || !s->x || !first) {
    free(k), free(id), free(first);
    bcs_trisurf_free(s);
    return bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  }
  for (long long i = 0; i < nc; i++) {
    for (int d = 0; d < 3; d++) k[i].x[d] = sp->c[3 * i + d] * scale;
    k[i].i = i;
  }
  qsort(k, (size_t)nc, sizeof *k, vkey_cmp);
  /* group: the group's representative is its smallest corner index (the sort's first) */
  for (long long i = 0; i < nc;) {
    long long j = i;
    while (j < nc && !memcmp(k[j].x, k[i].x, sizeof k[i].x)) j++;
    for (long long q = i; q < j; q++) first[k[q].i] = k[i].i;
    i = j;
  }
  for (long long i = 0; i < nc; i++) id[i] = -1;
  long long nv = 0;
  for (long long i = 0; i < nc; i++) {
    long long r = first[i];
    if (id[r] < 0) {
      id[r] = nv;
      for (int d = 0; d < 3; d++) s->x[3 * nv + d] = sp->c[3 * r + d] * scale;
      nv++;
    }
    s->t[i] = id[r];
  }
  s->nv = nv;
  s->nt = sp->n;
  for (long long i = 0; i < sp->n; i++) s->src[i] = i;
  free(k), free(id), free(first);
  return BCS_OK;
}

static int read_stl_binary(FILE *f, long long n, soup *sp, const char *path, bcs_err *e) {
  unsigned char rec[50];
  for (long long i = 0; i < n; i++) {
    if (fread(rec, 1, 50, f) != 50)
      return bcs_fail(e, BCS_EINPUT, "%s: binary STL ends inside triangle %lld of %lld", path,
                      i + 1, n);
    double v[9];
    for (int a = 0; a < 9; a++) {
      float fl;
      memcpy(&fl, rec + 12 + 4 * a, 4); /* little-endian IEEE float, as the format defines */
      v[a] = fl;
      if (!isfinite(v[a]))
        return bcs_fail(e, BCS_EINPUT, "%s: triangle %lld has a non-finite coordinate", path,
                        i + 1);
    }
    if (soup_push(sp, v)) return bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  }
  return BCS_OK;
}

static int read_stl_ascii(FILE *f, soup *sp, const char *path, bcs_err *e) {
  char line[512];
  long long ln = 0;
  int nvx = 0, in_facet = 0;
  double v[9];
  while (fgets(line, sizeof line, f)) {
    ln++;
    char w[32] = "";
    if (sscanf(line, " %31s", w) != 1) continue;
    if (!strcasecmp(w, "facet")) {
      if (in_facet)
        return bcs_fail(e, BCS_EINPUT, "%s:%lld: 'facet' inside a facet (missing 'endfacet')",
                        path, ln);
      in_facet = 1, nvx = 0;
    } else if (!strcasecmp(w, "vertex")) {
      double a, b, c;
      if (!in_facet || nvx >= 3)
        return bcs_fail(e, BCS_EINPUT, "%s:%lld: 'vertex' %s", path, ln,
                        in_facet ? "beyond the third of a facet (only triangles are supported)"
                                 : "outside a facet");
      if (sscanf(line, " %*s %lf %lf %lf", &a, &b, &c) != 3 || !isfinite(a) || !isfinite(b) ||
          !isfinite(c))
        return bcs_fail(e, BCS_EINPUT, "%s:%lld: expected 'vertex X Y Z' with three finite "
                        "numbers", path, ln);
      v[3 * nvx] = a, v[3 * nvx + 1] = b, v[3 * nvx + 2] = c;
      nvx++;
    } else if (!strcasecmp(w, "endfacet")) {
      if (!in_facet || nvx != 3)
        return bcs_fail(e, BCS_EINPUT, "%s:%lld: a facet with %d vertices (3 expected)", path, ln,
                        nvx);
      if (soup_push(sp, v)) return bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
      in_facet = 0;
    } else if (strcasecmp(w, "outer") && strcasecmp(w, "endloop") && strcasecmp(w, "solid") &&
               strcasecmp(w, "endsolid")) {
      return bcs_fail(e, BCS_EINPUT, "%s:%lld: unexpected '%s' in an ASCII STL file", path, ln, w);
    }
  }
  if (in_facet) return bcs_fail(e, BCS_EINPUT, "%s: the last facet is not closed", path);
  return BCS_OK;
}

/* Triangles of a gmsh .msh (every 2-D entity; tri3 and tri6 corners); refuses volume
 * elements (that is --mesh). */
static int read_msh(const char *path, soup *sp, bcs_err *e);

/* read_msh as a bcs_gmsh_probe callback (the triangles are dropped). */
static int msh_reader(const char *path, void *ctx, bcs_err *e) {
  (void)ctx;
  soup sp = {NULL, 0, 0};
  int rc = read_msh(path, &sp, e);
  free(sp.c);
  return rc;
}

static int read_msh(const char *path, soup *sp, bcs_err *e) {
  int ierr = 0;
  gmshInitialize(0, NULL, 0, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh could not be initialised");
  int rc = bcs_gmsh_opt("General.Terminal", 0, e);
  if (rc == BCS_OK) {
    gmshOpen(path, &ierr);
    if (ierr) {
      bcs_gmsh_fail(e, "reading");
      rc = bcs_fail(e, BCS_EINPUT, "%s: not a mesh gmsh can read: %s", path, e->msg);
    }
  }
  int *ty = NULL;
  size_t nty = 0;
  if (rc == BCS_OK) {
    gmshModelMeshGetElementTypes(&ty, &nty, 3, -1, &ierr);
    if (nty)
      rc = bcs_fail(e, BCS_EINPUT, "%s holds volume elements: give a volume mesh with --mesh, "
                    "a surface with --surface", path);
    gmshFree(ty);
  }
  size_t *nt = NULL, nn = 0, ncoord = 0, npar = 0;
  double *coord = NULL, *par = NULL;
  if (rc == BCS_OK) {
    gmshModelMeshGetNodes(&nt, &nn, &coord, &ncoord, &par, &npar, -1, -1, 0, 0, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "reading the nodes");
  }
  size_t maxt = 0;
  for (size_t i = 0; i < nn; i++) maxt = nt[i] > maxt ? nt[i] : maxt;
  long long *pos = NULL;
  if (rc == BCS_OK && maxt > 64 * nn + 1000000)
    rc = bcs_fail(e, BCS_EINPUT, "%s: node tag %zu for %zu nodes: renumber the mesh", path, maxt, nn);
  if (rc == BCS_OK && !(pos = malloc(sizeof *pos * (maxt + 1))))
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  if (rc == BCS_OK) {
    for (size_t i = 0; i <= maxt; i++) pos[i] = -1;
    for (size_t i = 0; i < nn; i++) pos[nt[i]] = (long long)i;
  }
  static const int TY[2] = {2, 9};
  for (int k = 0; rc == BCS_OK && k < 2; k++) {
    size_t *et = NULL, *en = NULL, net = 0, nen = 0;
    gmshModelMeshGetElementsByType(TY[k], &et, &net, &en, &nen, -1, 0, 1, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "reading triangles");
    size_t npe = TY[k] == 2 ? 3 : 6;
    for (size_t i = 0; rc == BCS_OK && i < net; i++) {
      double v[9];
      for (int a = 0; a < 3; a++) {
        size_t t = en[npe * i + (size_t)a];
        if (t > maxt || pos[t] < 0) {
          rc = bcs_fail(e, BCS_EINPUT, "%s: triangle %zu uses node %zu, which the file does "
                        "not define", path, et[i], t);
          break;
        }
        memcpy(v + 3 * a, coord + 3 * pos[t], 3 * sizeof *v);
      }
      if (rc == BCS_OK && soup_push(sp, v))
        rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
    }
    gmshFree(et);
    gmshFree(en);
  }
  free(pos);
  gmshFree(nt);
  gmshFree(coord);
  gmshFree(par);
  gmshFinalize(&ierr);
  return rc;
}

int bcs_trisurf_read(const char *path, double scale, bcs_trisurf *s, bcs_err *e) {
  memset(s, 0, sizeof *s);
  if (!(scale > 0)) scale = 1.0;
  FILE *f = fopen(path, "rb");
  if (!f) return bcs_fail(e, BCS_EINPUT, "'%s': cannot read it: %s", path, strerror(errno));
  size_t n = strlen(path);
  soup sp = {NULL, 0, 0};
  int rc = BCS_OK;
  if (n > 4 && !strcasecmp(path + n - 4, ".msh")) {
    fclose(f);
    /* gmsh's reader can crash on a malformed file: read it in a child first (as --mesh) */
    rc = bcs_gmsh_probe(path, msh_reader, NULL, e);
    if (!rc) rc = read_msh(path, &sp, e);
  } else if (n > 4 && !strcasecmp(path + n - 4, ".stl")) {
    unsigned char h[84];
    size_t got = fread(h, 1, 84, f);
    fseek(f, 0, SEEK_END);
    long size = ftell(f);
    uint32_t nt = 0;
    if (got == 84) memcpy(&nt, h + 80, 4);
    if (got == 84 && size == 84 + 50 * (long)nt) {
      fseek(f, 84, SEEK_SET);
      rc = read_stl_binary(f, nt, &sp, path, e);
    } else if (got >= 5 && !strncasecmp((const char *)h, "solid", 5)) {
      fseek(f, 0, SEEK_SET);
      rc = read_stl_ascii(f, &sp, path, e);
    } else {
      rc = bcs_fail(e, BCS_EINPUT, "%s: neither an ASCII STL (starts with 'solid') nor a binary "
                    "STL (84-byte header + 50 bytes per triangle; this file has %ld bytes)",
                    path, size);
    }
    fclose(f);
  } else {
    fclose(f);
    rc = bcs_fail(e, BCS_EINPUT, "'%s': accepted surface files: .stl (binary or ASCII) or .msh "
                  "(gmsh, triangles)", path);
  }
  if (rc == BCS_OK && sp.n < 4)
    rc = bcs_fail(e, BCS_EINPUT, "%s: %lld triangles: a breast surface needs many more", path,
                  sp.n);
  if (rc == BCS_OK) rc = soup_to_surf(&sp, scale, s, path, e);
  free(sp.c);
  return rc;
}

int bcs_trisurf_units(bcs_trisurf *s, const char *path, double scale, const char *units,
                      double *extent, bcs_err *e) {
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (long long i = 0; i < s->nv; i++)
    for (int d = 0; d < 3; d++) lo[d] = fmin(lo[d], s->x[3 * i + d]), hi[d] = fmax(hi[d], s->x[3 * i + d]);
  double L = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
  if (scale > 0) {
    for (long long i = 0; i < 3 * s->nv; i++) s->x[i] *= scale;
    L *= scale;
    *extent = L;
    if (!(L >= EXTENT_MIN_MM && L <= EXTENT_MAX_MM))
      return bcs_fail(e, BCS_EINPUT, "%s: with --units %s the surface is %.4g mm across; "
                      "accepted %g-%g mm (a breast): check the unit", path, units, L,
                      EXTENT_MIN_MM, EXTENT_MAX_MM);
    return BCS_OK;
  }
  *extent = L;
  if (L >= EXTENT_MIN_MM && L <= EXTENT_MAX_MM) return BCS_OK;
  const char *looks = "no length unit (mm, cm or m)", *opt = "";
  if (L * 1000 >= EXTENT_MIN_MM && L * 1000 <= EXTENT_MAX_MM) looks = "metres", opt = " --units m";
  else if (L * 10 >= EXTENT_MIN_MM && L * 10 <= EXTENT_MAX_MM) looks = "centimetres", opt = " --units cm";
  return bcs_fail(e, BCS_EINPUT, "%s: the surface is %.4g units across (bounding box), which "
                  "looks like %s: bcsplan works in millimetres (a breast is %g-%g mm across); "
                  "convert the file or give%s", path, L, looks, EXTENT_MIN_MM, EXTENT_MAX_MM,
                  *opt ? opt : " --units m|cm|mm");
}

/* ---------- topology ---------- */

typedef struct dedge {
  long long lo, hi, tri;
  int fwd; /* 1: the triangle runs lo -> hi */
} dedge;

static int dedge_cmp(const void *a, const void *b) {
  const dedge *p = a, *q = b;
  if (p->lo != q->lo) return p->lo < q->lo ? -1 : 1;
  if (p->hi != q->hi) return p->hi < q->hi ? -1 : 1;
  return p->tri < q->tri ? -1 : p->tri > q->tri;
}

static dedge *edges_of(const bcs_trisurf *s) {
  dedge *d = malloc(sizeof *d * (size_t)(3 * s->nt + 1));
  if (!d) return NULL;
  for (long long t = 0; t < s->nt; t++)
    for (int a = 0; a < 3; a++) {
      long long u = s->t[3 * t + a], v = s->t[3 * t + (a + 1) % 3];
      dedge *q = d + 3 * t + a;
      q->lo = u < v ? u : v, q->hi = u < v ? v : u, q->tri = t, q->fwd = u < v;
    }
  qsort(d, (size_t)(3 * s->nt), sizeof *d, dedge_cmp);
  return d;
}

static long long src_of(const bcs_trisurf *s, long long t) { return s->src ? s->src[t] : t; }

static long long uf_find(long long *p, long long i) {
  while (p[i] != i) i = p[i] = p[p[i]];
  return i;
}

int bcs_trisurf_check(const bcs_trisurf *s, const char *what, double extent,
                      long long *nboundary, bcs_err *e) {
  *nboundary = 0;
  const double hmin = 1e-6 * extent;
  for (long long t = 0; t < s->nt; t++) {
    const long long *c = s->t + 3 * t;
    const double *p = s->x + 3 * c[0], *q = s->x + 3 * c[1], *r = s->x + 3 * c[2];
    if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2])
      return bcs_fail(e, BCS_EINPUT, "%s: triangle %lld is degenerate: two of its corners are "
                      "the same point (%.4g, %.4g, %.4g) mm; remove it (e.g. meshfix, "
                      "MeshLab's 'remove zero-area faces')", what, src_of(s, t) + 1,
                      s->x[3 * (c[0] == c[1] || c[0] == c[2] ? c[0] : c[1])],
                      s->x[3 * (c[0] == c[1] || c[0] == c[2] ? c[0] : c[1]) + 1],
                      s->x[3 * (c[0] == c[1] || c[0] == c[2] ? c[0] : c[1]) + 2]);
    double u[3], v[3], w[3], n[3];
    sub3(q, p, u), sub3(r, p, v), sub3(r, q, w);
    cross3(u, v, n);
    double lmax = fmax(norm3(u), fmax(norm3(v), norm3(w)));
    if (!(norm3(n) / lmax > hmin))
      return bcs_fail(e, BCS_EINPUT, "%s: triangle %lld (corners (%.4g, %.4g, %.4g), (%.4g, "
                      "%.4g, %.4g), (%.4g, %.4g, %.4g) mm) is degenerate: its corners are "
                      "collinear (height %.3g mm); remove it", what, src_of(s, t) + 1, p[0], p[1],
                      p[2], q[0], q[1], q[2], r[0], r[1], r[2], norm3(n) / lmax);
  }
  dedge *d = edges_of(s);
  long long *uf = malloc(sizeof *uf * (size_t)(s->nt + 1));
  if (!d || !uf) {
    free(d), free(uf);
    return bcs_fail(e, BCS_ENOMEM, "out of memory checking %s", what);
  }
  for (long long t = 0; t < s->nt; t++) uf[t] = t;
  int rc = BCS_OK;
  long long ne = 3 * s->nt;
  for (long long i = 0; i < ne && rc == BCS_OK;) {
    long long j = i;
    while (j < ne && d[j].lo == d[i].lo && d[j].hi == d[i].hi) j++;
    const double *a = s->x + 3 * d[i].lo, *b = s->x + 3 * d[i].hi;
    if (j - i > 2)
      rc = bcs_fail(e, BCS_EINPUT, "%s: non-manifold edge from (%.4g, %.4g, %.4g) to (%.4g, "
                    "%.4g, %.4g) mm: shared by %lld triangles (%lld, %lld, %lld, ...), a surface "
                    "edge has one or two", what, a[0], a[1], a[2], b[0], b[1], b[2], j - i,
                    src_of(s, d[i].tri) + 1, src_of(s, d[i + 1].tri) + 1,
                    src_of(s, d[i + 2].tri) + 1);
    else if (j - i == 2) {
      if (d[i].fwd == d[i + 1].fwd)
        rc = bcs_fail(e, BCS_EINPUT, "%s: inconsistent orientation: triangles %lld and %lld "
                      "both run their shared edge (%.4g, %.4g, %.4g) -> (%.4g, %.4g, %.4g) mm "
                      "the same way (one of them is flipped; re-orient the surface, e.g. "
                      "MeshLab's 're-orient all faces coherently')", what,
                      src_of(s, d[i].tri) + 1, src_of(s, d[i + 1].tri) + 1, a[0], a[1], a[2],
                      b[0], b[1], b[2]);
      long long ra = uf_find(uf, d[i].tri), rb = uf_find(uf, d[i + 1].tri);
      if (ra != rb) uf[ra] = rb;
    } else
      (*nboundary)++;
    i = j;
  }
  if (rc == BCS_OK && s->nt > 0) {
    long long pieces = 0, first_other = -1, r0 = uf_find(uf, 0);
    for (long long t = 0; t < s->nt; t++)
      if (uf_find(uf, t) == t) pieces++;
    for (long long t = 0; t < s->nt && first_other < 0; t++)
      if (uf_find(uf, t) != r0) first_other = t;
    if (pieces > 1)
      rc = bcs_fail(e, BCS_EINPUT, "%s: the surface has %lld separate pieces (triangle %lld is "
                    "not connected to triangle 1 across edges): give one connected surface",
                    what, pieces, src_of(s, first_other) + 1);
  }
  free(d);
  free(uf);
  return rc;
}

int bcs_trisurf_check_self_intersection(const bcs_trisurf *s, const char *what, bcs_err *e) {
  long long cnt = 0, first[2];
  BCS_TRY(bcs_surface_self_intersections(s->x, s->nv, s->t, s->nt, &cnt, first, e));
  if (cnt) {
    const double *p = s->x + 3 * s->t[3 * first[0]], *q = s->x + 3 * s->t[3 * first[1]];
    return bcs_fail(e, BCS_EINPUT, "%s: the surface intersects itself (CGAL): %lld pairs of "
                    "triangles cross, the first triangles %lld and %lld (corners at (%.4g, %.4g, "
                    "%.4g) and (%.4g, %.4g, %.4g) mm); repair the surface", what, cnt,
                    src_of(s, first[0]) + 1, src_of(s, first[1]) + 1, p[0], p[1], p[2], q[0],
                    q[1], q[2]);
  }
  return BCS_OK;
}

int bcs_fit_plane(const double *x, const long long *idx, long long n, double point[3],
                  double normal[3], double *maxdev, bcs_err *e) {
  if (n < 3) return bcs_fail(e, BCS_EINPUT, "a plane needs at least 3 points (%lld given)", n);
  double c[3] = {0, 0, 0}, A[9] = {0}, w[3];
  for (long long i = 0; i < n; i++)
    for (int d = 0; d < 3; d++) c[d] += x[3 * idx[i] + d] / (double)n;
  for (long long i = 0; i < n; i++) {
    double r[3];
    sub3(x + 3 * idx[i], c, r);
    for (int a = 0; a < 3; a++)
      for (int b = 0; b < 3; b++) A[3 * a + b] += r[a] * r[b];
  }
  lapack_int info = LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'V', 'U', 3, A, 3, w);
  if (info != 0) return bcs_fail(e, BCS_ELIB, "LAPACKE_dsyev failed (info %d) fitting a plane", (int)info);
  /* eigenvalues ascending: column 0 is the normal */
  for (int d = 0; d < 3; d++) normal[d] = A[3 * d], point[d] = c[d];
  double nn = norm3(normal);
  for (int d = 0; d < 3; d++) normal[d] /= nn;
  *maxdev = 0;
  for (long long i = 0; i < n; i++) {
    double r[3];
    sub3(x + 3 * idx[i], c, r);
    *maxdev = fmax(*maxdev, fabs(dot3(r, normal)));
  }
  if (w[1] < 1e-6 * w[2])
    return bcs_fail(e, BCS_EINPUT, "the boundary points lie on a line: no plane can be fitted");
  return BCS_OK;
}

/* ---------- closing by the chest-wall plane ---------- */

/* Boundary vertices (each once) of s into *idx. */
static int boundary_vertices(const bcs_trisurf *s, long long **idx, long long *n, bcs_err *e) {
  dedge *d = edges_of(s);
  char *mark = calloc((size_t)s->nv + 1, 1);
  *idx = malloc(sizeof **idx * (size_t)(s->nv + 1));
  if (!d || !mark || !*idx) {
    free(d), free(mark), free(*idx);
    return bcs_fail(e, BCS_ENOMEM, "out of memory");
  }
  long long ne = 3 * s->nt;
  for (long long i = 0; i < ne;) {
    long long j = i;
    while (j < ne && d[j].lo == d[i].lo && d[j].hi == d[i].hi) j++;
    if (j - i == 1) mark[d[i].lo] = mark[d[i].hi] = 1;
    i = j;
  }
  *n = 0;
  for (long long v = 0; v < s->nv; v++)
    if (mark[v]) (*idx)[(*n)++] = v;
  free(d), free(mark);
  return BCS_OK;
}

/* Edge-point table for clipping: the new vertex on edge (lo, hi). */
typedef struct epoint {
  long long lo, hi, v;
} epoint;
typedef struct etable {
  epoint *e;
  size_t cap;
} etable;

static long long *et_slot(etable *t, long long lo, long long hi) {
  uint64_t h = (uint64_t)lo * 0x9E3779B97F4A7C15ull ^ (uint64_t)hi * 0xC2B2AE3D27D4EB4Full;
  size_t i = (size_t)(h % t->cap);
  while (t->e[i].v >= 0 && !(t->e[i].lo == lo && t->e[i].hi == hi)) i = (i + 1) % t->cap;
  t->e[i].lo = lo, t->e[i].hi = hi;
  return &t->e[i].v;
}

typedef struct growsurf {
  bcs_trisurf s;
  long long vcap, tcap;
} growsurf;

static int gs_vertex(growsurf *g, const double *p) {
  if (g->s.nv == g->vcap) {
    long long cap = 2 * g->vcap + 64;
    double *x = realloc(g->s.x, sizeof *x * 3 * (size_t)cap);
    if (!x) return BCS_ENOMEM;
    g->s.x = x, g->vcap = cap;
  }
  memcpy(g->s.x + 3 * g->s.nv++, p, 3 * sizeof *p);
  return BCS_OK;
}
static int gs_tri(growsurf *g, long long a, long long b, long long c, long long src) {
  if (g->s.nt == g->tcap) {
    long long cap = 2 * g->tcap + 64;
    long long *t = realloc(g->s.t, sizeof *t * 3 * (size_t)cap), *sr = t ? realloc(g->s.src, sizeof *sr * (size_t)cap) : NULL;
    if (t) g->s.t = t;
    if (!sr) return BCS_ENOMEM;
    g->s.src = sr, g->tcap = cap;
  }
  g->s.t[3 * g->s.nt] = a, g->s.t[3 * g->s.nt + 1] = b, g->s.t[3 * g->s.nt + 2] = c;
  g->s.src[g->s.nt++] = src;
  return BCS_OK;
}

/* Clip s at the plane (P, n): keep the part with d = (x - P).n >= 0.  Vertices with
 * |d| <= CLIP_EPS_MM, and boundary vertices with d <= BCS_CHEST_TOL_MM, are moved onto the
 * plane first.  out receives the kept surface (unused vertices dropped). */
static int clip_surface(const bcs_trisurf *s, const double *P, const double *n, bcs_trisurf *out,
                        long long *nclipped, long long *nsnapped, bcs_err *e) {
  long long *bidx = NULL, nb = 0;
  BCS_TRY(boundary_vertices(s, &bidx, &nb, e));
  double *x = malloc(sizeof *x * 3 * (size_t)(s->nv + 1)), *d = malloc(sizeof *d * (size_t)(s->nv + 1));
  if (!x || !d) {
    free(x), free(d), free(bidx);
    return bcs_fail(e, BCS_ENOMEM, "out of memory");
  }
  memcpy(x, s->x, sizeof *x * 3 * (size_t)s->nv);
  *nsnapped = 0;
  for (long long v = 0; v < s->nv; v++) {
    double r[3];
    sub3(x + 3 * v, P, r);
    d[v] = dot3(r, n);
  }
  for (long long i = 0; i < nb; i++) {
    long long v = bidx[i];
    if (d[v] > CLIP_EPS_MM && d[v] <= BCS_CHEST_TOL_MM) (*nsnapped)++;
    if (d[v] > 0 && d[v] <= BCS_CHEST_TOL_MM) d[v] = 0.0; /* moved onto the plane below */
  }
  free(bidx);
  for (long long v = 0; v < s->nv; v++) {
    if (fabs(d[v]) <= CLIP_EPS_MM) d[v] = 0.0;
    if (d[v] == 0.0) {
      double r[3];
      sub3(x + 3 * v, P, r);
      double dd = dot3(r, n);
      for (int k = 0; k < 3; k++) x[3 * v + k] -= dd * n[k];
    }
  }
  growsurf g;
  memset(&g, 0, sizeof g);
  int rc = BCS_OK;
  long long *vmap = malloc(sizeof *vmap * (size_t)(s->nv + 1));
  etable et = {NULL, (size_t)(2 * s->nt + 64)};
  et.e = malloc(sizeof *et.e * et.cap);
  if (!vmap || !et.e) rc = bcs_fail(e, BCS_ENOMEM, "out of memory");
  for (size_t i = 0; rc == BCS_OK && i < et.cap; i++) et.e[i].v = -1;
  for (long long v = 0; rc == BCS_OK && v < s->nv; v++) vmap[v] = -1;
  *nclipped = 0;
  for (long long t = 0; rc == BCS_OK && t < s->nt; t++) {
    const long long *c = s->t + 3 * t;
    int nf = 0, nbk = 0;
    for (int a = 0; a < 3; a++) nf += d[c[a]] > 0, nbk += d[c[a]] < 0;
    if (nf == 0) { /* entirely behind or in the plane */
      (*nclipped)++;
      continue;
    }
    if (nbk) (*nclipped)++;
    /* Sutherland-Hodgman against d >= 0: polygon of at most 4 vertices (new ids) */
    long long poly[4];
    int np = 0;
    for (int a = 0; a < 3 && rc == BCS_OK; a++) {
      long long u = c[a], w = c[(a + 1) % 3];
      if (d[u] >= 0) {
        if (vmap[u] < 0) {
          vmap[u] = g.s.nv;
          if (gs_vertex(&g, x + 3 * u)) rc = BCS_ENOMEM;
        }
        poly[np++] = vmap[u];
      }
      if ((d[u] > 0 && d[w] < 0) || (d[u] < 0 && d[w] > 0)) {
        long long lo = u < w ? u : w, hi = u < w ? w : u;
        long long *slot = et_slot(&et, lo, hi);
        if (*slot < 0) {
          double f = d[lo] / (d[lo] - d[hi]), p[3];
          for (int k = 0; k < 3; k++) p[k] = x[3 * lo + k] + f * (x[3 * hi + k] - x[3 * lo + k]);
          double r[3];
          sub3(p, P, r);
          double dd = dot3(r, n);
          for (int k = 0; k < 3; k++) p[k] -= dd * n[k];
          *slot = g.s.nv;
          if (gs_vertex(&g, p)) rc = BCS_ENOMEM;
        }
        poly[np++] = *slot;
      }
    }
    for (int k = 1; rc == BCS_OK && k + 1 < np; k++)
      if (gs_tri(&g, poly[0], poly[k], poly[k + 1], src_of(s, t))) rc = BCS_ENOMEM;
  }
  if (rc == BCS_ENOMEM) rc = bcs_fail(e, BCS_ENOMEM, "out of memory clipping the surface");
  free(vmap), free(et.e), free(x), free(d);
  if (rc) {
    bcs_trisurf_free(&g.s);
    return rc;
  }
  *out = g.s;
  return BCS_OK;
}

/* The single boundary loop of s, in the triangles' direction: *loop (vertex ids), *n. */
static int boundary_loop(const bcs_trisurf *s, const char *what, long long **loop, long long *n,
                         bcs_err *e) {
  dedge *d = edges_of(s);
  long long *next = malloc(sizeof *next * (size_t)(s->nv + 1));
  *loop = malloc(sizeof **loop * (size_t)(s->nv + 1));
  if (!d || !next || !*loop) {
    free(d), free(next), free(*loop);
    return bcs_fail(e, BCS_ENOMEM, "out of memory");
  }
  for (long long v = 0; v < s->nv; v++) next[v] = -1;
  long long ne = 3 * s->nt, nbe = 0, start = -1;
  int rc = BCS_OK;
  for (long long i = 0; i < ne && rc == BCS_OK;) {
    long long j = i;
    while (j < ne && d[j].lo == d[i].lo && d[j].hi == d[i].hi) j++;
    if (j - i == 1) {
      long long a = d[i].fwd ? d[i].lo : d[i].hi, b = d[i].fwd ? d[i].hi : d[i].lo;
      if (next[a] >= 0) {
        const double *p = s->x + 3 * a;
        rc = bcs_fail(e, BCS_EINPUT, "%s: the open boundary passes twice through the vertex "
                      "(%.4g, %.4g, %.4g) mm (two holes touching there): it cannot be closed "
                      "by one chest-wall plane", what, p[0], p[1], p[2]);
      }
      next[a] = b;
      nbe++;
      if (start < 0) start = a;
    }
    i = j;
  }
  *n = 0;
  if (rc == BCS_OK && nbe == 0)
    rc = bcs_fail(e, BCS_EINPUT, "%s: nothing of the surface lies behind or on the chest-wall "
                  "plane: the surface stays closed, so the plane does not cut it; check "
                  "--chest-point / --chest-normal", what);
  if (rc == BCS_OK) {
    long long v = start;
    do {
      (*loop)[(*n)++] = v;
      v = next[v];
    } while (v >= 0 && v != start && *n <= nbe);
    if (*n != nbe) {
      const double *p = s->x + 3 * start;
      rc = bcs_fail(e, BCS_EINPUT, "%s: after closing by the chest-wall plane the surface has "
                    "several open boundaries (holes); the one through (%.4g, %.4g, %.4g) mm has "
                    "%lld of the %lld boundary edges: it cannot be closed by one plane; fill "
                    "the holes or move the plane", what, p[0], p[1], p[2], *n, nbe);
    }
  }
  free(d), free(next);
  if (rc) free(*loop), *loop = NULL;
  return rc;
}

/* Orthonormal e1, e2 completing n. */
static void plane_frame(const double *n, double *e1, double *e2) {
  double a[3] = {1, 0, 0};
  if (fabs(n[0]) > 0.9) a[0] = 0, a[1] = 1;
  cross3(n, a, e1);
  double l = norm3(e1);
  for (int i = 0; i < 3; i++) e1[i] /= l;
  cross3(n, e1, e2);
}

static int seg_cross(const double *a, const double *b, const double *c, const double *d) {
  double d1 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
  double d2 = (b[0] - a[0]) * (d[1] - a[1]) - (b[1] - a[1]) * (d[0] - a[0]);
  double d3 = (d[0] - c[0]) * (a[1] - c[1]) - (d[1] - c[1]) * (a[0] - c[0]);
  double d4 = (d[0] - c[0]) * (b[1] - c[1]) - (d[1] - c[1]) * (b[0] - c[0]);
  return ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
}

/* The rim in plane coordinates must be a simple polygon. */
static int check_rim(const bcs_trisurf *s, const long long *loop, long long n, const double *P,
                     const double *nrm, const char *what, bcs_err *e) {
  double e1[3], e2[3];
  plane_frame(nrm, e1, e2);
  double *q = malloc(sizeof *q * 2 * (size_t)(n + 1));
  if (!q) return bcs_fail(e, BCS_ENOMEM, "out of memory");
  for (long long i = 0; i < n; i++) {
    double r[3];
    sub3(s->x + 3 * loop[i], P, r);
    q[2 * i] = dot3(r, e1), q[2 * i + 1] = dot3(r, e2);
  }
  int rc = BCS_OK;
  for (long long i = 0; i < n && rc == BCS_OK; i++)
    for (long long j = i + 2; j < n && rc == BCS_OK; j++) {
      if (i == 0 && j == n - 1) continue;
      if (seg_cross(q + 2 * i, q + 2 * ((i + 1) % n), q + 2 * j, q + 2 * ((j + 1) % n))) {
        const double *p = s->x + 3 * loop[i];
        rc = bcs_fail(e, BCS_EINPUT, "%s: the rim where the surface meets the chest-wall plane "
                      "crosses itself near (%.4g, %.4g, %.4g) mm: the base cannot be closed by "
                      "a plane there; check the plane", what, p[0], p[1], p[2]);
      }
    }
  free(q);
  return rc;
}

/* Volume enclosed by s + the fan of the rim from its centroid (signed, >0 outward). */
static double closed_volume(const bcs_trisurf *s, const long long *loop, long long n) {
  double v = 0, c[3] = {0, 0, 0};
  for (long long t = 0; t < s->nt; t++) {
    const double *p = s->x + 3 * s->t[3 * t], *q = s->x + 3 * s->t[3 * t + 1], *r = s->x + 3 * s->t[3 * t + 2];
    double qr[3];
    cross3(q, r, qr);
    v += dot3(p, qr) / 6.0;
  }
  for (long long i = 0; i < n; i++)
    for (int k = 0; k < 3; k++) c[k] += s->x[3 * loop[i] + k] / (double)n;
  /* the base closes the loop run backwards: triangles (c, loop[i+1], loop[i]) */
  for (long long i = 0; i < n; i++) {
    const double *a = s->x + 3 * loop[(i + 1) % n], *b = s->x + 3 * loop[i];
    double ab[3];
    cross3(a, b, ab);
    v += dot3(c, ab) / 6.0;
  }
  return v;
}

/* Generalised winding number of the closed surface (s + rim fan) at p: 1 inside, 0 outside. */
static double winding(const bcs_trisurf *s, const long long *loop, long long n, const double *p) {
  double w = 0, c[3] = {0, 0, 0};
  for (long long i = 0; i < n; i++)
    for (int k = 0; k < 3; k++) c[k] += s->x[3 * loop[i] + k] / (double)n;
  long long total = s->nt + n;
  for (long long t = 0; t < total; t++) {
    const double *A, *B, *C;
    if (t < s->nt) A = s->x + 3 * s->t[3 * t], B = s->x + 3 * s->t[3 * t + 1], C = s->x + 3 * s->t[3 * t + 2];
    else A = c, B = s->x + 3 * loop[(t - s->nt + 1) % n], C = s->x + 3 * loop[t - s->nt];
    double a[3], b[3], cc[3], bc[3];
    sub3(A, p, a), sub3(B, p, b), sub3(C, p, cc);
    double la = norm3(a), lb = norm3(b), lc = norm3(cc);
    cross3(b, cc, bc);
    double num = dot3(a, bc);
    double den = la * lb * lc + dot3(a, b) * lc + dot3(a, cc) * lb + dot3(b, cc) * la;
    w += 2.0 * atan2(num, den);
  }
  return w / (4.0 * M_PI);
}

static void flip(bcs_trisurf *s) {
  for (long long t = 0; t < s->nt; t++) {
    long long k = s->t[3 * t + 1];
    s->t[3 * t + 1] = s->t[3 * t + 2], s->t[3 * t + 2] = k;
  }
}

/* ---------- cavity ---------- */

/* Icosphere of level L projected onto the unit sphere. */
static int icosphere(int L, bcs_trisurf *s, bcs_err *e) {
  memset(s, 0, sizeof *s);
  const double t = (1.0 + sqrt(5.0)) / 2.0;
  double v0[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                      {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  long long f0[20][3] = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9},
                         {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2},
                         {3, 2, 6}, {3, 6, 8}, {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10},
                         {8, 6, 7}, {9, 8, 1}};
  long long nt = 20, nv = 12;
  for (int l = 0; l < L; l++) nt *= 4;
  long long vcap = 12 + 3 * nt / 2 + 16;
  s->x = malloc(sizeof *s->x * 3 * (size_t)vcap);
  s->t = malloc(sizeof *s->t * 3 * (size_t)nt);
  long long *tmp = malloc(sizeof *tmp * 3 * (size_t)nt);
  etable et = {NULL, (size_t)(4 * nt + 64)};
  et.e = malloc(sizeof *et.e * et.cap);
  if (!s->x || !s->t || !tmp || !et.e) {
    free(tmp), free(et.e), bcs_trisurf_free(s);
    return bcs_fail(e, BCS_ENOMEM, "out of memory");
  }
  for (int i = 0; i < 12; i++) {
    double l = norm3(v0[i]);
    for (int k = 0; k < 3; k++) s->x[3 * i + k] = v0[i][k] / l;
  }
  for (int i = 0; i < 20; i++)
    for (int k = 0; k < 3; k++) s->t[3 * i + k] = f0[i][k];
  long long cur = 20;
  for (int l = 0; l < L; l++) {
    for (size_t i = 0; i < et.cap; i++) et.e[i].v = -1;
    long long k = 0;
    for (long long f = 0; f < cur; f++) {
      long long c[3] = {s->t[3 * f], s->t[3 * f + 1], s->t[3 * f + 2]}, m[3];
      for (int a = 0; a < 3; a++) {
        long long u = c[a], w = c[(a + 1) % 3], lo = u < w ? u : w, hi = u < w ? w : u;
        long long *slot = et_slot(&et, lo, hi);
        if (*slot < 0) {
          double p[3];
          for (int q = 0; q < 3; q++) p[q] = 0.5 * (s->x[3 * lo + q] + s->x[3 * hi + q]);
          double ln = norm3(p);
          for (int q = 0; q < 3; q++) s->x[3 * nv + q] = p[q] / ln;
          *slot = nv++;
        }
        m[a] = *slot;
      }
      long long T[4][3] = {{c[0], m[0], m[2]}, {m[0], c[1], m[1]}, {m[2], m[1], c[2]}, {m[0], m[1], m[2]}};
      for (int q = 0; q < 4; q++, k++)
        for (int a = 0; a < 3; a++) tmp[3 * k + a] = T[q][a];
    }
    cur = k;
    memcpy(s->t, tmp, sizeof *tmp * 3 * (size_t)cur);
  }
  s->nv = nv, s->nt = cur;
  free(tmp), free(et.e);
  return BCS_OK;
}

/* ---------- gmsh ---------- */

typedef struct size_ctx {
  void *skin, *cavity; /* closest-point trees */
  double hc, hs, hf;
} size_ctx;

static double threshold(double d, double hmin, double hmax) {
  double dmin = 0.5 * hmin;
  if (d <= dmin) return hmin;
  double h = hmin + GROWTH * (d - dmin);
  return h < hmax ? h : hmax;
}

static double size_cb(int dim, int tag, double x, double y, double z, void *data) {
  (void)dim, (void)tag;
  const size_ctx *c = data;
  double p[3] = {x, y, z};
  double h = threshold(bcs_surface_tree_distance(c->skin, p), c->hs, c->hf);
  if (c->cavity) h = fmin(h, threshold(bcs_surface_tree_distance(c->cavity, p), c->hc, c->hf));
  return h;
}

static int add_discrete(const bcs_trisurf *s, size_t node0, size_t elem0, bcs_err *e) {
  int ierr = 0;
  int tag = gmshModelAddDiscreteEntity(2, -1, NULL, 0, &ierr);
  if (ierr) return bcs_gmsh_fail(e, "adding a discrete surface");
  size_t *nt = malloc(sizeof *nt * (size_t)(s->nv + 1)), *et = malloc(sizeof *et * (size_t)(s->nt + 1)),
         *en = malloc(sizeof *en * 3 * (size_t)(s->nt + 1));
  int rc = BCS_OK;
  if (!nt || !et || !en) rc = bcs_fail(e, BCS_ENOMEM, "out of memory");
  if (rc == BCS_OK) {
    for (long long i = 0; i < s->nv; i++) nt[i] = node0 + (size_t)i;
    for (long long i = 0; i < s->nt; i++) {
      et[i] = elem0 + (size_t)i;
      for (int a = 0; a < 3; a++) en[3 * i + a] = node0 + (size_t)s->t[3 * i + a];
    }
    gmshModelMeshAddNodes(2, tag, nt, (size_t)s->nv, s->x, 3 * (size_t)s->nv, NULL, 0, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "adding surface nodes");
  }
  if (rc == BCS_OK) {
    gmshModelMeshAddElementsByType(tag, 2, et, (size_t)s->nt, en, 3 * (size_t)s->nt, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "adding surface triangles");
  }
  free(nt), free(et), free(en);
  return rc;
}

/* One node coordinate of surface entity tag. */
static int surface_node(int tag, double p[3], bcs_err *e) {
  int ierr = 0;
  size_t *nt = NULL, nn = 0, nc = 0, np = 0;
  double *c = NULL, *par = NULL;
  gmshModelMeshGetNodes(&nt, &nn, &c, &nc, &par, &np, 2, tag, 1, 0, &ierr);
  int rc = BCS_OK;
  if (ierr || nn == 0) rc = bcs_fail(e, BCS_ELIB, "gmsh: surface %d has no nodes", tag);
  else memcpy(p, c, 3 * sizeof *p);
  gmshFree(nt), gmshFree(c), gmshFree(par);
  return rc;
}

/* Build the model, mesh it and write it to msh_path with physical groups breast / cavity /
 * chest_wall and the surface group clamp. */
static int gmsh_build(const bcs_trisurf *skin, const long long *loop, long long nloop,
                      const bcs_trisurf *cav, const double *P, const double *n, size_ctx *sz,
                      int order, int verbose, const char *msh_path, bcs_err *e) {
  int ierr = 0, rc = BCS_OK;
  gmshInitialize(0, NULL, 0, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh could not be initialised");
#define OPT(name, v) \
  if (rc == BCS_OK) rc = bcs_gmsh_opt(name, v, e)
  OPT("General.Terminal", verbose ? 1 : 0);
  OPT("General.Verbosity", verbose ? 4 : 1);
  OPT("General.NumThreads", 1);
  OPT("Mesh.MaxNumThreads1D", 1);
  OPT("Mesh.MaxNumThreads2D", 1);
  OPT("Mesh.MaxNumThreads3D", 1);
  OPT("Mesh.Algorithm", 6);
  OPT("Mesh.Algorithm3D", 1);
  OPT("Mesh.Optimize", 1);
  OPT("Mesh.OptimizeThreshold", 0.5);
  OPT("Mesh.MeshSizeFromPoints", 0);
  OPT("Mesh.MeshSizeFromCurvature", 0);
  OPT("Mesh.MeshSizeExtendFromBoundary", 0);
  OPT("Mesh.MeshSizeMin", 0.5 * fmin(sz->hc, sz->hs));
  OPT("Mesh.MeshSizeMax", sz->hf);
  OPT("Mesh.RandomSeed", 1);
  OPT("Mesh.MshFileVersion", 4.1);
  OPT("Mesh.Binary", 0);
  OPT("Mesh.SaveAll", 0);
#undef OPT
  if (rc == BCS_OK) gmshModelAdd("bcsplan-surface", &ierr);
  if (rc == BCS_OK) rc = add_discrete(skin, 1, 1, e);
  if (rc == BCS_OK && cav) rc = add_discrete(cav, 1 + (size_t)skin->nv, 1 + (size_t)skin->nt, e);
  if (rc == BCS_OK) {
    /* angle 40 degrees: a breast has no sharp edges, so the skin stays a few large patches */
    gmshModelMeshClassifySurfaces(40.0 * M_PI / 180.0, 1, 1, M_PI, 0, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "classifying the surface triangles");
  }
  if (rc == BCS_OK) {
    gmshModelMeshCreateGeometry(NULL, 0, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "reparametrising the surfaces");
  }
  int *ents = NULL;
  size_t nents = 0;
  int skinS[256], cavS[256], ns = 0, nc = 0;
  if (rc == BCS_OK) {
    gmshModelGetEntities(&ents, &nents, 2, &ierr);
    for (size_t i = 0; rc == BCS_OK && i + 1 < nents; i += 2) {
      double p[3];
      rc = surface_node(ents[i + 1], p, e);
      if (rc) break;
      int is_cav = sz->cavity && bcs_surface_tree_distance(sz->cavity, p) < 1e-3;
      if ((is_cav ? nc : ns) >= 256) rc = bcs_fail(e, BCS_EMESH, "too many surface patches");
      else if (is_cav) cavS[nc++] = ents[i + 1];
      else skinS[ns++] = ents[i + 1];
    }
    gmshFree(ents);
  }
  if (rc == BCS_OK && (ns == 0 || (cav && nc == 0)))
    rc = bcs_fail(e, BCS_EMESH, "gmsh's surface classification found %d skin and %d cavity "
                  "patches", ns, nc);
  int rim[512], nr = 0;
  if (rc == BCS_OK) {
    int dts[512];
    for (int i = 0; i < ns; i++) dts[2 * i] = 2, dts[2 * i + 1] = skinS[i];
    int *bd = NULL;
    size_t nbd = 0;
    gmshModelGetBoundary(dts, 2 * (size_t)ns, &bd, &nbd, 1, 1, 0, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "finding the rim curves");
    for (size_t i = 0; rc == BCS_OK && i + 1 < nbd && nr < 512; i += 2) rim[nr++] = bd[i + 1];
    gmshFree(bd);
    if (rc == BCS_OK && nr == 0) rc = bcs_fail(e, BCS_EMESH, "gmsh found no rim curve");
  }
  /* base and slab in the plane frame */
  double e1[3], e2[3];
  plane_frame(n, e1, e2);
  double lo1 = INFINITY, hi1 = -INFINITY, lo2 = INFINITY, hi2 = -INFINITY;
  for (long long i = 0; i < nloop; i++) {
    double r[3];
    sub3(skin->x + 3 * loop[i], P, r);
    lo1 = fmin(lo1, dot3(r, e1)), hi1 = fmax(hi1, dot3(r, e1));
    lo2 = fmin(lo2, dot3(r, e2)), hi2 = fmax(hi2, dot3(r, e2));
  }
  double c1 = 0.5 * (lo1 + hi1), c2 = 0.5 * (lo2 + hi2);
  double half = 0.5 * fmax(hi1 - lo1, hi2 - lo2) + SLAB_RIM_MM;
  int V[3] = {0, 0, 0}; /* breast, cavity, chest */
  int clampS[5];
  if (rc == BCS_OK) {
    int rl = gmshModelGeoAddCurveLoop(rim, (size_t)nr, -1, 1, &ierr);
    int base = ierr ? 0 : gmshModelGeoAddPlaneSurface(&rl, 1, -1, &ierr);
    int Pt[8];
    for (int k = 0; k < 8 && !ierr; k++) {
      double a = c1 + ((k & 1) ? half : -half), b = c2 + ((k & 2) ? half : -half);
      double h = (k & 4) ? 0.0 : -SLAB_DEPTH_MM, q[3];
      for (int i = 0; i < 3; i++) q[i] = P[i] + a * e1[i] + b * e2[i] + h * n[i];
      Pt[k] = gmshModelGeoAddPoint(q[0], q[1], q[2], 0.0, -1, &ierr);
    }
    static const int LN[12][2] = {{0, 1}, {1, 3}, {3, 2}, {2, 0}, {4, 5}, {5, 7},
                                  {7, 6}, {6, 4}, {0, 4}, {1, 5}, {3, 7}, {2, 6}};
    int L[12];
    for (int k = 0; k < 12 && !ierr; k++) L[k] = gmshModelGeoAddLine(Pt[LN[k][0]], Pt[LN[k][1]], -1, &ierr);
    int loops[6][4] = {{L[0], L[1], L[2], L[3]},   {L[4], L[5], L[6], L[7]},
                       {L[0], L[9], -L[4], -L[8]}, {L[1], L[10], -L[5], -L[9]},
                       {L[2], L[11], -L[6], -L[10]}, {L[3], L[8], -L[7], -L[11]}};
    int CL[6], S[7];
    for (int k = 0; k < 6 && !ierr; k++) CL[k] = gmshModelGeoAddCurveLoop(loops[k], 4, -1, 0, &ierr);
    int topw[2] = {CL[1], rl};
    if (!ierr) S[0] = gmshModelGeoAddPlaneSurface(&CL[0], 1, -1, &ierr);
    if (!ierr) S[1] = gmshModelGeoAddPlaneSurface(topw, 2, -1, &ierr);
    for (int k = 2; k < 6 && !ierr; k++) S[k] = gmshModelGeoAddPlaneSurface(&CL[k], 1, -1, &ierr);
    S[6] = base;
    clampS[0] = S[0];
    for (int k = 2; k < 6; k++) clampS[k - 1] = S[k];
    int sl = ierr ? 0 : gmshModelGeoAddSurfaceLoop(S, 7, -1, &ierr);
    if (!ierr) V[2] = gmshModelGeoAddVolume(&sl, 1, -1, &ierr);
    int bs[260];
    for (int i = 0; i < ns; i++) bs[i] = skinS[i];
    bs[ns] = base;
    int bl = ierr ? 0 : gmshModelGeoAddSurfaceLoop(bs, (size_t)ns + 1, -1, &ierr);
    int cl = 0;
    if (cav && !ierr) cl = gmshModelGeoAddSurfaceLoop(cavS, (size_t)nc, -1, &ierr);
    int bw[2] = {bl, cl};
    if (!ierr) V[0] = gmshModelGeoAddVolume(bw, cav ? 2 : 1, -1, &ierr);
    if (cav && !ierr) V[1] = gmshModelGeoAddVolume(&cl, 1, -1, &ierr);
    if (!ierr) gmshModelGeoSynchronize(&ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "building the breast, cavity and chest-wall volumes");
  }
  if (rc == BCS_OK) {
    gmshModelMeshSetSizeCallback(size_cb, sz, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "setting the mesh size callback");
  }
  if (rc == BCS_OK) {
    gmshModelMeshGenerate(3, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "generating the 3-D mesh of the surface's volume");
  }
  if (rc == BCS_OK && order == 2) { /* tet10: edge nodes on the (reparametrised) surfaces */
    rc = bcs_gmsh_opt("Mesh.SecondOrderLinear", 0, e);
    if (rc == BCS_OK) rc = bcs_gmsh_opt("Mesh.HighOrderOptimize", 0, e);
    if (rc == BCS_OK) gmshModelMeshSetOrder(2, &ierr);
    if (rc == BCS_OK && ierr) rc = bcs_gmsh_fail(e, "raising the mesh to second order");
  }
  static const char *VN[3] = {"breast", "cavity", "chest_wall"};
  for (int k = 0; rc == BCS_OK && k < 3; k++) {
    if (!V[k]) continue;
    gmshModelAddPhysicalGroup(3, &V[k], 1, k + 1, &ierr);
    if (!ierr) gmshModelSetPhysicalName(3, k + 1, VN[k], &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "adding a physical group");
  }
  if (rc == BCS_OK) {
    gmshModelAddPhysicalGroup(2, clampS, 5, 3, &ierr);
    if (!ierr) gmshModelSetPhysicalName(2, 3, "clamp", &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "adding the clamp group");
  }
  if (rc == BCS_OK) {
    gmshWrite(msh_path, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "writing the temporary mesh");
  }
  gmshFinalize(&ierr);
  return rc;
}

/* ---------- the whole path ---------- */

/* Read + units + topology + (closed required?) for one file. */
static int load_checked(const char *path, const char *what, double scale, const char *units,
                        int detect_units, bcs_trisurf *s, double *extent, long long *nbnd,
                        bcs_err *e) {
  BCS_TRY(bcs_trisurf_read(path, 1.0, s, e));
  int rc = BCS_OK;
  if (detect_units) rc = bcs_trisurf_units(s, what, scale, units, extent, e);
  else if (scale > 0)
    for (long long i = 0; i < 3 * s->nv; i++) s->x[i] *= scale;
  if (rc == BCS_OK) rc = bcs_trisurf_check(s, what, *extent, nbnd, e);
  if (rc) bcs_trisurf_free(s);
  return rc;
}

int bcs_surface_mesh(const bcs_surface_opts *o, bcs_mesh *m, bcs_surface_info *si, bcs_err *e) {
  bcs_surface_info local;
  if (!si) si = &local;
  memset(si, 0, sizeof *si);
  memset(m, 0, sizeof *m);
  double t0 = bcs_wtime();
  char what[1100], cwhat[1100];
  if (o->input && o->input_what[0]) snprintf(what, sizeof what, "%s", o->input_what);
  else snprintf(what, sizeof what, "--surface %s", o->file);
  snprintf(cwhat, sizeof cwhat, "--cavity-surface %s", o->cavity_file);
  bcs_trisurf S, C, cav;
  memset(&S, 0, sizeof S), memset(&C, 0, sizeof C), memset(&cav, 0, sizeof cav);
  long long nb = 0, *bidx = NULL, *loop = NULL, nloop = 0;
  void *tskin = NULL, *tcav = NULL;
  char tmp[4200] = "";
  if (o->input) { /* a copy: clipping and turning work on it */
    const bcs_trisurf *in = o->input;
    S.nv = in->nv, S.nt = in->nt;
    S.x = malloc(sizeof *S.x * 3 * (size_t)(in->nv + 1));
    S.t = malloc(sizeof *S.t * 3 * (size_t)(in->nt + 1));
    S.src = malloc(sizeof *S.src * (size_t)(in->nt + 1));
    if (!S.x || !S.t || !S.src) {
      bcs_trisurf_free(&S);
      return bcs_fail(e, BCS_ENOMEM, "out of memory copying the surface");
    }
    memcpy(S.x, in->x, sizeof *S.x * 3 * (size_t)in->nv);
    memcpy(S.t, in->t, sizeof *S.t * 3 * (size_t)in->nt);
    for (long long t = 0; t < in->nt; t++) S.src[t] = in->src ? in->src[t] : t;
    int r0 = bcs_trisurf_units(&S, what, 0.0, "mm", &si->extent_mm, e);
    if (r0 == BCS_OK) r0 = bcs_trisurf_check(&S, what, si->extent_mm, &nb, e);
    if (r0) {
      bcs_trisurf_free(&S);
      return r0;
    }
  } else
    BCS_TRY(load_checked(o->file, what, o->scale, o->units, 1, &S, &si->extent_mm, &nb, e));
  si->nv_in = S.nv, si->nt_in = S.nt;
  int rc = BCS_OK;
  double P[3] = {0, 0, 0}, n[3] = {0, 0, 1};
  if (o->have_chest) {
    double l = norm3(o->chest_normal);
    for (int k = 0; k < 3; k++) P[k] = o->chest_point[k] * (o->scale > 0 ? o->scale : 1.0),
                                n[k] = o->chest_normal[k] / l;
  }
  si->closed_input = nb == 0;
  if (nb == 0) { /* closed: drop the base triangles lying in the given plane */
    if (!o->have_chest)
      rc = bcs_fail(e, BCS_EINPUT, "%s is a closed surface: give the chest-wall plane that "
                    "holds its base with --chest-point X:Y:Z --chest-normal NX:NY:NZ (a plane "
                    "is fitted only to an open surface's boundary)", what);
    long long k = 0;
    for (long long t = 0; rc == BCS_OK && t < S.nt; t++) {
      int flat = 1;
      for (int a = 0; a < 3; a++) {
        double r[3];
        sub3(S.x + 3 * S.t[3 * t + a], P, r);
        flat &= fabs(dot3(r, n)) <= BASE_FLAT_MM;
      }
      if (flat) continue;
      memmove(S.t + 3 * k, S.t + 3 * t, 3 * sizeof *S.t);
      S.src[k++] = S.src[t];
    }
    /* a base not in the plane: the clip below cuts the surface where it crosses the plane
     * (and refuses a surface the plane does not cut) */
    S.nt = k;
  } else if (!o->have_chest) { /* fit the plane to the open boundary */
    rc = boundary_vertices(&S, &bidx, &nb, e);
    if (rc == BCS_OK) rc = bcs_fit_plane(S.x, bidx, nb, P, n, &si->fit_max_mm, e);
    if (rc == BCS_OK) {
      double c[3] = {0, 0, 0}, r[3];
      for (long long v = 0; v < S.nv; v++)
        for (int k = 0; k < 3; k++) c[k] += S.x[3 * v + k] / (double)S.nv;
      sub3(c, P, r);
      if (dot3(r, n) < 0)
        for (int k = 0; k < 3; k++) n[k] = -n[k];
      si->plane_fitted = 1;
      if (si->fit_max_mm > BCS_CHEST_TOL_MM)
        rc = bcs_fail(e, BCS_EINPUT, "%s: the open boundary is not planar: it is up to %.2f mm "
                      "from its least-squares plane (more than %.1f mm), so the surface cannot "
                      "be closed by a fitted chest wall; give the plane with --chest-point "
                      "X:Y:Z --chest-normal NX:NY:NZ (the part behind it is cut away)", what,
                      si->fit_max_mm, BCS_CHEST_TOL_MM);
    }
    free(bidx);
  }
  for (int k = 0; k < 3; k++) si->plane[k] = P[k], si->plane[3 + k] = n[k];
  if (rc == BCS_OK) rc = clip_surface(&S, P, n, &C, &si->nclipped, &si->nsnapped, e);
  if (rc == BCS_OK && C.nt < 4)
    rc = bcs_fail(e, BCS_EINPUT, "%s: nothing of the surface lies in front of the chest-wall "
                  "plane (point (%.4g, %.4g, %.4g), normal (%.4g, %.4g, %.4g) into the "
                  "breast); check the plane and its normal's sign", what, P[0], P[1], P[2], n[0],
                  n[1], n[2]);
  if (rc == BCS_OK) rc = bcs_trisurf_check(&C, what, si->extent_mm, &nb, e);
  if (rc == BCS_OK) rc = boundary_loop(&C, what, &loop, &nloop, e);
  for (long long i = 0; rc == BCS_OK && i < nloop; i++) {
    double r[3];
    sub3(C.x + 3 * loop[i], P, r);
    double d = dot3(r, n);
    if (fabs(d) > 1e-6 * si->extent_mm) {
      const double *p = C.x + 3 * loop[i];
      rc = bcs_fail(e, BCS_EINPUT, "%s: the open boundary is %.2f mm in front of the chest-wall "
                    "plane at (%.4g, %.4g, %.4g) mm (more than %.1f mm): the surface cannot be "
                    "closed by that plane; extend the surface to the chest wall or move the "
                    "plane", what, d, p[0], p[1], p[2], BCS_CHEST_TOL_MM);
    }
  }
  if (rc == BCS_OK) rc = check_rim(&C, loop, nloop, P, n, what, e);
  if (rc == BCS_OK) rc = bcs_trisurf_check_self_intersection(&C, what, e);
  if (rc == BCS_OK) {
    double v = closed_volume(&C, loop, nloop);
    if (v < 0) { /* inward: turn every triangle and the loop */
      flip(&C);
      for (long long i = 0; i < nloop / 2; i++) {
        long long k = loop[i];
        loop[i] = loop[nloop - 1 - i], loop[nloop - 1 - i] = k;
      }
      v = -v;
    }
    si->breast_volume_surface_mm3 = v;
  }
  /* the cavity */
  int have_cav = o->have_cavity || o->cavity_file[0], order = 1;
  if (rc == BCS_OK && o->have_cavity && o->cavity_file[0])
    rc = bcs_fail(e, BCS_EINPUT, "give the cavity either as an ellipsoid (--cavity-centre, "
                  "--cavity-semi-axes) or as --cavity-surface FILE, not both");
  if (rc == BCS_OK && o->have_cavity) {
    rc = icosphere(ICO_LEVEL, &cav, e);
    double Q[9], sc = o->scale > 0 ? o->scale : 1.0;
    bcs_rotation_matrix(o->rot_axis, o->rot_deg, Q);
    for (long long v = 0; rc == BCS_OK && v < cav.nv; v++) {
      double l[3], *x = cav.x + 3 * v;
      for (int k = 0; k < 3; k++) l[k] = o->cavity_semi_axes[k] * sc * x[k];
      for (int k = 0; k < 3; k++)
        x[k] = o->cavity_centre[k] * sc + Q[3 * k] * l[0] + Q[3 * k + 1] * l[1] + Q[3 * k + 2] * l[2];
    }
  } else if (rc == BCS_OK && o->cavity_file[0]) {
    double ext = si->extent_mm;
    rc = load_checked(o->cavity_file, cwhat, o->scale, o->units, 0, &cav, &ext, &nb, e);
    if (rc == BCS_OK && nb)
      rc = bcs_fail(e, BCS_EINPUT, "%s: the cavity surface is open (%lld boundary edges): a "
                    "cavity must be a closed surface", cwhat, nb);
    if (rc == BCS_OK) rc = bcs_trisurf_check_self_intersection(&cav, cwhat, e);
  }
  if (rc == BCS_OK && have_cav) {
    double v = 0;
    for (long long t = 0; t < cav.nt; t++) {
      const double *p = cav.x + 3 * cav.t[3 * t], *q = cav.x + 3 * cav.t[3 * t + 1], *r = cav.x + 3 * cav.t[3 * t + 2];
      double qr[3];
      cross3(q, r, qr);
      v += dot3(p, qr) / 6.0;
    }
    if (v < 0) flip(&cav), v = -v;
    si->cavity_volume_surface_mm3 = v;
  }
  if (rc == BCS_OK && !(tskin = bcs_surface_tree_new(C.x, C.nv, C.t, C.nt, e))) rc = e->code ? e->code : BCS_ELIB;
  if (rc == BCS_OK && have_cav) {
    const char *cw = o->cavity_file[0] ? cwhat : "the cavity ellipsoid";
    double w = winding(&C, loop, nloop, cav.x);
    if (w < 0.5)
      rc = bcs_fail(e, BCS_EINPUT, "%s lies outside the breast surface %s (its point (%.4g, "
                    "%.4g, %.4g) mm is outside): move the cavity into the breast", cw, what,
                    cav.x[0], cav.x[1], cav.x[2]);
    si->min_skin_mm = si->min_chest_mm = INFINITY;
    long long ws = 0, wc = 0;
    for (long long v = 0; rc == BCS_OK && v < cav.nv; v++) {
      double ds = bcs_surface_tree_distance(tskin, cav.x + 3 * v), r[3];
      sub3(cav.x + 3 * v, P, r);
      double dc = dot3(r, n);
      if (ds < si->min_skin_mm) si->min_skin_mm = ds, ws = v;
      if (dc < si->min_chest_mm) si->min_chest_mm = dc, wc = v;
    }
    /* the skin distance is unsigned: a cavity vertex within the margin may be outside the
     * breast (the cavity crosses the skin); a surface that never comes within the margin
     * of the skin cannot cross it, so only those vertices (at most 64 of them, evenly
     * spread) get the winding-number test */
    if (rc == BCS_OK && si->min_skin_mm < BCS_TISSUE_MARGIN_MM) {
      long long nclose = 0;
      for (long long v = 0; v < cav.nv; v++)
        nclose += bcs_surface_tree_distance(tskin, cav.x + 3 * v) < BCS_TISSUE_MARGIN_MM;
      long long step = nclose / 64 + 1, k = 0;
      for (long long v = 0; v < cav.nv; v++) {
        if (!(bcs_surface_tree_distance(tskin, cav.x + 3 * v) < BCS_TISSUE_MARGIN_MM)) continue;
        if (k++ % step) continue;
        if (winding(&C, loop, nloop, cav.x + 3 * v) < 0.5) {
          si->min_skin_mm = -bcs_surface_tree_distance(tskin, cav.x + 3 * v);
          ws = v;
          break;
        }
      }
    }
    if (rc == BCS_OK && (si->min_skin_mm < BCS_TISSUE_MARGIN_MM || si->min_chest_mm < BCS_TISSUE_MARGIN_MM)) {
      int skin = si->min_skin_mm - BCS_TISSUE_MARGIN_MM <= si->min_chest_mm - BCS_TISSUE_MARGIN_MM;
      const double *p = cav.x + 3 * (skin ? ws : wc);
      double d = skin ? si->min_skin_mm : si->min_chest_mm;
      if (d < 0)
        rc = bcs_fail(e, BCS_EINPUT, "%s leaves the breast: it crosses the %s, its point (%.4g, "
                      "%.4g, %.4g) mm is %.2f mm outside; at least %.1f mm of tissue is required "
                      "between the cavity and the skin and the chest wall; make the cavity "
                      "smaller or move it", cw, skin ? "skin" : "chest-wall plane", p[0], p[1],
                      p[2], -d, BCS_TISSUE_MARGIN_MM);
      else
        rc = bcs_fail(e, BCS_EINPUT, "%s comes within %.2f mm of the %s at (%.4g, %.4g, %.4g) "
                      "mm: at least %.1f mm of tissue is required between the cavity and the "
                      "skin and the chest wall; make the cavity smaller or move it", cw, d,
                      skin ? "skin" : "chest wall", p[0], p[1], p[2], BCS_TISSUE_MARGIN_MM);
    }
    if (rc == BCS_OK && !(tcav = bcs_surface_tree_new(cav.x, cav.nv, cav.t, cav.nt, e)))
      rc = e->code ? e->code : BCS_ELIB;
  }
  /* sizes of the fidelity level */
  if (rc == BCS_OK) {
    bcs_patient q;
    memset(&q, 0, sizeof q);
    snprintf(q.fidelity, sizeof q.fidelity, "%s", o->fidelity[0] ? o->fidelity : "standard");
    q.intact = !have_cav;
    if (o->have_cavity)
      for (int k = 0; k < 3; k++) q.semi_axes_mm[k] = o->cavity_semi_axes[k] * (o->scale > 0 ? o->scale : 1.0);
    else if (have_cav)
      q.semi_axes_mm[0] = q.semi_axes_mm[1] = q.semi_axes_mm[2] =
          cbrt(3.0 * si->cavity_volume_surface_mm3 / (4.0 * M_PI));
    rc = bcs_mesher_sizes(&q, q.fidelity, &si->h_cavity_mm, &si->h_skin_mm, &si->h_far_mm, &order, e);
  }
  char tdir[4096] = "";
  if (rc == BCS_OK) { /* a private folder in $TMPDIR for gmsh's .msh (gmsh picks the format
                         from the name) */
    const char *td = getenv("TMPDIR");
    snprintf(tdir, sizeof tdir, "%s/bcsplan-surface-XXXXXX", td && td[0] ? td : "/tmp");
    if (!mkdtemp(tdir)) {
      rc = bcs_fail(e, BCS_EIO, "cannot create a temporary folder '%s': %s", tdir, strerror(errno));
      tdir[0] = '\0';
    } else
      snprintf(tmp, sizeof tmp, "%s/surface.msh", tdir);
  }
  if (rc == BCS_OK) {
    size_ctx sz = {tskin, tcav, si->h_cavity_mm, si->h_skin_mm, si->h_far_mm};
    rc = gmsh_build(&C, loop, nloop, have_cav ? &cav : NULL, P, n, &sz, order, o->verbose, tmp, e);
    if (rc) bcs_err_context(e, "%s: meshing the closed surface", what);
  }
  if (rc == BCS_OK) {
    bcs_import_opts io;
    memset(&io, 0, sizeof io);
    io.scale = 1.0;
    snprintf(io.units, sizeof io.units, "mm");
    io.intact = !have_cav;
    io.remesh = o->remesh;
    rc = bcs_mesh_import(tmp, &io, m, NULL, e);
    if (rc) bcs_err_context(e, "%s: reading back the volume mesh", what);
    /* tet10: curving onto the surfaces can fold an element (as on the parametric mesh's
     * OCC surfaces): such elements are straightened */
    if (rc == BCS_OK && m->order == 2) rc = bcs_mesh_straighten_invalid(m, &si->n_straightened, e);
  }
  if (tmp[0]) remove(tmp);
  if (tdir[0]) rmdir(tdir);
  bcs_surface_tree_free(tskin);
  bcs_surface_tree_free(tcav);
  free(loop);
  bcs_trisurf_free(&S), bcs_trisurf_free(&C), bcs_trisurf_free(&cav);
  si->t_mesh_s = bcs_wtime() - t0;
  return rc;
}
