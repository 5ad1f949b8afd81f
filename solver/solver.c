/* solver.c - the solver stage entry point: read the run folder, run the healing simulation. */
#include "bcs_solver.h"

#include <stdio.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_healing.h"
#include "bcs_mesh.h"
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
  bcs_mesh m;
  memset(&m, 0, sizeof m);
  int rc = bcs_mesh_read_h5(&m, path, e);
  if (rc) return bcs_err_context(e, "solver");
  rc = bcs_healing_run(dir, &m, &p, o, e);
  bcs_mesh_free(&m);
  return rc;
}
