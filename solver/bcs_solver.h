/* bcs_solver.h - public interface of the solver stage (issues 3 and 4).
 *
 * bcs_solver_run reads DIR/patient.json and DIR/mesh.h5, simulates healing and writes
 *   DIR/fields.h5 + DIR/fields.xdmf  (saved times: u, rho, c nodal; phi, kappa, Jp, Je, a0
 *                                     per element (averaged over its integration points))
 *   DIR/curves.csv                    (one row per accepted step)
 *   DIR/solve.json                    (status complete|partial, steps, iterations, wall time)
 *   DIR/checkpoint.h5                 (for --resume)
 * fields.h5 layout:
 *   /times float64[K]; /step_000000 ... each with u[N,3] rho[N] c[N] phi[E] kappa[E] Jp[E]
 *   Je[E] a0[E,3] and attribute time_h; /intact/u[N,3]: the equilibrated intact breast (same
 *   mesh, cavity elements given healthy tissue) for surface metrics (MODEL.md section 7);
 *   /mesh/nodes, /mesh/cells, /mesh/region: copy of the mesh (fields.xdmf refers to it, so
 *   fields.h5 + fields.xdmf open in ParaView on their own; u_intact is shown at every time).
 *   Saved times: 0 (after the t = 0+ equilibrium), every save_every_h, 384 h, and until_h.
 * curves.csv has one row at t = 0 (after the t = 0+ equilibrium) and one per accepted step;
 *   volume fractions are deformed / reference (undeformed mesh) volumes; "nan" where
 *   undefined (no cavity: cavity_volume_fraction, jp_cavity_mean).
 * solve.json also has: transport_iterations, wall_s_local_update / _transport / _mechanics,
 *   cavity_volume_fraction_168h / _384h / _672h, rho_centre_peak (+ _time_h), clamped_max
 *   (largest clamped negative undershoot of rho/rho_phys or c/c_max),
 *   local_update_skipped_fraction.
 * curves.csv columns (first row is the header):
 *   time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,c_centre,phi_centre,
 *   jp_cavity_mean,newton_iterations,stagger_iterations
 */
#ifndef BCS_SOLVER_H
#define BCS_SOLVER_H

#include "bcs_error.h"

struct bcs_params;

typedef struct bcs_solve_opts {
  double until_h;      /* stop time; 0 (default) = patient.json's until_h (itself 2688 h =
                          16 weeks by default) */
  double max_dt_h;     /* cap on the time step (0 = patient.json's max_dt_h, else automatic) */
  const char *fidelity;/* tolerances preset, NULL = from patient.json */
  int resume;          /* continue from DIR/checkpoint.h5 */
  int progress;        /* 1 = progress line on stderr (driver sets it when isatty) */
  int nthreads;        /* 0 = all cores */
  double save_every_h; /* field output interval (default 168 h) */
  /* ---- additions (healing engineer); bcs_solve_opts_default sets them ---- */
  int verbose;         /* 1 = one line per step (and per cut) on stderr */
  int checkpoint_every;      /* accepted steps between checkpoints (default 25) */
  double checkpoint_minutes; /* and at least every this many wall minutes (default 5) */
  double tol_scale;    /* multiplies every time-step tolerance (error and change bounds);
                          default 1 (for refinement studies; env BCS_TOL_SCALE multiplies
                          it, so the CLI can be used for them) */
  int time_order;      /* 1 = backward Euler (default), 2 = variable-step BDF2 for the
                          transport and the point ODEs (see solver/healing_step.c); 0 = the
                          default, which env BCS_TIME_ORDER=1/2 replaces.  solve.json records
                          "time_order"; a checkpoint resumes with its own order. */
  int fbar;            /* tet4 F-bar-patch mechanics (bcs_mech_set_fbar): -1 = default (on for
                          tet4; env BCS_FBAR=0/1 replaces the default), 0 = off, 1 = on;
                          ignored for tet10 (no locking).  solve.json records "fbar". */
  /* Parameters.  bcs_solver_run fills them from DIR/params.json (else the default set
   * harbin2023, k0/k1 from patient.json) when params is NULL; with params_name set the
   * per-region k0/k1 of DIR/stiffness.json replace params' k0/k1.  params_hash / params_name
   * identify the set (for solve.json and for refusing a checkpoint of another set). */
  const struct bcs_params *params; /* test hook: NULL = the run folder's set */
  unsigned long long params_hash;  /* 0 = unknown (test hook params) */
  const char *params_name;         /* NULL = test hook params (used as given) */
  /* Internal hooks for tests and benchmarks (not on the command line): */
  int stop_after_steps; /* > 0: after this many accepted steps write the checkpoint and
                           return BCS_ESTATE as if killed (also env BCS_STOP_AFTER_STEPS) */
} bcs_solve_opts;

void bcs_solve_opts_default(bcs_solve_opts *o);

/* Stop request (SIGINT/SIGTERM; issue 12).  bcs_solver_request_stop only stores sig, so a
 * signal handler may call it.  A running time loop then saves the checkpoint at its next
 * checkpoint boundary (at most CK_BOUNDARY accepted steps later, so that the resumed run
 * repeats the uninterrupted one bitwise), writes curves.csv, the fields reached and solve.json
 * with status "interrupted", and returns BCS_ESTOPPED naming the signal and the time;
 * `bcsplan solve --resume DIR` continues it.  bcs_solver_stop_signal() is the stored signal
 * (0: none).  Test hook: env BCS_CHECKPOINT_EVERY=N replaces opts.checkpoint_every. */
void bcs_solver_request_stop(int sig);
int bcs_solver_stop_signal(void);
int bcs_solver_run(const char *dir, const bcs_solve_opts *o, bcs_err *e);

/* ---- stiffness-map stage (solver/stiffness.c) ----
 * The stiffness rule is the run's parameter set's (DIR/params.json, else the default set;
 * bcs_paramset_stiffness in bcs_paramset.h).
 * Read DIR/patient.json and DIR/mesh.h5; write DIR/stiffness.h5 (per element E_MPa, k0_MPa,
 * k1_MPa, E_t0_MPa = initial collagen x E), DIR/stiffness.xdmf and DIR/stiffness.json
 * (per-region k0/k1 that the solver uses). */
int bcs_stiffness_run(const char *dir, bcs_err *e);
/* Per-region k0, k1 (index region-1) from DIR/stiffness.json; *found = 0 if it is absent. */
int bcs_stiffness_read(const char *dir, double k0[3], double k1[3], int *found, bcs_err *e);

#endif
