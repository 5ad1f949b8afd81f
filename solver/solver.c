/* solver.c - the solver stage entry point: read the run folder (patient.json, params.json,
 * mesh.h5), run the healing simulation. */
#include "bcs_solver.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_healing.h"
#include "bcs_mesh.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"

void bcs_solve_opts_default(bcs_solve_opts *o) {
  memset(o, 0, sizeof *o);
  o->until_h = 0;      /* from patient.json */
  o->max_dt_h = 0;     /* from patient.json, else automatic */
  o->fidelity = NULL;  /* from patient.json */
  o->save_every_h = 168.0;
  o->checkpoint_every = 25;
  o->checkpoint_minutes = 5.0;
  o->tol_scale = 1.0;
  o->time_order = 0;
  o->fbar = -1;        /* default: on for tet4 */
}

int bcs_solver_run(const char *dir, const bcs_solve_opts *o, bcs_err *e) {
  bcs_solve_opts def;
  if (!o) {
    bcs_solve_opts_default(&def);
    o = &def;
  }
  char path[4200];
  bcs_patient p;
  snprintf(path, sizeof path, "%s/patient.json", dir);
  if (!bcs_exists(path))
    return bcs_fail(e, BCS_ESTATE, "'%s' is missing: run `bcsplan plan --out %s` (or `bcsplan "
                    "mesh`) first", path, dir);
  BCS_TRY(bcs_patient_read_json(&p, path, e));
  snprintf(path, sizeof path, "%s/mesh.h5", dir);
  if (!bcs_exists(path))
    return bcs_fail(e, BCS_ESTATE, "'%s' is missing: run `bcsplan mesh %s` first", path, dir);
  /* The run's parameter set, unless the caller passes its own (test hook). */
  bcs_solve_opts oo = *o;
  bcs_params par;
  bcs_paramset *ps = NULL;
  if (!o->params) {
    ps = malloc(sizeof *ps);
    if (!ps) return bcs_fail(e, BCS_ENOMEM, "solver: out of memory");
    int rc = bcs_paramset_for_run(dir, p.params_hash, o->verbose, ps, NULL, e);
    if (!rc) rc = bcs_paramset_to_params(ps, p.fibro_frac, &par, e);
    if (rc) {
      free(ps);
      return bcs_err_context(e, "solver");
    }
    /* the patient's resolved moduli (the inputs stage applied the same rule) */
    if (p.k0_MPa > 0 && p.k1_MPa > 0) {
      par.k0 = p.k0_MPa;
      par.k1 = p.k1_MPa;
    }
    oo.params = &par;
    oo.params_hash = ps->hash;
    oo.params_name = ps->name;
  }
  bcs_mesh m;
  memset(&m, 0, sizeof m);
  int rc = bcs_mesh_read_h5(&m, path, e);
  if (rc) {
    free(ps);
    return bcs_err_context(e, "solver");
  }
  rc = bcs_healing_run(dir, &m, &p, &oo, e);
  bcs_mesh_free(&m);
  free(ps);
  return rc;
}
