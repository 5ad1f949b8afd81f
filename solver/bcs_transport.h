/* bcs_transport.h - finite-element transport of fibroblasts rho and cytokine c (issue 4).
 *
 * Solves, in the reference configuration (MODEL.md section 4),
 *   rho_dot = -Div Q_rho + s_rho,  Q_rho = -D_rho(phi, c) C^-1 Grad rho
 *   c_dot   = -Div Q_c   + s_c,    Q_c   = -D_c C^-1 Grad c
 * on a tet4 / tet10 bcs_mesh with backward Euler in time and Newton on the coupled nonlinear
 * system (the sources couple rho and c).  Inside one step C (right Cauchy-Green), phi and
 * the nodal Je are frozen inputs (staggered coupling: the caller iterates if it wants).
 *
 * Discretisation (why rho, c stay non-negative):
 *   - mass lumped: row-sum for tet4, HRZ (diagonal scaling) for tet10 (row-sum would give
 *     zero corner masses);
 *   - sources evaluated at the nodes with the same lumped weights (nodal quadrature), so the
 *     reaction part is a set of decoupled per-node 2x2 problems;
 *   - diffusion: C and phi are read at integration point g of element k from arrays indexed
 *     [k*nqp + g] (C: 9 doubles per point, row-major), nqp = 4 (bcs_quad_tet(2), the
 *     mechanics' rule).  tet4: Galerkin with that rule.  tet10: by default P1 on the 8
 *     sub-tets through the 10 nodes (corner sub-tets take D C^-1 of the nearest point, the
 *     inner octahedron the mean), because P2 Galerkin has positive off-diagonal stiffness
 *     and undershoots unresolved fronts (measured: rho = -1.5 % rho_phys after one 24 h step
 *     of pure diffusion across a cavity edge, growing with proliferation); opts.tet10_p2 = 1
 *     selects P2 Galerkin.  Both are O(h^2) in L2 with the lumped mass (tests).
 *   D_rho(phi, c) (bcs_D_rho) takes c at the integration point from the current Newton
 *     iterate (element shape functions, clipped at 0); the tet10 sub-tets use c like D C^-1
 *     (nearest point on a corner sub-tet, D(phi_g, c_g) C_g^-1 averaged on the octahedron,
 *     whose diagonal is fixed per step from c at t_n).  Only when p->d_rho_cyt != 0 (the
 *     harbin2025 set): then K_rho depends on c, is re-assembled at every Newton residual,
 *     and d(R_rho)/dc enters the Jacobian (below).
 *   Non-negativity then holds when the stiffness is an M-matrix (non-obtuse (sub-)tets and
 *   C^-1 not too anisotropic; e.g. Kuhn box meshes with diagonal C) and dt * (proliferation
 *   rate) < 1.  On Delaunay meshes some (sub-)tets are obtuse (17 % of the off-diagonals of
 *   the quick-p2 reference mesh are positive) and c undershoots ahead of its front (-1.2e-3
 *   c_max there); opts.dmp (discrete upwinding, off by default: see there) removes that at a
 *   cost in accuracy.  Callers must check stats.min_rho / stats.min_c.
 *
 * Unknowns are solved in scaled form (rho/rho_phys, c/c_max); all arrays in this API are in
 * physical units (cells/mm^3, g/mm^3).  Linear algebra: the coupled Newton system has two
 * symmetric diagonal blocks on the node graph (rho-rho, c-c) and cross-field terms at the
 * nodes (the sources) plus, when d_rho_cyt != 0, the non-symmetric sparse block
 * d(R_rho)/dc on the element graph; each block is factored with bcs_linsolve (CHOLMOD + METIS,
 * symbolic analysis once per mesh, UMFPACK fallback) and the coupled update is solved by
 * block Gauss-Seidel (inexact-Newton accuracy, usually one sweep).  Factors are reused across
 * the Newton iterations of one step while the residual falls >= 10x per iteration, and
 * across calls only with opts.reuse_factor.  bcs_transport_step itself allocates
 * nothing (the factorisation library reallocates its numeric factor internally), except
 * G and its graph once, at the first step with d_rho_cyt != 0.
 *
 * Dirichlet (default): every node of a BCS_FACE_CLAMP triangle has rho = rho_phys, c = 0;
 * zero flux elsewhere.  bcs_transport_set_dirichlet replaces that set (per node and field).
 *
 * Thread safety: one bcs_transport per thread (it owns its workspace).
 */
#ifndef BCS_TRANSPORT_H
#define BCS_TRANSPORT_H

#include <stdint.h>

#include "bcs_error.h"
#include "bcs_kernels.h"
#include "bcs_mesh.h"

typedef struct bcs_transport bcs_transport;

typedef struct bcs_transport_opts {
  int max_iter;  /* Newton iterations per step, default 20 */
  double rtol;   /* converged when, for both fields, the scaled residual
                    max_a |R_a| dt / m_a (dimensionless: change in the scaled field that the
                    residual represents) <= rtol * max(1, max_a |u_a|); default 1e-10 */
  int verbose;   /* 1: print one line per Newton iteration to stderr (default: 1 if the
                    environment variable BCS_TRANSPORT_VERBOSE is set) */
  int tet10_p2;  /* tet10 diffusion: 0 (default) P1 on the 8 sub-tets through the 10 nodes
                    (M-matrix: non-negative rho, c); 1 P2 Galerkin (4-point rule), which
                    undershoots fronts (no maximum principle).  Ignored for tet4. */
  int dmp;       /* discrete upwinding of the P1 (tet4, tet10 sub-tet) diffusion matrices
                    (bcs_transport_dmp_fix), a bit per field: 1 rho, 2 c (3 both).  Default
                    0 (off), a measured choice: on the quick-p2 reference mesh 17 % of the
                    off-diagonals are positive, and upwinding c moves V/V0 by +1.2 / +1.4
                    points at 384 / 672 h (fixed 2 h steps, harbin2023; rho: < 0.03 points),
                    away from the converged answer, while the undershoot it removes is
                    -1.2e-3 c_max ahead of the front (see healing_internal.h NEG_TOL).  With
                    it, rho, c stay non-negative on any mesh (tests/test_transport_time.c).
                    K_rho on the c-dependent path (d_rho_cyt != 0) is never upwinded (its
                    derivative G would have to follow the sign pattern); tet10 P2 Galerkin
                    (opts.tet10_p2) is never upwinded.  The environment BCS_TRANSPORT_DMP=0..3
                    sets the default (measuring). */
  int reuse_factor; /* 0 (default): factors refreshed at every call (results depend only on
                    the call's inputs).  1: keep the block factors across calls with the same
                    dt (e.g. the stagger iterations of one step, or steps of equal size),
                    refreshed when an iteration reduces the residual < 10x; results then
                    depend on the history within the tolerance, so call
                    bcs_transport_drop_factor where a restart must reproduce the run (e.g. at
                    every checkpoint boundary). */
} bcs_transport_opts;

typedef struct bcs_transport_stats {
  int iterations;       /* Newton iterations (linear solves) of the last step */
  int factorizations;   /* numeric factorisations of the block pair (usually < iterations) */
  int gs_sweeps;        /* block Gauss-Seidel sweeps, summed over the iterations */
  int converged;        /* 1 if the last step converged (else the step returned BCS_ENUM) */
  double res[2];        /* final scaled residual (see opts.rtol) for rho, c */
  double du[2];         /* inf-norm of the last Newton update, scaled (rho/rho_phys, c/c_max) */
  double dchange[2];    /* inf-norm of (new - old) over the step, scaled: for step control */
  double min_rho, min_c;/* minimum nodal values at t_{n+1} (physical units) */
  double max_rho, max_c;
  /* Balance of the step (physical units, per hour; lumped integrals):
   *   rate = (int rho_{n+1} - int rho_n)/dt,  source = int s_rho(t_{n+1}),
   *   inflow = total reaction at the Dirichlet nodes (flux INTO the domain),
   *   and rate == source + inflow up to the Newton tolerance. [0] rho, [1] c. */
  double rate[2], source[2], inflow[2];
  double t_assemble, t_factor, t_solve; /* seconds spent in the last step */
} bcs_transport_stats;

void bcs_transport_opts_default(bcs_transport_opts *o);

/* Discrete upwinding of a symmetric matrix K in CSR (rp, ci: sorted rows with the diagonal):
 * each positive off-diagonal is added to its row's diagonal and set to 0, which keeps the row
 * sums and the symmetry and leaves non-positive off-diagonals (an M-matrix with the lumped
 * mass).  Returns the number of entries moved.  Pure function of its arguments. */
int64_t bcs_transport_dmp_fix(const int64_t *rp, const int64_t *ci, int64_t nn, double *K);

/* Create for a mesh (kept by pointer: must outlive T) and parameters (copied).  Builds the
 * node graph, lumped masses and the default Dirichlet set (the symbolic analysis of the
 * blocks is done at the first step). */
int bcs_transport_create(bcs_transport **T, const bcs_mesh *m, const bcs_params *p,
                         bcs_err *e);
void bcs_transport_destroy(bcs_transport *T);

/* Replace parameters (same mesh; e.g. a cohort sample) / Newton options. */
void bcs_transport_set_params(bcs_transport *T, const bcs_params *p);
void bcs_transport_set_opts(bcs_transport *T, const bcs_transport_opts *o);
/* Forget the kept factors (opts.reuse_factor): the next step refactors. set_params,
 * set_opts and set_dirichlet also do this. */
void bcs_transport_drop_factor(bcs_transport *T);

/* Replace the Dirichlet set.  fixed[2*nnodes]: flag per (node a, field f) at 2a+f;
 * values[2*nnodes] in physical units (may be NULL: rho_phys for rho, 0 for c).
 * fixed == NULL removes all Dirichlet conditions (pure zero-flux problem). */
int bcs_transport_set_dirichlet(bcs_transport *T, const unsigned char *fixed,
                                const double *values, bcs_err *e);

/* Integration points per element (4: bcs_quad_tet(2)) for the [k*nqp + g] arrays. */
int bcs_transport_nqp(const bcs_transport *T);

/* Lumped nodal masses m_a (mm^3, nnodes); sum = mesh volume. */
const double *bcs_transport_lumped_mass(const bcs_transport *T);

/* One backward-Euler step of length dt (h) from (rho_old, c_old) at t_n.
 *   C_qp     [9*nelem*nqp] right Cauchy-Green at t_{n+1}, or NULL for the identity;
 *   phi_qp   [nelem*nqp] collagen for D_rho(phi), or NULL for phi = 1;
 *   Je_nodal [nnodes] elastic Jacobian at the nodes for H(Je), or NULL for Je = 1
 *            (use bcs_transport_qp_to_nodes to project integration-point values);
 *   rho, c   [nnodes] in: initial Newton guess (e.g. the old values), out: t_{n+1}.
 * Dirichlet values are imposed on rho, c before iterating.  Returns BCS_ENUM (message with
 * iteration count and residuals) if Newton does not converge within max_iter or produces
 * NaN; then rho, c hold the last iterate and must not be accepted.  st may be NULL. */
int bcs_transport_step(bcs_transport *T, double dt, const double *rho_old, const double *c_old,
                       const double *C_qp, const double *phi_qp, const double *Je_nodal,
                       double *rho, double *c, bcs_transport_stats *st, bcs_err *e);

/* Project integration-point values qp[(k*nqp + g)*ncomp + i] to nodes
 * nodal[a*ncomp + i].  Each element's values are represented by the linear field through
 * its nqp points (exact for fields linear in reference coordinates), evaluated at the
 * element's nodes when extrapolate = 1, or by the element's weighted mean when
 * extrapolate = 0 (bounded by the qp values: use for phi, densities); nodes average the
 * element contributions with the element lumped-mass weights. */
void bcs_transport_qp_to_nodes(const bcs_transport *T, int ncomp, const double *qp,
                               int extrapolate, double *nodal);

/* Interpolate a nodal field to integration points, qp[k*nqp + g] = sum_a N_a(xi_g) f_a.
 * Note: for tet10, non-negative nodal values can interpolate to negative qp values (corner
 * shape functions are negative at the 4-point rule); clamp_zero = 1 clamps at 0. */
void bcs_transport_nodes_to_qp(const bcs_transport *T, const double *nodal, int clamp_zero,
                               double *qp);

/* Lumped integral sum_a m_a f_a of a nodal field (e.g. total cells). */
double bcs_transport_integral(const bcs_transport *T, const double *f);

/* Lumped integrals of the sources at nodal state (rho, c, Je_nodal may be NULL = 1):
 * out[0] = int s_rho (cells/h), out[1] = int s_c (g/h). */
void bcs_transport_source_integral(const bcs_transport *T, const double *rho, const double *c,
                                   const double *Je_nodal, double out[2]);

/* Boundary flux into the domain over a step (the reaction at the Dirichlet nodes of the
 * full, unconstrained residual at (rho, c) with the same inputs as bcs_transport_step):
 * out[0] cells/h, out[1] g/h.  Equals stats.inflow after a step. */
int bcs_transport_boundary_flux(bcs_transport *T, double dt, const double *rho_old,
                                const double *c_old, const double *C_qp, const double *phi_qp,
                                const double *Je_nodal, const double *rho, const double *c,
                                double out[2], bcs_err *e);

/* ---------------------------------------------------------------- test-only
 * For the tests of the Newton linearisation (tests/test_transport_cyt.c); not part of the
 * solver API, do not call from production code. */

/* force = 1: take the c-dependent D_rho(phi, c) path (K[0] re-assembled at every residual
 * evaluation, G = d(R_rho)/dc in the Newton Jacobian) even when d_rho_cyt == 0 (it must then
 * give the same bits as the default path).  offdiag = 0: leave G out of the Jacobian (an
 * inexact Newton, to measure what G buys).  Defaults: force 0, offdiag 1.  Drops the factor. */
void bcs_transport_test_cyt_path(bcs_transport *T, int force, int offdiag);

/* on = 1: refactor the blocks at every Newton iteration (plain Newton, to see its quadratic
 * convergence; the default reuses a factor after an iteration that reduced the residual
 * >= 10x, which converges linearly at a rate ~1e-2). */
void bcs_transport_test_full_newton(bcs_transport *T, int on);

/* At the state (rho, c) with the inputs of bcs_transport_step (no Dirichlet values imposed):
 * R[2 nnodes] the full residual in transport.c's scaling (row 2a+f of field f at node a:
 * m_a (u_a - uold_a)/dt + (K_f u)_a - m_a s_f(a)/scale_f with u = (rho/rho_phys, c/c_max);
 * Dirichlet rows not modified), and, if Jd != NULL, the Newton Jacobian the step linearises
 * with there, dense row-major [(2 nnodes)^2] in the same ordering, Jd[i*2nn + j] ~ dR_i/du_j:
 * the diagonal blocks as factored, the nodal source cross terms, and (c-dependent path) G.
 * Rows and columns of Dirichlet DOFs hold the identity (the update vanishes there); the
 * free-free part is the exact derivative of R.  Either output may be NULL. */
int bcs_transport_test_linearize(bcs_transport *T, double dt, const double *rho_old,
                                 const double *c_old, const double *C_qp, const double *phi_qp,
                                 const double *Je_nodal, const double *rho, const double *c,
                                 double *R, double *Jd, bcs_err *e);

#endif
