/* test_mesh_mphtxt.c - COMSOL text meshes, the held-fixed region, the quality floor and
 * --remesh, and report surface metrics on imported geometry (issue 13).
 *
 * - tet2 node order: a box mesh (breast over a chest-wall slab, cubic cavity; tet10 by straight
 *   edge midpoints) written by this test in COMSOL's lattice order, derived here from its
 *   definition (vertices first, then the other P2 lattice points in lexicographic order, x
 *   fastest) rather than taken from the reader, every other element listed in the other
 *   orientation; imported, every VTK edge node is exactly the midpoint of its VTK edge, every
 *   element positive, and the region volumes the exact box volumes;
 * - round trip in memory: the mesher's coarse reference mesh (tet4, and tet10 = coarse-p2 with
 *   curved edges) written as .mphtxt (bcs_mesh_write_mphtxt) and as .msh: the .mphtxt import
 *   equals the generated mesh bitwise (17 digits) and the .msh import within 1e-11 mm, the
 *   same cells, regions and tagged faces; region volumes by the tet10 quadrature of the curved
 *   map equal to 1e-12 relative (gmsh's 8:(2,3) 9:(1,3) and COMSOL's 5:(0,2) 6:(1,2) orders
 *   both map to the same element); the same file re-written in the comment-less Mesh version 2
 *   layout (parameter and up/down sections, as iso2mesh writes) imports identically;
 *   --region clamp=3 (COMSOL boundary 3) gives the generated clamp faces;
 * - CLI round trip ($BCSPLAN): `bcsplan mesh --export-mphtxt` of the coarse reference, then
 *   `plan --until 24` on its mesh.msh and on the .mphtxt: identical curves.csv (tet4, tet10);
 * - held-fixed region: a box with a second "breast" (domain 4) beside the first on the slab,
 *   `plan --fixed-region 4 --until 24`: every node of domain 4 has u exactly 0 in every saved
 *   step of fields.h5 while the breast moves; in memory, a .msh group named "contralateral"
 *   is held fixed by name, each of its nodes on a clamp triangle;
 * - validation ($BCSPLAN): .mphtxt files built to cause each error (missing region, empty
 *   region, unmapped domain, folded (inverted) element, degenerate element, element below the
 *   quality floor (offering --remesh), hexahedra, mixed tet/tet2, metres, cavity touching the
 *   held-fixed region, a truncated file, a boundary number with no triangles) exit 2, name the
 *   file and the reason, create no run folder; malformed --region / --fixed-region values and
 *   the import options without --mesh are refused the same way;
 * - --remesh: the below-floor file is accepted with --remesh; in memory (tet4 and tet10) the
 *   re-meshed volume keeps every region volume to 1e-12 (its boundary is kept), has gamma >=
 *   the floor and the input's element order;
 * - --region clamp=1 names the file's boundary 1 (the slab bottom: 50 triangles) as the
 *   Dirichlet faces;
 * - report metrics on imported geometry: the coarse reference and the box breast imported from
 *   .mphtxt, a uniform shrink X -> s X gives the volume change 100 (s^3 - 1) % and the nipple
 *   displacement (s - 1) X_nipple exactly; a rigid shift t gives the nipple displacement t,
 *   no volume change and the lower-contour shift t_y.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "bcs_report.h"

#include "test_run_util.h"

/* VTK edge slots (common/bcs_mesh.h) */
static const int VTK_EDGE[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};

/* COMSOL's tet2 order from its definition: the P2 lattice points (i, j, k) / 2 of the unit
 * tetrahedron (corners 0 = origin, 1 = x, 2 = y, 3 = z), vertices first, then the others in
 * lexicographic order (k slowest, i fastest).  slot[p] = the VTK slot of COMSOL node p. */
static void comsol_tet2_slots(int slot[10]) {
  int p = 4;
  for (int a = 0; a < 4; a++) slot[a] = a;
  for (int k = 0; k <= 2; k++)
    for (int j = 0; j <= 2 - k; j++)
      for (int i = 0; i <= 2 - k - j; i++) {
        int b[4] = {2 - i - j - k, i, j, k}, nz = 0, v[2] = {0, 0};
        for (int c = 0; c < 4; c++)
          if (b[c]) v[nz < 2 ? nz : 1] = c, nz++;
        if (nz == 1) continue; /* a vertex */
        for (int s = 0; s < 6; s++)
          if ((VTK_EDGE[s][0] == v[0] && VTK_EDGE[s][1] == v[1])) slot[p] = 4 + s;
        p++;
      }
  assert_int_equal(p, 10);
}

/* Box breast [-50,50]^2 x [0,60] over a slab [-50,50]^2 x [-20,0], 5 x 5 x 4 cubes of 6 tets
 * (cube edge 20 mm), domains: 1 breast, 2 cavity (cube [-10,10]^2 x [20,40]), 3 slab. */
enum {
  V_GOOD, V_NOCHEST, V_FIXED, V_FIXED_CAVITY, V_EXTRA_DOMAIN, V_FOLD, V_DEGENERATE, V_SLIVER,
  V_HEX, V_MIXED, V_V2
};

static int box_domain(const double c[3], int variant) {
  int cav = fabs(c[0]) < 10 && fabs(c[1]) < 10 && c[2] > 20 && c[2] < 40;
  if (variant == V_FIXED_CAVITY)
    cav = c[0] > 10 && c[0] < 30 && fabs(c[1]) < 10 && c[2] > 20 && c[2] < 40;
  if (c[2] < 0) return variant == V_NOCHEST ? 1 : 3;
  if (cav) return 2;
  if ((variant == V_FIXED || variant == V_FIXED_CAVITY) && c[0] > 30) return 4;
  if (variant == V_EXTRA_DOMAIN && c[0] < -30) return 5;
  return 1;
}

static void make_box(bcs_mesh *m, int order) {
  bcs_err e;
  double lo[3] = {-50, -50, -20}, hi[3] = {50, 50, 60};
  int n[3] = {5, 5, 4};
  if (order == 1) {
    assert_int_equal(bcs_mesh_box(m, lo, hi, n, 1, &e), BCS_OK);
    return;
  }
  bcs_mesh q;
  assert_int_equal(bcs_mesh_box(&q, lo, hi, n, 1, &e), BCS_OK);
  assert_int_equal(bcs_mesh_to_order2(&q, m, &e), BCS_OK);
  bcs_mesh_free(&q);
}

static void centroid(const bcs_mesh *m, int64_t k, double c[3]) {
  c[0] = c[1] = c[2] = 0;
  for (int a = 0; a < 4; a++)
    for (int i = 0; i < 3; i++) c[i] += m->x[3 * m->cells[(size_t)k * m->npe + a] + i] / 4;
}

/* Index of the node at x (exact grid point), -1 if none. */
static int64_t node_at(const bcs_mesh *m, double x, double y, double z) {
  for (int64_t i = 0; i < m->nnodes; i++)
    if (m->x[3 * i] == x && m->x[3 * i + 1] == y && m->x[3 * i + 2] == z) return i;
  return -1;
}

/* The sliver variant: move the interior breast node (30, 30, 20) towards (30, 30, 40) until
 * the worst element's gamma is in (0.005, 0.04) with every element still positive. */
static void make_sliver(bcs_mesh *m) {
  int64_t a = node_at(m, 30, 30, 20);
  assert_true(a >= 0);
  for (double t = 0.5; t < 0.999; t += 0.005) {
    m->x[3 * a + 2] = 20 + 20 * t;
    double qmin = 1;
    for (int64_t k = 0; k < m->nelem; k++) {
      const int64_t *c = m->cells + (size_t)k * m->npe;
      qmin = fmin(qmin, bcs_tet_gamma(m->x + 3 * c[0], m->x + 3 * c[1], m->x + 3 * c[2], m->x + 3 * c[3]));
    }
    if (qmin <= 0) break;
    if (qmin < 0.04 && qmin > 0.005) return;
  }
  fail_msg("no sliver position found");
}

/* Write the box as .mphtxt by this test's own writer: COMSOL order, every other element in
 * the other orientation (corners 1 and 2 swapped, the lattice order re-derived), boundary
 * triangles: none but the slab bottom as boundary 1 (index 0), so that --region clamp=1 can
 * name it.  variant as above; scale multiplies the coordinates. */
static void write_box(const char *path, int order, int variant, double scale) {
  bcs_mesh m;
  make_box(&m, variant == V_MIXED ? 1 : order);
  if (variant == V_SLIVER) make_sliver(&m);
  int slot[10];
  comsol_tet2_slots(slot);
  int npe = m.npe, v2 = variant == V_V2;
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  if (!v2) fprintf(f, "# Created by test_mesh_mphtxt\n\n# Major & minor version\n");
  fprintf(f, "0 1\n1%s\n5 mesh1\n1%s\n3 obj\n\n0 0 1\n4 Mesh%s\n%d%s\n3%s\n%lld%s\n1%s\n",
          v2 ? "" : " # number of tags", v2 ? "" : " # number of types", v2 ? "" : " # class",
          v2 ? 2 : 4, v2 ? "" : " # version", v2 ? "" : " # sdim", (long long)m.nnodes,
          v2 ? "" : " # number of mesh vertices", v2 ? "" : " # lowest mesh vertex index");
  for (int64_t i = 0; i < m.nnodes; i++)
    fprintf(f, "%.17g %.17g %.17g\n", scale * m.x[3 * i], scale * m.x[3 * i + 1],
            scale * m.x[3 * i + 2]);
  int ntypes = 2 + (variant == V_HEX) + (variant == V_MIXED);
  fprintf(f, "%d%s\n", ntypes, v2 ? "" : " # number of element types");
  /* boundary triangles: the bottom face z = -20 (boundary 1) */
  int64_t nb = 0;
  for (int64_t t = 0; t < m.ntri; t++) {
    const int64_t *c = m.tris + (size_t)t * m.tri_npe;
    nb += m.x[3 * c[0] + 2] == -20 && m.x[3 * c[1] + 2] == -20 && m.x[3 * c[2] + 2] == -20;
  }
  fprintf(f, "3 tri%s\n3%s\n%lld%s\n", v2 ? "" : " # type name",
          v2 ? "" : " # number of vertices per element", (long long)nb,
          v2 ? "" : " # number of elements");
  for (int64_t t = 0; t < m.ntri; t++) {
    const int64_t *c = m.tris + (size_t)t * m.tri_npe;
    if (m.x[3 * c[0] + 2] == -20 && m.x[3 * c[1] + 2] == -20 && m.x[3 * c[2] + 2] == -20)
      fprintf(f, "%lld %lld %lld\n", (long long)c[0] + 1, (long long)c[1] + 1, (long long)c[2] + 1);
  }
  if (v2) fprintf(f, "1\n0\n");
  fprintf(f, "%lld%s\n", (long long)nb, v2 ? "" : " # number of geometric entity indices");
  for (int64_t t = 0; t < nb; t++) fprintf(f, "0\n");
  if (v2) {
    fprintf(f, "%lld\n", (long long)nb);
    for (int64_t t = 0; t < nb; t++) fprintf(f, "0 1\n");
  }
  int64_t ne = m.nelem + (variant == V_DEGENERATE);
  fprintf(f, "%s%s\n%d%s\n%lld%s\n", npe == 10 ? "4 tet2" : "3 tet", v2 ? "" : " # type name",
          npe, v2 ? "" : " # number of vertices per element", (long long)ne,
          v2 ? "" : " # number of elements");
  for (int64_t k = 0; k < m.nelem; k++) {
    const int64_t *c = m.cells + (size_t)k * npe;
    int64_t w[10];
    for (int a = 0; a < npe; a++) w[a] = c[a];
    if (k % 2) { /* the other orientation: corners 1 <-> 2, edges follow the corners */
      int perm[4] = {0, 2, 1, 3};
      int64_t q[10];
      for (int a = 0; a < 4; a++) q[a] = c[perm[a]];
      for (int s = 0; s < 6 && npe == 10; s++) { /* edge (perm[i], perm[j]) of the old cell */
        int i = VTK_EDGE[s][0], j = VTK_EDGE[s][1];
        for (int t = 0; t < 6; t++)
          if ((VTK_EDGE[t][0] == perm[i] && VTK_EDGE[t][1] == perm[j]) ||
              (VTK_EDGE[t][1] == perm[i] && VTK_EDGE[t][0] == perm[j]))
            q[4 + s] = c[4 + t];
      }
      memcpy(w, q, sizeof q);
    }
    for (int p = 0; p < npe; p++) fprintf(f, "%lld%c", (long long)w[npe == 10 ? slot[p] : p] + 1,
                                           p + 1 == npe ? '\n' : ' ');
  }
  if (variant == V_DEGENERATE) { /* four corners of the bottom face: flat */
    int64_t q[4] = {node_at(&m, -50, -50, -20), node_at(&m, -30, -50, -20),
                    node_at(&m, -30, -30, -20), node_at(&m, -50, -30, -20)};
    fprintf(f, "%lld %lld %lld %lld\n", (long long)q[0] + 1, (long long)q[1] + 1,
            (long long)q[2] + 1, (long long)q[3] + 1);
  }
  if (v2) fprintf(f, "%d\n0\n", npe);
  fprintf(f, "%lld%s\n", (long long)ne, v2 ? "" : " # number of geometric entity indices");
  for (int64_t k = 0; k < m.nelem; k++) {
    double c[3];
    centroid(&m, k, c);
    fprintf(f, "%d\n", box_domain(c, variant));
  }
  if (variant == V_DEGENERATE) fprintf(f, "3\n");
  if (v2) fprintf(f, "0\n");
  if (variant == V_HEX) fprintf(f, "3 hex # type name\n8 # number of vertices per element\n"
                                   "1 # number of elements\n1 2 7 8 37 38 43 44\n"
                                   "1 # number of geometric entity indices\n1\n");
  if (variant == V_MIXED) fprintf(f, "4 tet2 # type name\n10 # number of vertices per element\n"
                                     "1 # number of elements\n1 2 3 4 5 6 7 8 9 10\n"
                                     "1 # number of geometric entity indices\n1\n");
  fclose(f);
  if (variant == V_FOLD) { /* move the interior node (-30, -30, 40) through to z = 62: the
                              elements around it fold over their neighbours */
    char *t = NULL;
    size_t n;
    bcs_err e;
    assert_int_equal(bcs_read_text(path, &t, &n, &e), BCS_OK);
    int64_t a = node_at(&m, -30, -30, 40);
    char old[128], neu[128];
    snprintf(old, sizeof old, "\n%.17g %.17g %.17g\n", m.x[3 * a], m.x[3 * a + 1], m.x[3 * a + 2]);
    snprintf(neu, sizeof neu, "\n%.17g %.17g %.17g\n", m.x[3 * a], m.x[3 * a + 1], 38.0 - 20.0);
    char *p = strstr(t, old);
    assert_non_null(p);
    size_t pre = (size_t)(p - t);
    FILE *g = fopen(path, "w");
    fwrite(t, 1, pre, g);
    fputs(neu, g);
    fputs(p + strlen(old), g);
    fclose(g);
    free(t);
  }
  bcs_mesh_free(&m);
}

static void opts0(bcs_import_opts *o) { memset(o, 0, sizeof *o); }

/* ---------- tet2 order ---------- */

static void test_tet2_order(void **st) {
  (void)st;
  char path[4200];
  snprintf(path, sizeof path, "%s/box2.mphtxt", TMP);
  write_box(path, 2, V_GOOD, 1);
  bcs_import_opts o;
  opts0(&o);
  bcs_mesh m;
  bcs_err e;
  bcs_import_info ii;
  if (bcs_mesh_import(path, &o, &m, &ii, &e)) fail_msg("%s", e.msg);
  assert_int_equal(m.npe, 10);
  for (int64_t k = 0; k < m.nelem; k++) {
    const int64_t *c = m.cells + (size_t)k * 10;
    assert_true(bcs_mesh_tet_volume(&m, k) > 0);
    for (int s = 0; s < 6; s++)
      for (int i = 0; i < 3; i++) {
        double mid = (m.x[3 * c[VTK_EDGE[s][0]] + i] + m.x[3 * c[VTK_EDGE[s][1]] + i]) / 2;
        if (m.x[3 * c[4 + s] + i] != mid) fail_msg("element %lld slot %d is not its edge's midpoint", (long long)k, 4 + s);
      }
  }
  double qmin, qmean, rv[4];
  long long hist[10];
  assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_OK);
  assert_true(fabs(rv[2] - 8000) < 1e-9 && fabs(rv[1] - (600000 - 8000)) < 1e-6 &&
              fabs(rv[3] - 200000) < 1e-6);
  printf("tet2 box: %lld elements, volumes breast %.6f cavity %.6f chest %.6f mm^3; %s\n",
         (long long)m.nelem, rv[1], rv[2], rv[3], ii.groups);
  /* the comment-less version 2 layout of the same: the same mesh */
  char p2[4200];
  snprintf(p2, sizeof p2, "%s/box2_v2.mphtxt", TMP);
  write_box(p2, 2, V_V2, 1);
  bcs_mesh m2;
  if (bcs_mesh_import(p2, &o, &m2, &ii, &e)) fail_msg("v2: %s", e.msg);
  assert_int_equal(m2.nelem, m.nelem);
  assert_memory_equal(m2.cells, m.cells, sizeof *m.cells * (size_t)(10 * m.nelem));
  assert_memory_equal(m2.x, m.x, sizeof *m.x * (size_t)(3 * m.nnodes));
  bcs_mesh_free(&m2);
  bcs_mesh_free(&m);
}

/* ---------- in-memory round trip of the reference mesh ---------- */

static int cmp3(const void *a, const void *b) {
  const int64_t *x = a, *y = b;
  for (int i = 0; i < 3; i++)
    if (x[i] != y[i]) return x[i] < y[i] ? -1 : 1;
  return 0;
}
static int64_t *faces(const bcs_mesh *m, int t, int64_t *n) {
  int64_t *f = malloc(sizeof *f * (size_t)(3 * m->ntri + 3)), k = 0;
  for (int64_t i = 0; i < m->ntri; i++) {
    if (m->tri_tag[i] != t) continue;
    int64_t *o = f + 3 * k++;
    for (int a = 0; a < 3; a++) o[a] = m->tris[(size_t)i * m->tri_npe + a];
    int64_t s;
    if (o[0] > o[1]) s = o[0], o[0] = o[1], o[1] = s;
    if (o[1] > o[2]) s = o[1], o[1] = o[2], o[2] = s;
    if (o[0] > o[1]) s = o[0], o[0] = o[1], o[1] = s;
  }
  qsort(f, (size_t)k, 3 * sizeof *f, cmp3);
  *n = k;
  return f;
}

static void assert_same_mesh(const bcs_mesh *a, const bcs_mesh *b, double tol) {
  assert_int_equal(a->order, b->order);
  assert_int_equal(a->nnodes, b->nnodes);
  assert_int_equal(a->nelem, b->nelem);
  for (int64_t i = 0; i < 3 * a->nnodes; i++)
    if (!(fabs(a->x[i] - b->x[i]) <= tol)) fail_msg("node %lld moved by %g", (long long)i / 3, fabs(a->x[i] - b->x[i]));
  assert_memory_equal(a->cells, b->cells, sizeof *a->cells * (size_t)(a->npe * a->nelem));
  assert_memory_equal(a->region, b->region, sizeof *a->region * (size_t)a->nelem);
  for (int t = 1; t <= 4; t++) {
    int64_t na, nb;
    int64_t *fa = faces(a, t, &na), *fb = faces(b, t, &nb);
    if (na != nb) fail_msg("tag %d: %lld vs %lld faces", t, (long long)na, (long long)nb);
    assert_memory_equal(fa, fb, sizeof *fa * (size_t)(3 * na));
    free(fa), free(fb);
  }
}

/* The same mesh in the comment-less Mesh version 2 layout (parameters, up/down pairs),
 * 1-based vertex indices. */
static void write_v2(const bcs_mesh *m, const char *path) {
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fprintf(f, "0 1\n1\n5 mesh1\n1\n3 obj\n\n0 0 1\n4 Mesh\n2\n3\n%lld\n1\n", (long long)m->nnodes);
  for (int64_t i = 0; i < m->nnodes; i++)
    fprintf(f, "%.17g %.17g %.17g\n", m->x[3 * i], m->x[3 * i + 1], m->x[3 * i + 2]);
  fprintf(f, "1\n%s\n%d\n%lld\n", m->npe == 10 ? "4 tet2" : "3 tet", m->npe, (long long)m->nelem);
  int slot[10];
  comsol_tet2_slots(slot);
  for (int64_t k = 0; k < m->nelem; k++)
    for (int p = 0; p < m->npe; p++)
      fprintf(f, "%lld%c", (long long)m->cells[(size_t)k * m->npe + (m->npe == 10 ? slot[p] : p)] + 1,
              p + 1 == m->npe ? '\n' : ' ');
  fprintf(f, "%d\n0\n%lld\n", m->npe, (long long)m->nelem);
  for (int64_t k = 0; k < m->nelem; k++) fprintf(f, "%d\n", m->region[k]);
  fprintf(f, "0\n");
  fclose(f);
}

static void roundtrip(const char *fid) {
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "%s", fid);
  char msh[4200], mph[4200], v2[4200];
  snprintf(msh, sizeof msh, "%s/ref_%s.msh", TMP, fid);
  snprintf(mph, sizeof mph, "%s/ref_%s.mphtxt", TMP, fid);
  snprintf(v2, sizeof v2, "%s/ref2_%s.mphtxt", TMP, fid);
  bcs_mesh g, a, b;
  bcs_err e;
  if (bcs_mesher_mesh(&p, 0, msh, &g, NULL, &e)) fail_msg("%s", e.msg);
  assert_int_equal(bcs_mesh_write_mphtxt(&g, mph, &e), BCS_OK);
  bcs_import_opts o;
  opts0(&o);
  bcs_import_info ii;
  if (bcs_mesh_import(mph, &o, &a, &ii, &e)) fail_msg("mphtxt: %s", e.msg);
  printf("%s: .mphtxt %lld nodes; %s; Dirichlet: %s\n", fid, (long long)a.nnodes, ii.groups,
         ii.clamp_rule);
  assert_same_mesh(&g, &a, 0.0); /* 17 digits: bitwise */
  if (bcs_mesh_import(msh, &o, &b, &ii, &e)) fail_msg("msh: %s", e.msg);
  assert_same_mesh(&a, &b, 1e-11);
  double q[2][4], qmin, qmean;
  long long hist[10];
  assert_int_equal(bcs_mesh_quality(&a, &qmin, &qmean, hist, q[0], &e), BCS_OK);
  assert_int_equal(bcs_mesh_quality(&b, &qmin, &qmean, hist, q[1], &e), BCS_OK);
  for (int r = 1; r <= 3; r++) {
    printf("  region %d volume: mphtxt %.9f, msh %.9f mm^3\n", r, q[0][r], q[1][r]);
    /* the .msh keeps 16 digits: nodes within 1e-11 mm, element volumes within ~1e-12
     * relative each; 1e-10 on the sums */
    assert_true(fabs(q[0][r] - q[1][r]) <= 1e-10 * q[0][r]);
  }
  bcs_mesh_free(&b);
  /* comment-less version 2 */
  write_v2(&g, v2);
  if (bcs_mesh_import(v2, &o, &b, &ii, &e)) fail_msg("v2: %s", e.msg);
  assert_same_mesh(&g, &b, 0.0);
  bcs_mesh_free(&b);
  /* the clamp by boundary number (the writer's clamp = boundary 3) */
  o.clamp_tag = 3;
  if (bcs_mesh_import(mph, &o, &b, &ii, &e)) fail_msg("clamp=3: %s", e.msg);
  assert_non_null(strstr(ii.clamp_rule, "clamp boundaries"));
  assert_same_mesh(&g, &b, 0.0);
  bcs_mesh_free(&b);
  bcs_mesh_free(&a);
  bcs_mesh_free(&g);
}

static void test_roundtrip_tet4(void **st) {
  (void)st;
  roundtrip("coarse");
}
static void test_roundtrip_tet10(void **st) {
  (void)st;
  roundtrip("coarse-p2");
}

/* ---------- CLI ---------- */

static char *slurp_or_fail(const char *path) {
  char *t = NULL;
  size_t n;
  bcs_err e;
  if (bcs_read_text(path, &t, &n, &e)) fail_msg("%s", e.msg);
  return t;
}

static void cli_roundtrip(const char *fid) {
  char gen[4200], mph[4200], msh[4300], a[4200], b[4200], pa[4300], pb[4300];
  snprintf(gen, sizeof gen, "%s/gen_%s", TMP, fid);
  snprintf(mph, sizeof mph, "%s/gen_%s.mphtxt", TMP, fid);
  snprintf(msh, sizeof msh, "%s/mesh.msh", gen);
  snprintf(a, sizeof a, "%s/via_msh_%s", TMP, fid);
  snprintf(b, sizeof b, "%s/via_mphtxt_%s", TMP, fid);
  const char *a0[] = {"mesh", "--fidelity", fid, "--out", gen, "--export-mphtxt", mph, NULL};
  if (run(a0)) fail_msg("mesh --export-mphtxt failed: %s", ERR);
  assert_non_null(strstr(OUT, "COMSOL text mesh"));
  const char *a1[] = {"plan", "--mesh", msh, "--fidelity", "coarse", "--until", "24", "--out", a, NULL};
  if (run(a1)) fail_msg("plan via .msh failed: %s", ERR);
  const char *a2[] = {"plan", "--mesh", mph, "--fidelity", "coarse", "--until", "24", "--out", b, NULL};
  if (run(a2)) fail_msg("plan via .mphtxt failed: %s", ERR);
  assert_non_null(strstr(OUT, "groups breast=domain 1"));
  char *c1 = slurp_or_fail(bcs_path(pa, sizeof pa, a, "curves.csv"));
  char *c2 = slurp_or_fail(bcs_path(pb, sizeof pb, b, "curves.csv"));
  int rows = 0;
  for (const char *s = c1; *s; s++) rows += *s == '\n';
  printf("%s: curves.csv via .msh and via .mphtxt: %d lines, %s\n", fid, rows,
         strcmp(c1, c2) ? "DIFFERENT" : "identical");
  assert_string_equal(c1, c2);
  assert_true(rows >= 4);
  free(c1), free(c2);
}

static void test_cli_roundtrip_tet4(void **st) {
  (void)st;
  cli_roundtrip("coarse");
}
static void test_cli_roundtrip_tet10(void **st) {
  (void)st;
  cli_roundtrip("coarse-p2");
}

/* ---------- held-fixed region ---------- */

/* max |u| over the nodes with flag[i] == want, over every saved step of DIR/fields.h5 */
static void fields_u_max(const char *dir, const unsigned char *flag, int64_t n, double out[2],
                         int *nsteps) {
  char path[4300];
  hid_t f = H5Fopen(bcs_path(path, sizeof path, dir, "fields.h5"), H5F_ACC_RDONLY, H5P_DEFAULT);
  assert_true(f >= 0);
  double *u = malloc(sizeof *u * (size_t)(3 * n));
  out[0] = out[1] = 0;
  *nsteps = 0;
  for (int k = 0;; k++) {
    char g[64];
    snprintf(g, sizeof g, "/step_%06d/u", k);
    if (H5Lexists(f, g, H5P_DEFAULT) <= 0) {
      snprintf(g, sizeof g, "/step_%06d", k);
      if (H5Lexists(f, g, H5P_DEFAULT) <= 0) break;
      continue;
    }
    hid_t d = H5Dopen2(f, g, H5P_DEFAULT);
    assert_true(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, u) >= 0);
    H5Dclose(d);
    (*nsteps)++;
    for (int64_t i = 0; i < n; i++) {
      double v = sqrt(u[3 * i] * u[3 * i] + u[3 * i + 1] * u[3 * i + 1] + u[3 * i + 2] * u[3 * i + 2]);
      out[flag[i] ? 1 : 0] = fmax(out[flag[i] ? 1 : 0], v);
    }
  }
  free(u);
  H5Fclose(f);
}

static void test_fixed_region(void **st) {
  (void)st;
  char file[4200], dir[4200];
  snprintf(file, sizeof file, "%s/box_fixed.mphtxt", TMP);
  snprintf(dir, sizeof dir, "%s/fixed_run", TMP);
  write_box(file, 1, V_FIXED, 1);
  /* in memory: every node of domain 4 on a clamp triangle, the domain relabelled chest wall */
  bcs_import_opts o;
  opts0(&o);
  o.fixed_tag = 4;
  bcs_mesh m;
  bcs_err e;
  bcs_import_info ii;
  if (bcs_mesh_import(file, &o, &m, &ii, &e)) fail_msg("%s", e.msg);
  printf("fixed region: %s; %s\n", ii.groups, ii.clamp_rule);
  assert_non_null(strstr(ii.clamp_rule, "held-fixed region: 90 elements, all 48 of its nodes"));
  unsigned char *clamped = calloc((size_t)m.nnodes, 1), *infix = calloc((size_t)m.nnodes, 1);
  for (int64_t t = 0; t < m.ntri; t++)
    if (m.tri_tag[t] == BCS_FACE_CLAMP)
      for (int a = 0; a < 3; a++) clamped[m.tris[(size_t)t * 3 + a]] = 1;
  int64_t nfix = 0;
  for (int64_t i = 0; i < m.nnodes; i++) {
    infix[i] = m.x[3 * i] >= 30 && m.x[3 * i + 2] >= 0; /* the nodes of domain 4 */
    nfix += infix[i];
    if (infix[i] && !clamped[i]) fail_msg("node %lld of the fixed region is not clamped", (long long)i);
  }
  for (int64_t k = 0; k < m.nelem; k++) assert_true(m.region[k] >= 1 && m.region[k] <= 3);
  bcs_mesh_free(&m);
  /* the same through the CLI: u = 0 exactly on the fixed region in every saved step */
  const char *a[] = {"plan", "--mesh", file, "--fixed-region", "4", "--fidelity", "coarse",
                     "--until", "24", "--out", dir, NULL};
  if (run(a)) fail_msg("plan --fixed-region failed: %s", ERR);
  assert_non_null(strstr(OUT, "held-fixed region"));
  double mx[2];
  int ns;
  /* mesh.h5 node order is the imported one: recompute the flags from its coordinates */
  char h5[4300];
  bcs_mesh r;
  assert_int_equal(bcs_mesh_read_h5(&r, bcs_path(h5, sizeof h5, dir, "mesh.h5"), &e), BCS_OK);
  unsigned char *fl = calloc((size_t)r.nnodes, 1);
  int64_t nf2 = 0;
  for (int64_t i = 0; i < r.nnodes; i++) fl[i] = r.x[3 * i] >= 30 && r.x[3 * i + 2] >= 0, nf2 += fl[i];
  assert_int_equal(nf2, nfix);
  fields_u_max(dir, fl, r.nnodes, mx, &ns);
  printf("fixed region via the CLI: %d saved steps, max |u| on its %lld nodes %g mm, elsewhere "
         "%g mm\n", ns, (long long)nfix, mx[1], mx[0]);
  assert_true(ns >= 2);
  assert_true(mx[1] == 0.0);
  assert_true(mx[0] > 1e-3);
  bcs_mesh_free(&r);
  free(fl), free(clamped), free(infix);
  /* a .msh with a group named "contralateral": held fixed by name */
  char msh[4200];
  snprintf(msh, sizeof msh, "%s/box_contra.msh", TMP);
  {
    bcs_mesh b;
    make_box(&b, 1);
    FILE *f = fopen(msh, "w");
    fprintf(f, "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n4\n3 1 \"breast\"\n"
               "3 2 \"cavity\"\n3 3 \"chest_wall\"\n3 4 \"Contralateral\"\n$EndPhysicalNames\n"
               "$Nodes\n%lld\n", (long long)b.nnodes);
    for (int64_t i = 0; i < b.nnodes; i++)
      fprintf(f, "%lld %.17g %.17g %.17g\n", (long long)i + 1, b.x[3 * i], b.x[3 * i + 1], b.x[3 * i + 2]);
    fprintf(f, "$EndNodes\n$Elements\n%lld\n", (long long)b.nelem);
    for (int64_t k = 0; k < b.nelem; k++) {
      double c[3];
      centroid(&b, k, c);
      int d = box_domain(c, V_FIXED);
      const int64_t *q = b.cells + 4 * k;
      fprintf(f, "%lld 4 2 %d %d %lld %lld %lld %lld\n", (long long)k + 1, d, d, (long long)q[0] + 1,
              (long long)q[1] + 1, (long long)q[2] + 1, (long long)q[3] + 1);
    }
    fprintf(f, "$EndElements\n");
    fclose(f);
    bcs_mesh_free(&b);
  }
  opts0(&o);
  if (bcs_mesh_import(msh, &o, &m, &ii, &e)) fail_msg("contralateral .msh: %s", e.msg);
  printf("contralateral .msh: %s; %s\n", ii.groups, ii.clamp_rule);
  assert_non_null(strstr(ii.clamp_rule, "held-fixed region: 90 elements, all 48 of its nodes"));
  assert_non_null(strstr(ii.groups, "fixed=4 ('Contralateral')"));
  bcs_mesh_free(&m);
}

/* ---------- validation and --remesh ---------- */

static void test_validation(void **st) {
  (void)st;
  char good[4200], dir[4200];
  snprintf(good, sizeof good, "%s/box.mphtxt", TMP);
  snprintf(dir, sizeof dir, "%s/box_run", TMP);
  write_box(good, 1, V_GOOD, 1);
  const char *ok[] = {"mesh", "--mesh", good, "--out", dir, NULL};
  if (run(ok)) fail_msg("box import failed: %s", ERR);
  assert_non_null(strstr(OUT, "CBVP 1.33")); /* 20^3 / (100 x 100 x 60) */
  /* the Dirichlet faces by COMSOL boundary number: the file's boundary 1 is the slab bottom,
   * 5 x 5 squares of 2 triangles */
  snprintf(dir, sizeof dir, "%s/box_run_clamp", TMP);
  const char *ok2[] = {"mesh", "--mesh", good, "--region", "clamp=1", "--out", dir, NULL};
  if (run(ok2)) fail_msg("--region clamp=1 failed: %s", ERR);
  assert_non_null(strstr(OUT, "the clamp boundaries: 50 faces"));
  struct {
    int variant, order;
    double scale;
    const char *extra[4];
    const char *want[2];
  } cases[] = {
      {V_NOCHEST, 1, 1, {NULL}, {"no chest wall region", "domains: 1 (594 tets), 2 (6 tets)"}},
      {V_GOOD, 1, 1, {"--region", "cavity=7", NULL}, {"--region cavity=7: domain 7 has no tetrahedra", "empty"}},
      {V_EXTRA_DOMAIN, 1, 1, {NULL}, {"domain 5 (", "is not mapped"}},
      {V_FOLD, 1, 1, {NULL}, {"is inverted: it folds over element", NULL}},
      {V_DEGENERATE, 1, 1, {NULL}, {"element 601 (chest wall region) is degenerate", NULL}},
      {V_SLIVER, 1, 1, {NULL}, {"below the solver's floor 0.05", "--remesh"}},
      {V_HEX, 1, 1, {NULL}, {"element type 'hex'", "only tetrahedra"}},
      {V_MIXED, 1, 1, {NULL}, {"both 'tet' and 'tet2'", NULL}},
      {V_GOOD, 1, 0.001, {NULL}, {"looks like metres", "--units m"}},
      {V_FIXED_CAVITY, 1, 1, {"--fixed-region", "4", NULL}, {"cavity touches the held-fixed region", NULL}},
      {V_GOOD, 1, 1, {"--fixed-region", "9", NULL}, {"--fixed-region 9: domain 9 has no tetrahedra", NULL}},
      {V_GOOD, 1, 1, {"--fixed-region", "contralateral", NULL}, {"no domain names", NULL}},
      {V_FIXED, 1, 1, {NULL}, {"domain 4 (", "--fixed-region 4"}},
      {-1, 1, 1, {NULL}, {"cut short", NULL}},
      {V_GOOD, 1, 1, {"--region", "clamp=1,,2", NULL}, {"accepted NAME=TAG[,TAG...]", NULL}},
      {V_GOOD, 1, 1, {"--fixed-region", "0", NULL}, {"is a positive integer", NULL}},
      {V_GOOD, 1, 1, {"--region", "clamp=9", NULL}, {"--region clamp=9: boundary 9 has no triangles", NULL}},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    char file[4200];
    snprintf(file, sizeof file, "%s/bad%zu.mphtxt", TMP, i);
    if (cases[i].variant >= 0) {
      write_box(file, cases[i].order, cases[i].variant, cases[i].scale);
    } else { /* the good file cut in the middle of the coordinates */
      char *t = slurp_or_fail(good);
      t[strlen(t) / 4] = '\0';
      assert_int_equal(bcs_write_text(file, t, &(bcs_err){0}), BCS_OK);
      free(t);
    }
    snprintf(dir, sizeof dir, "%s/bad_run%zu", TMP, i);
    const char *args[16] = {"mesh", "--mesh", file, "--out", dir};
    int k = 5;
    for (int j = 0; cases[i].extra[j]; j++) args[k++] = cases[i].extra[j];
    args[k] = NULL;
    int rc = run(args);
    printf("case %zu: exit %d: %s", i, rc, ERR);
    if (rc != 2) fail_msg("case %zu: exit %d (stderr: %s)", i, rc, ERR);
    if (bcs_exists(dir)) fail_msg("case %zu: run folder created", i);
    int cli_only = cases[i].extra[0] && (strstr(cases[i].extra[1], ",,") ||
                                         !strcmp(cases[i].extra[1], "0"));
    if (!cli_only && !strstr(ERR, file)) fail_msg("case %zu: the file is not named: %s", i, ERR);
    for (int j = 0; j < 2 && cases[i].want[j]; j++)
      if (!strstr(ERR, cases[i].want[j]))
        fail_msg("case %zu: '%s' not in: %s", i, cases[i].want[j], ERR);
  }
}

/* the import options without --mesh are refused before anything is read or written */
static void test_options_need_mesh(void **st) {
  (void)st;
  char dir[4200];
  snprintf(dir, sizeof dir, "%s/no_mesh_run", TMP);
  const char *opts[][3] = {{"--remesh", NULL, NULL}, {"--fixed-region", "4", NULL},
                           {"--region", "clamp=2,3", NULL}};
  for (size_t i = 0; i < sizeof opts / sizeof opts[0]; i++) {
    const char *a[8] = {"mesh", "--fidelity", "coarse", "--out", dir, opts[i][0], opts[i][1], NULL};
    int rc = run(a);
    if (rc != 2 || !strstr(ERR, "describe an imported mesh") || bcs_exists(dir))
      fail_msg("%s without --mesh: exit %d, %s", opts[i][0], rc, ERR);
  }
}

static void test_remesh(void **st) {
  (void)st;
  char file[4200], dir[4200];
  snprintf(file, sizeof file, "%s/sliver.mphtxt", TMP);
  snprintf(dir, sizeof dir, "%s/remesh_run", TMP);
  write_box(file, 1, V_SLIVER, 1);
  const char *a[] = {"mesh", "--mesh", file, "--remesh", "--out", dir, NULL};
  if (run(a)) fail_msg("--remesh failed: %s", ERR);
  printf("--remesh: %s", OUT);
  /* in memory: the volumes are kept, the quality is above the floor */
  for (int order = 1; order <= 2; order++) { /* tet10: re-meshed from the corners */
    if (order == 2) {
      snprintf(file, sizeof file, "%s/sliver2.mphtxt", TMP);
      write_box(file, 2, V_SLIVER, 1);
    }
    bcs_import_opts o;
    opts0(&o);
    bcs_mesh ref, m;
    bcs_err e;
    bcs_import_info ii;
    make_box(&ref, 1);
    if (bcs_mesh_import(file, &o, &m, &ii, &e) == BCS_OK) fail_msg("order %d: no floor", order);
    assert_non_null(strstr(e.msg, "--remesh"));
    o.remesh = 1;
    if (bcs_mesh_import(file, &o, &m, &ii, &e)) fail_msg("%s", e.msg);
    double qmin, qmean, rv[4];
    long long hist[10];
    assert_int_equal(bcs_mesh_quality(&m, &qmin, &qmean, hist, rv, &e), BCS_OK);
    printf("re-meshed (order %d): %lld nodes, %lld tets (was %lld), gamma min %.3f mean %.3f; "
           "volumes %.9f %.9f %.9f mm^3\n", m.order, (long long)m.nnodes, (long long)m.nelem,
           (long long)ref.nelem, qmin, qmean, rv[1], rv[2], rv[3]);
    assert_int_equal(m.order, order);
    assert_true(qmin >= BCS_IMPORT_QUALITY_FLOOR);
    /* the boundary is kept (flat faces: tet10 edges straight), so the volumes are exact */
    assert_true(fabs(rv[2] - 8000) < 1e-12 * 8000 && fabs(rv[1] - 592000) < 1e-12 * 592000 &&
                fabs(rv[3] - 200000) < 1e-12 * 200000);
    bcs_mesh_free(&m);
    bcs_mesh_free(&ref);
  }
}

/* ---------- report metrics on imported geometry ---------- */

static void metrics_case(const char *file, double R, const char *what) {
  bcs_import_opts o;
  opts0(&o);
  bcs_mesh m;
  bcs_err e;
  if (bcs_mesh_import(file, &o, &m, NULL, &e)) fail_msg("%s", e.msg);
  bcs_skin sk;
  assert_int_equal(bcs_skin_extract(&m, BCS_FACE_SKIN, &sk, &e), BCS_OK);
  size_t n3 = 3 * (size_t)m.nnodes;
  double *ui = calloc(n3, sizeof *ui), *u = calloc(n3, sizeof *u);
  const double s = 0.96;
  for (size_t i = 0; i < n3; i++) u[i] = (s - 1) * m.x[i];
  bcs_surface_metrics sm;
  assert_int_equal(bcs_surface_metrics_compute(&m, &sk, ui, u, R, 0, 0.1, &sm, &e), BCS_OK);
  const double *xn = m.x + 3 * sm.nipple_node;
  printf("%s: shrink %.2f: volume change %.9f %% (exact %.9f), nipple at (%.2f, %.2f, %.2f) "
         "moved %.6f mm\n", what, s, sm.breast_volume_change_pct, 100 * (s * s * s - 1), xn[0],
         xn[1], xn[2], sm.nipple_disp_mag_mm);
  assert_true(fabs(sm.breast_volume_change_pct - 100 * (s * s * s - 1)) < 1e-9);
  for (int d = 0; d < 3; d++) assert_true(fabs(sm.nipple_disp_mm[d] - (s - 1) * xn[d]) < 1e-9);
  const double t[3] = {-2.5, 3.0, -1.0};
  for (size_t i = 0; i < n3; i++) u[i] = t[i % 3];
  assert_int_equal(bcs_surface_metrics_compute(&m, &sk, ui, u, R, 0, 0.1, &sm, &e), BCS_OK);
  for (int d = 0; d < 3; d++) assert_true(fabs(sm.nipple_disp_mm[d] - t[d]) < 1e-12);
  assert_true(fabs(sm.breast_volume_change_pct) < 1e-10);
  assert_true(fabs(sm.lower_contour_shift_mm - t[1]) < 1e-12);
  printf("%s: rigid shift: nipple moved (%.3f, %.3f, %.3f) mm, volume change %.2g %%, lower "
         "contour shift %.3f mm\n", what, sm.nipple_disp_mm[0], sm.nipple_disp_mm[1],
         sm.nipple_disp_mm[2], sm.breast_volume_change_pct, sm.lower_contour_shift_mm);
  free(ui), free(u);
  bcs_skin_free(&sk);
  bcs_mesh_free(&m);
}

static void test_report_metrics_imported(void **st) {
  (void)st;
  char ref[4200], box[4200];
  snprintf(ref, sizeof ref, "%s/ref_coarse.mphtxt", TMP); /* from test_roundtrip_tet4 */
  if (!bcs_exists(ref)) {
    bcs_patient p;
    bcs_patient_reference(&p);
    snprintf(p.fidelity, sizeof p.fidelity, "coarse");
    bcs_mesh g;
    bcs_err e;
    if (bcs_mesher_mesh(&p, 0, NULL, &g, NULL, &e)) fail_msg("%s", e.msg);
    assert_int_equal(bcs_mesh_write_mphtxt(&g, ref, &e), BCS_OK);
    bcs_mesh_free(&g);
  }
  metrics_case(ref, 0, "imported reference hemisphere");
  snprintf(box, sizeof box, "%s/box_metrics.mphtxt", TMP);
  write_box(box, 1, V_GOOD, 1);
  metrics_case(box, 0, "imported box breast");
}

int main(void) {
  const char *tmpdir = getenv("TMPDIR");
  BIN = getenv("BCSPLAN");
  snprintf(TMP, sizeof TMP, "%s/geo13_mphtxt_XXXXXX", tmpdir && *tmpdir ? tmpdir : "/tmp");
  if (!mkdtemp(TMP)) return 1;
  setenv("BCS_CACHE_DIR", "off", 1);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_tet2_order),
      cmocka_unit_test(test_roundtrip_tet4),
      cmocka_unit_test(test_roundtrip_tet10),
      cmocka_unit_test(test_validation),
      cmocka_unit_test(test_options_need_mesh),
      cmocka_unit_test(test_remesh),
      cmocka_unit_test(test_report_metrics_imported),
      cmocka_unit_test(test_fixed_region),
      cmocka_unit_test(test_cli_roundtrip_tet4),
      cmocka_unit_test(test_cli_roundtrip_tet10),
  };
  const char *only = getenv("BCS_TEST_ONLY");
  if (only && *only) cmocka_set_test_filter(only);
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMP);
  if (rc == 0 && system(cmd) != 0) fprintf(stderr, "could not remove %s\n", TMP);
  return rc;
}
