/* bcs_kernels.h - pointwise physics of MODEL.md sections 4-5 as pure functions.
 *
 * Nothing here knows about meshes, elements or matrices: every function maps the state at
 * one integration point to stresses, tangents, rates or updated state.  Tensors are 3x3
 * row-major double[9] (symmetric ones stored in full); fourth-order tensors double[81] with
 * T[((i*3+j)*3+k)*3+l].  Units: mm, h, MPa, cells/mm^3, g/mm^3.
 */
#ifndef BCS_KERNELS_H
#define BCS_KERNELS_H

#include "bcs_error.h"

/* Every constant of MODEL.md sections 4-6.  The values live in parameter-set files
 * (data/params/NAME.json, read by bcs_paramset.h); nothing here has a default. */
typedef struct bcs_params {
  /* mechanics (k0, k1 of the region; the set's stiffness rule gives them per patient) */
  double k0, k1, kf, k2;
  double t_rho, t_rho_c, K_t, K_t_c;
  /* transport: D_rho(phi, c) = d_rho_phi (1e-3 v(phi))^2/6 sw(phi) + d_rho_0
   *                           + d_rho_cyt c/(K_rho_cyt + c)      (harbin2025 term)
   * v(phi) = sum_i v_poly[i] phi^(i+1) um/h, sw = 1 - 1/(1 + exp(-D_sw_k (phi - D_sw_phi))) */
  double d_rho_phi, d_rho_0, D_c;
  double d_rho_cyt, K_rho_cyt;
  double v_poly[5];
  double D_sw_k, D_sw_phi;
  /* fibroblasts */
  double p_rho, p_rho_c, p_rho_e, K_rho_c, K_rho_rho, d_rho;
  double theta_e, gamma_c;
  /* cytokine */
  double p_c_rho, p_c_e, K_c_c, d_c;
  /* collagen */
  double p_phi, p_phi_c, p_phi_e, K_phi_c, d_phi, d_phi_c, K_phi_rho;
  /* remodelling */
  double tau_omega, tau_kappa, gamma_kappa, tau_lp;
  double lp_lo, lp_hi;     /* plastic dead zone: le in [lp_lo, lp_hi] does not remodel */
  /* reference values and initial state of the cavity (MODEL.md section 6) */
  double rho_phys, c_max;  /* healthy fibroblast density; initial cavity cytokine */
  double rho_wound;        /* initial fibroblast density in the cavity */
  double phi_wound;        /* initial collagen in the cavity */
} bcs_params;

/* A named set as bcs_params: bcs_params_named(name, p, e) in bcs_paramset.h
 * ("harbin2023", "harbin2025", "cbm2023-code"; k0, k1 at the reference f = 0.30). */
/* Set k0, k1 from Young's modulus E (MPa) and Poisson ratio nu. */
void bcs_params_set_stiffness(bcs_params *p, double E, double nu);

/* Microstructural state at one integration point. */
typedef struct bcs_ipstate {
  double phi;       /* collagen, healthy = 1 */
  double kappa;     /* dispersion in [0, 1/3] */
  double lp[3];     /* plastic stretches along a0, s0, n0 */
  double a0[3], s0[3], n0[3]; /* orthonormal frame */
} bcs_ipstate;

/* Kinematic quantities of the Fe Fp split for total C. */
typedef struct bcs_kin {
  double Ce[9];
  double Je, Jp, J; /* J = det F = Je Jp */
  double I1e, I4e;
} bcs_kin;
int bcs_kinematics(const bcs_ipstate *q, const double C[9], bcs_kin *k);

/* Total 2nd Piola-Kirchhoff stress S = S_pas + S_act at total C.
 * Optional outputs (NULL to skip):
 *   dSdC[81]  dS_ij/dC_kl, symmetrised in (k,l): dS = dSdC : dC for symmetric dC
 *             (the material tangent is 2*dSdC);
 *   dSdrho[9], dSdc[9]: derivatives with respect to rho and c.
 * Returns BCS_OK, or BCS_ENUM when det C <= 0 (element inverted). */
int bcs_stress(const bcs_params *p, const bcs_ipstate *q, double rho, double c, const double C[9],
               double S[9], double dSdC[81], double dSdrho[9], double dSdc[9]);

/* Potential whose 2 dW/dC equals S at fixed (q, rho, c): W = Jp Psi(Ce) + Jp T f(phi) ln(trA),
 * f(phi) = phi/(K_t^2 + phi^2) (the active stress is the gradient of the second term).
 * Used for energy checks and line searches. */
double bcs_energy(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                  const double C[9]);

/* Fibroblast diffusivity D_rho(phi, c) (mm^2/h) and its derivatives (either may be NULL). */
double bcs_D_rho(const bcs_params *p, double phi, double c, double *dD_dphi, double *dD_dc);
/* Mechanosensing switch H(Je) and its derivative. */
double bcs_H(const bcs_params *p, double Je, double *dH_dJe);

/* Sources s_rho, s_c (MODEL.md section 4) at (rho, c, H) and their Jacobian
 * ds[0] = ds_rho/drho, ds[1] = ds_rho/dc, ds[2] = ds_c/drho, ds[3] = ds_c/dc. */
void bcs_sources(const bcs_params *p, double rho, double c, double H, double s[2], double ds[4]);

/* Collagen production rate phi_dot_plus at (rho, c, H, phi). */
double bcs_phi_dot_plus(const bcs_params *p, double rho, double c, double H, double phi);

/* Backward-Euler collagen update at one point over dt at fixed rho, c, H (values at t_{n+1}):
 * the positive root of phi = phi_n + dt (P/(K_phi_rho + phi) - (d_phi + c rho d_phi_c) phi),
 * P = (p_phi + p_phi_c c/(K_phi_c + c) + p_phi_e H) rho.  The same closed form as the phi
 * equation inside bcs_local_update (which adds H = H(Je) with Je from the plastic state);
 * rho < 0 and c < 0 are clipped to 0 as there.  Used by the radial reduced model (no
 * mechanics: H = H(1)). */
double bcs_phi_step(const bcs_params *p, double dt, double rho, double c, double H,
                    double phi_n);

/* Implicit (backward-Euler) local update of the microstructure over a step dt at fixed
 * total C, rho, c (values at t_{n+1}): from qold to qnew.  Solved to tolerance by a local
 * Newton iteration; deterministic where the largest eigenvalues of Ce coincide.
 * Optional dq_dC[9*9]: derivative of the updated internal variables
 *   (phi, kappa, lp_a, lp_s, lp_n, and the three components of the rotation of a0 as
 *    defined in biology.c) with respect to C_kl (symmetrised), row r = variable.
 * Returns BCS_ENUM (with message) if the local Newton does not converge. */
int bcs_local_update(const bcs_params *p, double dt, double rho, double c, const double C[9],
                     const bcs_ipstate *qold, bcs_ipstate *qnew, double *dq_dC, bcs_err *e);

/* Initial states of MODEL.md section 6. */
void bcs_ipstate_healthy(bcs_ipstate *q);
void bcs_ipstate_cavity(const bcs_params *p, bcs_ipstate *q); /* phi = p->phi_wound */

/* ---- additions (kernels engineer) ---- */

/* Notes on the functions above (implementation facts callers rely on):
 * - bcs_energy returns NAN when det C <= 0 or trA <= 0 or the fibre exponential overflows
 *   (|Ef| > ~120); bcs_stress and bcs_stress_dq return BCS_ENUM in the same cases.
 * - bcs_local_update clips rho < 0 and c < 0 to 0; it orthonormalises the incoming frame
 *   (Gram-Schmidt on a0, s0; n0 = a0 x s0) before use; qnew may alias qold.  The fibre
 *   rotation rate carries two documented regularisations (biology.c header): the eigen-gap
 *   weight w = g^2/(g^2 + 1e-6), g = (lmax - lmed)/lmax, and f(cos theta) which switches the
 *   rotation off continuously when a0 is perpendicular to e_max (f >= 0.985 below 60 deg).
 *   Cost (CPU, this machine, test_local_update_cost): ~2 us per call at a healthy point,
 *   ~6 us at an active point with anisotropic Fp, ~9-13 us with dq_dC; rare hard points
 *   (largest eigenvector of Ce swapping as the frame turns) take up to a few ms.  With
 *   anisotropic Fp and large dt r the backward-Euler frame equations can have more than one
 *   root; the one returned is deterministic (same inputs, same bits) but may switch under
 *   tiny changes of C (seen in ~0.1 % of cavity-like random states). */

/* Rows of dq_dC / dSdq: the internal variables of one integration point. Rows 5..7 are the
 * infinitesimal rotation omega of the whole frame: d a0 = omega x a0, d s0 = omega x s0,
 * d n0 = omega x n0.  Row 8 is reserved (always 0). */
enum { BCS_Q_PHI = 0, BCS_Q_KAPPA = 1, BCS_Q_LP = 2, BCS_Q_ROT = 5, BCS_NQ = 9 };

/* Derivative of S with respect to the internal variables in the row layout above:
 * dSdq[r*9 + ij] = dS_ij/dq_r at fixed C, rho, c.  With dq_dC from bcs_local_update the
 * consistent tangent is dSdC + sum_r dSdq[r] (x) dq_dC[r].  Returns BCS_ENUM if det C <= 0. */
int bcs_stress_dq(const bcs_params *p, const bcs_ipstate *q, double rho, double c,
                  const double C[9], double dSdq[81]);

/* Derivatives of the sources with respect to H: ds_dH[0] = ds_rho/dH, ds_dH[1] = ds_c/dH. */
void bcs_sources_dH(const bcs_params *p, double rho, double c, double H, double ds_dH[2]);

/* bcs_local_update with a starting guess for the new fibre direction (qguess->a0; qguess may
 * be NULL: then identical to bcs_local_update).  Where the backward-Euler frame equations have
 * several roots (see the note above), passing the previous iterate's result of the same step
 * keeps the root selection continuous across the caller's iterations.  The result is still a
 * converged root of the same equations; it depends on the guess only through which root. */
int bcs_local_update_guess(const bcs_params *p, double dt, double rho, double c,
                           const double C[9], const bcs_ipstate *qold, const bcs_ipstate *qguess,
                           bcs_ipstate *qnew, double *dq_dC, bcs_err *e);

/* bcs_local_update_guess for a BDF2 step (solver/healing_step.c): the backward-Euler
 * equations of phi, kappa and lp with the step dt = b h and the old values of qold replaced by
 * the BDF2 combination (qold's phi, kappa, lp hold a1 x_n - a2 x_{n-1}), while the frame
 * equation keeps its own backward-Euler step dtf = h from qold's frame (the frame of t_n).
 * With dtf == dt it is bcs_local_update_guess. */
int bcs_local_update_bdf(const bcs_params *p, double dt, double dtf, double rho, double c,
                         const double C[9], const bcs_ipstate *qold, const bcs_ipstate *qguess,
                         bcs_ipstate *qnew, double *dq_dC, bcs_err *e);

/* Symmetric 3x3 eigen-decomposition (cyclic Jacobi, deterministic): lam[0] >= lam[1] >=
 * lam[2], row i of V is the unit eigenvector of lam[i], signed so that its largest-magnitude
 * component is positive.  Returns BCS_ENUM on non-finite input. */
int bcs_eig_sym3(const double A[9], double lam[3], double V[9]);
/* The same, with Jacobi started from the orthonormal rows of V0 (e.g. the eigenvectors of a
 * nearby matrix): the same eigenpairs and conventions to round-off, fewer rotations when V0
 * nearly diagonalises A. */
int bcs_eig_sym3_from(const double A[9], const double V0[9], double lam[3], double V[9]);

#endif
