/* bcs_fem.h - reference-element shape functions and quadrature for tet4 / tet10.
 *
 * Node order as in bcs_mesh.h (VTK).  Reference tet: (0,0,0) (1,0,0) (0,1,0) (0,0,1),
 * barycentric L0 = 1-r-s-t, L1 = r, L2 = s, L3 = t.
 */
#ifndef BCS_FEM_H
#define BCS_FEM_H

/* Quadrature rule on the reference tet: weights sum to 1/6. */
typedef struct bcs_quad {
  int n;
  double xi[64][3];
  double w[64];
  int degree; /* polynomials up to this degree are integrated exactly */
} bcs_quad;

/* Rules: degree 1 (1 point), 2 (4 points, the production rule), 3 (5 points, one negative
 * weight), 4..5 (collapsed Gauss-Legendre product, 64 points, positive
 * weights).  Returns 0, or -1 for an unsupported degree. */
int bcs_quad_tet(int degree, bcs_quad *q);

/* Shape functions N[npe] and reference gradients dN[npe][3] at xi. npe = 4 or 10. */
void bcs_shape_tet(int npe, const double xi[3], double *N, double (*dN)[3]);

/* Physical gradients at one point: given node coordinates X[npe][3] and reference
 * gradients dN, compute dNdX[npe][3] and return det J (the volume scale; > 0 for a
 * well-oriented element). */
double bcs_grad_tet(int npe, const double (*X)[3], const double (*dN)[3], double (*dNdX)[3]);

/* Triangle rules (reference (0,0),(1,0),(0,1), weights sum to 1/2): degree 1 (1 point),
 * 2 (3 points), 3..7 (collapsed Gauss product); xi[][2] unused.  tri3/tri6 shapes with edge
 * nodes (0,1) (1,2) (2,0). */
int bcs_quad_tri(int degree, bcs_quad *q);
void bcs_shape_tri(int npe, const double xi[2], double *N, double (*dN)[2]);

#endif
