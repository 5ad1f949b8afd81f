/* bcs_healing.h - internal: the coupled time loop (healing.c, with healing_step.c and
 * healing_io.c), called by bcs_solver_run. */
#ifndef BCS_HEALING_H
#define BCS_HEALING_H

#include "bcs_error.h"
#include "bcs_kernels.h"
#include "bcs_mesh.h"
#include "bcs_patient.h"
#include "bcs_solver.h"

/* Causes of a step cut (counted in solve.json "cuts_by_reason"). */
enum bcs_cut_reason {
  BCS_CUT_MECH = 0,   /* mechanics Newton did not converge */
  BCS_CUT_INVERTED,   /* an element inverted (det F <= 0) */
  BCS_CUT_TRANSPORT,  /* transport Newton did not converge */
  BCS_CUT_LOCAL,      /* local microstructure update did not converge */
  BCS_CUT_STAGGER,    /* staggered coupling did not converge */
  BCS_CUT_NAN,        /* non-finite value */
  BCS_CUT_NEGATIVE,   /* rho, c or phi negative */
  BCS_CUT_BOUND,      /* change per step above its bound */
  BCS_CUT_ERROR,      /* estimated time-integration error above tolerance */
  BCS_CUT_NREASONS
};
const char *bcs_cut_reason_name(int r);

/* Tolerance presets of a fidelity ("coarse", "standard", "fine", optional "-p2"). */
typedef struct bcs_healing_tols {
  double dt0_h;        /* first step */
  double dt_min_h;     /* give up below this */
  double dt_max_h;     /* automatic cap (the user cap may be lower) */
  double err_tol;      /* time-step error per step, scaled fields */
  double bound[5];     /* max change per step: rho/rho_phys, c/c_max, phi, lp, kappa */
  double stagger_tol;  /* scaled change between stagger iterations */
  int stagger_max;
  double mech_atol;    /* mechanics Newton: absolute residual (N) */
  double mech_utol;    /* and last update (mm) */
} bcs_healing_tols;
int bcs_healing_tols_for(const char *fidelity, bcs_healing_tols *t, bcs_err *e);

/* Run (or resume) the simulation in dir on mesh m for patient p.  Writes every output
 * documented in bcs_solver.h. */
int bcs_healing_run(const char *dir, const bcs_mesh *m, const bcs_patient *p,
                    const bcs_solve_opts *o, bcs_err *e);

#endif
