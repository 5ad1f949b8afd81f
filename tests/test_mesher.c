/* test_mesher.c - gmsh meshes of the breast model (MODEL.md sections 2 and 6).
 *
 * Coarse meshes everywhere except one standard-fidelity check of the reference patient;
 * cavities elongated along x, y and z at the reference location (test_elongated_reference_coarse).
 * Tolerances (see each test): a triangulation inscribed in a sphere of radius r with edge h
 * encloses less volume by about 3 h^2 / (8 r^2) (mean sagitta h^2/(8r) over the surface);
 * the mesher sets h_cav = k r with k = 0.22 (coarse) / 0.115 (standard), i.e. 1.8 % / 0.5 %.
 * gmsh's edges scatter around the target size (up to ~1.3 h), hence the bounds 3 % (coarse)
 * and the 1 % target (standard).  The polyhedral volume can only be below the exact one.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---------- patients ---------- */

/* Reference patient with the cavity volume set by cbvp and placed like the input stage does
 * (MODEL.md section 2): on the quadrant bisector (right breast: UOQ 10:30, UIQ 1:30, LOQ 7:30,
 * LIQ 4:30; central on the axis) at the reference distance 28.504 mm and height 35.5 mm, or
 * else the nearest point towards (0, 0, R/2) where it keeps the 3 mm margin.  axes: NULL for
 * a sphere, else the A:B:C ratio of an ellipsoid (along x, y, z).  Returns 0 if it fits
 * nowhere. */
/* Sampled fit test (exact for a sphere): the least tissue between the axis-aligned cavity of
 * p centred at c and the skin or the chest wall, mm. */
static double tissue_margin(const bcs_patient *p, const double c[3]) {
  double R = p->breast_radius_mm, worst = INFINITY;
  for (int u = 0; u <= 24; u++)
    for (int v = 0; v < 48; v++) {
      double t = M_PI * u / 24, f = 2 * M_PI * v / 48;
      double q[3] = {c[0] + p->semi_axes_mm[0] * sin(t) * cos(f),
                     c[1] + p->semi_axes_mm[1] * sin(t) * sin(f),
                     c[2] + p->semi_axes_mm[2] * cos(t)};
      double m = fmin(R - sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), q[2]);
      if (m < worst) worst = m;
    }
  return worst;
}

static int make_patient(bcs_patient *p, double cbvp, const char *loc, const double *axes,
                        const char *fid) {
  bcs_patient_reference(p);
  snprintf(p->fidelity, sizeof p->fidelity, "%s", fid);
  double R = p->breast_radius_mm, V = cbvp / 100.0 * p->breast_volume_mm3;
  p->cbvp_pct = cbvp;
  p->cavity_volume_mm3 = V;
  double a[3] = {1, 1, 1};
  if (axes) {
    memcpy(a, axes, sizeof a);
    p->cavity_shape = BCS_CAVITY_ELLIPSOID;
  }
  double sc = cbrt(3.0 * V / (4.0 * M_PI * a[0] * a[1] * a[2]));
  for (int i = 0; i < 3; i++) p->semi_axes_mm[i] = sc * a[i], p->axes_ratio[i] = a[i];
  double H = -1;
  if (!strcmp(loc, "UOQ")) H = 10.5;
  if (!strcmp(loc, "UIQ")) H = 1.5;
  if (!strcmp(loc, "LOQ")) H = 7.5;
  if (!strcmp(loc, "LIQ")) H = 4.5;
  double d = hypot(17.5, 22.5), th = 2.0 * M_PI * H / 12.0;
  double p0[3] = {H < 0 ? 0 : d * sin(th), H < 0 ? 0 : d * cos(th), 35.5};
  double p1[3] = {0, 0, R / 2};
  snprintf(p->location, sizeof p->location, "%s", loc);
  for (int i = 0; i <= 2000; i++) {
    double s = i / 2000.0, c[3];
    for (int k = 0; k < 3; k++) c[k] = p0[k] + s * (p1[k] - p0[k]);
    if (tissue_margin(p, c) >= BCS_TISSUE_MARGIN_MM) {
      memcpy(p->centre_mm, c, sizeof c);
      return 1;
    }
  }
  return 0;
}

/* ---------- mesh checks ---------- */

static void tri_normal(const bcs_mesh *m, const int64_t *t, double n[3], double c[3]) {
  const double *a = m->x + 3 * t[0], *b = m->x + 3 * t[1], *d = m->x + 3 * t[2];
  double u[3], w[3];
  for (int k = 0; k < 3; k++) u[k] = b[k] - a[k], w[k] = d[k] - a[k], c[k] = (a[k] + b[k] + d[k]) / 3;
  n[0] = u[1] * w[2] - u[2] * w[1];
  n[1] = u[2] * w[0] - u[0] * w[2];
  n[2] = u[0] * w[1] - u[1] * w[0];
}

static double ellipsoid_k(const bcs_patient *p, const double *x) {
  double k = 0;
  for (int i = 0; i < 3; i++) {
    double q = (x[i] - p->centre_mm[i]) / p->semi_axes_mm[i];
    k += q * q;
  }
  return sqrt(k);
}

/* Closed surface of tagged tris plus the region-boundary tris of the base disk (plane z = 0,
 * centroid inside radius R); returns its CGAL volume and closedness. */
static double tagged_plus_base(const bcs_mesh *m, double R, int tag1, int tag2,
                               unsigned region_mask, int *closed) {
  long long *rb, nrb;
  bcs_err e;
  assert_int_equal(bcs_mesh_region_boundary(m, region_mask, &rb, &nrb, &e), BCS_OK);
  long long *t = malloc(sizeof *t * (size_t)(3 * (m->ntri + nrb) + 3)), n = 0;
  for (int64_t i = 0; i < m->ntri; i++)
    if (m->tri_tag[i] == tag1 || m->tri_tag[i] == tag2) {
      for (int a = 0; a < 3; a++) t[3 * n + a] = m->tris[(size_t)i * m->tri_npe + a];
      n++;
    }
  for (long long i = 0; i < nrb; i++) {
    int flat = 1;
    double cx = 0, cy = 0;
    for (int a = 0; a < 3; a++) {
      flat &= fabs(m->x[3 * rb[3 * i + a] + 2]) < 1e-9;
      cx += m->x[3 * rb[3 * i + a]] / 3;
      cy += m->x[3 * rb[3 * i + a] + 1] / 3;
    }
    if (flat && cx * cx + cy * cy < R * R) {
      memcpy(t + 3 * n, rb + 3 * i, 3 * sizeof *t);
      n++;
    }
  }
  double v;
  assert_int_equal(bcs_surface_volume(m->x, m->nnodes, t, n, &v, closed, &e), BCS_OK);
  free(t);
  free(rb);
  return v;
}

typedef struct tol {
  double cav_deficit; /* max relative deficit of the polyhedral cavity volume */
  double breast_deficit;
} tol;

static void check_mesh(const bcs_patient *p, const bcs_mesh *m, const bcs_mesh_info *in,
                       tol t) {
  const double R = p->breast_radius_mm, half = fmax(90.0, R + 15.0), eps = 1e-6 * R;
  assert_int_equal(in->nnodes, m->nnodes);
  assert_int_equal(in->nelem, m->nelem);
  assert_int_equal(in->ntri, m->ntri);
  /* every region and face group present (cavity ones only with a cavity) */
  long long nreg[4] = {0}, ntag[5] = {0};
  for (int64_t k = 0; k < m->nelem; k++) {
    assert_true(m->region[k] >= 1 && m->region[k] <= 3);
    nreg[m->region[k]]++;
  }
  for (int64_t i = 0; i < m->ntri; i++) {
    assert_true(m->tri_tag[i] >= 1 && m->tri_tag[i] <= 4);
    ntag[m->tri_tag[i]]++;
  }
  assert_true(nreg[BCS_REGION_BREAST] > 0 && nreg[BCS_REGION_CHEST] > 0);
  assert_true(ntag[BCS_FACE_SKIN] > 0 && ntag[BCS_FACE_CLAMP] > 0 && ntag[BCS_FACE_SLAB_TOP] > 0);
  if (p->intact) {
    assert_int_equal(nreg[BCS_REGION_CAVITY], 0);
    assert_int_equal(ntag[BCS_FACE_CAVITY], 0);
  } else {
    assert_true(nreg[BCS_REGION_CAVITY] > 0 && ntag[BCS_FACE_CAVITY] > 0);
  }
  /* boundary nodes on their surfaces, triangles oriented outward of the owner region */
  for (int64_t i = 0; i < m->ntri; i++) {
    const int64_t *tr = m->tris + (size_t)i * m->tri_npe;
    double n[3], c[3];
    tri_normal(m, tr, n, c);
    int tag = m->tri_tag[i];
    for (int a = 0; a < 3; a++) {
      const double *x = m->x + 3 * tr[a];
      if (tag == BCS_FACE_SKIN)
        assert_true(fabs(sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) - R) < eps && x[2] > -eps);
      else if (tag == BCS_FACE_CAVITY)
        assert_true(fabs(ellipsoid_k(p, x) - 1.0) < 1e-6);
      else if (tag == BCS_FACE_CLAMP)
        assert_true(fabs(x[2] + 20) < eps || fabs(fabs(x[0]) - half) < eps ||
                    fabs(fabs(x[1]) - half) < eps);
      else
        assert_true(fabs(x[2]) < eps && x[0] * x[0] + x[1] * x[1] > R * R * (1 - 1e-6));
    }
    double o[3] = {0, 0, 0}; /* skin: outward = away from the hemisphere centre */
    if (tag == BCS_FACE_CAVITY)
      for (int k = 0; k < 3; k++) o[k] = p->centre_mm[k];
    if (tag == BCS_FACE_CLAMP || tag == BCS_FACE_SLAB_TOP) o[2] = -10; /* slab centre */
    double dot = 0;
    if (tag == BCS_FACE_CAVITY) /* ellipsoid: compare with the gradient direction */
      for (int k = 0; k < 3; k++)
        dot += n[k] * (c[k] - o[k]) / (p->semi_axes_mm[k] * p->semi_axes_mm[k]);
    else
      for (int k = 0; k < 3; k++) dot += n[k] * (c[k] - o[k]);
    assert_true(dot > 0);
  }
  /* quality */
  assert_true(in->quality_min > 0 && in->quality_min <= in->quality_mean && in->quality_mean <= 1);
  long long hs = 0;
  for (int i = 0; i < 10; i++) hs += in->quality_hist[i];
  assert_int_equal(hs, m->nelem);
  /* skin + base: closed, positive (skin oriented outward), below the hemisphere volume */
  int closed;
  double vb = tagged_plus_base(m, R, BCS_FACE_SKIN, -1, (1u << 1) | (1u << 2), &closed);
  assert_int_equal(closed, 1);
  double vt = 2.0 / 3.0 * M_PI * R * R * R;
  assert_true(fabs(vb - in->breast_volume_mesh_mm3) < 1e-9 * vt);
  assert_true(fabs(in->breast_volume_target_mm3 - vt) < 1e-9 * vt);
  double db = 1.0 - vb / vt;
  assert_true(db > 0 && db < t.breast_deficit);
  /* chest wall: clamp + slab top + interface, all flat -> the box volume up to rounding */
  double vs = tagged_plus_base(m, R, BCS_FACE_CLAMP, BCS_FACE_SLAB_TOP, 1u << 3, &closed);
  assert_int_equal(closed, 1);
  double vbox = 4.0 * half * half * 20.0;
  assert_true(fabs(vs - vbox) < 1e-9 * vbox);
  if (!p->intact) {
    long long *ct, nct;
    bcs_err e;
    double vc;
    assert_int_equal(bcs_mesh_surface(m, BCS_FACE_CAVITY, &ct, &nct, &e), BCS_OK);
    assert_int_equal(bcs_surface_volume(m->x, m->nnodes, ct, nct, &vc, &closed, &e), BCS_OK);
    free(ct);
    assert_int_equal(closed, 1);
    assert_true(fabs(vc - in->cavity_volume_mesh_mm3) < 1e-9 * vc);
    double V = 4.0 / 3.0 * M_PI * p->semi_axes_mm[0] * p->semi_axes_mm[1] * p->semi_axes_mm[2];
    double dc = 1.0 - vc / V;
    if (!(dc > 0 && dc < t.cav_deficit))
      print_error("cavity deficit %.3f %% (bound %.1f %%) for CBVP %.2f at %s\n", 100 * dc,
                  100 * t.cav_deficit, p->cbvp_pct, p->location);
    assert_true(dc > 0 && dc < t.cav_deficit);
  }
}

static int mesh_mem(const bcs_patient *p, bcs_mesh *m, bcs_mesh_info *in) {
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_mesher_mesh(p, 0, NULL, m, in, &e);
  if (rc) print_error("meshing failed: %s\n", e.msg);
  return rc;
}

/* ---------- tests ---------- */

/* The reference patient at standard fidelity: cavity and breast volume within 1 % (issue 2),
 * node count within the solver's budget (5k-8k nodes). */
static void test_reference_standard(void **st) {
  (void)st;
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "standard");
  bcs_mesh m;
  bcs_mesh_info in;
  assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
  char line[600];
  print_message("%s\n", bcs_mesh_info_line(&in, line, sizeof line));
  tol t = {0.01, 0.01};
  check_mesh(&p, &m, &in, t);
  assert_true(fabs(in.cavity_volume_target_mm3 - 115500.0) < 1.0); /* MODEL.md: 115.5 cm^3 */
  assert_true(fabs(in.cavity_volume_fe_mm3 / in.cavity_volume_target_mm3 - 1) < 0.01);
  assert_true(m.nnodes >= 5000 && m.nnodes <= 8000);
  bcs_mesh_free(&m);
}

/* The extremes of the CBVP range at standard fidelity: the cavity size scales with r, so the
 * 1 % target holds for a 11.7 mm and a 39.8 mm cavity alike (expected deficit 0.5 %). */
static void test_cbvp_extremes_standard(void **st) {
  (void)st;
  const double cb[2] = {0.5, 20.0};
  for (int i = 0; i < 2; i++) {
    bcs_patient p;
    assert_true(make_patient(&p, cb[i], "UOQ", NULL, "standard"));
    bcs_mesh m;
    bcs_mesh_info in;
    assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
    char line[600];
    print_message("CBVP %.1f: %s\n", cb[i], bcs_mesh_info_line(&in, line, sizeof line));
    tol t = {0.01, 0.01};
    check_mesh(&p, &m, &in, t);
    bcs_mesh_free(&m);
  }
}

/* CBVP 0.5 %, 5 %, 8.7 %, 20 % at every location, coarse: bounds of the file header. */
static void test_cbvp_locations_coarse(void **st) {
  (void)st;
  const double cb[] = {0.5, 5.0, 8.7, 20.0};
  const char *loc[] = {"UOQ", "UIQ", "LOQ", "LIQ", "central"};
  tol t = {0.03, 0.015}; /* breast: h_skin = 11 mm, R = 85.8 -> 0.6 %, x2.5 for scatter */
  for (size_t i = 0; i < 4; i++)
    for (size_t j = 0; j < 5; j++) {
      bcs_patient p;
      assert_true(make_patient(&p, cb[i], loc[j], NULL, "coarse"));
      bcs_mesh m;
      bcs_mesh_info in;
      assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
      print_message("CBVP %4.1f %-7s centre (%6.1f %6.1f %5.1f) r %5.2f: %lld nodes, cavity "
                    "%+.2f %%, breast %+.2f %%, qmin %.3f, %.2f s\n",
                    cb[i], loc[j], p.centre_mm[0], p.centre_mm[1], p.centre_mm[2],
                    p.semi_axes_mm[0], in.nnodes,
                    100 * (in.cavity_volume_mesh_mm3 / in.cavity_volume_target_mm3 - 1),
                    100 * (in.breast_volume_mesh_mm3 / in.breast_volume_target_mm3 - 1),
                    in.quality_min, in.t_mesh_s);
      check_mesh(&p, &m, &in, t);
      /* no slivers: Frontal-Delaunay's gamma ~ 0.002 slivers on the cavity trigger the
       * MeshAdapt remesh (measured minimum over this sweep: 0.106) */
      assert_true(in.quality_min > 0.05);
      bcs_mesh_free(&m);
    }
}

/* Ellipsoidal cavities (1.5:1:0.75 at 5 %, elongated 2:1:0.6 at 10 %): sized from the
 * mean-curvature integral so the polyhedral deficit matches a sphere's, hence the same
 * coarse bound; the elongated one must also stay within the coarse node budget (its pointed
 * ends must not drive the whole surface to the finest size). */
static void test_ellipsoid_coarse(void **st) {
  (void)st;
  const double ax[2][3] = {{1.5, 1.0, 0.75}, {2.0, 1.0, 0.6}};
  const double cb[2] = {5.0, 10.0};
  const char *loc[2] = {"UOQ", "UIQ"};
  for (int i = 0; i < 2; i++) {
    bcs_patient p;
    assert_true(make_patient(&p, cb[i], loc[i], ax[i], "coarse"));
    bcs_mesh m;
    bcs_mesh_info in;
    assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
    print_message("ellipsoid %.1f:%.1f:%.2f CBVP %.0f: %lld nodes, cavity %+.2f %%\n", ax[i][0],
                  ax[i][1], ax[i][2], cb[i], in.nnodes,
                  100 * (in.cavity_volume_mesh_mm3 / in.cavity_volume_target_mm3 - 1));
    tol t = {0.03, 0.015};
    check_mesh(&p, &m, &in, t);
    assert_true(in.nnodes < 3500);
    bcs_mesh_free(&m);
  }
}

/* Cavities elongated along x (3:1:1 to 5:1:1, also 3:1:2 and 3:1:3) at the reference location,
 * as `bcsplan mesh --cavity ellipsoid --axes 3:1:1 --cbvp 2` places them: gmsh's
 * Frontal-Delaunay left the cavity surface empty when the sphere's seam ran through the tip
 * ("No elements in volume 3 4"), while the same cavities along y and z meshed.  Every one must
 * mesh with the coarse bound of the file header on the polyhedral cavity volume against
 * 4/3 pi abc (1.6-1.8 % measured), as must the y and z directions. */
static void test_elongated_reference_coarse(void **st) {
  (void)st;
  const struct {
    double ax[3], cbvp;
  } C[] = {
      {{3, 1, 1}, 1}, {{3, 1, 1}, 2}, {{3, 1, 1}, 5}, {{4, 1, 1}, 1}, {{4, 1, 1}, 2},
      {{5, 1, 1}, 1}, {{3, 1, 2}, 2}, {{3, 1, 3}, 2}, {{1, 3, 1}, 2}, {{1, 1, 3}, 1},
  };
  tol t = {0.03, 0.015};
  for (size_t i = 0; i < sizeof C / sizeof C[0]; i++) {
    bcs_patient p;
    bcs_patient_reference(&p); /* keeps the reference centre (-17.5, 22.5, 35.5) mm */
    snprintf(p.fidelity, sizeof p.fidelity, "coarse");
    const double *a = C[i].ax;
    double V = C[i].cbvp / 100.0 * p.breast_volume_mm3;
    double sc = cbrt(3.0 * V / (4.0 * M_PI * a[0] * a[1] * a[2]));
    p.cavity_shape = BCS_CAVITY_ELLIPSOID;
    p.cbvp_pct = C[i].cbvp;
    p.cavity_volume_mm3 = V;
    for (int k = 0; k < 3; k++) p.semi_axes_mm[k] = sc * a[k], p.axes_ratio[k] = a[k];
    assert_true(tissue_margin(&p, p.centre_mm) >= BCS_TISSUE_MARGIN_MM); /* a valid input */
    bcs_mesh m;
    bcs_mesh_info in;
    if (mesh_mem(&p, &m, &in) != BCS_OK)
      fail_msg("ellipsoid %g:%g:%g CBVP %g at the reference location did not mesh", a[0], a[1],
               a[2], C[i].cbvp);
    double dv = in.cavity_volume_mesh_mm3 / (4.0 / 3.0 * M_PI * p.semi_axes_mm[0] *
                                             p.semi_axes_mm[1] * p.semi_axes_mm[2]) - 1.0;
    print_message("ellipsoid %g:%g:%g CBVP %g: %lld nodes, cavity %+.2f %%, qmin %.3f, %.2f s\n",
                  a[0], a[1], a[2], C[i].cbvp, in.nnodes, 100 * dv, in.quality_min,
                  in.t_mesh_s);
    assert_true(dv < 0 && -dv < t.cav_deficit);
    check_mesh(&p, &m, &in, t);
    assert_true(in.quality_min > 0.05);
    bcs_mesh_free(&m);
  }
}

static void test_intact_coarse(void **st) {
  (void)st;
  bcs_patient p;
  bcs_patient_reference(&p);
  p.intact = 1;
  snprintf(p.fidelity, sizeof p.fidelity, "coarse");
  bcs_mesh m;
  bcs_mesh_info in;
  assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
  tol t = {0.03, 0.015};
  check_mesh(&p, &m, &in, t);
  assert_true(in.cavity_volume_mesh_mm3 == 0.0);
  bcs_mesh_free(&m);
}

/* tet10 (coarse-p2): VTK edge-node order (node 4+a near the midpoint of VTK edge a, which
 * catches gmsh's 8/9 order), curved cavity edges on the sphere, and the curved FE cavity
 * volume within 0.5 % although the corner polyhedron misses ~3 %. */
static void test_p2_coarse(void **st) {
  (void)st;
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "coarse-p2");
  bcs_mesh m;
  bcs_mesh_info in;
  assert_int_equal(mesh_mem(&p, &m, &in), BCS_OK);
  assert_int_equal(m.order, 2);
  assert_int_equal(m.npe, 10);
  assert_int_equal(m.tri_npe, 6);
  static const int edge[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  for (int64_t k = 0; k < m.nelem; k++) {
    const int64_t *c = m.cells + 10 * k;
    for (int a = 0; a < 6; a++) {
      const double *x0 = m.x + 3 * c[edge[a][0]], *x1 = m.x + 3 * c[edge[a][1]],
                   *xm = m.x + 3 * c[4 + a];
      double l = 0, dm = 0;
      for (int d = 0; d < 3; d++) {
        l += (x1[d] - x0[d]) * (x1[d] - x0[d]);
        double mid = 0.5 * (x0[d] + x1[d]);
        dm += (xm[d] - mid) * (xm[d] - mid);
      }
      assert_true(dm < 0.04 * l); /* within 0.2 edge lengths of the straight midpoint */
    }
  }
  static const int tedge[3][2] = {{0, 1}, {1, 2}, {2, 0}}; /* tri6 edge nodes 3, 4, 5 */
  for (int64_t i = 0; i < m.ntri; i++) {
    const int64_t *tr = m.tris + 6 * i;
    for (int a = 0; a < 3; a++) {
      const double *x0 = m.x + 3 * tr[tedge[a][0]], *x1 = m.x + 3 * tr[tedge[a][1]],
                   *xm = m.x + 3 * tr[3 + a];
      double l = 0, dm = 0;
      for (int d = 0; d < 3; d++) {
        l += (x1[d] - x0[d]) * (x1[d] - x0[d]);
        dm += (xm[d] - 0.5 * (x0[d] + x1[d])) * (xm[d] - 0.5 * (x0[d] + x1[d]));
      }
      assert_true(dm < 0.04 * l); /* flipped triangles keep their edge nodes matched */
    }
  }
  long long on = 0, all = 0;
  for (int64_t i = 0; i < m.ntri; i++)
    if (m.tri_tag[i] == BCS_FACE_CAVITY)
      for (int a = 3; a < 6; a++, all++)
        on += fabs(ellipsoid_k(&p, m.x + 3 * m.tris[6 * i + a]) - 1.0) < 1e-6;
  assert_true(on >= all - 6 * in.n_straightened); /* curved: edge nodes on the sphere */
  assert_true(fabs(in.cavity_volume_fe_mm3 / in.cavity_volume_target_mm3 - 1) < 0.005);
  assert_true(fabs(in.breast_volume_fe_mm3 / in.breast_volume_target_mm3 - 1) < 0.005);
  tol t = {0.045, 0.02}; /* corner polyhedron with h x 1.3 (P2_SIZE_FACTOR): 1.7^2 x 1.8 % */
  check_mesh(&p, &m, &in, t);
  bcs_mesh_free(&m);
}

static int same_file(const char *a, const char *b) {
  char *ta, *tb;
  size_t la, lb;
  bcs_err e;
  if (bcs_read_text(a, &ta, &la, &e)) return 0;
  if (bcs_read_text(b, &tb, &lb, &e)) {
    free(ta);
    return 0;
  }
  int same = la == lb && memcmp(ta, tb, la) == 0;
  free(ta);
  free(tb);
  return same;
}

static void rm_run(const char *dir) {
  const char *f[] = {"mesh.msh", "mesh.h5", "mesh.xdmf", "mesh.json"};
  char p[512];
  for (int i = 0; i < 4; i++) remove(bcs_path(p, sizeof p, dir, f[i]));
  rmdir(dir);
}

/* Stage files, byte-identical repeat without cache, cache hit with identical files, cache
 * miss on changed geometry, no temporary files left behind. */
static void test_run_determinism_cache(void **st) {
  (void)st;
  char base[] = "/tmp/bcs_test_mesher_XXXXXX";
  assert_non_null(mkdtemp(base));
  char d1[256], d2[256], d3[256], d4[256], d5[256], cache[256], p1[300], p2[300];
  snprintf(d1, sizeof d1, "%s/run1", base);
  snprintf(d2, sizeof d2, "%s/run2", base);
  snprintf(d3, sizeof d3, "%s/run3", base);
  snprintf(d4, sizeof d4, "%s/run4", base);
  snprintf(d5, sizeof d5, "%s/run5", base);
  snprintf(cache, sizeof cache, "%s/cache", base);
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "coarse");
  bcs_mesh_info i1, i2, i3, i4, i5;
  bcs_err e;
  setenv("BCS_CACHE_DIR", "off", 1);
  assert_int_equal(bcs_mesher_run(&p, d1, 0, &i1, &e), BCS_OK);
  assert_int_equal(bcs_mesher_run(&p, d2, 0, &i2, &e), BCS_OK);
  assert_int_equal(i1.cached, 0);
  assert_int_equal(i2.cached, 0);
  const char *files[] = {"mesh.msh", "mesh.h5"};
  for (int f = 0; f < 2; f++)
    assert_true(same_file(bcs_path(p1, sizeof p1, d1, files[f]), bcs_path(p2, sizeof p2, d2, files[f])));
  assert_true(same_file(bcs_path(p1, sizeof p1, d1, "mesh.xdmf"), bcs_path(p2, sizeof p2, d2, "mesh.xdmf")));
  assert_false(bcs_exists(bcs_path(p1, sizeof p1, d1, "mesh.tmp.msh")));
  assert_false(bcs_exists(bcs_path(p1, sizeof p1, d1, "mesh.h5.tmp")));
  /* file contents: physical groups in the .msh, the .h5 reads back as a valid tagged mesh */
  char *txt;
  size_t len;
  assert_int_equal(bcs_read_text(bcs_path(p1, sizeof p1, d1, "mesh.msh"), &txt, &len, &e), BCS_OK);
  assert_non_null(strstr(txt, "$MeshFormat\n4.1 0 8"));
  const char *groups[] = {"2 1 \"skin\"", "2 2 \"cavity_surface\"", "2 3 \"clamp\"",
                          "2 4 \"slab_top\"", "3 1 \"breast\"", "3 2 \"cavity\"",
                          "3 3 \"chest_wall\""};
  for (int g = 0; g < 7; g++) assert_non_null(strstr(txt, groups[g]));
  free(txt);
  assert_int_equal(bcs_read_text(bcs_path(p1, sizeof p1, d1, "mesh.json"), &txt, &len, &e), BCS_OK);
  char want[64];
  snprintf(want, sizeof want, "\"nnodes\":%lld", i1.nnodes);
  assert_non_null(strstr(txt, want));
  free(txt);
  bcs_mesh m;
  assert_int_equal(bcs_mesh_read_h5(&m, bcs_path(p1, sizeof p1, d1, "mesh.h5"), &e), BCS_OK);
  tol t = {0.03, 0.015};
  check_mesh(&p, &m, &i1, t);
  bcs_mesh_free(&m);
  /* cache */
  setenv("BCS_CACHE_DIR", cache, 1);
  assert_int_equal(bcs_mesher_run(&p, d3, 0, &i3, &e), BCS_OK);
  assert_int_equal(i3.cached, 0);
  assert_int_equal(bcs_mesher_run(&p, d4, 0, &i4, &e), BCS_OK);
  assert_int_equal(i4.cached, 1);
  assert_true(i4.t_mesh_s == 0.0);
  assert_int_equal(i4.nnodes, i1.nnodes);
  assert_true(i4.quality_min == i1.quality_min);
  assert_true(i4.cavity_volume_mesh_mm3 == i1.cavity_volume_mesh_mm3);
  for (int f = 0; f < 2; f++)
    assert_true(same_file(bcs_path(p1, sizeof p1, d1, files[f]), bcs_path(p2, sizeof p2, d4, files[f])));
  /* a damaged cache entry is ignored (meshed again, same files) */
  {
    char key[32], c5[400];
    snprintf(key, sizeof key, "%016llx", i3.geometry_key);
    snprintf(c5, sizeof c5, "%s/%s/mesh.h5", cache, key);
    assert_true(bcs_exists(c5));
    assert_int_equal(bcs_write_text(c5, "not an HDF5 file", &e), BCS_OK);
    rm_run(d4);
    assert_int_equal(bcs_mesher_run(&p, d4, 0, &i4, &e), BCS_OK);
    assert_int_equal(i4.cached, 0);
    assert_true(same_file(bcs_path(p1, sizeof p1, d1, "mesh.h5"), bcs_path(p2, sizeof p2, d4, "mesh.h5")));
    rm_run(d4); /* and the entry was replaced: a hit again */
    assert_int_equal(bcs_mesher_run(&p, d4, 0, &i4, &e), BCS_OK);
    assert_int_equal(i4.cached, 1);
  }
  p.centre_mm[2] += 1.0; /* other geometry: no hit */
  assert_int_equal(bcs_mesher_run(&p, d5, 0, &i5, &e), BCS_OK);
  assert_int_equal(i5.cached, 0);
  unsetenv("BCS_CACHE_DIR");
  rm_run(d1), rm_run(d2), rm_run(d3), rm_run(d4), rm_run(d5);
  /* cache entries: <key>/mesh.msh, mesh.h5 */
  char cmd[600];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", base);
  assert_int_equal(system(cmd), 0);
}

/* Input errors are reported before a run folder exists. */
static void test_errors(void **st) {
  (void)st;
  bcs_patient p;
  bcs_err e;
  bcs_mesh_info in;
  const char *dir = "/tmp/bcs_test_mesher_never_created";
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "ultra");
  assert_int_equal(bcs_mesher_run(&p, dir, 0, &in, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "fidelity 'ultra'"));
  assert_false(bcs_exists(dir));
  bcs_patient_reference(&p);
  p.semi_axes_mm[0] = p.semi_axes_mm[1] = p.semi_axes_mm[2] = 45.0; /* pokes through */
  assert_int_equal(bcs_mesher_run(&p, dir, 0, &in, &e), BCS_EINPUT);
  assert_non_null(strstr(e.msg, "does not fit"));
  assert_false(bcs_exists(dir));
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_errors),
      cmocka_unit_test(test_reference_standard),
      cmocka_unit_test(test_cbvp_extremes_standard),
      cmocka_unit_test(test_cbvp_locations_coarse),
      cmocka_unit_test(test_ellipsoid_coarse),
      cmocka_unit_test(test_elongated_reference_coarse),
      cmocka_unit_test(test_intact_coarse),
      cmocka_unit_test(test_p2_coarse),
      cmocka_unit_test(test_run_determinism_cache),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
