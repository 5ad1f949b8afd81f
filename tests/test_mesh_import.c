/* test_mesh_import.c - `--mesh FILE`: imported gmsh volume meshes (issue 13, part B).
 *
 * - round trip in memory: the mesher's coarse reference mesh (and its tet10 version) written
 *   as .msh 4.1 and re-saved by gmsh as .msh 2.2 imports to the same node numbering (the
 *   coordinates within 1e-11 mm: the ASCII file keeps 16 digits), cells and regions (bitwise)
 *   and the same tagged boundary faces; without the surface groups (default rule:
 *   chest-wall faces not facing the breast) and with --clamp-plane planes the Dirichlet faces
 *   are the generated clamp;
 * - CLI round trip ($BCSPLAN): `plan --fidelity coarse --until 48` on the generated reference
 *   patient and on its mesh.msh through --mesh give the same curves.csv: the same rows with
 *   every column textually equal except phi_centre, within 1e-6 relative (measured 1.6e-7):
 *   the imported cavity centre is the meshed cavity's centroid, 0.007 mm from the nominal
 *   centre, and phi_centre is interpolated at that point (rho_centre, at the nearest node, is
 *   equal); and the
 *   imported run folder has mesh.msh, mesh.h5, mesh.xdmf, mesh.json and patient.json with the
 *   computed CBVP;
 * - validation ($BCSPLAN): each error triggered by a file built here (MSH 2.2 text of a box
 *   breast over a chest-wall slab with a cubic cavity) exits 2, names the file and the reason
 *   and creates no run folder: missing region, unmapped group, hexahedron, inverted element,
 *   degenerate element, metres / centimetres, cavity on the outer boundary, not a mesh, tet4
 *   with -p2, unknown --region tag, parametric inputs with --mesh; --units m and --region
 *   make the refused files acceptable.
 */
#define _DEFAULT_SOURCE /* strsep */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <fcntl.h>
#include <gmshc.h>
#include <math.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"

#include "test_run_util.h"

static void ref_patient(bcs_patient *p, const char *fid) {
  bcs_patient_reference(p);
  snprintf(p->fidelity, sizeof p->fidelity, "%s", fid);
}

/* Sorted (corners sorted) tagged faces of m with tag t, as a malloc'd array [3n]. */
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
  }
  for (int64_t i = 0; i < k; i++) {
    int64_t *o = f + 3 * i, s;
    if (o[0] > o[1]) s = o[0], o[0] = o[1], o[1] = s;
    if (o[1] > o[2]) s = o[1], o[1] = o[2], o[2] = s;
    if (o[0] > o[1]) s = o[0], o[0] = o[1], o[1] = s;
  }
  qsort(f, (size_t)k, 3 * sizeof *f, cmp3);
  *n = k;
  return f;
}

static void assert_same_faces(const bcs_mesh *a, const bcs_mesh *b, int tag) {
  int64_t na, nb;
  int64_t *fa = faces(a, tag, &na), *fb = faces(b, tag, &nb);
  if (na != nb) fail_msg("tag %d: %lld vs %lld faces", tag, (long long)na, (long long)nb);
  assert_memory_equal(fa, fb, sizeof *fa * (size_t)(3 * na));
  free(fa);
  free(fb);
}

static void assert_same_mesh(const bcs_mesh *a, const bcs_mesh *b, int slab_top) {
  assert_int_equal(a->order, b->order);
  assert_int_equal(a->nnodes, b->nnodes);
  assert_int_equal(a->nelem, b->nelem);
  /* the ASCII .msh keeps 16 significant digits: coordinates round-trip to ~1e-14 mm */
  for (int64_t i = 0; i < 3 * a->nnodes; i++)
    if (fabs(a->x[i] - b->x[i]) > 1e-11) fail_msg("node %lld moved", (long long)i / 3);
  assert_memory_equal(a->cells, b->cells, sizeof *a->cells * (size_t)(a->npe * a->nelem));
  assert_memory_equal(a->region, b->region, sizeof *a->region * (size_t)a->nelem);
  for (int t = 1; t <= (slab_top ? 4 : 3); t++) assert_same_faces(a, b, t);
}

/* Re-save a .msh as version 2.2 with gmsh. */
static void save_as_22(const char *in, const char *out) {
  int ierr = 0;
  gmshInitialize(0, NULL, 0, &ierr);
  gmshOptionSetNumber("General.Terminal", 0, &ierr);
  gmshOpen(in, &ierr);
  assert_int_equal(ierr, 0);
  gmshOptionSetNumber("Mesh.MshFileVersion", 2.2, &ierr);
  gmshOptionSetNumber("Mesh.SaveAll", 0, &ierr);
  gmshWrite(out, &ierr);
  assert_int_equal(ierr, 0);
  gmshFinalize(&ierr);
}

static void roundtrip(const char *fid) {
  bcs_patient p;
  ref_patient(&p, fid);
  char msh[4200], m22[4200], bare[4200];
  snprintf(msh, sizeof msh, "%s/ref_%s.msh", TMP, fid);
  snprintf(m22, sizeof m22, "%s/ref22_%s.msh", TMP, fid);
  snprintf(bare, sizeof bare, "%s/bare_%s.msh", TMP, fid);
  bcs_mesh g, im;
  bcs_err e;
  if (bcs_mesher_mesh(&p, 0, msh, &g, NULL, &e)) fail_msg("%s", e.msg);
  bcs_import_opts o;
  memset(&o, 0, sizeof o);
  bcs_import_info ii;
  if (bcs_mesh_import(msh, &o, &im, &ii, &e)) fail_msg("%s", e.msg);
  printf("%s: imported %lld nodes; %s; Dirichlet: %s\n", fid, (long long)im.nnodes, ii.groups,
         ii.clamp_rule);
  assert_non_null(strstr(ii.clamp_rule, "clamp surface group"));
  assert_same_mesh(&g, &im, 1);
  bcs_mesh_free(&im);
  save_as_22(msh, m22);
  if (bcs_mesh_import(m22, &o, &im, &ii, &e)) fail_msg("2.2: %s", e.msg);
  printf("%s, msh 2.2: Dirichlet: %s\n", fid, ii.clamp_rule);
  assert_same_mesh(&g, &im, 1);
  bcs_mesh_free(&im);
  /* no surface groups: default rule, then planes */
  bcs_mesh v = g;
  v.ntri = 0;
  assert_int_equal(bcs_mesh_write_msh(&v, bare, &e), BCS_OK);
  if (bcs_mesh_import(bare, &o, &im, &ii, &e)) fail_msg("bare: %s", e.msg);
  printf("%s, no surface groups: Dirichlet: %s\n", fid, ii.clamp_rule);
  assert_non_null(strstr(ii.clamp_rule, "not facing the breast"));
  assert_same_mesh(&g, &im, 1);
  bcs_mesh_free(&im);
  double H = 0; /* slab half width (90 mm, or R + 15 for large breasts) */
  for (int64_t i = 0; i < g.nnodes; i++) H = fmax(H, g.x[3 * i]);
  double planes[5][7] = {{0, 0, -20, 0, 0, 1, 1e-6}, {H, 0, 0, 1, 0, 0, 1e-6},
                         {-H, 0, 0, 1, 0, 0, 1e-6}, {0, H, 0, 0, 1, 0, 1e-6},
                         {0, -H, 0, 0, -1, 0, 1e-6}};
  o.nplanes = 5;
  memcpy(o.plane, planes, sizeof planes);
  if (bcs_mesh_import(bare, &o, &im, &ii, &e)) fail_msg("planes: %s", e.msg);
  assert_same_mesh(&g, &im, 1);
  bcs_mesh_free(&im);
  o.nplanes = 1; /* the bottom only: fewer clamp faces, the rest slab top */
  if (bcs_mesh_import(bare, &o, &im, &ii, &e)) fail_msg("bottom: %s", e.msg);
  int64_t nc = 0, ngc = 0;
  for (int64_t i = 0; i < im.ntri; i++) nc += im.tri_tag[i] == BCS_FACE_CLAMP;
  for (int64_t i = 0; i < g.ntri; i++) ngc += g.tri_tag[i] == BCS_FACE_CLAMP;
  assert_true(nc > 0 && nc < ngc);
  bcs_mesh_free(&im);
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

static void test_cli_roundtrip(void **st) {
  (void)st;
  char gen[4200], imp[4200], msh[4300], path[4300];
  snprintf(gen, sizeof gen, "%s/gen", TMP);
  snprintf(imp, sizeof imp, "%s/imp", TMP);
  snprintf(msh, sizeof msh, "%s/mesh.msh", gen);
  const char *a1[] = {"plan", "--fidelity", "coarse", "--until", "48", "--out", gen, NULL};
  if (run(a1)) fail_msg("generated run failed: %s", ERR);
  const char *a2[] = {"plan", "--mesh", msh, "--fidelity", "coarse", "--until", "48", "--out",
                      imp, NULL};
  if (run(a2)) fail_msg("imported run failed: %s", ERR);
  assert_non_null(strstr(OUT, "bcsplan: imported"));
  assert_non_null(strstr(OUT, "CBVP 8.62"));
  static const char *files[] = {"mesh.msh", "mesh.h5", "mesh.xdmf", "mesh.json", "patient.json",
                                "curves.csv", "report.html"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++)
    if (!bcs_exists(bcs_path(path, sizeof path, imp, files[i]))) fail_msg("no %s", files[i]);
  char *pj = slurp_or_fail(bcs_path(path, sizeof path, imp, "patient.json"));
  assert_non_null(strstr(pj, "\"mesh_file\""));
  free(pj);
  char *c1 = slurp_or_fail(bcs_path(path, sizeof path, gen, "curves.csv"));
  char *c2 = slurp_or_fail(bcs_path(path, sizeof path, imp, "curves.csv"));
  char *s1 = c1, *s2 = c2, *l1, *l2;
  int rows = 0;
  double worst = 0;
  l1 = strsep(&s1, "\n"), l2 = strsep(&s2, "\n");
  assert_string_equal(l1, l2); /* header */
  int phi_col = -1, col = 0;
  for (char *h = l1, *t; (t = strsep(&h, ",")); col++)
    if (!strcmp(t, "phi_centre")) phi_col = col;
  assert_true(phi_col >= 0);
  for (;;) {
    l1 = strsep(&s1, "\n"), l2 = strsep(&s2, "\n");
    if (!l1 || !l2 || !*l1 || !*l2) {
      assert_true((!l1 || !*l1) && (!l2 || !*l2));
      break;
    }
    rows++;
    char *p1 = l1, *p2 = l2, *t1, *t2;
    for (col = 0; (t1 = strsep(&p1, ",")) && (t2 = strsep(&p2, ",")); col++) {
      if (col != phi_col) { /* every other column: the same text */
        if (strcmp(t1, t2)) fail_msg("row %d column %d: %s vs %s", rows, col, t1, t2);
        continue;
      }
      double x = atof(t1), y = atof(t2), d = fabs(x - y) / fmax(fabs(x), 1e-300);
      if (d > worst) worst = d;
    }
    assert_null(p2);
  }
  printf("curves.csv: %d rows identical but phi_centre (largest relative difference %.2e)\n",
         rows, worst);
  assert_true(rows >= 5);
  assert_true(worst < 1e-6);
  free(c1);
  free(c2);
}

/* MSH 2.2 text of a box breast [-50,50]^2 x [0,60] over a slab [-50,50]^2 x [-20,0] with a
 * 20 mm cubic cavity at (0, 0, 30) (5 x 5 x 4 cubes of 6 tets).  scale multiplies the
 * coordinates; variant: 0 good, 1 no chest-wall elements (the slab is breast), 2 breast group named "fat", 3 one hexahedron
 * more, 4 one element inverted, 5 one degenerate element more, 6 cavity at the top. */
static void write_box(const char *path, double scale, int variant) {
  bcs_mesh m;
  bcs_err e;
  double lo[3] = {-50, -50, -20}, hi[3] = {50, 50, 60};
  int n[3] = {5, 5, 4};
  assert_int_equal(bcs_mesh_box(&m, lo, hi, n, 1, &e), BCS_OK);
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fprintf(f, "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n3\n");
  fprintf(f, "3 1 \"%s\"\n3 2 \"cavity\"\n3 3 \"%s\"\n$EndPhysicalNames\n",
          variant == 2 ? "fat" : "Breast", "Chest_Wall");
  fprintf(f, "$Nodes\n%lld\n", (long long)m.nnodes);
  for (int64_t i = 0; i < m.nnodes; i++)
    fprintf(f, "%lld %.17g %.17g %.17g\n", (long long)i + 1, scale * m.x[3 * i],
            scale * m.x[3 * i + 1], scale * m.x[3 * i + 2]);
  int extra = variant == 3 || variant == 5;
  fprintf(f, "$EndNodes\n$Elements\n%lld\n", (long long)m.nelem + extra);
  for (int64_t k = 0; k < m.nelem; k++) {
    const int64_t *c = m.cells + 4 * k;
    double z = 0, x = 0, y = 0;
    for (int a = 0; a < 4; a++)
      x += m.x[3 * c[a]] / 4, y += m.x[3 * c[a] + 1] / 4, z += m.x[3 * c[a] + 2] / 4;
    int reg = z < 0 ? 3 : 1;
    if (fabs(x) < 10 && fabs(y) < 10 && (variant == 6 ? z > 40 : (z > 20 && z < 40))) reg = 2;
    if (variant == 1 && reg == 3) reg = 1; /* no chest-wall elements */
    int64_t c1 = c[1], c2 = c[2];
    if (variant == 4 && k == 7) c1 = c[2], c2 = c[1];
    fprintf(f, "%lld 4 2 %d %d %lld %lld %lld %lld\n", (long long)k + 1, reg, reg,
            (long long)c[0] + 1, (long long)c1 + 1, (long long)c2 + 1, (long long)c[3] + 1);
  }
  if (variant == 3) /* a hexahedron on the first cube's corners */
    fprintf(f, "%lld 5 2 1 1 1 2 8 7 37 38 44 43\n", (long long)m.nelem + 1);
  if (variant == 5) /* four corners of the bottom face: flat */
    fprintf(f, "%lld 4 2 3 3 1 2 8 7\n", (long long)m.nelem + 1);
  fprintf(f, "$EndElements\n");
  fclose(f);
  bcs_mesh_free(&m);
}

static void test_validation(void **st) {
  (void)st;
  char good[4200], dir[4200];
  snprintf(good, sizeof good, "%s/box.msh", TMP);
  snprintf(dir, sizeof dir, "%s/box_run", TMP);
  write_box(good, 1, 0);
  const char *ok[] = {"mesh", "--mesh", good, "--fidelity", "coarse", "--out", dir, NULL};
  if (run(ok)) fail_msg("box import failed: %s", ERR);
  assert_non_null(strstr(OUT, "CBVP 1.33")); /* 20^3 / (100 x 100 x 60) */
  assert_non_null(strstr(OUT, "not facing the breast"));
  struct {
    double scale;
    int variant;
    const char *extra[4];
    const char *want[2];
  } cases[] = {
      {1, 1, {NULL}, {"no chest wall region", "volume groups: 1 'Breast', 2 'cavity'"}},
      {1, 2, {NULL}, {"'fat' is not mapped", "--region"}},
      {1, 3, {NULL}, {"Hexahedron", "only tet4 and tet10"}},
      {1, 4, {NULL}, {"element 8 (chest wall region) is inverted", NULL}},
      {1, 5, {NULL}, {"is degenerate", NULL}},
      {0.001, 0, {NULL}, {"looks like metres", "--units m"}},
      {0.1, 0, {NULL}, {"looks like centimetres", "--units cm"}},
      {1, 6, {NULL}, {"cavity reaches the outer boundary", NULL}},
      {1, 0, {"--fidelity", "coarse-p2", NULL}, {"holds tet4", NULL}},
      {1, 0, {"--region", "clamp=9", NULL}, {"no physical surface group 9", NULL}},
      {1, 0, {"--region", "cavity=7", NULL}, {"--region cavity=7", "no physical volume group 7"}},
      {1, 0, {"--cbvp", "5", NULL}, {"--cbvp does not apply with --mesh", NULL}},
      {1, 0, {"--units", "cm", NULL}, {"with --units cm the breast is 1000 mm across", NULL}},
      {-1, 0, {NULL}, {"not a gmsh mesh", NULL}},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    char file[4200];
    snprintf(file, sizeof file, "%s/bad%zu.msh", TMP, i);
    if (cases[i].scale > 0) write_box(file, cases[i].scale, cases[i].variant);
    else assert_int_equal(bcs_write_text(file, "hello, not a mesh\n", &(bcs_err){0}), BCS_OK);
    snprintf(dir, sizeof dir, "%s/bad_run%zu", TMP, i);
    const char *args[16] = {"mesh", "--mesh", file, "--out", dir};
    int k = 5;
    for (int j = 0; cases[i].extra[j]; j++) args[k++] = cases[i].extra[j];
    args[k] = NULL;
    int rc = run(args);
    if (rc != 2) fail_msg("case %zu: exit %d (stderr: %s)", i, rc, ERR);
    if (bcs_exists(dir)) fail_msg("case %zu: run folder created", i);
    if (!strstr(ERR, file)) fail_msg("case %zu: the file is not named: %s", i, ERR);
    for (int j = 0; j < 2 && cases[i].want[j]; j++)
      if (!strstr(ERR, cases[i].want[j]))
        fail_msg("case %zu: '%s' not in: %s", i, cases[i].want[j], ERR);
  }
  /* the refused files become acceptable with --units m and --region */
  char file[4200];
  snprintf(file, sizeof file, "%s/bad5.msh", TMP);
  snprintf(dir, sizeof dir, "%s/units_run", TMP);
  const char *a1[] = {"mesh", "--mesh", file, "--units", "m", "--out", dir, NULL};
  if (run(a1)) fail_msg("--units m: %s", ERR);
  assert_non_null(strstr(OUT, "100.0 mm across"));
  snprintf(file, sizeof file, "%s/bad1.msh", TMP);
  snprintf(dir, sizeof dir, "%s/region_run", TMP);
  const char *a2[] = {"mesh", "--mesh", file, "--region", "breast=1", "--out", dir, NULL};
  if (run(a2)) fail_msg("--region: %s", ERR);
}

int main(void) {
  const char *tmpdir = getenv("TMPDIR");
  BIN = getenv("BCSPLAN");
  snprintf(TMP, sizeof TMP, "%s/geo13_import_XXXXXX", tmpdir && *tmpdir ? tmpdir : "/tmp");
  if (!mkdtemp(TMP)) return 1;
  setenv("BCS_CACHE_DIR", "off", 1);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_roundtrip_tet4),
      cmocka_unit_test(test_roundtrip_tet10),
      cmocka_unit_test(test_validation),
      cmocka_unit_test(test_cli_roundtrip),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMP);
  if (rc == 0 && system(cmd) != 0) fprintf(stderr, "could not remove %s\n", TMP);
  return rc;
}
