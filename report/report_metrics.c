/* report_metrics.c - surface and volume metrics on arrays (see bcs_report.h). */
#include <cairo/cairo.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_report.h"
#include "bcs_patient.h"
#include "report_internal.h"

/* report/CMakeLists.txt defines BCS_REPORT_HAVE_SURFACE_DISTANCE when the mesher's CGAL shim
 * (a mesher .cpp file) defines bcs_surface_distance. */
#ifdef BCS_REPORT_HAVE_SURFACE_DISTANCE
#include "bcs_mesher.h"
#endif

/* ---- small vector helpers ---- */
static void sub3(const double *a, const double *b, double *o) {
  o[0] = a[0] - b[0];
  o[1] = a[1] - b[1];
  o[2] = a[2] - b[2];
}
static void cross3(const double *a, const double *b, double *o) {
  o[0] = a[1] * b[2] - a[2] * b[1];
  o[1] = a[2] * b[0] - a[0] * b[2];
  o[2] = a[0] * b[1] - a[1] * b[0];
}
static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static double norm3(const double *a) { return sqrt(dot3(a, a)); }

static double tri_area(const double x[9]) {
  double a[3], b[3], n[3];
  sub3(x + 3, x, a);
  sub3(x + 6, x, b);
  cross3(a, b, n);
  return 0.5 * norm3(n);
}

/* ---- skin extraction ---- */
static int cmp_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

static int64_t find_local(const int64_t *node, int64_t nn, int64_t g) {
  int64_t lo = 0, hi = nn - 1;
  while (lo <= hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (node[mid] == g) return mid;
    if (node[mid] < g) lo = mid + 1;
    else hi = mid - 1;
  }
  return -1;
}

void bcs_skin_free(bcs_skin *s) {
  if (!s) return;
  free(s->node);
  free(s->tri);
  memset(s, 0, sizeof *s);
}

int bcs_skin_extract(const bcs_mesh *m, int tag, bcs_skin *s, bcs_err *e) {
  memset(s, 0, sizeof *s);
  int tn = m->tri_npe;
  if (tn != 3 && tn != 6)
    return bcs_fail(e, BCS_ESTATE, "skin extraction: boundary triangles have %d nodes (expected 3 or 6)", tn);
  int64_t nf = 0;
  for (int64_t k = 0; k < m->ntri; k++)
    if (m->tri_tag[k] == tag) nf++;
  if (nf == 0)
    return bcs_fail(e, BCS_ESTATE, "the mesh has no boundary triangles tagged %d (skin = %d): "
                    "regenerate mesh.h5 with `bcsplan mesh`", tag, BCS_FACE_SKIN);
  int64_t *all = malloc(sizeof(int64_t) * (size_t)(nf * tn));
  int64_t sub = tn == 3 ? 1 : 4;
  s->tri = malloc(sizeof(int64_t) * (size_t)(3 * nf * sub));
  if (!all || !s->tri) {
    free(all);
    bcs_skin_free(s);
    return bcs_fail(e, BCS_ENOMEM, "skin extraction: out of memory for %lld triangles", (long long)nf);
  }
  int64_t c = 0;
  for (int64_t k = 0; k < m->ntri; k++)
    if (m->tri_tag[k] == tag)
      for (int j = 0; j < tn; j++) {
        int64_t g = m->tris[k * tn + j];
        if (g < 0 || g >= m->nnodes) {
          free(all);
          bcs_skin_free(s);
          return bcs_fail(e, BCS_ESTATE, "mesh.h5: triangle %lld refers to node %lld (mesh has %lld nodes)",
                          (long long)k, (long long)g, (long long)m->nnodes);
        }
        all[c++] = g;
      }
  qsort(all, (size_t)c, sizeof(int64_t), cmp_i64);
  int64_t nn = 0;
  for (int64_t i = 0; i < c; i++)
    if (i == 0 || all[i] != all[nn - 1]) all[nn++] = all[i];
  s->node = realloc(all, sizeof(int64_t) * (size_t)(nn ? nn : 1));
  if (!s->node) s->node = all;
  s->nn = nn;
  /* tri6 corners 0,1,2 then edges 3:(0,1) 4:(1,2) 5:(2,0): four sub-triangles with the
   * parent's orientation */
  static const int split[4][3] = {{0, 3, 5}, {3, 1, 4}, {5, 4, 2}, {3, 4, 5}};
  int64_t t = 0;
  for (int64_t k = 0; k < m->ntri; k++) {
    if (m->tri_tag[k] != tag) continue;
    const int64_t *f = m->tris + k * tn;
    if (tn == 3) {
      for (int j = 0; j < 3; j++) s->tri[3 * t + j] = find_local(s->node, nn, f[j]);
      t++;
    } else {
      for (int q = 0; q < 4; q++, t++)
        for (int j = 0; j < 3; j++) s->tri[3 * t + j] = find_local(s->node, nn, f[split[q][j]]);
    }
  }
  s->nt = t;
  return BCS_OK;
}

/* ---- exact integrals of a linear function on a triangle ---- */
static void sort_w(const double w[3], double o[3]) {
  o[0] = w[0];
  o[1] = w[1];
  o[2] = w[2];
  for (int i = 0; i < 2; i++)
    for (int j = 0; j < 2 - i; j++)
      if (o[j] > o[j + 1]) {
        double t = o[j];
        o[j] = o[j + 1];
        o[j + 1] = t;
      }
}

double bcs_tri_area_above(const double x[9], const double w[3], double t) {
  double A = tri_area(x), s[3];
  sort_w(w, s);
  if (t >= s[2]) return 0.0;
  if (t < s[0]) return A;
  if (t >= s[1]) /* only the corner of the largest value is above: similar triangle */
    return A * (s[2] - t) * (s[2] - t) / ((s[2] - s[0]) * (s[2] - s[1]));
  /* s[0] <= t < s[1]: the corner of the smallest value is below */
  if (s[1] == s[0]) return A;
  return A - A * (t - s[0]) * (t - s[0]) / ((s[1] - s[0]) * (s[2] - s[0]));
}

double bcs_tri_positive_integral(const double x[9], const double w[3]) {
  double A = tri_area(x), s[3];
  sort_w(w, s);
  if (s[0] >= 0) return A * (s[0] + s[1] + s[2]) / 3.0;
  if (s[2] <= 0) return 0.0;
  if (s[1] <= 0) { /* one positive corner: triangle of area A2 with apex value s2 */
    double A2 = A * s[2] * s[2] / ((s[2] - s[0]) * (s[2] - s[1]));
    return A2 * s[2] / 3.0;
  }
  /* two positive corners: total minus the negative corner triangle */
  double A0 = A * s[0] * s[0] / ((s[1] - s[0]) * (s[2] - s[0]));
  return A * (s[0] + s[1] + s[2]) / 3.0 - A0 * s[0] / 3.0;
}

/* ---- clock, quadrant, interpolation ---- */
double bcs_clock_hours(double x, double y) {
  double h = atan2(x, y) * 6.0 / M_PI; /* 0 at +y, 3 at +x */
  if (h < 0) h += 12.0;
  if (h >= 12.0) h -= 12.0;
  return h;
}

const char *bcs_quadrant_of(double x, double y, int side) {
  int upper = y >= 0;
  int outer = side == BCS_SIDE_LEFT ? x > 0 : x < 0;
  if (upper) return outer ? "UOQ" : "UIQ";
  return outer ? "LOQ" : "LIQ";
}

int bcs_interp_linear(const double *t, const double *v, int n, double tq, double *out, bcs_err *e) {
  if (n <= 0) return bcs_fail(e, BCS_EINPUT, "interpolation: no samples");
  if (tq < t[0] - 1e-9 || tq > t[n - 1] + 1e-9)
    return bcs_fail(e, BCS_EINPUT, "interpolation: t = %g h outside [%g, %g] h", tq, t[0], t[n - 1]);
  if (n == 1 || tq <= t[0]) {
    *out = v[0];
    return BCS_OK;
  }
  for (int i = 1; i < n; i++) {
    if (tq <= t[i]) {
      double dt = t[i] - t[i - 1];
      double a = dt > 0 ? (tq - t[i - 1]) / dt : 1.0;
      *out = (1 - a) * v[i - 1] + a * v[i];
      return BCS_OK;
    }
  }
  *out = v[n - 1];
  return BCS_OK;
}

/* ---- volumes ---- */
static double tet_vol(const double *a, const double *b, const double *c, const double *d) {
  double p[3], q[3], r[3], n[3];
  sub3(b, a, p);
  sub3(c, a, q);
  sub3(d, a, r);
  cross3(p, q, n);
  return dot3(n, r) / 6.0;
}

double bcs_mesh_region_volume(const bcs_mesh *m, const double *u, unsigned region_mask) {
  /* tet10 (VTK order) split: 4 corner tets and the inner octahedron 4,5,6,7,8,9 cut along
   * its diagonal 6-8 (edge midpoints (0,2) and (1,3)) into 4 tets. */
  static const int sub10[8][4] = {{0, 4, 6, 7}, {4, 1, 5, 8}, {6, 5, 2, 9}, {7, 8, 9, 3},
                                  {6, 8, 4, 5}, {6, 8, 5, 9}, {6, 8, 9, 7}, {6, 8, 7, 4}};
  static const int sub4[1][4] = {{0, 1, 2, 3}};
  int npe = m->npe, ns = npe == 10 ? 8 : 1;
  const int(*sub)[4] = npe == 10 ? sub10 : sub4;
  double vol = 0.0;
  for (int64_t k = 0; k < m->nelem; k++) {
    int r = m->region[k];
    if (r < 0 || r > 31 || !(region_mask & (1u << r))) continue;
    const int64_t *c = m->cells + k * npe;
    double p[10][3];
    for (int j = 0; j < npe; j++)
      for (int d = 0; d < 3; d++) p[j][d] = m->x[3 * c[j] + d] + (u ? u[3 * c[j] + d] : 0.0);
    for (int s = 0; s < ns; s++) vol += tet_vol(p[sub[s][0]], p[sub[s][1]], p[sub[s][2]], p[sub[s][3]]);
  }
  return vol;
}

/* ---- projected area by rasterisation (cairo) ---- */
int bcs_projected_area(const double *p, int64_t n, const int64_t *tri, int64_t nt, double px_mm,
                       double *area, bcs_err *e) {
  *area = 0.0;
  if (n <= 0 || nt <= 0) return BCS_OK;
  if (px_mm <= 0) px_mm = 0.1;
  double lo[2] = {p[0], p[1]}, hi[2] = {p[0], p[1]};
  for (int64_t i = 0; i < n; i++)
    for (int d = 0; d < 2; d++) {
      if (p[3 * i + d] < lo[d]) lo[d] = p[3 * i + d];
      if (p[3 * i + d] > hi[d]) hi[d] = p[3 * i + d];
    }
  /* pixel grid anchored at multiples of px_mm so that two shapes share the same lattice */
  double ox = floor(lo[0] / px_mm) - 2, oy = floor(lo[1] / px_mm) - 2;
  double wx = ceil(hi[0] / px_mm) + 2 - ox, wy = ceil(hi[1] / px_mm) + 2 - oy;
  if (wx * wy > 1.2e8)
    return bcs_fail(e, BCS_EINPUT, "projected area: %g x %g pixels at %g mm/pixel is too large",
                    wx, wy, px_mm);
  cairo_surface_t *s = cairo_image_surface_create(CAIRO_FORMAT_A8, (int)wx, (int)wy);
  if (cairo_surface_status(s) != CAIRO_STATUS_SUCCESS) {
    cairo_surface_destroy(s);
    return bcs_fail(e, BCS_ENOMEM, "projected area: cannot allocate a %gx%g raster", wx, wy);
  }
  cairo_t *cr = cairo_create(s);
  cairo_set_antialias(cr, CAIRO_ANTIALIAS_NONE);
  cairo_set_fill_rule(cr, CAIRO_FILL_RULE_WINDING);
  cairo_set_source_rgba(cr, 0, 0, 0, 1);
  for (int64_t k = 0; k < nt; k++) {
    const int64_t *t = tri + 3 * k;
    for (int j = 0; j < 3; j++) {
      double X = p[3 * t[j]] / px_mm - ox, Y = p[3 * t[j] + 1] / px_mm - oy;
      if (j == 0) cairo_move_to(cr, X, Y);
      else cairo_line_to(cr, X, Y);
    }
    cairo_close_path(cr);
    cairo_fill(cr); /* one triangle at a time: the union, whatever the orientation */
  }
  cairo_destroy(cr);
  cairo_surface_flush(s);
  unsigned char *data = cairo_image_surface_get_data(s);
  int stride = cairo_image_surface_get_stride(s);
  long long count = 0;
  for (int y = 0; y < (int)wy; y++)
    for (int x = 0; x < (int)wx; x++)
      if (data[(size_t)y * (size_t)stride + (size_t)x] >= 128) count++;
  cairo_surface_destroy(s);
  *area = (double)count * px_mm * px_mm;
  return BCS_OK;
}

/* ---- chest-wall frame of an imported breast ---- */
typedef struct redge {
  int64_t a, b; /* a < b (local skin nodes) */
  int64_t from, to; /* the direction in its triangle */
} redge;

static int redge_cmp(const void *x, const void *y) {
  const redge *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return 0;
}

int bcs_chest_frame(const bcs_mesh *m, const bcs_skin *skin, double o[3], double Q[9]) {
  o[0] = o[1] = o[2] = 0;
  for (int i = 0; i < 9; i++) Q[i] = (i % 4 == 0) ? 1.0 : 0.0;
  int64_t ne = 3 * skin->nt;
  if (ne == 0) return 0;
  redge *E = malloc(sizeof *E * (size_t)ne);
  if (!E) return 0;
  for (int64_t k = 0; k < skin->nt; k++)
    for (int j = 0; j < 3; j++) {
      int64_t f = skin->tri[3 * k + j], t = skin->tri[3 * k + (j + 1) % 3];
      redge *r = E + 3 * k + j;
      r->a = f < t ? f : t, r->b = f < t ? t : f, r->from = f, r->to = t;
    }
  qsort(E, (size_t)ne, sizeof *E, redge_cmp);
  double n[3] = {0, 0, 0}, c[3] = {0, 0, 0}, L = 0;
  for (int64_t i = 0; i < ne;) {
    int64_t j = i + 1;
    while (j < ne && E[j].a == E[i].a && E[j].b == E[i].b) j++;
    if (j - i == 1) { /* a rim edge */
      const double *pa = m->x + 3 * skin->node[E[i].from], *pb = m->x + 3 * skin->node[E[i].to];
      double cr[3], d[3];
      cross3(pa, pb, cr);
      sub3(pb, pa, d);
      double l = norm3(d);
      for (int q = 0; q < 3; q++) n[q] += cr[q], c[q] += 0.5 * l * (pa[q] + pb[q]);
      L += l;
    }
    i = j;
  }
  free(E);
  double nn = norm3(n);
  if (!(L > 0) || !(nn > 0)) return 0;
  for (int q = 0; q < 3; q++) o[q] = c[q] / L, n[q] /= nn;
  /* towards the skin: the skin's mean node lies in front of the chest wall */
  double mean[3] = {0, 0, 0};
  for (int64_t i = 0; i < skin->nn; i++)
    for (int q = 0; q < 3; q++) mean[q] += m->x[3 * skin->node[i] + q] / (double)skin->nn;
  double d[3];
  sub3(mean, o, d);
  if (dot3(d, n) < 0)
    for (int q = 0; q < 3; q++) n[q] = -n[q];
  /* the smallest rotation e_z -> n: R = I + [v]x + [v]x^2 / (1 + cos), v = e_z x n */
  double v[3] = {-n[1], n[0], 0}, cs = n[2];
  if (cs <= -1 + 1e-12) { /* half a turn about x */
    Q[4] = -1, Q[8] = -1;
    return 1;
  }
  double K[9] = {0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0}, K2[9];
  for (int r = 0; r < 3; r++)
    for (int q = 0; q < 3; q++) {
      K2[3 * r + q] = 0;
      for (int k = 0; k < 3; k++) K2[3 * r + q] += K[3 * r + k] * K[3 * k + q];
    }
  for (int i = 0; i < 9; i++) Q[i] += K[i] + K2[i] / (1 + cs);
  return 1;
}

/* ---- surface metrics ---- */
int rp_skin_state(const bcs_mesh *m, const bcs_skin *skin, const double *u_intact, const double *u,
                  double **xi_out, double **xd_out, double **w_out, bcs_err *e) {
  int64_t nn = skin->nn, nt = skin->nt;
  *xi_out = *xd_out = *w_out = NULL;
  if (nn == 0 || nt == 0) return bcs_fail(e, BCS_ESTATE, "surface metrics: the skin is empty");
  double *xi = malloc(sizeof(double) * 3 * (size_t)nn); /* intact skin positions */
  double *xd = malloc(sizeof(double) * 3 * (size_t)nn); /* deformed */
  double *nrm = calloc(3 * (size_t)nn, sizeof(double));
  double *w = malloc(sizeof(double) * (size_t)nn);
  if (!xi || !xd || !nrm || !w) {
    free(xi), free(xd), free(nrm), free(w);
    return bcs_fail(e, BCS_ENOMEM, "surface metrics: out of memory (%lld skin nodes)", (long long)nn);
  }
  for (int64_t i = 0; i < nn; i++) {
    int64_t g = skin->node[i];
    for (int d = 0; d < 3; d++) {
      xi[3 * i + d] = m->x[3 * g + d] + (u_intact ? u_intact[3 * g + d] : 0.0);
      xd[3 * i + d] = m->x[3 * g + d] + (u ? u[3 * g + d] : 0.0);
    }
  }
  /* area-weighted outward normals of the intact skin */
  for (int64_t k = 0; k < nt; k++) {
    const int64_t *t = skin->tri + 3 * k;
    double a[3], b[3], n[3];
    sub3(xi + 3 * t[1], xi + 3 * t[0], a);
    sub3(xi + 3 * t[2], xi + 3 * t[0], b);
    cross3(a, b, n); /* |n| = 2 * area */
    for (int j = 0; j < 3; j++)
      for (int d = 0; d < 3; d++) nrm[3 * t[j] + d] += n[d];
  }
  for (int64_t i = 0; i < nn; i++) {
    double l = norm3(nrm + 3 * i);
    for (int d = 0; d < 3; d++) nrm[3 * i + d] = l > 0 ? nrm[3 * i + d] / l : 0.0;
    double dd[3];
    sub3(xd + 3 * i, xi + 3 * i, dd);
    w[i] = -dot3(dd, nrm + 3 * i);
  }
  free(nrm);
  *xi_out = xi, *xd_out = xd, *w_out = w;
  return BCS_OK;
}

int bcs_surface_metrics_compute(const bcs_mesh *m, const bcs_skin *skin, const double *u_intact,
                                const double *u, double R, int side, double raster_mm,
                                bcs_surface_metrics *out, bcs_err *e) {
  memset(out, 0, sizeof *out);
  out->time_h = NAN;
  out->surface_rms_mm = out->surface_hausdorff_mm = NAN;
  int64_t nn = skin->nn, nt = skin->nt;
  double *xi = NULL, *xd = NULL, *w = NULL;
  BCS_TRY(rp_skin_state(m, skin, u_intact, u, &xi, &xd, &w, e));
  /* nipple: skin node nearest (0,0,R) in the reference configuration */
  int64_t nip = 0;
  if (R > 0) {
    double best = INFINITY, target[3] = {0, 0, R};
    for (int64_t i = 0; i < nn; i++) {
      double dd[3];
      sub3(m->x + 3 * skin->node[i], target, dd);
      double d2 = dot3(dd, dd);
      if (d2 < best) best = d2, nip = i;
    }
  } else {
    for (int64_t i = 1; i < nn; i++)
      if (m->x[3 * skin->node[i] + 2] > m->x[3 * skin->node[nip] + 2]) nip = i;
  }
  out->nipple_node = skin->node[nip];
  sub3(xd + 3 * nip, xi + 3 * nip, out->nipple_disp_mm);
  out->nipple_disp_mag_mm = norm3(out->nipple_disp_mm);
  out->nipple_frontal_mag_mm = hypot(out->nipple_disp_mm[0], out->nipple_disp_mm[1]);
  out->frontal_nipple_dx_mm = out->nipple_disp_mm[0];
  out->frontal_nipple_dy_mm = out->nipple_disp_mm[1];
  out->frontal_nipple_lateral_mm = side == BCS_SIDE_LEFT ? out->nipple_disp_mm[0] : -out->nipple_disp_mm[0];
  /* deepest dent (first node in index order on ties: deterministic) */
  int64_t imax = 0;
  for (int64_t i = 1; i < nn; i++)
    if (w[i] > w[imax]) imax = i;
  out->max_inward_mm = w[imax];
  out->max_inward_node = skin->node[imax];
  memcpy(out->max_inward_x_mm, xi + 3 * imax, sizeof(double) * 3);
  out->max_inward_dist_axis_mm = hypot(xi[3 * imax], xi[3 * imax + 1]);
  {
    double dd[3];
    sub3(xi + 3 * imax, xi + 3 * nip, dd);
    out->max_inward_dist_nipple_mm = norm3(dd);
  }
  if (out->max_inward_dist_axis_mm >= 1.0) {
    out->max_inward_clock_h = bcs_clock_hours(xi[3 * imax], xi[3 * imax + 1]);
    snprintf(out->max_inward_quadrant, sizeof out->max_inward_quadrant, "%s",
             bcs_quadrant_of(xi[3 * imax], xi[3 * imax + 1], side));
  } else {
    out->max_inward_clock_h = NAN;
    out->max_inward_quadrant[0] = '\0';
  }
  /* areas and dent volume on the intact triangles */
  double a1 = 0, a2 = 0, vpos = 0, vnet = 0;
  for (int64_t k = 0; k < nt; k++) {
    const int64_t *t = skin->tri + 3 * k;
    double x9[9], w3[3];
    for (int j = 0; j < 3; j++) {
      memcpy(x9 + 3 * j, xi + 3 * t[j], sizeof(double) * 3);
      w3[j] = w[t[j]];
    }
    a1 += bcs_tri_area_above(x9, w3, 1.0);
    a2 += bcs_tri_area_above(x9, w3, 2.0);
    vpos += bcs_tri_positive_integral(x9, w3);
    vnet += tri_area(x9) * (w3[0] + w3[1] + w3[2]) / 3.0;
  }
  out->area_inward_gt_1mm_cm2 = a1 / 100.0;
  out->area_inward_gt_2mm_cm2 = a2 / 100.0;
  out->dent_volume_cm3 = vpos / 1000.0;
  out->net_inward_volume_cm3 = vnet / 1000.0;
  /* breast volume (breast + cavity regions) */
  unsigned mask = (1u << BCS_REGION_BREAST) | (1u << BCS_REGION_CAVITY);
  double vi = bcs_mesh_region_volume(m, u_intact, mask), vd = bcs_mesh_region_volume(m, u, mask);
  out->breast_volume_intact_cm3 = vi / 1000.0;
  out->breast_volume_cm3 = vd / 1000.0;
  out->breast_volume_change_pct = vi != 0 ? 100.0 * (vd - vi) / vi : NAN;
  /* frontal view */
  double ymin_i = INFINITY, ymin_d = INFINITY;
  for (int64_t i = 0; i < nn; i++) {
    if (xi[3 * i + 1] < ymin_i) ymin_i = xi[3 * i + 1];
    if (xd[3 * i + 1] < ymin_d) ymin_d = xd[3 * i + 1];
  }
  out->lower_contour_intact_y_mm = ymin_i;
  out->lower_contour_y_mm = ymin_d;
  out->lower_contour_shift_mm = ymin_d - ymin_i;
  double pa_i = 0, pa_d = 0;
  int st = bcs_projected_area(xi, nn, skin->tri, nt, raster_mm, &pa_i, e);
  if (!st) st = bcs_projected_area(xd, nn, skin->tri, nt, raster_mm, &pa_d, e);
  if (st) {
    free(xi), free(xd), free(w);
    return st;
  }
  out->projected_area_intact_cm2 = pa_i / 100.0;
  out->projected_area_cm2 = pa_d / 100.0;
  out->projected_area_diff_cm2 = (pa_d - pa_i) / 100.0;
  /* RMS / Hausdorff between intact and deformed skin (CGAL shim of the mesher) */
#ifdef BCS_REPORT_HAVE_SURFACE_DISTANCE
  {
    long long *t3 = malloc(sizeof(long long) * 3 * (size_t)nt);
    if (t3) {
      for (int64_t k = 0; k < 3 * nt; k++) t3[k] = (long long)skin->tri[k];
      double hd = NAN, rms = NAN;
      bcs_err e2;
      bcs_err_clear(&e2);
      if (bcs_surface_distance(xi, nn, t3, nt, xd, nn, t3, nt, &hd, &rms, &e2) == BCS_OK) {
        out->have_distance = 1;
        out->surface_hausdorff_mm = hd;
        out->surface_rms_mm = rms;
      }
      free(t3);
    }
  }
#endif
  free(xi), free(xd), free(w);
  return BCS_OK;
}

/* ---- base64 ---- */
char *bcs_base64(const unsigned char *data, size_t n) {
  static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  size_t outn = 4 * ((n + 2) / 3);
  char *o = malloc(outn + 1);
  if (!o) return NULL;
  size_t j = 0;
  for (size_t i = 0; i < n; i += 3) {
    unsigned v = (unsigned)data[i] << 16;
    if (i + 1 < n) v |= (unsigned)data[i + 1] << 8;
    if (i + 2 < n) v |= data[i + 2];
    o[j++] = tab[(v >> 18) & 63];
    o[j++] = tab[(v >> 12) & 63];
    o[j++] = i + 1 < n ? tab[(v >> 6) & 63] : '=';
    o[j++] = i + 2 < n ? tab[v & 63] : '=';
  }
  o[j] = '\0';
  return o;
}
