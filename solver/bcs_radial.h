/* bcs_radial.h - the radial reduced model: a spherical cavity in healing tissue, transport of
 * rho and c (MODEL.md section 4) with the local collagen ODE, WITHOUT mechanics.
 *
 * What it is: the 3-D model's biology restricted to radial symmetry with C = I (Je = 1, so
 * H = H(1) everywhere) and the reference configuration fixed.  It therefore models nothing
 * of the mechanics: no cavity contraction (V/V0), no active stress, no plastic remodelling,
 * no surface deformation.  It is used for the cavity-centre biology (rho, c, phi at the
 * centre over time), where the 3-D model's mechanics enters only through H(Je) and the
 * deformation of the reference volume, and was checked against the 3-D model for that
 * (README "Radial reduced model").
 *
 * Discretisation (from the study program bench/infiltration_1d.c, scheme "lumped"):
 *   0 <= r <= R_cav cavity, R_cav < r <= R_out tissue; P1 elements in r with the r^2 weight
 *   (weak form int N rho_dot r^2 + int D_rho(phi, c) N' rho' r^2 = int N s_rho r^2, the same for
 *   c with D_c), each of [0, R_cav] and [R_cav, R_out] split into equal elements of size about
 *   h so that R_cav is a node; lumped mass int N_i r^2 (exact), nodal sources; phi at 2 Gauss
 *   points per element driven by the interpolated rho, c; diffusion integrated by the same
 *   2-point rule.  Symmetry (natural) at r = 0, Dirichlet rho = rho_phys, c = 0 at R_out.
 *   Backward Euler with fixed steps dt; each step: Newton on the coupled (rho, c) system at the
 *   current phi (exact Jacobian including dD_rho/dc; banded LAPACKE_dgbsv; scaled unknowns
 *   rho/rho_phys, c/c_max), each iteration followed by the local phi update (bcs_phi_step),
 *   until the (rho, c) correction and the phi change are both below tol.  A step that does
 *   not converge in max_newton iterations is discarded and done as two half steps
 *   (recursively, at most 12 halvings): no unconverged step is ever accepted.
 * Kernels shared with the 3-D solver (bcs_kernels.h): bcs_D_rho, bcs_sources, bcs_H,
 * bcs_phi_step.  Initial state: MODEL.md section 6 (cavity nodes, including the node at
 * R_cav, rho_wound and c_max; cavity Gauss points phi_wound; tissue rho_phys, 0, 1).
 * Units mm, h, cells/mm^3, g/mm^3. */
#ifndef BCS_RADIAL_H
#define BCS_RADIAL_H

#include "bcs_error.h"
#include "bcs_kernels.h"

typedef struct bcs_radial_opts {
  double R_cav;        /* cavity radius, mm (> 0) */
  double R_out;        /* outer (Dirichlet) radius, mm; 0: R_cav + BCS_RADIAL_MARGIN_MM */
  double h;            /* element size, mm; 0: BCS_RADIAL_H_MM */
  double dt;           /* time step, h; 0: BCS_RADIAL_DT_H */
  double until_h;      /* end time, h (> 0) */
  double save_every_h; /* centre values saved every this many hours (and at until_h); 0: 12 */
  double tol;          /* iteration tolerance (scaled units), [1e-14, 1e-3]; 0: 1e-10 */
  int max_newton;      /* 0: 40 */
  /* verification hooks: sources off (s_rho = s_c = 0, phi frozen) and a custom initial c */
  int no_sources;
  double (*c_init)(double r, void *ctx); /* NULL: MODEL.md section 6 */
  void *c_init_ctx;
} bcs_radial_opts;

#define BCS_RADIAL_MARGIN_MM 30.0
#define BCS_RADIAL_H_MM 0.25
#define BCS_RADIAL_DT_H 0.5

/* Result: centre values at the saved times, run statistics, and the final profiles. */
typedef struct bcs_radial_out {
  int n;                     /* saved times (the first is t = 0) */
  double *t, *rho0, *c0, *phi0; /* centre: rho, c at r = 0; phi at the innermost Gauss point */
  double min_rho, min_c, min_phi; /* over all nodes / points and all accepted steps */
  double max_rho;
  int steps, cuts, newton_its; /* accepted (sub)steps, halvings, Newton iterations */
  int nn;                    /* final profiles: node radii, rho, c; phi averaged to nodes */
  double *r, *rho, *c, *phi;
  double R_cav, R_out, h_cav, h_tis, dt, r_phi0; /* as used */
  double cpu_s;
} bcs_radial_out;

/* Defaults filled in; returns BCS_EINPUT naming the field when an option is out of range. */
int bcs_radial_opts_check(bcs_radial_opts *o, bcs_err *e);

/* Run the radial model with parameters p.  out is filled (free with bcs_radial_out_free,
 * also after a failure: then it holds the values up to the last accepted step).
 * Returns BCS_OK, BCS_EINPUT (options), BCS_ENOMEM, or BCS_ENUM (a step that did not converge
 * even after 12 halvings, or a non-finite state), with the time in the message. */
int bcs_radial_run(const bcs_params *p, const bcs_radial_opts *o, bcs_radial_out *out,
                   bcs_err *e);
void bcs_radial_out_free(bcs_radial_out *out);

/* Equal-volume sphere radius of a cavity volume (mm^3). */
double bcs_radial_sphere_radius(double volume_mm3);

/* The radial fidelity level on a run folder made by `bcsplan plan --fidelity radial`: reads
 * DIR/patient.json and the run's parameter set (as the 3-D solver does), runs the model to
 * until_h (> 0 overrides patient.json) and writes DIR/curves.csv (the 3-D columns; the
 * mechanical ones empty), DIR/solve.json, DIR/metrics.csv, DIR/profile.csv (r, rho, c, phi at
 * the last time) and DIR/report.json, each through a
 * temporary name and rename.  The report says the level models no mechanics, contraction or
 * surface deformation; those quantities are written as not computed (empty / null). */
int bcs_radial_run_folder(const char *dir, double until_h, int verbose, bcs_err *e);

#endif
