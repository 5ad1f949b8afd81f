/* mesh_io.c - mesh checks and writers that do not need gmsh: element quality, finite-element
 * volume of a region, boundary extraction, XDMF sidecar, mesh.json.
 *
 * Quality measure: gamma = 3 r_in / r_circ of the corner tetrahedron (1 for the regular tet,
 * -> 0 for slivers and needles), signed by the corner volume, so an inverted element has
 * gamma < 0.  For tet10 the Jacobian determinant of the quadratic map is also sampled at the 27
 * points of a collapsed 3x3x3 Gauss rule and at the 10 nodes; an element whose Jacobian is
 * not positive everywhere there is reported as degenerate (quality 0 or below).
 */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"

/* ---------- small vector helpers ---------- */
static void sub3(const double *a, const double *b, double *c) {
  c[0] = a[0] - b[0];
  c[1] = a[1] - b[1];
  c[2] = a[2] - b[2];
}
static void cross3(const double *a, const double *b, double *c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
static double dot3(const double *a, const double *b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static double norm3(const double *a) { return sqrt(dot3(a, a)); }

/* gamma = 3 r_in / r_circ of a tetrahedron, signed by its volume. */
double bcs_tet_gamma(const double *p0, const double *p1, const double *p2, const double *p3) {
  const double *p[4] = {p0, p1, p2, p3};
  double a[3], b[3], c[3], n[3];
  sub3(p1, p0, a);
  sub3(p2, p0, b);
  sub3(p3, p0, c);
  cross3(a, b, n);
  double v6 = dot3(n, c); /* 6 V */
  if (v6 == 0.0 || !isfinite(v6)) return 0.0;
  /* inscribed radius r = 3V / (sum of face areas) */
  static const int face[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
  double area = 0.0;
  for (int f = 0; f < 4; f++) {
    double u[3], w[3], q[3];
    sub3(p[face[f][1]], p[face[f][0]], u);
    sub3(p[face[f][2]], p[face[f][0]], w);
    cross3(u, w, q);
    area += 0.5 * norm3(q);
  }
  double r_in = 0.5 * fabs(v6) / area;
  /* circumradius R = sqrt((aA+bB+cC)(aA+bB-cC)(aA-bB+cC)(-aA+bB+cC)) / (24 V) with a, A
   * lengths of opposite edges */
  double d01[3], d23[3], d02[3], d13[3], d03[3], d12[3];
  sub3(p1, p0, d01);
  sub3(p3, p2, d23);
  sub3(p2, p0, d02);
  sub3(p3, p1, d13);
  sub3(p3, p0, d03);
  sub3(p2, p1, d12);
  double x = norm3(d01) * norm3(d23), y = norm3(d02) * norm3(d13), z = norm3(d03) * norm3(d12);
  double s = (x + y + z) * (x + y - z) * (x - y + z) * (-x + y + z);
  if (s < 0.0) s = 0.0;
  double r_circ = sqrt(s) / (4.0 * fabs(v6)); /* 24 V = 4 * 6V */
  if (r_circ <= 0.0) return 0.0;
  double g = 3.0 * r_in / r_circ;
  if (g > 1.0) g = 1.0; /* rounding */
  return v6 > 0 ? g : -g;
}

/* Quadratic tet shape-function gradients (VTK order) at reference point (r,s,t); dN[10][3]. */
static void tet10_dshape(double r, double s, double t, double dN[10][3]) {
  double l0 = 1.0 - r - s - t;
  /* corners: N0 = l0(2l0-1), N1 = r(2r-1), N2 = s(2s-1), N3 = t(2t-1) */
  double d0 = -(4.0 * l0 - 1.0);
  dN[0][0] = d0, dN[0][1] = d0, dN[0][2] = d0;
  dN[1][0] = 4.0 * r - 1.0, dN[1][1] = 0, dN[1][2] = 0;
  dN[2][0] = 0, dN[2][1] = 4.0 * s - 1.0, dN[2][2] = 0;
  dN[3][0] = 0, dN[3][1] = 0, dN[3][2] = 4.0 * t - 1.0;
  /* edges: 4:(0,1)=4 l0 r, 5:(1,2)=4 r s, 6:(0,2)=4 l0 s, 7:(0,3)=4 l0 t, 8:(1,3)=4 r t,
   * 9:(2,3)=4 s t */
  dN[4][0] = 4.0 * (l0 - r), dN[4][1] = -4.0 * r, dN[4][2] = -4.0 * r;
  dN[5][0] = 4.0 * s, dN[5][1] = 4.0 * r, dN[5][2] = 0;
  dN[6][0] = -4.0 * s, dN[6][1] = 4.0 * (l0 - s), dN[6][2] = -4.0 * s;
  dN[7][0] = -4.0 * t, dN[7][1] = -4.0 * t, dN[7][2] = 4.0 * (l0 - t);
  dN[8][0] = 4.0 * t, dN[8][1] = 0, dN[8][2] = 4.0 * r;
  dN[9][0] = 0, dN[9][1] = 4.0 * t, dN[9][2] = 4.0 * s;
}

static double tet10_detj(const bcs_mesh *m, int64_t k, double r, double s, double t) {
  double dN[10][3], J[3][3] = {{0}};
  tet10_dshape(r, s, t, dN);
  const int64_t *c = m->cells + (size_t)k * 10;
  for (int a = 0; a < 10; a++) {
    const double *xa = m->x + 3 * c[a];
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) J[i][j] += xa[i] * dN[a][j];
  }
  return J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
         J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
         J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
}

/* Collapsed 3x3x3 Gauss rule on the unit tet (exact for total degree <= 3, which covers the
 * cubic Jacobian determinant of a tet10): point i -> (r,s,t), weight w (sum 1/6). */
static void collapsed_rule(double pts[27][3], double w[27]) {
  static const double g[3] = {0.11270166537925831, 0.5, 0.88729833462074169};
  static const double gw[3] = {5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0};
  int n = 0;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      for (int k = 0; k < 3; k++) {
        double u = g[i], v = g[j], z = g[k];
        pts[n][0] = u * (1 - v) * (1 - z);
        pts[n][1] = v * (1 - z);
        pts[n][2] = z;
        w[n] = gw[i] * gw[j] * gw[k] * (1 - v) * (1 - z) * (1 - z);
        n++;
      }
}

/* Minimum and maximum of the Jacobian determinant of tet10 element k over the 27 rule points
 * and the 10 nodes. */
static void tet10_jrange(const bcs_mesh *m, int64_t k, double *jmin, double *jmax) {
  double pts[27][3], w[27];
  collapsed_rule(pts, w);
  static const double nodes[10][3] = {{0, 0, 0},   {1, 0, 0},   {0, 1, 0}, {0, 0, 1},
                                      {.5, 0, 0},  {.5, .5, 0}, {0, .5, 0}, {0, 0, .5},
                                      {.5, 0, .5}, {0, .5, .5}};
  double lo = INFINITY, hi = -INFINITY;
  for (int i = 0; i < 37; i++) {
    const double *q = i < 27 ? pts[i] : nodes[i - 27];
    double dj = tet10_detj(m, k, q[0], q[1], q[2]);
    if (dj < lo) lo = dj;
    if (dj > hi) hi = dj;
  }
  *jmin = lo;
  *jmax = hi;
}

int bcs_mesh_quality(const bcs_mesh *m, double *qmin, double *qmean, long long hist[10],
                     double *region_volume, bcs_err *e) {
  static const char *rname[4] = {"?", "breast", "cavity", "chest wall"};
  double pts[27][3], w[27];
  collapsed_rule(pts, w);
  double mn = INFINITY, sum = 0.0;
  for (int i = 0; i < 10; i++) hist[i] = 0;
  if (region_volume)
    for (int r = 0; r < 4; r++) region_volume[r] = 0.0;
  for (int64_t k = 0; k < m->nelem; k++) {
    const int64_t *c = m->cells + (size_t)k * m->npe;
    double q = bcs_tet_gamma(m->x + 3 * c[0], m->x + 3 * c[1], m->x + 3 * c[2], m->x + 3 * c[3]);
    int reg = m->region[k];
    double vol = fabs(bcs_mesh_tet_volume(m, k));
    if (m->order == 2) {
      double jmin, jmax, v = 0.0;
      for (int i = 0; i < 27; i++) v += w[i] * tet10_detj(m, k, pts[i][0], pts[i][1], pts[i][2]);
      tet10_jrange(m, k, &jmin, &jmax);
      vol = v;
      if (!(jmin > 0.0) && q > 0.0) q = jmin / jmax; /* curved element folded somewhere */
    }
    if (!(q > 0.0)) {
      const double *x0 = m->x + 3 * c[0];
      return bcs_fail(e, BCS_EMESH,
                      "mesh rejected: element %lld (%s region) is %s (quality %.3g, corner 0 at "
                      "(%.2f, %.2f, %.2f) mm); try another fidelity level or report the "
                      "geometry",
                      (long long)k, (reg >= 1 && reg <= 3) ? rname[reg] : "unknown",
                      q < 0 ? "inverted" : "degenerate", q, x0[0], x0[1], x0[2]);
    }
    if (q < mn) mn = q;
    sum += q;
    int b = (int)(q * 10.0);
    if (b > 9) b = 9;
    hist[b]++;
    if (region_volume && reg >= 0 && reg <= 3) region_volume[reg] += vol;
  }
  *qmin = m->nelem ? mn : 0.0;
  *qmean = m->nelem ? sum / (double)m->nelem : 0.0;
  return BCS_OK;
}

int bcs_mesh_straighten_invalid(bcs_mesh *m, long long *nfixed, bcs_err *e) {
  static const int edge[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  *nfixed = 0;
  if (m->order != 2) return BCS_OK;
  for (int pass = 0; pass < 5; pass++) {
    long long bad = 0;
    for (int64_t k = 0; k < m->nelem; k++) {
      double jmin, jmax;
      tet10_jrange(m, k, &jmin, &jmax);
      if (jmin > 1e-3 * jmax) continue;
      const int64_t *c = m->cells + (size_t)k * 10;
      for (int a = 0; a < 6; a++) {
        double *xm = m->x + 3 * c[4 + a];
        const double *x0 = m->x + 3 * c[edge[a][0]], *x1 = m->x + 3 * c[edge[a][1]];
        for (int d = 0; d < 3; d++) xm[d] = 0.5 * (x0[d] + x1[d]);
      }
      bad++;
    }
    *nfixed += bad;
    if (bad == 0) return BCS_OK;
  }
  return bcs_fail(e, BCS_EMESH,
                  "curved tet10 elements stay invalid after straightening their edges five "
                  "times: use a tet4 fidelity level");
}

/* ---------- boundary extraction ---------- */

int bcs_mesh_surface(const bcs_mesh *m, int tag, long long **tri, long long *ntri, bcs_err *e) {
  long long n = 0;
  for (int64_t i = 0; i < m->ntri; i++)
    if (m->tri_tag[i] == tag) n++;
  long long *t = malloc(sizeof *t * (size_t)(3 * n + 1));
  if (!t) return bcs_fail(e, BCS_ENOMEM, "out of memory extracting surface %d", tag);
  long long j = 0;
  for (int64_t i = 0; i < m->ntri; i++)
    if (m->tri_tag[i] == tag) {
      for (int a = 0; a < 3; a++) t[3 * j + a] = m->tris[(size_t)i * m->tri_npe + a];
      j++;
    }
  *tri = t;
  *ntri = n;
  return BCS_OK;
}

typedef struct face_rec {
  int64_t v[3]; /* sorted corner ids */
  int64_t elem;
  int lf;       /* local face */
} face_rec;

static int face_cmp(const void *a, const void *b) {
  const face_rec *x = a, *y = b;
  for (int i = 0; i < 3; i++)
    if (x->v[i] != y->v[i]) return x->v[i] < y->v[i] ? -1 : 1;
  if (x->elem != y->elem) return x->elem < y->elem ? -1 : 1;
  return x->lf - y->lf;
}

static void sort3(int64_t *v) {
  int64_t t;
  if (v[0] > v[1]) t = v[0], v[0] = v[1], v[1] = t;
  if (v[1] > v[2]) t = v[1], v[1] = v[2], v[2] = t;
  if (v[0] > v[1]) t = v[0], v[0] = v[1], v[1] = t;
}

/* Local faces of a tet (corners), each ordered so that its normal (right hand) points out of
 * a positively oriented tet. */
static const int tet_face[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};

int bcs_mesh_region_boundary(const bcs_mesh *m, unsigned region_mask, long long **tri,
                             long long *ntri, bcs_err *e) {
  int64_t nin = 0;
  for (int64_t k = 0; k < m->nelem; k++)
    if (region_mask & (1u << m->region[k])) nin++;
  face_rec *f = malloc(sizeof *f * (size_t)(4 * nin + 1));
  if (!f) return bcs_fail(e, BCS_ENOMEM, "out of memory extracting a region boundary");
  int64_t nf = 0;
  for (int64_t k = 0; k < m->nelem; k++) {
    if (!(region_mask & (1u << m->region[k]))) continue;
    const int64_t *c = m->cells + (size_t)k * m->npe;
    for (int lf = 0; lf < 4; lf++) {
      face_rec *r = &f[nf++];
      for (int a = 0; a < 3; a++) r->v[a] = c[tet_face[lf][a]];
      sort3(r->v);
      r->elem = k;
      r->lf = lf;
    }
  }
  qsort(f, (size_t)nf, sizeof *f, face_cmp);
  long long *t = malloc(sizeof *t * (size_t)(3 * nf + 1));
  if (!t) {
    free(f);
    return bcs_fail(e, BCS_ENOMEM, "out of memory extracting a region boundary");
  }
  long long n = 0;
  for (int64_t i = 0; i < nf;) {
    int64_t j = i + 1;
    while (j < nf && f[j].v[0] == f[i].v[0] && f[j].v[1] == f[i].v[1] && f[j].v[2] == f[i].v[2])
      j++;
    if (j - i == 1) {
      const int64_t *c = m->cells + (size_t)f[i].elem * m->npe;
      for (int a = 0; a < 3; a++) t[3 * n + a] = c[tet_face[f[i].lf][a]];
      n++;
    }
    i = j;
  }
  free(f);
  *tri = t;
  *ntri = n;
  return BCS_OK;
}

/* Orient every boundary triangle outward from its owner region (skin/breast, cavity surface/
 * cavity, clamp+slab top/chest wall) and check each one is a face of an element of that region.
 * Also checks every tet has positive corner volume (otherwise it is reported, not fixed). */
int bcs_mesh_orient_tris(bcs_mesh *m, bcs_err *e) {
  face_rec *f = malloc(sizeof *f * (size_t)(4 * m->nelem + 1));
  if (!f) return bcs_fail(e, BCS_ENOMEM, "out of memory orienting boundary triangles");
  for (int64_t k = 0; k < m->nelem; k++) {
    const int64_t *c = m->cells + (size_t)k * m->npe;
    for (int lf = 0; lf < 4; lf++) {
      face_rec *r = &f[4 * k + lf];
      for (int a = 0; a < 3; a++) r->v[a] = c[tet_face[lf][a]];
      sort3(r->v);
      r->elem = k;
      r->lf = lf;
    }
  }
  qsort(f, (size_t)(4 * m->nelem), sizeof *f, face_cmp);
  int rc = BCS_OK;
  for (int64_t i = 0; i < m->ntri; i++) {
    int64_t *t = m->tris + (size_t)i * m->tri_npe;
    int tag = m->tri_tag[i];
    int owner = tag == BCS_FACE_SKIN     ? BCS_REGION_BREAST
                : tag == BCS_FACE_CAVITY ? BCS_REGION_CAVITY
                                         : BCS_REGION_CHEST;
    face_rec key;
    memcpy(key.v, t, sizeof key.v);
    sort3(key.v);
    key.elem = -1;
    key.lf = 0;
    /* lower bound */
    int64_t lo = 0, hi = 4 * m->nelem;
    while (lo < hi) {
      int64_t mid = lo + (hi - lo) / 2;
      if (face_cmp(&f[mid], &key) < 0)
        lo = mid + 1;
      else
        hi = mid;
    }
    int64_t found = -1;
    for (int64_t j = lo; j < 4 * m->nelem && f[j].v[0] == key.v[0] && f[j].v[1] == key.v[1] &&
                         f[j].v[2] == key.v[2];
         j++)
      if (m->region[f[j].elem] == owner) found = f[j].elem;
    if (found < 0) {
      rc = bcs_fail(e, BCS_EMESH,
                    "boundary triangle %lld (tag %d) is not a face of any element of region %d: "
                    "the mesh is not conforming",
                    (long long)i, tag, owner);
      break;
    }
    /* outward if the fourth vertex of the owner tet is behind the triangle's plane */
    const int64_t *c = m->cells + (size_t)found * m->npe;
    int64_t opp = -1;
    for (int a = 0; a < 4; a++)
      if (c[a] != t[0] && c[a] != t[1] && c[a] != t[2]) opp = c[a];
    double u[3], w[3], n[3], d[3];
    sub3(m->x + 3 * t[1], m->x + 3 * t[0], u);
    sub3(m->x + 3 * t[2], m->x + 3 * t[0], w);
    cross3(u, w, n);
    sub3(m->x + 3 * opp, m->x + 3 * t[0], d);
    if (dot3(n, d) > 0.0) {
      int64_t s = t[1];
      t[1] = t[2];
      t[2] = s;
      if (m->tri_npe == 6) { /* edges (0,1)(1,2)(2,0) -> (0,2)(2,1)(1,0) */
        s = t[3];
        t[3] = t[5];
        t[5] = s;
      }
    }
  }
  free(f);
  return rc;
}

/* ---------- XDMF ---------- */

int bcs_mesh_write_xdmf(const bcs_mesh *m, const char *h5_name, const char *xdmf_path,
                        bcs_err *e) {
  bcs_atomic a;
  BCS_TRY(bcs_atomic_open(&a, xdmf_path, e));
  FILE *f = a.f;
  const char *topo = m->order == 2 ? "Tetrahedron_10" : "Tetrahedron";
  const char *ttopo = m->order == 2 ? "Triangle_6" : "Triangle";
  long long nn = (long long)m->nnodes, ne = (long long)m->nelem, nt = (long long)m->ntri;
  fprintf(f,
          "<?xml version=\"1.0\" ?>\n"
          "<Xdmf Version=\"3.0\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n"
          "  <Domain>\n"
          "    <Grid Name=\"mesh\" GridType=\"Uniform\">\n"
          "      <Topology TopologyType=\"%s\" NumberOfElements=\"%lld\">\n"
          "        <DataItem Dimensions=\"%lld %d\" NumberType=\"Int\" Precision=\"8\" "
          "Format=\"HDF\">%s:/cells</DataItem>\n"
          "      </Topology>\n"
          "      <Geometry GeometryType=\"XYZ\">\n"
          "        <DataItem Name=\"nodes\" Dimensions=\"%lld 3\" NumberType=\"Float\" "
          "Precision=\"8\" Format=\"HDF\">%s:/nodes</DataItem>\n"
          "      </Geometry>\n"
          "      <Attribute Name=\"region\" AttributeType=\"Scalar\" Center=\"Cell\">\n"
          "        <DataItem Dimensions=\"%lld\" NumberType=\"Int\" Precision=\"4\" "
          "Format=\"HDF\">%s:/region</DataItem>\n"
          "      </Attribute>\n"
          "    </Grid>\n"
          "    <Grid Name=\"boundary\" GridType=\"Uniform\">\n"
          "      <Topology TopologyType=\"%s\" NumberOfElements=\"%lld\">\n"
          "        <DataItem Dimensions=\"%lld %d\" NumberType=\"Int\" Precision=\"8\" "
          "Format=\"HDF\">%s:/tris</DataItem>\n"
          "      </Topology>\n"
          "      <Geometry GeometryType=\"XYZ\">\n"
          "        <DataItem Dimensions=\"%lld 3\" NumberType=\"Float\" Precision=\"8\" "
          "Format=\"HDF\">%s:/nodes</DataItem>\n"
          "      </Geometry>\n"
          "      <Attribute Name=\"tri_tag\" AttributeType=\"Scalar\" Center=\"Cell\">\n"
          "        <DataItem Dimensions=\"%lld\" NumberType=\"Int\" Precision=\"4\" "
          "Format=\"HDF\">%s:/tri_tag</DataItem>\n"
          "      </Attribute>\n"
          "    </Grid>\n"
          "  </Domain>\n"
          "</Xdmf>\n",
          topo, ne, ne, m->npe, h5_name, nn, h5_name, ne, h5_name, ttopo, nt, nt, m->tri_npe,
          h5_name, nn, h5_name, nt, h5_name);
  return bcs_atomic_commit(&a, e);
}

/* ---------- info ---------- */

static double pct(double v, double t) { return t > 0 ? 100.0 * (v / t - 1.0) : 0.0; }

char *bcs_mesh_info_line(const bcs_mesh_info *in, char *buf, unsigned long n) {
  char curved[96] = "";
  if (in->order == 2) /* tet10: also the volumes of the curved elements */
    snprintf(curved, sizeof curved, "; curved elements: cavity %+.2f %%, breast %+.2f %%",
             pct(in->cavity_volume_fe_mm3, in->cavity_volume_target_mm3),
             pct(in->breast_volume_fe_mm3, in->breast_volume_target_mm3));
  snprintf(buf, n,
           "%s: %lld nodes, %lld tet%d, %lld boundary tris, %s %.2f s; quality min %.3f "
           "mean %.3f; cavity %.1f/%.1f mm^3 (%+.2f %%), breast %.0f/%.0f mm^3 (%+.2f %%)%s",
           in->fidelity, in->nnodes, in->nelem, in->order == 2 ? 10 : 4, in->ntri,
           in->cached ? "cached," : "meshed in", in->t_mesh_s, in->quality_min,
           in->quality_mean, in->cavity_volume_mesh_mm3, in->cavity_volume_target_mm3,
           pct(in->cavity_volume_mesh_mm3, in->cavity_volume_target_mm3),
           in->breast_volume_mesh_mm3, in->breast_volume_target_mm3,
           pct(in->breast_volume_mesh_mm3, in->breast_volume_target_mm3), curved);
  return buf;
}

int bcs_mesh_info_write_json(const bcs_mesh_info *in, const char *path, bcs_err *e) {
  json_object *o = json_object_new_object();
  if (!o) return bcs_fail(e, BCS_ENOMEM, "out of memory writing %s", path);
  char key[32];
  snprintf(key, sizeof key, "%016llx", in->geometry_key);
  json_object_object_add(o, "mesher_version", json_object_new_string(BCS_MESHER_VERSION));
  json_object_object_add(o, "fidelity", json_object_new_string(in->fidelity));
  json_object_object_add(o, "cache_key", json_object_new_string(key));
  json_object_object_add(o, "order", json_object_new_int(in->order));
  json_object_object_add(o, "nnodes", json_object_new_int64(in->nnodes));
  json_object_object_add(o, "nelem", json_object_new_int64(in->nelem));
  json_object_object_add(o, "ntri", json_object_new_int64(in->ntri));
  json_object_object_add(o, "t_mesh_s", json_object_new_double(in->t_mesh_s));
  json_object_object_add(o, "cached", json_object_new_boolean(in->cached));
  json_object_object_add(o, "quality_measure", json_object_new_string("gamma = 3 r_in / r_circ"));
  json_object_object_add(o, "remeshed", json_object_new_int(in->remeshed));
  json_object_object_add(o, "tet10_straightened", json_object_new_int64(in->n_straightened));
  json_object_object_add(o, "quality_min", json_object_new_double(in->quality_min));
  json_object_object_add(o, "quality_mean", json_object_new_double(in->quality_mean));
  json_object *h = json_object_new_array();
  for (int i = 0; i < 10; i++) json_object_array_add(h, json_object_new_int64(in->quality_hist[i]));
  json_object_object_add(o, "quality_hist", h);
  json_object_object_add(o, "cavity_volume_mesh_mm3",
                         json_object_new_double(in->cavity_volume_mesh_mm3));
  json_object_object_add(o, "cavity_volume_fe_mm3", json_object_new_double(in->cavity_volume_fe_mm3));
  json_object_object_add(o, "cavity_volume_target_mm3",
                         json_object_new_double(in->cavity_volume_target_mm3));
  json_object_object_add(o, "breast_volume_mesh_mm3",
                         json_object_new_double(in->breast_volume_mesh_mm3));
  json_object_object_add(o, "breast_volume_fe_mm3", json_object_new_double(in->breast_volume_fe_mm3));
  json_object_object_add(o, "breast_volume_target_mm3",
                         json_object_new_double(in->breast_volume_target_mm3));
  json_object_object_add(o, "h_cavity_mm", json_object_new_double(in->h_cavity_mm));
  json_object_object_add(o, "h_skin_mm", json_object_new_double(in->h_skin_mm));
  json_object_object_add(o, "h_far_mm", json_object_new_double(in->h_far_mm));
  const char *s = json_object_to_json_string_ext(o, JSON_C_TO_STRING_PRETTY);
  size_t len = strlen(s);
  char *buf = malloc(len + 2);
  int rc;
  if (!buf) {
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory writing %s", path);
  } else {
    memcpy(buf, s, len);
    buf[len] = '\n';
    buf[len + 1] = '\0';
    rc = bcs_write_text(path, buf, e);
    free(buf);
  }
  json_object_put(o);
  return rc;
}
