/* mesher.c - geometry, meshing and conversion with the gmsh 4.8 C API (OpenCASCADE kernel),
 * mesh cache and the mesh stage driver bcs_mesher_run.
 *
 * Geometry (MODEL.md section 2): upper hemisphere of radius R on z = 0, slab
 * [-90,90]^2 x [-20,0] (widened to [-(R+15), R+15]^2 when R > 75 mm), cavity = unit sphere
 * (poles turned onto the longest semi-axis, seam onto the shortest: see orient_unit_sphere)
 * dilated to the semi-axes (global x, y, z axes) at the centre, then rotated about the centre
 * by the patient's cavity rotation (OCC rotate).  The three are fragmented into one
 * conforming model; the volumes are identified
 * from the fragment map (the cavity's image is the cavity, the rest of the hemisphere's image
 * is the breast, the slab's image is the chest wall) and the faces from their bounding boxes:
 *   cavity surface = boundary of the cavity volume;
 *   skin           = breast boundary faces that are not cavity faces and rise above z = 0;
 *   base           = breast boundary faces in the plane z = 0 (interface, untagged);
 *   clamp          = slab boundary faces in the planes z = -20, x = +-90, y = +-90;
 *   slab top       = slab boundary faces in z = 0 that are not breast faces.
 *
 * Size field: Min of two thresholds on the distances to the cavity surface and to the skin
 * (evaluated analytically in a gmsh size callback, see size_ctx).  Near the
 * cavity h_cav = k_level * r_c with r_c the smallest radius of curvature of the cavity (r for a
 * sphere, c^2/a for semi-axes a >= b >= c): the inscribed triangulation of a sphere with edge h
 * loses a volume fraction of about 3 h^2 / (8 r^2) (mean sagitta h^2/(8r) over the surface), so
 * k = 0.115 at standard keeps the cavity volume deficit near 0.5 %, below the 1 % target.
 *
 * Meshing: one thread, Frontal-Delaunay 2-D, Delaunay 3-D (HXT is not reproducible in gmsh
 * 4.8 even with one thread), gmsh's tet optimiser (Netgen's is not compiled into Debian's
 * gmsh).  Second order ("-p2"): gmshModelMeshSetOrder(2) with
 * curved edges on the geometry (Mesh.SecondOrderLinear = 0); the quality check samples the
 * Jacobian of every curved element.
 */
#include <errno.h>
#include <gmshc.h>
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "mesher_internal.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define SLAB_HALF_REF 90.0 /* MODEL.md: slab 180 x 180 x 20 mm */
#define SLAB_RIM 15.0      /* mm of slab kept beyond the breast base for large breasts */
#define BREAST_R_MAX 150.0 /* mm (about 7 litres): beyond any plausible breast */
/* Half width of the chest-wall slab: the reference 90 mm, widened to R + 15 mm for breasts
 * whose base would otherwise reach the clamped sides (R > 75 mm, about 880 cm^3). */
static double slab_half(const bcs_patient *p) {
  return fmax(SLAB_HALF_REF, p->breast_radius_mm + SLAB_RIM);
}
#define SLAB_HALF (slab_half(p))
#define SLAB_DEPTH 20.0
#define GEO_TOL 1e-3 /* mm: bounding-box tolerance for face identification */

/* ---------- fidelity levels ---------- */

typedef struct level {
  const char *name;
  double k_cav;  /* h_cav / smallest cavity radius of curvature */
  double h_skin; /* mm */
  double h_far;  /* mm */
} level;

static const level LEVELS[] = {
    {"quick", 0.22, 11.0, 22.0}, /* the coarse mesh (shared through the cache); looser time
                                    tolerances in the solver */
    {"coarse", 0.22, 11.0, 22.0},
    {"standard", 0.115, 6.5, 14.0},
    {"fine", 0.06, 3.4, 7.5},
};
#define P2_SIZE_FACTOR 1.3 /* tet10: same accuracy target with fewer, larger elements */
#define GROWTH 0.3         /* size increase per mm of distance from a refined surface */
#define H_CAV_MIN 0.8      /* mm: floor for very small cavities */

/* Mean curvature of the ellipsoid with semi-axes s at its surface point ps:
 * H = |(|ps|^2 - a^2 - b^2 - c^2)| / (2 a^2 b^2 c^2 |n|^3), n = (x/a^2, y/b^2, z/c^2);
 * also the Gaussian curvature K = 1/(a^2 b^2 c^2 |n|^4). */
static void ellipsoid_curvatures(const double *s, const double *ps, double *H, double *K) {
  double n2 = 0.0, p2 = 0.0, abc2 = 1.0, sum2 = 0.0;
  for (int i = 0; i < 3; i++) {
    double s2 = s[i] * s[i];
    n2 += ps[i] * ps[i] / (s2 * s2);
    p2 += ps[i] * ps[i];
    abc2 *= s2;
    sum2 += s2;
  }
  *K = 1.0 / (abc2 * n2 * n2);
  *H = fabs(p2 - sum2) / (2.0 * abc2 * n2 * sqrt(n2));
}

/* Cavity length scale rho with the same polyhedral volume deficit as a sphere of radius rho
 * meshed with edge k rho: a triangulation of edge h inscribed in a surface of mean curvature
 * H loses about h^2 H / 8 of volume per unit area (sphere: 3 h^2 / (8 r^2) of its volume),
 * so a uniform h = k rho with rho = sqrt(3 V / int H dA) gives the sphere's relative deficit
 * 3 k^2 / 8.  Sphere: rho = r exactly; ellipsoid: midpoint rule in (theta, phi). */
static double cavity_length_scale(const bcs_patient *p) {
  const double *s = p->semi_axes_mm;
  if (s[0] == s[1] && s[1] == s[2]) return s[0];
  const int nt = 90, np = 180;
  double iH = 0.0;
  for (int i = 0; i < nt; i++) {
    double th = M_PI * (i + 0.5) / nt, st = sin(th), ct = cos(th);
    for (int j = 0; j < np; j++) {
      double ph = 2.0 * M_PI * (j + 0.5) / np, sp = sin(ph), cp = cos(ph);
      double x[3] = {s[0] * st * cp, s[1] * st * sp, s[2] * ct};
      double xt[3] = {s[0] * ct * cp, s[1] * ct * sp, -s[2] * st};
      double xp[3] = {-s[0] * st * sp, s[1] * st * cp, 0.0};
      double n[3] = {xt[1] * xp[2] - xt[2] * xp[1], xt[2] * xp[0] - xt[0] * xp[2],
                     xt[0] * xp[1] - xt[1] * xp[0]};
      double H, K;
      ellipsoid_curvatures(s, x, &H, &K);
      iH += H * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) * (M_PI / nt) * (2.0 * M_PI / np);
    }
  }
  double V = 4.0 / 3.0 * M_PI * s[0] * s[1] * s[2];
  return sqrt(3.0 * V / iH);
}

static int level_sizes(const bcs_patient *p, const char *fidelity, double *k_cavity,
                       double *h_cavity, double *h_skin, double *h_far, int *order, bcs_err *e) {
  char base[24];
  const char *f = (fidelity && fidelity[0]) ? fidelity : "standard";
  snprintf(base, sizeof base, "%s", f);
  int ord = 1;
  size_t n = strlen(base);
  if (n > 3 && strcmp(base + n - 3, "-p2") == 0) {
    ord = 2;
    base[n - 3] = '\0';
  }
  const level *lv = NULL;
  for (size_t i = 0; i < sizeof LEVELS / sizeof LEVELS[0]; i++)
    if (strcmp(base, LEVELS[i].name) == 0) lv = &LEVELS[i];
  if (!lv)
    return bcs_fail(e, BCS_EINPUT,
                    "fidelity '%s' is unknown: use quick, coarse, standard or fine, optionally with "
                    "the suffix -p2 (quadratic tets), e.g. standard-p2",
                    f);
  /* BCS_MESH_SIZES=K_CAV:H_SKIN:H_FAR replaces the level's sizes (measuring graded meshes;
   * part of the cache key) */
  level ov = *lv;
  const char *ms = getenv("BCS_MESH_SIZES");
  if (ms && ms[0]) {
    if (sscanf(ms, "%lf:%lf:%lf", &ov.k_cav, &ov.h_skin, &ov.h_far) != 3 || !(ov.k_cav > 0) ||
        !(ov.h_skin > 0) || !(ov.h_far > 0))
      return bcs_fail(e, BCS_EINPUT, "BCS_MESH_SIZES '%s': give K_CAV:H_SKIN:H_FAR, three "
                      "positive numbers (e.g. 0.115:11:22)", ms);
    lv = &ov;
  }
  double fac = ord == 2 ? P2_SIZE_FACTOR : 1.0;
  double hs = lv->h_skin * fac, hf = lv->h_far * fac;
  double hc = hs;
  if (!p->intact) {
    hc = lv->k_cav * cavity_length_scale(p) * fac;
    if (hc < H_CAV_MIN) hc = H_CAV_MIN;
    if (hc > hs) hc = hs;
  }
  *k_cavity = lv->k_cav * fac;
  *h_cavity = hc;
  *h_skin = hs;
  *h_far = hf;
  *order = ord;
  return BCS_OK;
}

int bcs_mesher_sizes(const bcs_patient *p, const char *fidelity, double *h_cavity,
                     double *h_skin, double *h_far, int *order, bcs_err *e) {
  double k;
  return level_sizes(p, fidelity, &k, h_cavity, h_skin, h_far, order, e);
}

/* ---------- gmsh helpers ---------- */
#define gmsh_fail bcs_gmsh_fail
#define opt bcs_gmsh_opt

int bcs_gmsh_fail(bcs_err *e, const char *what) {
  char *msg = NULL;
  int ierr = 0;
  gmshLoggerGetLastError(&msg, &ierr);
  int rc = bcs_fail(e, BCS_ELIB, "gmsh failed while %s: %s", what,
                    (msg && msg[0]) ? msg : "no message (run with verbose to see gmsh output)");
  if (msg) gmshFree(msg);
  return rc;
}

int bcs_gmsh_opt(const char *name, double v, bcs_err *e) {
  int ierr = 0;
  gmshOptionSetNumber(name, v, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh rejected option %s = %g", name, v);
  return BCS_OK;
}

typedef struct int_list {
  int *v;
  int n, cap;
} int_list;

static int il_push(int_list *l, int x) {
  if (l->n == l->cap) {
    int cap = l->cap ? 2 * l->cap : 16;
    int *v = realloc(l->v, sizeof *v * (size_t)cap);
    if (!v) return BCS_ENOMEM;
    l->v = v;
    l->cap = cap;
  }
  l->v[l->n++] = x;
  return BCS_OK;
}
static int il_has(const int_list *l, int x) {
  for (int i = 0; i < l->n; i++)
    if (l->v[i] == x) return 1;
  return 0;
}
static void il_free(int_list *l) {
  free(l->v);
  l->v = NULL;
  l->n = l->cap = 0;
}

/* Model entities found after the fragment. */
typedef struct model_ents {
  int vol_breast, vol_cavity, vol_chest; /* 0 if absent */
  int_list skin, cavity, clamp, slab_top, base;
} model_ents;

static void ents_free(model_ents *m) {
  il_free(&m->skin);
  il_free(&m->cavity);
  il_free(&m->clamp);
  il_free(&m->slab_top);
  il_free(&m->base);
}

/* Boundary faces of one volume (unsigned tags) into l. */
static int vol_faces(int vol, int_list *l, bcs_err *e) {
  int dt[2] = {3, vol}, *out = NULL, ierr = 0;
  size_t nout = 0;
  gmshModelGetBoundary(dt, 2, &out, &nout, 0, 0, 0, &ierr);
  if (ierr) return gmsh_fail(e, "getting the boundary of a volume");
  int rc = BCS_OK;
  for (size_t i = 0; i + 1 < nout && rc == BCS_OK; i += 2)
    if (out[i] == 2 && !il_has(l, abs(out[i + 1]))) rc = il_push(l, abs(out[i + 1]));
  gmshFree(out);
  if (rc) return bcs_fail(e, BCS_ENOMEM, "out of memory listing faces");
  return BCS_OK;
}

static int bbox(int dim, int tag, double b[6], bcs_err *e) {
  int ierr = 0;
  gmshModelGetBoundingBox(dim, tag, &b[0], &b[1], &b[2], &b[3], &b[4], &b[5], &ierr);
  if (ierr) return gmsh_fail(e, "getting a bounding box");
  return BCS_OK;
}

static int near(double a, double b) { return fabs(a - b) < GEO_TOL; }

/* Sampled check that the cavity lies strictly inside the hemisphere above z = 0 (the input
 * stage enforces the clinical margin BCS_TISSUE_MARGIN_MM; this guards the geometry). */
static int check_cavity_inside(const bcs_patient *p, bcs_err *e) {
  const double *c = p->centre_mm, *s = p->semi_axes_mm;
  double R = p->breast_radius_mm, worst_skin = INFINITY, worst_base = INFINITY, Q[9];
  bcs_patient_cavity_frame(p, Q); /* surface points c + Q (s * u) of the rotated ellipsoid */
  for (int i = 0; i <= 36; i++) {
    double th = M_PI * i / 36.0;
    for (int j = 0; j < 72; j++) {
      double ph = 2.0 * M_PI * j / 72.0;
      double l[3] = {s[0] * sin(th) * cos(ph), s[1] * sin(th) * sin(ph), s[2] * cos(th)}, q[3];
      for (int a = 0; a < 3; a++) q[a] = c[a] + Q[3 * a] * l[0] + Q[3 * a + 1] * l[1] + Q[3 * a + 2] * l[2];
      double r = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
      if (R - r < worst_skin) worst_skin = R - r;
      if (q[2] < worst_base) worst_base = q[2];
    }
  }
  if (worst_skin < 0.5 || worst_base < 0.5)
    return bcs_fail(e, BCS_EINPUT,
                    "cavity (semi-axes %.2f, %.2f, %.2f mm at (%.2f, %.2f, %.2f) mm) does not fit "
                    "inside the breast of radius %.2f mm: %.2f mm to the skin and %.2f mm to the "
                    "chest wall (at least %.1f mm of tissue is required); choose a smaller CBVP "
                    "or another location",
                    s[0], s[1], s[2], c[0], c[1], c[2], R, worst_skin, worst_base,
                    BCS_TISSUE_MARGIN_MM);
  return BCS_OK;
}

/* Parametrisation of the cavity surface.  OCC's sphere has its poles on its local z axis and
 * its seam (the periodic boundary of the longitude) on the meridian through its local +x;
 * dilating it keeps that parametrisation.  If the seam passes through a strongly curved point
 * that is not a pole - the tip of a cavity elongated along x (3:1:1 and beyond, 3:1:2,
 * 3:1:3) - gmsh 4.8's Frontal-Delaunay inserts no interior node next to the seam's closely
 * spaced nodes ("Point ... cannot be inserted because it is too close to another point"),
 * the surface stays empty and the 3-D step fails with "No elements in volume".  Elongation
 * along z (tips at the poles) or y (tips away from the seam) meshed.  So before the dilation
 * the unit sphere is turned (an exact rotation: the shape is unchanged) so that its poles lie
 * on the longest semi-axis and its seam crosses the end of the shortest one, the flattest
 * point: the seam then meets the most curved points only at the poles, where the sphere's
 * parametrisation is singular anyway.  Ties keep z for the poles and x for the seam, so a
 * sphere and an ellipsoid elongated along z are built exactly as before. */
static int orient_unit_sphere(int dt[2], const double c[3], const double s[3], bcs_err *e) {
  int L = 2, S = -1, ierr = 0;
  for (int i = 1; i >= 0; i--)
    if (s[i] > s[L]) L = i;
  for (int i = 0; i < 3; i++)
    if (i != L && (S < 0 || s[i] < s[S])) S = i;
  double x1[3] = {1.0, 0.0, 0.0}; /* image of the sphere's local +x (seam direction) */
  if (L != 2) { /* quarter turn about e_z x e_L: e_z -> e_L */
    double ax[3] = {L == 1 ? -1.0 : 0.0, L == 0 ? 1.0 : 0.0, 0.0}, Q[9];
    gmshModelOccRotate(dt, 2, c[0], c[1], c[2], ax[0], ax[1], ax[2], M_PI / 2, &ierr);
    if (ierr) return gmsh_fail(e, "turning the cavity sphere onto its longest axis");
    bcs_rotation_matrix(ax, 90.0, Q);
    for (int a = 0; a < 3; a++) x1[a] = Q[3 * a];
  }
  if (fabs(x1[S]) < 0.5) { /* quarter turn about e_L: seam onto the shortest axis */
    double ax[3] = {0.0, 0.0, 0.0};
    ax[L] = 1.0;
    gmshModelOccRotate(dt, 2, c[0], c[1], c[2], ax[0], ax[1], ax[2], M_PI / 2, &ierr);
    if (ierr) return gmsh_fail(e, "turning the cavity sphere's seam");
  }
  return BCS_OK;
}

static int build_geometry(const bcs_patient *p, model_ents *me, bcs_err *e) {
  int ierr = 0;
  double R = p->breast_radius_mm;
  int breast = gmshModelOccAddSphere(0, 0, 0, R, -1, 0.0, M_PI / 2, 2 * M_PI, &ierr);
  if (ierr) return gmsh_fail(e, "adding the breast hemisphere");
  int slab = gmshModelOccAddBox(-SLAB_HALF, -SLAB_HALF, -SLAB_DEPTH, 2 * SLAB_HALF,
                                2 * SLAB_HALF, SLAB_DEPTH, -1, &ierr);
  if (ierr) return gmsh_fail(e, "adding the chest-wall slab");
  int cav = 0;
  if (!p->intact) {
    const double *c = p->centre_mm, *s = p->semi_axes_mm;
    cav = gmshModelOccAddSphere(c[0], c[1], c[2], 1.0, -1, -M_PI / 2, M_PI / 2, 2 * M_PI, &ierr);
    if (ierr) return gmsh_fail(e, "adding the cavity sphere");
    int dt[2] = {3, cav};
    BCS_TRY(orient_unit_sphere(dt, c, s, e));
    gmshModelOccDilate(dt, 2, c[0], c[1], c[2], s[0], s[1], s[2], &ierr);
    if (ierr) return gmsh_fail(e, "dilating the cavity to its semi-axes");
    if (p->cavity_rot_deg != 0.0) {
      const double *ax = p->cavity_rot_axis;
      gmshModelOccRotate(dt, 2, c[0], c[1], c[2], ax[0], ax[1], ax[2],
                         p->cavity_rot_deg * M_PI / 180.0, &ierr);
      if (ierr) return gmsh_fail(e, "rotating the cavity about its centre");
    }
  }
  int obj[4] = {3, breast, 3, slab}, tool[2] = {3, cav};
  int *out = NULL, **map = NULL;
  size_t nout = 0, *mapn = NULL, mapnn = 0;
  gmshModelOccFragment(obj, 4, tool, p->intact ? 0 : 2, &out, &nout, &map, &mapn, &mapnn, -1, 1,
                       1, &ierr);
  if (ierr) return gmsh_fail(e, "fragmenting breast, slab and cavity");
  int rc = BCS_OK;
  int expect = p->intact ? 2 : 3;
  if ((int)mapnn != expect) rc = bcs_fail(e, BCS_ELIB, "fragment returned %zu maps", mapnn);
  /* map[0] = images of the hemisphere, map[1] = slab, map[2] = cavity */
  if (rc == BCS_OK && !p->intact) {
    if (mapn[2] != 2 || map[2][0] != 3)
      rc = bcs_fail(e, BCS_EMESH, "the cavity was split by the fragment (it touches the skin or "
                                  "the chest wall): reduce the CBVP or move the cavity");
    else
      me->vol_cavity = map[2][1];
  }
  if (rc == BCS_OK) {
    for (size_t j = 0; j + 1 < mapn[0]; j += 2)
      if (map[0][j] == 3 && map[0][j + 1] != me->vol_cavity) {
        if (me->vol_breast)
          rc = bcs_fail(e, BCS_EMESH, "the breast split into several volumes in the fragment");
        me->vol_breast = map[0][j + 1];
      }
    if (mapn[1] != 2 || map[1][0] != 3)
      rc = bcs_fail(e, BCS_EMESH, "the chest-wall slab split into several volumes");
    else
      me->vol_chest = map[1][1];
    if (rc == BCS_OK && !me->vol_breast) rc = bcs_fail(e, BCS_EMESH, "no breast volume left");
  }
  gmshFree(out);
  for (size_t i = 0; i < mapnn; i++) gmshFree(map[i]);
  gmshFree(map);
  gmshFree(mapn);
  if (rc) return rc;
  gmshModelOccSynchronize(&ierr);
  if (ierr) return gmsh_fail(e, "synchronising the OpenCASCADE model");

  /* faces by geometry */
  int_list fb = {0}, fs = {0};
  if (me->vol_cavity) BCS_TRY(vol_faces(me->vol_cavity, &me->cavity, e));
  rc = vol_faces(me->vol_breast, &fb, e);
  if (rc == BCS_OK) rc = vol_faces(me->vol_chest, &fs, e);
  for (int i = 0; i < fb.n && rc == BCS_OK; i++) {
    int t = fb.v[i];
    double b[6];
    if ((rc = bbox(2, t, b, e))) break;
    if (il_has(&me->cavity, t)) continue;
    if (near(b[2], 0.0) && near(b[5], 0.0))
      rc = il_push(&me->base, t);
    else
      rc = il_push(&me->skin, t);
  }
  for (int i = 0; i < fs.n && rc == BCS_OK; i++) {
    int t = fs.v[i];
    double b[6];
    if ((rc = bbox(2, t, b, e))) break;
    int bottom = near(b[2], -SLAB_DEPTH) && near(b[5], -SLAB_DEPTH);
    int side = (near(b[0], b[3]) && near(fabs(b[0]), SLAB_HALF)) ||
               (near(b[1], b[4]) && near(fabs(b[1]), SLAB_HALF));
    int top = near(b[2], 0.0) && near(b[5], 0.0);
    if (bottom || side)
      rc = il_push(&me->clamp, t);
    else if (top && !il_has(&me->base, t))
      rc = il_push(&me->slab_top, t);
    else if (!top)
      rc = bcs_fail(e, BCS_EMESH, "unexpected chest-wall face %d (bbox z %.2f..%.2f)", t, b[2],
                    b[5]);
  }
  il_free(&fb);
  il_free(&fs);
  if (rc) return rc == BCS_ENOMEM ? bcs_fail(e, rc, "out of memory identifying faces") : rc;
  if (me->skin.n == 0 || me->base.n == 0 || me->clamp.n != 5 || me->slab_top.n == 0 ||
      (!p->intact && me->cavity.n == 0))
    return bcs_fail(e, BCS_EMESH,
                    "face identification failed: %d skin, %d base, %d clamp (5 expected), %d "
                    "slab-top, %d cavity faces",
                    me->skin.n, me->base.n, me->clamp.n, me->slab_top.n, me->cavity.n);

  /* physical groups */
  struct {
    int dim, tag;
    int *v, n;
    const char *name;
  } g[] = {
      {3, BCS_REGION_BREAST, &me->vol_breast, 1, "breast"},
      {3, BCS_REGION_CAVITY, &me->vol_cavity, 1, "cavity"},
      {3, BCS_REGION_CHEST, &me->vol_chest, 1, "chest_wall"},
      {2, BCS_FACE_SKIN, me->skin.v, me->skin.n, "skin"},
      {2, BCS_FACE_CAVITY, me->cavity.v, me->cavity.n, "cavity_surface"},
      {2, BCS_FACE_CLAMP, me->clamp.v, me->clamp.n, "clamp"},
      {2, BCS_FACE_SLAB_TOP, me->slab_top.v, me->slab_top.n, "slab_top"},
  };
  for (size_t i = 0; i < sizeof g / sizeof g[0]; i++) {
    if (g[i].n == 0 || g[i].v[0] == 0) continue; /* intact: no cavity */
    gmshModelAddPhysicalGroup(g[i].dim, g[i].v, (size_t)g[i].n, g[i].tag, &ierr);
    if (ierr) return gmsh_fail(e, "adding a physical group");
    gmshModelSetPhysicalName(g[i].dim, g[i].tag, g[i].name, &ierr);
    if (ierr) return gmsh_fail(e, "naming a physical group");
  }
  return BCS_OK;
}

/* Size field.  gmsh 4.8's Distance field samples OCC surface triangulations (about 10 s per
 * mesh here, mostly in BRepMesh), so the same Distance -> Threshold grading is evaluated
 * analytically in a size callback: the geometry is a sphere cap and an ellipsoid. */
typedef struct size_ctx {
  double R;          /* breast radius */
  int cavity;        /* 0: intact */
  double c[3], s[3]; /* cavity centre, semi-axes */
  double Q[9];       /* cavity frame (x_global = c + Q x_local) */
  double hc, hs, hf; /* sizes at cavity, skin, far */
} size_ctx;

/* Threshold: hmin up to distance 0.5 hmin, then linear growth GROWTH per mm up to hmax. */
static double threshold(double d, double hmin, double hmax) {
  double dmin = 0.5 * hmin;
  if (d <= dmin) return hmin;
  double h = hmin + GROWTH * (d - dmin);
  return h < hmax ? h : hmax;
}

/* Distance to the skin (hemisphere cap of radius R above z = 0). */
static double dist_skin(const size_ctx *z, double x, double y, double w) {
  if (w >= 0.0) return fabs(z->R - sqrt(x * x + y * y + w * w));
  double rho = sqrt(x * x + y * y); /* below the base: nearest is the rim circle */
  return sqrt((rho - z->R) * (rho - z->R) + w * w);
}

/* Point (x, y, w) in the cavity's frame: q = Q^T (x - c). */
static void cavity_local(const size_ctx *z, double x, double y, double w, double q[3]) {
  double d[3] = {x - z->c[0], y - z->c[1], w - z->c[2]};
  for (int i = 0; i < 3; i++) q[i] = z->Q[i] * d[0] + z->Q[3 + i] * d[1] + z->Q[6 + i] * d[2];
}

/* First-order distance to the ellipsoid sum(q_i/s_i)^2 = 1: |k - 1| / |grad k| (exact for a
 * sphere). */
static double dist_cavity(const size_ctx *z, double x, double y, double w) {
  double q[3];
  cavity_local(z, x, y, w, q);
  double k2 = 0.0, g2 = 0.0;
  for (int i = 0; i < 3; i++) {
    k2 += q[i] * q[i] / (z->s[i] * z->s[i]);
    g2 += q[i] * q[i] / (z->s[i] * z->s[i] * z->s[i] * z->s[i]);
  }
  double k = sqrt(k2);
  if (g2 <= 0.0) return fmin(z->s[0], fmin(z->s[1], z->s[2]));
  return fabs(k - 1.0) * k / sqrt(g2);
}

/* Cavity size near (x,y,w): the uniform cavity size hc, but at most half the smallest
 * principal radius of curvature of the ellipsoid at the radial projection of the point
 * (kmax = H + sqrt(H^2 - K)), so the pointed ends of an elongated cavity keep about 12 edges
 * per turn.  For a sphere hc < r/2 always holds, so the size is hc everywhere. */
static double cavity_size(const size_ctx *z, double x, double y, double w) {
  double q[3], k2 = 0.0;
  cavity_local(z, x, y, w, q);
  for (int i = 0; i < 3; i++) k2 += q[i] * q[i] / (z->s[i] * z->s[i]);
  if (k2 <= 1e-24) return z->hc;
  double kk = sqrt(k2), ps[3] = {q[0] / kk, q[1] / kk, q[2] / kk}, H, K;
  ellipsoid_curvatures(z->s, ps, &H, &K);
  double kmax = H + sqrt(fmax(H * H - K, 0.0));
  double h = 0.5 / kmax;
  if (h > z->hc) h = z->hc;
  if (h < H_CAV_MIN) h = H_CAV_MIN;
  return h;
}

static double size_callback(int dim, int tag, double x, double y, double w, void *data) {
  (void)dim;
  (void)tag;
  const size_ctx *z = data;
  double h = threshold(dist_skin(z, x, y, w), z->hs, z->hf);
  if (z->cavity) {
    double hc = threshold(dist_cavity(z, x, y, w), cavity_size(z, x, y, w), z->hf);
    if (hc < h) h = hc;
  }
  return h;
}

static int set_options(int verbose, double hmin, double hmax, bcs_err *e) {
  BCS_TRY(opt("General.Terminal", verbose ? 1 : 0, e));
  BCS_TRY(opt("General.Verbosity", verbose ? 4 : 1, e));
  BCS_TRY(opt("General.NumThreads", 1, e));
  BCS_TRY(opt("Mesh.MaxNumThreads1D", 1, e));
  BCS_TRY(opt("Mesh.MaxNumThreads2D", 1, e));
  BCS_TRY(opt("Mesh.MaxNumThreads3D", 1, e));
  BCS_TRY(opt("Mesh.Algorithm", 6, e)); /* Frontal-Delaunay (cavity: see mesh_once) */
  /* Delaunay 3-D: HXT (10) is not reproducible here even with one thread (node counts vary
   * run to run); Netgen's optimiser is not compiled into Debian's gmsh 4.8. */
  BCS_TRY(opt("Mesh.Algorithm3D", 1, e));
  BCS_TRY(opt("Mesh.Optimize", 1, e));
  BCS_TRY(opt("Mesh.OptimizeNetgen", 0, e));
  BCS_TRY(opt("Mesh.OptimizeThreshold", 0.5, e)); /* default 0.3 leaves a few slivers */
  BCS_TRY(opt("Mesh.HighOrderOptimize", 0, e)); /* did not repair folded tet10 here: see
                                                    bcs_mesh_straighten_invalid */
  BCS_TRY(opt("Mesh.MeshSizeFromPoints", 0, e));
  BCS_TRY(opt("Mesh.MeshSizeFromCurvature", 0, e));
  BCS_TRY(opt("Mesh.MeshSizeExtendFromBoundary", 0, e));
  BCS_TRY(opt("Mesh.MeshSizeMin", hmin, e));
  BCS_TRY(opt("Mesh.MeshSizeMax", hmax, e));
  BCS_TRY(opt("Mesh.RandomSeed", 1, e));
  BCS_TRY(opt("Mesh.SecondOrderLinear", 0, e));
  BCS_TRY(opt("Mesh.MshFileVersion", 4.1, e));
  BCS_TRY(opt("Mesh.Binary", 0, e));
  BCS_TRY(opt("Mesh.SaveAll", 0, e));
  return BCS_OK;
}

/* ---------- conversion gmsh -> bcs_mesh ---------- */

typedef struct tag_map {
  size_t max;
  int64_t *idx; /* gmsh node tag -> 0-based index, -1 unused */
} tag_map;

/* Elements of one gmsh entity of type `type`. */
static int entity_elems(int dim, int tag, int type, size_t **nodes, size_t *nn, bcs_err *e) {
  int ierr = 0;
  size_t *et = NULL, net = 0;
  gmshModelMeshGetElementsByType(type, &et, &net, nodes, nn, tag, 0, 1, &ierr);
  if (ierr) return gmsh_fail(e, "reading mesh elements");
  (void)dim;
  gmshFree(et);
  return BCS_OK;
}

static int convert(const model_ents *me, int order, bcs_mesh *m, size_t **tag_of, bcs_err *e) {
  int ierr = 0;
  int tet_type = order == 2 ? 11 : 4, tri_type = order == 2 ? 9 : 2;
  int npe = order == 2 ? 10 : 4, tnpe = order == 2 ? 6 : 3;
  int vols[3] = {me->vol_breast, me->vol_cavity, me->vol_chest};
  int regs[3] = {BCS_REGION_BREAST, BCS_REGION_CAVITY, BCS_REGION_CHEST};
  size_t *vn[3] = {NULL, NULL, NULL}, vnn[3] = {0, 0, 0};
  const int_list *fl[4] = {&me->skin, &me->cavity, &me->clamp, &me->slab_top};
  int ftag[4] = {BCS_FACE_SKIN, BCS_FACE_CAVITY, BCS_FACE_CLAMP, BCS_FACE_SLAB_TOP};
  int rc = BCS_OK;
  size_t *ntag = NULL, nntag = 0;
  double *coord = NULL, *par = NULL;
  size_t ncoord = 0, npar = 0;
  int64_t *idx = NULL;
  for (int v = 0; v < 3 && rc == BCS_OK; v++)
    if (vols[v]) rc = entity_elems(3, vols[v], tet_type, &vn[v], &vnn[v], e);
  if (rc) goto done;
  gmshModelMeshGetNodes(&ntag, &nntag, &coord, &ncoord, &par, &npar, -1, -1, 0, 0, &ierr);
  if (ierr) {
    rc = gmsh_fail(e, "reading mesh nodes");
    goto done;
  }
  size_t maxtag = 0;
  for (size_t i = 0; i < nntag; i++)
    if (ntag[i] > maxtag) maxtag = ntag[i];
  idx = malloc(sizeof *idx * (maxtag + 1));
  if (!idx) {
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory converting the mesh");
    goto done;
  }
  /* number the nodes used by tets in increasing gmsh tag order (deterministic) */
  for (size_t i = 0; i <= maxtag; i++) idx[i] = -1;
  int64_t nelem = 0;
  for (int v = 0; v < 3; v++) {
    nelem += (int64_t)(vnn[v] / (size_t)npe);
    for (size_t i = 0; i < vnn[v]; i++) {
      if (vn[v][i] > maxtag) {
        rc = bcs_fail(e, BCS_ELIB, "gmsh element refers to unknown node %zu", vn[v][i]);
        goto done;
      }
      idx[vn[v][i]] = 0;
    }
  }
  int64_t nn = 0;
  for (size_t t = 0; t <= maxtag; t++)
    if (idx[t] == 0) idx[t] = nn++ + 1; /* provisional 1-based to keep 0 = used marker */
  for (size_t t = 0; t <= maxtag; t++)
    if (idx[t] > 0) idx[t] -= 1;
  /* count tagged triangles */
  int64_t ntri = 0;
  size_t *fn[4][64];
  size_t fnn[4][64];
  memset(fn, 0, sizeof fn);
  for (int f = 0; f < 4; f++) {
    if (fl[f]->n > 64) {
      rc = bcs_fail(e, BCS_EMESH, "too many faces in one group");
      goto done;
    }
    for (int i = 0; i < fl[f]->n; i++) {
      if ((rc = entity_elems(2, fl[f]->v[i], tri_type, &fn[f][i], &fnn[f][i], e))) goto faces;
      ntri += (int64_t)(fnn[f][i] / (size_t)tnpe);
    }
  }
  rc = bcs_mesh_alloc(m, order, nn, nelem, ntri, e);
  if (rc) goto faces;
  *tag_of = malloc(sizeof **tag_of * (size_t)(nn + 1));
  if (!*tag_of) {
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory converting the mesh");
    goto faces;
  }
  for (size_t i = 0; i < nntag; i++)
    if (idx[ntag[i]] >= 0) {
      for (int d = 0; d < 3; d++) m->x[3 * idx[ntag[i]] + d] = coord[3 * i + d];
      (*tag_of)[idx[ntag[i]]] = ntag[i];
    }
  int64_t k = 0;
  for (int v = 0; v < 3; v++) {
    for (size_t j = 0; j < vnn[v]; j += (size_t)npe, k++) {
      int64_t *c = m->cells + (size_t)k * npe;
      for (int a = 0; a < npe; a++) c[a] = idx[vn[v][j + a]];
      if (npe == 10) { /* gmsh 8:(2,3) 9:(1,3) -> VTK 8:(1,3) 9:(2,3) */
        int64_t s = c[8];
        c[8] = c[9];
        c[9] = s;
      }
      m->region[k] = regs[v];
    }
  }
  int64_t it = 0;
  for (int f = 0; f < 4; f++)
    for (int i = 0; i < fl[f]->n; i++)
      for (size_t j = 0; j < fnn[f][i]; j += (size_t)tnpe, it++) {
        for (int a = 0; a < tnpe; a++) {
          size_t t = fn[f][i][j + a];
          if (t > maxtag || idx[t] < 0) {
            rc = bcs_fail(e, BCS_EMESH, "boundary triangle node %zu is not a tet node", t);
            goto faces;
          }
          m->tris[(size_t)it * tnpe + a] = idx[t];
        }
        m->tri_tag[it] = ftag[f];
      }
faces:
  for (int f = 0; f < 4; f++)
    for (int i = 0; i < 64; i++) gmshFree(fn[f][i]);
done:
  for (int v = 0; v < 3; v++) gmshFree(vn[v]);
  gmshFree(ntag);
  gmshFree(coord);
  gmshFree(par);
  free(idx);
  return rc;
}

/* ---------- checks shared by fresh and cached meshes ---------- */

int bcs_mesher_check(const bcs_patient *p, const bcs_mesh *m, bcs_mesh_info *info,
                     bcs_err *e) {
  double rv[4];
  BCS_TRY(bcs_mesh_quality(m, &info->quality_min, &info->quality_mean, info->quality_hist, rv, e));
  info->order = m->order;
  info->nnodes = m->nnodes;
  info->nelem = m->nelem;
  info->ntri = m->ntri;
  info->cavity_volume_fe_mm3 = rv[BCS_REGION_CAVITY];
  info->breast_volume_fe_mm3 = rv[BCS_REGION_BREAST] + rv[BCS_REGION_CAVITY];
  info->cavity_volume_target_mm3 = p->intact ? 0.0 : p->cavity_volume_mm3;
  {
    const double *s = p->semi_axes_mm; /* geometric truth (cavity_volume_mm3 may be unset) */
    if (!p->intact && !(info->cavity_volume_target_mm3 > 0))
      info->cavity_volume_target_mm3 = 4.0 / 3.0 * M_PI * s[0] * s[1] * s[2];
  }
  double R = p->breast_radius_mm;
  info->breast_volume_target_mm3 = 2.0 / 3.0 * M_PI * R * R * R;
  long long *t = NULL, nt = 0;
  int closed = 0;
  double v = 0.0;
  int counts[5] = {0};
  for (int64_t i = 0; i < m->ntri; i++)
    if (m->tri_tag[i] >= 1 && m->tri_tag[i] <= 4) counts[m->tri_tag[i]]++;
  for (int r = 1; r <= 4; r++) {
    if (r == BCS_FACE_CAVITY && p->intact) continue;
    if (r == BCS_FACE_SLAB_TOP && p->mesh_file[0]) continue; /* imported: may have none */
    if (counts[r] == 0)
      return bcs_fail(e, BCS_EMESH, "boundary group %d has no triangles", r);
  }
  info->cavity_volume_mesh_mm3 = 0.0;
  if (!p->intact) {
    BCS_TRY(bcs_mesh_surface(m, BCS_FACE_CAVITY, &t, &nt, e));
    int rc = bcs_surface_volume(m->x, m->nnodes, t, nt, &v, &closed, e);
    free(t);
    if (rc) return rc;
    if (!closed)
      return bcs_fail(e, BCS_EMESH, "the cavity surface (%lld triangles) is not closed", nt);
    if (!(v > 0))
      return bcs_fail(e, BCS_EMESH, "the cavity surface is not oriented outward (volume %g)", v);
    info->cavity_volume_mesh_mm3 = v;
  }
  BCS_TRY(bcs_mesh_region_boundary(m, (1u << BCS_REGION_BREAST) | (1u << BCS_REGION_CAVITY), &t,
                                   &nt, e));
  int rc = bcs_surface_volume(m->x, m->nnodes, t, nt, &v, &closed, e);
  free(t);
  if (rc) return rc;
  if (!closed)
    return bcs_fail(e, BCS_EMESH, "the breast surface (skin + base) is not closed");
  info->breast_volume_mesh_mm3 = v;
  return BCS_OK;
}

/* Geometry checks done before anything is created or written. */
static int validate(const bcs_patient *p, bcs_err *e) {
  if (!(p->breast_radius_mm > 10.0 && p->breast_radius_mm < BREAST_R_MAX))
    return bcs_fail(e, BCS_EINPUT,
                    "breast radius %.2f mm is outside the meshable range (10, %.0f) mm; check "
                    "the breast volume",
                    p->breast_radius_mm, BREAST_R_MAX);
  if (!p->intact) {
    for (int i = 0; i < 3; i++)
      if (!(p->semi_axes_mm[i] > 0.5))
        return bcs_fail(e, BCS_EINPUT, "cavity semi-axis %d is %.3g mm; it must exceed 0.5 mm", i,
                        p->semi_axes_mm[i]);
    BCS_TRY(check_cavity_inside(p, e));
  }
  return BCS_OK;
}

/* One meshing attempt; cavity_meshadapt selects gmsh's MeshAdapt 2-D algorithm on the cavity
 * surface instead of Frontal-Delaunay. */
static int mesh_once(const bcs_patient *p, int verbose, const char *msh_path, int order,
                     double hc, double hs, double hf, int cavity_meshadapt, bcs_mesh *m,
                     bcs_mesh_info *info, bcs_err *e) {
  memset(m, 0, sizeof *m);
  memset(info, 0, sizeof *info);
  double t0 = bcs_wtime();
  int ierr = 0;
  gmshInitialize(0, NULL, 0, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh could not be initialised");
  model_ents me;
  memset(&me, 0, sizeof me);
  int rc = set_options(verbose, fmin(hc, hs) * 0.5, hf, e);
  if (rc == BCS_OK) {
    gmshModelAdd("bcsplan", &ierr);
    if (ierr) rc = gmsh_fail(e, "creating the model");
  }
  if (rc == BCS_OK) rc = build_geometry(p, &me, e);
  size_ctx sz = {p->breast_radius_mm, !p->intact, {p->centre_mm[0], p->centre_mm[1], p->centre_mm[2]},
                 {p->semi_axes_mm[0], p->semi_axes_mm[1], p->semi_axes_mm[2]}, {0}, hc, hs, hf};
  bcs_patient_cavity_frame(p, sz.Q);
  for (int i = 0; rc == BCS_OK && cavity_meshadapt && i < me.cavity.n; i++) {
    gmshModelMeshSetAlgorithm(2, me.cavity.v[i], 1, &ierr); /* MeshAdapt */
    if (ierr) rc = gmsh_fail(e, "selecting the cavity surface algorithm");
  }
  if (rc == BCS_OK) {
    gmshModelMeshSetSizeCallback(size_callback, &sz, &ierr);
    if (ierr) rc = gmsh_fail(e, "setting the mesh size callback");
  }
  if (rc == BCS_OK) {
    gmshModelMeshGenerate(3, &ierr);
    if (ierr) rc = gmsh_fail(e, "generating the 3-D mesh");
  }
  if (rc == BCS_OK && order == 2) {
    gmshModelMeshSetOrder(2, &ierr);
    if (ierr) rc = gmsh_fail(e, "raising the mesh to second order");
  }
  size_t *tag_of = NULL;
  if (rc == BCS_OK) rc = convert(&me, order, m, &tag_of, e);
  if (rc == BCS_OK && order == 2) {
    /* straighten folded curved elements and push the moved nodes back so .msh == .h5 */
    double *x0 = malloc(sizeof *x0 * (size_t)(3 * m->nnodes + 1));
    if (!x0) rc = bcs_fail(e, BCS_ENOMEM, "out of memory");
    if (rc == BCS_OK) {
      memcpy(x0, m->x, sizeof *x0 * (size_t)(3 * m->nnodes));
      rc = bcs_mesh_straighten_invalid(m, &info->n_straightened, e);
    }
    for (int64_t i = 0; rc == BCS_OK && info->n_straightened && i < m->nnodes; i++)
      if (memcmp(x0 + 3 * i, m->x + 3 * i, 3 * sizeof(double)) != 0) {
        gmshModelMeshSetNode(tag_of[i], m->x + 3 * i, 3, NULL, 0, &ierr);
        if (ierr) rc = gmsh_fail(e, "moving a straightened edge node");
      }
    free(x0);
  }
  free(tag_of);
  if (rc == BCS_OK && msh_path) {
    gmshWrite(msh_path, &ierr);
    if (ierr) rc = gmsh_fail(e, "writing the .msh file");
  }
  ents_free(&me);
  gmshFinalize(&ierr);
  info->t_mesh_s = bcs_wtime() - t0;
  if (rc == BCS_OK) rc = bcs_mesh_orient_tris(m, e);
  if (rc == BCS_OK) rc = bcs_mesher_check(p, m, info, e);
  if (rc) bcs_mesh_free(m);
  return rc;
}

/* Frontal-Delaunay surfaces are fast, but on the cavity sphere they occasionally leave a
 * non-convex edge that the 3-D Delaunay fills with a flat sliver whose four nodes all lie on
 * the sphere (gamma ~ 0.002), which no optimiser can move.  Such meshes are remeshed once
 * with MeshAdapt on the cavity surface (2-3x slower, no slivers seen); the choice depends
 * only on the first mesh, so the result stays deterministic. */
#define QUALITY_RETRY 0.1

int bcs_mesher_mesh(const bcs_patient *p, int verbose, const char *msh_path, bcs_mesh *m,
                    bcs_mesh_info *info, bcs_err *e) {
  bcs_mesh_info local;
  if (!info) info = &local;
  memset(info, 0, sizeof *info);
  memset(m, 0, sizeof *m);
  double hc, hs, hf;
  int order;
  BCS_TRY(bcs_mesher_sizes(p, p->fidelity, &hc, &hs, &hf, &order, e));
  BCS_TRY(validate(p, e));
  double t0 = bcs_wtime();
  int rc = mesh_once(p, verbose, msh_path, order, hc, hs, hf, 0, m, info, e);
  if (rc == BCS_OK && !p->intact && info->quality_min < QUALITY_RETRY) {
    bcs_mesh m2;
    bcs_mesh_info i2;
    bcs_err e2;
    bcs_err_clear(&e2);
    if (verbose)
      printf("bcsplan: min quality %.3f < %.2f: remeshing the cavity surface with MeshAdapt\n",
             info->quality_min, QUALITY_RETRY);
    if (mesh_once(p, verbose, msh_path, order, hc, hs, hf, 1, &m2, &i2, &e2) == BCS_OK &&
        i2.quality_min > info->quality_min) {
      bcs_mesh_free(m);
      *m = m2;
      *info = i2;
      info->remeshed = 1;
    } else {
      if (e2.code == BCS_OK) bcs_mesh_free(&m2);
      /* keep the first mesh; rewrite its .msh (the retry overwrote it) */
      bcs_mesh_free(m);
      rc = mesh_once(p, verbose, msh_path, order, hc, hs, hf, 0, m, info, e);
      info->remeshed = 2;
    }
  }
  info->t_mesh_s = bcs_wtime() - t0;
  snprintf(info->fidelity, sizeof info->fidelity, "%s", p->fidelity[0] ? p->fidelity : "standard");
  info->h_cavity_mm = hc;
  info->h_skin_mm = hs;
  info->h_far_mm = hf;
  return rc;
}

/* ---------- cache ---------- */

static unsigned long long cache_key(const bcs_patient *p, const char *fidelity) {
  /* geometry hash (common/bcs_patient.c) + fidelity level used + mesher version */
  unsigned long long g = bcs_patient_geometry_hash(p);
  uint64_t h = bcs_hash64(&g, sizeof g, BCS_HASH_SEED);
  /* quick meshes as coarse (same sizes): one cached mesh for both */
  char lvl[32];
  snprintf(lvl, sizeof lvl, "%s%s", strncmp(fidelity, "quick", 5) == 0 ? "coarse" : "",
           strncmp(fidelity, "quick", 5) == 0 ? fidelity + 5 : fidelity);
  h = bcs_hash64(lvl, strlen(lvl), h);
  h = bcs_hash64(BCS_MESHER_VERSION, strlen(BCS_MESHER_VERSION), h);
  const char *ms = getenv("BCS_MESH_SIZES"); /* see level_sizes */
  if (ms && ms[0]) h = bcs_hash64(ms, strlen(ms), h);
  return (unsigned long long)h;
}

/* Cache folder, or "" if disabled (BCS_CACHE_DIR=off or no home). */
static void cache_dir(char *out, size_t n) {
  const char *c = getenv("BCS_CACHE_DIR");
  out[0] = '\0';
  if (c && c[0]) {
    if (strcmp(c, "off") != 0 && strcmp(c, "0") != 0) snprintf(out, n, "%s", c);
    return;
  }
  const char *x = getenv("XDG_CACHE_HOME");
  if (x && x[0]) {
    snprintf(out, n, "%s/bcsplan", x);
    return;
  }
  const char *h = getenv("HOME");
  if (h && h[0]) snprintf(out, n, "%s/.cache/bcsplan", h);
}

static int copy_file(const char *from, const char *to, bcs_err *e) {
  FILE *in = fopen(from, "rb");
  if (!in) return bcs_fail(e, BCS_EIO, "cannot read '%s': %s", from, strerror(errno));
  bcs_atomic a;
  int rc = bcs_atomic_open(&a, to, e);
  if (rc) {
    fclose(in);
    return rc;
  }
  char buf[1 << 16];
  size_t k;
  while ((k = fread(buf, 1, sizeof buf, in)) > 0)
    if (fwrite(buf, 1, k, a.f) != k) break;
  int bad = ferror(in);
  fclose(in);
  if (bad) {
    bcs_atomic_abort(&a);
    return bcs_fail(e, BCS_EIO, "read error on '%s'", from);
  }
  return bcs_atomic_commit(&a, e);
}

static const char *CACHED_FILES[] = {"mesh.msh", "mesh.h5", "mesh.json"};
#define N_CACHED 3

/* Store dir's mesh files under cache/<key>: copy into a private temp folder, then rename it
 * into place (concurrent writers: the first rename wins, the others discard their copy). */
static void cache_store(const char *cdir, const char *key, const char *dir, int verbose) {
  char tmp[4096], fin[4096], a[4096], b[4096];
  bcs_err e;
  bcs_err_clear(&e);
  snprintf(fin, sizeof fin, "%s/%s", cdir, key);
  snprintf(tmp, sizeof tmp, "%s/.%s.tmp%ld", cdir, key, (long)getpid());
  if (bcs_mkdirs(tmp, &e)) goto fail;
  for (size_t i = 0; i < N_CACHED; i++) {
    bcs_path(a, sizeof a, dir, CACHED_FILES[i]);
    bcs_path(b, sizeof b, tmp, CACHED_FILES[i]);
    if (copy_file(a, b, &e)) goto fail;
  }
  if (rename(tmp, fin) != 0) goto cleanup; /* someone else stored it first */
  return;
fail:
  if (verbose) fprintf(stderr, "bcsplan: warning: mesh cache not updated: %s\n", e.msg);
cleanup:
  for (size_t i = 0; i < N_CACHED; i++) {
    bcs_path(b, sizeof b, tmp, CACHED_FILES[i]);
    remove(b);
  }
  rmdir(tmp);
}

/* ---------- stage driver ---------- */

int bcs_mesher_run(const bcs_patient *p, const char *dir, int verbose, bcs_mesh_info *info,
                   bcs_err *e) {
  bcs_mesh_info local;
  if (!info) info = &local;
  char path[4096], tmp[4096], cdir[4096], key[32];
  const char *fid = p->fidelity[0] ? p->fidelity : "standard";
  {
    double hc, hs, hf;
    int order;
    BCS_TRY(bcs_mesher_sizes(p, fid, &hc, &hs, &hf, &order, e));
    BCS_TRY(validate(p, e)); /* before the run folder is created */
  }
  BCS_TRY(bcs_mkdirs(dir, e));
  unsigned long long k = cache_key(p, fid);
  snprintf(key, sizeof key, "%016llx", k);
  cache_dir(cdir, sizeof cdir);
  bcs_mesh m;
  memset(&m, 0, sizeof m);
  int rc = BCS_OK, hit = 0;
  if (cdir[0]) {
    char c1[4096 + 64], c2[4096 + 64];
    snprintf(c1, sizeof c1, "%s/%s/mesh.msh", cdir, key);
    snprintf(c2, sizeof c2, "%s/%s/mesh.h5", cdir, key);
    if (bcs_exists(c1) && bcs_exists(c2)) {
      bcs_err ce;
      bcs_err_clear(&ce);
      int crc = copy_file(c1, bcs_path(path, sizeof path, dir, "mesh.msh"), &ce);
      if (!crc) crc = copy_file(c2, bcs_path(path, sizeof path, dir, "mesh.h5"), &ce);
      if (!crc) crc = bcs_mesh_read_h5(&m, path, &ce);
      if (!crc) {
        memset(info, 0, sizeof *info);
        double hc, hs, hf;
        int order;
        crc = bcs_mesher_sizes(p, fid, &hc, &hs, &hf, &order, &ce);
        info->h_cavity_mm = hc, info->h_skin_mm = hs, info->h_far_mm = hf;
        if (!crc && order != m.order)
          crc = bcs_fail(&ce, BCS_ESTATE, "cached mesh has order %d, %d expected", m.order, order);
        if (!crc) crc = bcs_mesher_check(p, &m, info, &ce);
        snprintf(info->fidelity, sizeof info->fidelity, "%s", fid);
        char c3[4096 + 64];
        snprintf(c3, sizeof c3, "%s/%s/mesh.json", cdir, key);
        json_object *j = json_object_from_file(c3), *v;
        if (j && json_object_object_get_ex(j, "remeshed", &v))
          info->remeshed = json_object_get_int(v);
        if (j && json_object_object_get_ex(j, "tet10_straightened", &v))
          info->n_straightened = json_object_get_int64(v);
        if (j) json_object_put(j);
      }
      if (!crc) {
        hit = 1;
      } else {
        bcs_mesh_free(&m);
        memset(&m, 0, sizeof m);
        if (verbose)
          fprintf(stderr, "bcsplan: warning: ignoring unusable cached mesh %s: %s\n", key,
                  ce.msg);
        /* drop the damaged entry so the fresh mesh can replace it */
        char ck[4096 + 64];
        for (size_t i = 0; i < N_CACHED; i++) {
          snprintf(ck, sizeof ck, "%s/%s/%s", cdir, key, CACHED_FILES[i]);
          remove(ck);
        }
        snprintf(ck, sizeof ck, "%s/%s", cdir, key);
        rmdir(ck);
      }
    }
  }
  if (!hit) {
    /* gmsh picks the format from the extension: write "mesh.tmp.msh", then rename */
    bcs_path(tmp, sizeof tmp, dir, "mesh.tmp.msh");
    rc = bcs_mesher_mesh(p, verbose, tmp, &m, info, e);
    if (rc) {
      remove(tmp);
      return rc;
    }
    rc = bcs_commit_file(tmp, bcs_path(path, sizeof path, dir, "mesh.msh"), e);
    if (rc == BCS_OK) rc = bcs_mesh_write_h5(&m, bcs_path(path, sizeof path, dir, "mesh.h5"), e);
  }
  info->cached = hit;
  if (hit) info->t_mesh_s = 0.0;
  info->geometry_key = k;
  if (rc == BCS_OK)
    rc = bcs_mesh_write_xdmf(&m, "mesh.h5", bcs_path(path, sizeof path, dir, "mesh.xdmf"), e);
  if (rc == BCS_OK) rc = bcs_mesh_info_write_json(info, bcs_path(path, sizeof path, dir, "mesh.json"), e);
  bcs_mesh_free(&m);
  if (rc) return bcs_err_context(e, "mesh stage (writing to %s)", dir);
  if (!hit && cdir[0]) {
    bcs_err ce;
    bcs_err_clear(&ce);
    if (bcs_mkdirs(cdir, &ce) == BCS_OK)
      cache_store(cdir, key, dir, verbose);
    else if (verbose)
      fprintf(stderr, "bcsplan: warning: mesh cache disabled: %s\n", ce.msg);
  }
  return BCS_OK;
}
