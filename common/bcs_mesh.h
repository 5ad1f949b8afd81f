/* bcs_mesh.h - the finite-element mesh every stage shares.
 *
 * Tetrahedra are linear (tet4, npe = 4) or quadratic (tet10, npe = 10).  Node order is the
 * VTK/XDMF one (not gmsh's): corners 0-3, then edge nodes
 *   4:(0,1) 5:(1,2) 6:(0,2) 7:(0,3) 8:(1,3) 9:(2,3).
 * (gmsh stores 8:(2,3) 9:(1,3); the mesher swaps them on read.)
 * Boundary triangles are tri3 (corners) or tri6 (corners, then edges (0,1) (1,2) (2,0)),
 * oriented with the outward normal of the tagged region (skin: out of the breast; cavity
 * surface: out of the cavity; clamp/slab top: out of the chest wall).
 * Indices are 0-based.  Coordinates in mm, frame of MODEL.md section 2.
 *
 * Canonical file: DIR/mesh.h5 (bcs_mesh_write_h5 / bcs_mesh_read_h5) with datasets
 *   /nodes   float64 [nnodes,3]
 *   /cells   int64   [nelem,npe]   (VTK order)
 *   /region  int32   [nelem]       (BCS_REGION_*)
 *   /tris    int64   [ntri,tri_npe]
 *   /tri_tag int32   [ntri]        (BCS_FACE_*)
 * and attributes order, npe on the root group.
 */
#ifndef BCS_MESH_H
#define BCS_MESH_H

#include <stdint.h>

#include "bcs_error.h"

enum bcs_region { BCS_REGION_BREAST = 1, BCS_REGION_CAVITY = 2, BCS_REGION_CHEST = 3 };
enum bcs_face {
  BCS_FACE_SKIN = 1,       /* breast skin (free, zero traction/flux) */
  BCS_FACE_CAVITY = 2,     /* cavity surface (interior interface) */
  BCS_FACE_CLAMP = 3,      /* chest-wall bottom and four sides (Dirichlet) */
  BCS_FACE_SLAB_TOP = 4    /* chest-wall top outside the breast (free) */
};

typedef struct bcs_mesh {
  int order;        /* 1 or 2 */
  int npe;          /* 4 or 10 */
  int tri_npe;      /* 3 or 6 */
  int64_t nnodes;
  double *x;        /* [3*nnodes] */
  int64_t nelem;
  int64_t *cells;   /* [npe*nelem] */
  int *region;      /* [nelem] */
  int64_t ntri;
  int64_t *tris;    /* [tri_npe*ntri] */
  int *tri_tag;     /* [ntri] */
} bcs_mesh;

/* Allocate arrays for the given sizes (contents zeroed). */
int bcs_mesh_alloc(bcs_mesh *m, int order, int64_t nnodes, int64_t nelem, int64_t ntri,
                   bcs_err *e);
void bcs_mesh_free(bcs_mesh *m);

int bcs_mesh_write_h5(const bcs_mesh *m, const char *path, bcs_err *e);
int bcs_mesh_read_h5(bcs_mesh *m, const char *path, bcs_err *e);

/* Signed volume of element k with its current node coordinates (corners only: the
 * straight-sided volume; exact for tet4 and for straight tet10). */
double bcs_mesh_tet_volume(const bcs_mesh *m, int64_t k);

/* Structured box [x0,x1]x[y0,y1]x[z0,z1] split into n[0]*n[1]*n[2] cubes of 6 tets each,
 * all region BCS_REGION_BREAST; boundary faces tagged: z = z0 -> BCS_FACE_CLAMP, all other
 * faces -> BCS_FACE_SKIN.  order 2 adds edge midpoints.  For tests and benchmarks. */
int bcs_mesh_box(bcs_mesh *m, const double lo[3], const double hi[3], const int n[3], int order,
                 bcs_err *e);

/* Promote a tet4 mesh to tet10 by inserting straight edge midpoints (deterministic). */
int bcs_mesh_to_order2(const bcs_mesh *in, bcs_mesh *out, bcs_err *e);

/* Flag per node (array of nnodes, caller frees): 1 if the node belongs to any element of
 * the given region. */
int bcs_mesh_node_in_region(const bcs_mesh *m, int region, unsigned char **flag, bcs_err *e);

#endif
