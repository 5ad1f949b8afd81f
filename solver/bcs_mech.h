/* bcs_mech.h - finite-strain quasi-static mechanics on a bcs_mesh (issue 3).
 *
 * Owns: quadrature, the element loop (tet4 / tet10), the sparsity pattern (computed once),
 * the threaded assembly, Dirichlet conditions, Newton-Raphson with line search, and the
 * CHOLMOD/UMFPACK solves with symbolic analysis reused.  Physics comes only through
 * bcs_stress() of bcs_kernels.h.
 *
 * Fields: the caller owns per-integration-point state q[nelem*nqp] (bcs_ipstate) and nodal
 * rho[nnodes], c[nnodes]; displacement u[3*nnodes] (node-major: u[3*a + i]).
 * rho and c are interpolated to the points with the element shape functions and clipped at 0
 * (tet10 shape functions undershoot next to the cavity's jump in c).
 *
 * Newton (bcs_mech_solve):
 *  - converged when no Dirichlet change is pending and either |R_free| <= atol, or
 *    |R_free| <= rtol * (largest |R_free| seen in this call) and the last max|du| <= utol;
 *  - a change of the prescribed values is applied through the tangent (lifting), so the first
 *    iteration spreads it over the interior; if the full change cannot be reached (inversion,
 *    no convergence) it is retried from the initial guess in 2, 4, 8, 16 increments;
 *  - backtracking line search (halving, up to 12 times) on |R_free| (Armijo-like 1e-4), and on
 *    det F > 0 at every point;
 *  - unconverged or inverted: BCS_ENUM, message names the element, region, point and position;
 *  - linear solves: CHOLMOD supernodal LL^T (METIS), UMFPACK LU if a tangent is not SPD;
 *    symbolic analysis once per pattern (i.e. once per mesh);
 *  - assembly: elements coloured so that no two of a colour share a node, colours processed in
 *    turn by nthreads threads: no locks, and bitwise the same result for any thread count.
 * Prints nothing unless opts.verbose (then one line per iteration on stderr).
 */
#ifndef BCS_MECH_H
#define BCS_MECH_H

#include <stdint.h>

#include "bcs_error.h"
#include "bcs_kernels.h"
#include "bcs_mesh.h"

typedef struct bcs_mech bcs_mech;

typedef struct bcs_newton_opts {
  int max_iter;      /* default 25 */
  double rtol;       /* residual norm relative to the largest seen, default 1e-8 */
  double atol;       /* absolute residual (N), default 1e-10 */
  double utol;       /* max |du| (mm), default 1e-8 */
  int line_search;   /* 1 = backtracking on the residual norm (default 1) */
  int verbose;       /* 1 = one line per iteration on stderr; 0 = silent */
  /* Modified Newton (factor reuse), default off.  When on, the last factorisation is kept
   * (also across calls of bcs_mech_solve, e.g. from one time step to the next) and the tangent
   * is refactored only when an iteration reduces the residual by less than reuse_ratio
   * (res_new > reuse_ratio * res_old), when the line search has to cut a step taken with an
   * old factor, or when Dirichlet values change. */
  int reuse_factor;
  double reuse_ratio; /* default 0.25 */
} bcs_newton_opts;

typedef struct bcs_newton_stats {
  int iterations;
  int converged;
  double res0, res;          /* first and last residual norms */
  double t_assemble, t_factor, t_solve; /* seconds, summed */
  int factorizations;
  int64_t ndof, nnz;
  int line_search_cuts;      /* step halvings */
  double du_max;             /* max |du| of the last step (mm) */
  int lu_fallback;           /* 1 if a tangent was not SPD and UMFPACK was used */
} bcs_newton_stats;

void bcs_newton_opts_default(bcs_newton_opts *o);

/* Create for a mesh; element-wise parameters: params[region-1] for regions 1..3 (breast,
 * cavity, chest wall), so a region can carry its own k0/k1.  nthreads <= 0: use all cores.
 * Default Dirichlet set: nodes on BCS_FACE_CLAMP triangles, u = 0. */
int bcs_mech_create(bcs_mech **M, const bcs_mesh *m, const bcs_params params[3], int nthreads,
                    bcs_err *e);
void bcs_mech_destroy(bcs_mech *M);

int bcs_mech_nqp(const bcs_mech *M);                 /* integration points per element */
/* Reference positions of the integration points (nelem*nqp*3) and their weights*detJ. */
const double *bcs_mech_qp_X(const bcs_mech *M);
const double *bcs_mech_qp_w(const bcs_mech *M);

/* Replace the Dirichlet set: fixed[3*nnodes] flags per DOF, values[3*nnodes]. */
int bcs_mech_set_dirichlet(bcs_mech *M, const unsigned char *fixed, const double *values,
                           bcs_err *e);

/* Solve Div(F S) = 0 for u (in: initial guess; out: solution).  On failure (no convergence,
 * inverted element) returns BCS_ENUM with the element and region in the message and leaves
 * u at the last iterate; never reports an unconverged solve as converged. */
int bcs_mech_solve(bcs_mech *M, const bcs_ipstate *q, const double *rho, const double *c,
                   double *u, const bcs_newton_opts *o, bcs_newton_stats *st, bcs_err *e);

/* Right Cauchy-Green C (9 per point) at every integration point for displacement u. */
int bcs_mech_qp_C(const bcs_mech *M, const double *u, double *C, bcs_err *e);

/* Deformed volume (integral of det F) of the elements of a region (0 = all). */
double bcs_mech_volume(const bcs_mech *M, const double *u, int region);

/* ---- additions (mech engineer) ---------------------------------------------------------
 * Quadrature: every element uses the degree-2, 4-point rule bcs_quad_tet(2) (tet4 and
 * tet10), so integration-point arrays are [elem*4 + g] for every consumer.  For straight tet10
 * it integrates the small-strain stiffness (degree 2) exactly, so no spurious modes, and the
 * hollow-sphere test shows the optimal rates (L2 3, H1 2); it does NOT integrate tet10
 * mass-like products N_a N_b (degree 4) exactly.  For tet4 the 4 points carry the pointwise
 * internal variables (F is constant per tet4).
 * The mesh passed to bcs_mech_create must stay alive (and unchanged) while M exists. */

/* Reference volume of the elements of a region (0 = all): sum of quadrature weights*detJ. */
double bcs_mech_ref_volume(const bcs_mech *M, int region);

/* Internal force f = int B^T S (all 3*nnodes DOFs, Dirichlet ones included: there it is the
 * reaction) and, if with_K, the raw tangent df/du (no Dirichlet rows removed) into the
 * matrix returned by bcs_mech_matrix.  BCS_ENUM if det F <= 0 somewhere. */
int bcs_mech_assemble(bcs_mech *M, const bcs_ipstate *q, const double *rho, const double *c,
                      const double *u, double *f, int with_K, bcs_err *e);
/* The assembled matrix: n = 3*nnodes, compressed columns with both triangles stored. */
void bcs_mech_matrix(const bcs_mech *M, int *n, const int **Ap, const int **Ai,
                     const double **Ax);

/* Energy int W dV (bcs_energy) at u (for checks). */
int bcs_mech_energy(const bcs_mech *M, const bcs_ipstate *q, const double *rho,
                    const double *c, const double *u, double *E, bcs_err *e);

/* Second Piola-Kirchhoff stress S (9 per point) at every integration point. */
int bcs_mech_qp_S(const bcs_mech *M, const bcs_ipstate *q, const double *rho, const double *c,
                  const double *u, double *S, bcs_err *e);

/* Optional replacement of the pointwise law (tests; NULL restores bcs_stress).  Must fill S
 * and, when dSdC != NULL, dSdC with the bcs_stress conventions. */
typedef int (*bcs_mech_stress_fn)(void *ctx, const bcs_params *p, const bcs_ipstate *q,
                                  double rho, double c, const double C[9], double S[9],
                                  double dSdC[81]);
void bcs_mech_set_stress(bcs_mech *M, bcs_mech_stress_fn fn, void *ctx);

/* Tet4 volumetric treatment: 0 = standard displacement element (default), 1 = F-bar-patch:
 * Fbar = (Jbar/J)^(1/3) F with Jbar the volume ratio of a patch of (mostly 5) face-connected
 * tets of one region (exact residual and tangent of sum w W(Cbar)).  Hollow sphere, k1/k0 = 50,
 * 13k DOFs: L2 error 5.6e-3 instead of 3.3e-2, energy error 5e-3 instead of 1.1e-1.  Widens the sparsity pattern to
 * the patches.  With it on, bcs_mech_qp_C returns Cbar (what the material sees) and
 * bcs_mech_qp_S the stress at Cbar; bcs_mech_volume still integrates the true det F.
 * BCS_EINPUT for tet10 (which does not lock at k1/k0 = 50: tests/test_mech_sphere.c). */
int bcs_mech_set_fbar(bcs_mech *M, int on, bcs_err *e);

/* Drop the kept factorisation (modified Newton). */
void bcs_mech_forget_factor(bcs_mech *M);

/* Number of element colours of the lock-free assembly. */
int bcs_mech_ncolors(const bcs_mech *M);

#endif
