/* bcs_surface.h - a breast surface (scan or segmentation) meshed into bcsplan's three-region
 * volume mesh (issue 13, --surface FILE; mesh_surface.c, CGAL parts in cgal_shim.cpp).
 *
 * Input: a triangle surface, STL (binary or ASCII; vertices merged by exact coordinates) or a
 * gmsh .msh holding triangles (tri3 / tri6 corners), in millimetres (or converted with
 * --units; a surface that is not 30-500 units across is refused, naming the unit it looks
 * like).  It is validated (each error names the file, the entity and the reason, BCS_EINPUT):
 * degenerate triangles (repeated corner, or height below 1e-6 of the extent), non-manifold
 * edges (more than two triangles), inconsistent orientation (two neighbours traverse their
 * shared edge the same way), more than one connected piece, self-intersection (CGAL
 * Polygon_mesh_processing::self_intersections, after clipping).
 *
 * Closing by the chest-wall plane (point P, unit normal n pointing from the chest wall into
 * the breast): given (--chest-point, --chest-normal), or else fitted by least squares to the
 * open boundary's vertices (LAPACKE dsyev: the eigenvector of the smallest eigenvalue of their
 * covariance; n turned towards the surface's centroid; the boundary must lie within
 * BCS_CHEST_TOL_MM of the fitted plane).  A closed input first loses its triangles lying in
 * the plane (within 0.1 mm; a closed input needs the plane given; one whose base is not in
 * the plane is cut where it crosses it).  The open surface is then
 * clipped at the plane (the part behind the chest wall is cut away), boundary vertices within
 * BCS_CHEST_TOL_MM in front of it are moved onto it, and the result must have exactly one
 * boundary loop, lying in the plane, whose projection is a simple polygon.  Its orientation is
 * made outward (the closed volume skin + base positive).
 *
 * The cavity: none (intact), an ellipsoid (centre, semi-axes, rotation about its centre; the
 * patient's rotated-ellipsoid frame, bcs_rotation_matrix) triangulated finely (icosphere of
 * 20,480 triangles mapped onto it), or a closed cavity surface file (same reader and checks,
 * must be closed).  It must lie inside the breast with at least BCS_TISSUE_MARGIN_MM to the
 * skin and to the chest-wall plane (checked at every cavity vertex: CGAL closest point to the
 * skin, generalised winding number for inside).
 *
 * Meshing (gmsh 4.8, built-in kernel): the skin and the cavity as discrete surfaces,
 * reparametrised (classifySurfaces + createGeometry) so gmsh remeshes them with the project's
 * size grading (bcs_mesher_sizes of the fidelity level: h_cavity at the cavity, h_skin at the
 * skin, growing 0.3 mm per mm up to h_far; distances by CGAL closest-point trees in the size
 * callback); the base is a plane surface bounded by the rim; the chest wall is a slab 20 mm
 * deep behind the plane, square, 15 mm wider than the base on each side (as the parametric
 * slab), its bottom and sides the Dirichlet faces.  Volumes breast, cavity, chest wall share
 * their faces, so the mesh is conforming.  The mesh goes through bcsplan's importer
 * (bcs_mesh_import: regions, boundary tags, element checks) from a temporary .msh file in
 * $TMPDIR (removed again), so everything downstream sees it as an imported mesh.  A -p2
 * fidelity raises it to tet10 (gmsh SetOrder 2, edge nodes on the reparametrised surfaces;
 * folded curved elements straightened, bcs_mesh_straighten_invalid).
 */
#ifndef BCS_SURFACE_H
#define BCS_SURFACE_H

#include "bcs_error.h"
#include "bcs_mesh.h"

#define BCS_CHEST_TOL_MM 5.0 /* rim within this of the chest-wall plane is moved onto it */

/* A triangle surface: x[3 nv], t[3 nt] (0-based corners); src[nt] the 0-based index of each
 * triangle in the file it came from (kept through clipping; NULL allowed). */
typedef struct bcs_trisurf {
  double *x;
  long long nv;
  long long *t;
  long long nt;
  long long *src;
} bcs_trisurf;

void bcs_trisurf_free(bcs_trisurf *s);

typedef struct bcs_surface_opts {
  char file[1024];        /* --surface FILE */
  char cavity_file[1024]; /* --cavity-surface FILE ("" none) */
  int have_chest;         /* --chest-point and --chest-normal given */
  double chest_point[3], chest_normal[3];
  int have_cavity;        /* --cavity-centre and --cavity-semi-axes given */
  double cavity_centre[3], cavity_semi_axes[3];
  double rot_axis[3], rot_deg; /* cavity rotation about its centre (deg 0: none) */
  double scale;           /* 0: mm, checked from the size; else 1 (mm), 10 (cm), 1000 (m) */
  char units[8];
  char fidelity[24];      /* mesh level (quick, coarse, standard, fine) */
  int verbose;            /* 1: gmsh prints its progress */
  int remesh;             /* 1: re-mesh the volume gmsh made when an element is below the
                           * quality floor (bcs_import_opts.remesh: --remesh) */
  const bcs_trisurf *input; /* not NULL: the breast surface itself (already in mm, e.g. the
                             skin of an imported --mesh), used instead of reading file; file
                             and input_what then only name it in messages */
  char input_what[1100];
} bcs_surface_opts;

typedef struct bcs_surface_info {
  long long nv_in, nt_in;      /* vertices (merged) and triangles of the breast file */
  int closed_input;            /* the file was closed (its base triangles were removed) */
  int plane_fitted;            /* the chest-wall plane was fitted to the open boundary */
  double plane[6];             /* point, unit normal (into the breast) */
  double fit_max_mm;           /* largest distance of a boundary vertex from the fitted plane */
  long long nclipped;          /* triangles cut or removed behind the chest wall */
  long long nsnapped;          /* boundary vertices moved onto the plane */
  double extent_mm;            /* breast surface size after scaling */
  double breast_volume_surface_mm3; /* enclosed by the closed surface (skin + base) */
  double cavity_volume_surface_mm3; /* enclosed by the cavity triangulation (0: none) */
  double min_skin_mm, min_chest_mm; /* least tissue between cavity and skin / chest wall */
  double h_cavity_mm, h_skin_mm, h_far_mm;
  double t_mesh_s;
  long long n_straightened;    /* tet10 (-p2): curved elements straightened */
} bcs_surface_info;

/* Read path (.stl binary/ASCII, .msh) into s, merging coincident vertices; coordinates
 * multiplied by scale (> 0).  BCS_EINPUT naming the file (and line) on bad input. */
int bcs_trisurf_read(const char *path, double scale, bcs_trisurf *s, bcs_err *e);

/* Units of a surface read with scale 1: scale 0 checks that it is 30-500 mm across (else
 * names the unit it looks like), scale > 0 multiplies.  *extent receives the size in mm. */
int bcs_trisurf_units(bcs_trisurf *s, const char *path, double scale, const char *units,
                      double *extent, bcs_err *e);

/* Topology checks (degenerate triangles, non-manifold edges, inconsistent orientation, one
 * connected piece); *nboundary = number of boundary edges (0: closed).  what names the
 * surface in messages ("--surface FILE"). */
int bcs_trisurf_check(const bcs_trisurf *s, const char *what, double extent,
                      long long *nboundary, bcs_err *e);

/* CGAL self-intersection check (BCS_EINPUT naming the first pair of triangles). */
int bcs_trisurf_check_self_intersection(const bcs_trisurf *s, const char *what, bcs_err *e);

/* Least-squares plane through the vertices idx[0..n-1] of x: point (centroid), unit normal;
 * *maxdev the largest distance of one of them from the plane. */
int bcs_fit_plane(const double *x, const long long *idx, long long n, double point[3],
                  double normal[3], double *maxdev, bcs_err *e);

/* The whole surface path: read, check, close and mesh (see above) into m (tet4, regions and
 * boundary tags as bcs_mesh_import gives them). */
int bcs_surface_mesh(const bcs_surface_opts *o, bcs_mesh *m, bcs_surface_info *si, bcs_err *e);

/* CGAL helpers (cgal_shim.cpp) */
int bcs_surface_self_intersections(const double *x, long long nnodes, const long long *tri3,
                                   long long ntri, long long *count, long long first[2],
                                   bcs_err *e);
void *bcs_surface_tree_new(const double *x, long long nnodes, const long long *tri3,
                           long long ntri, bcs_err *e);
double bcs_surface_tree_distance(const void *tree, const double p[3]);
void bcs_surface_tree_free(void *tree);

#endif
