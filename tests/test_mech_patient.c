/* t = 0+ equilibrium on the coarse reference-patient mesh from the mesher (integration of
 * mesher + kernels + mechanics).  Checks: Newton converges with the MODEL.md section 6 fields,
 * the breast volume ratio matches the free contraction of healthy tissue under its own active
 * pre-stress (lambda^3 from the 1-D balance, Brent), and the soft cavity contracts with it. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_roots.h>

#include "bcs_mesher.h"
#include "bcs_patient.h"
#include "test_mech_util.h"

/* S/I of healthy tissue (phi = 1, kappa = 1/3, lp = 1, rho_phys, c = 0) at C = lam^2 I */
static double free_S(double lam, void *vp) {
  const bcs_params *p = vp;
  double J = lam * lam * lam, Ef = lam * lam - 1;
  double T = p->rho_phys * p->t_rho, f = 1.0 / (p->K_t * p->K_t + 1.0);
  return 2 * p->k0 * (1 - 1 / (lam * lam)) + p->k1 * (J - 1) * J / (lam * lam) +
         (2.0 / 3.0) * p->kf * Ef * exp(p->k2 * Ef * Ef) + 2 * T * f / (3 * lam * lam);
}

static void test_reference_patient_t0(void **st) {
  (void)st;
  bcs_err err;
  bcs_err_clear(&err);
  setenv("BCS_CACHE_DIR", "off", 1);
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "coarse");
  bcs_mesh m;
  TM_CHECK(bcs_mesher_mesh(&p, 0, NULL, &m, NULL, &err));
  bcs_params par[3];
  tm_params3(par);
  bcs_mech *M;
  TM_CHECK(bcs_mech_create(&M, &m, par, 0, &err));
  bcs_ipstate *q = malloc(sizeof *q * (size_t)(4 * m.nelem));
  for (int64_t k = 0; k < m.nelem; k++)
    for (int g = 0; g < 4; g++) {
      if (m.region[k] == BCS_REGION_CAVITY) bcs_ipstate_cavity(&par[1], &q[4 * k + g]);
      else bcs_ipstate_healthy(&q[4 * k + g]);
    }
  unsigned char *cav;
  TM_CHECK(bcs_mesh_node_in_region(&m, BCS_REGION_CAVITY, &cav, &err));
  double *rho = tm_const(m.nnodes, 0), *c = tm_const(m.nnodes, 0), *u = tm_const(3 * m.nnodes, 0);
  for (int64_t a = 0; a < m.nnodes; a++) {
    rho[a] = cav[a] ? 0 : par[0].rho_phys;
    c[a] = cav[a] ? par[0].c_max : 0;
  }
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.reuse_factor = 1;
  bcs_newton_stats s;
  TM_CHECK(bcs_mech_solve(M, q, rho, c, u, &o, &s, &err));
  double Vc = bcs_mech_volume(M, u, BCS_REGION_CAVITY) / bcs_mech_ref_volume(M, BCS_REGION_CAVITY);
  double Vb = (bcs_mech_volume(M, u, BCS_REGION_BREAST) + bcs_mech_volume(M, u, BCS_REGION_CAVITY)) /
              (bcs_mech_ref_volume(M, BCS_REGION_BREAST) + bcs_mech_ref_volume(M, BCS_REGION_CAVITY));
  gsl_set_error_handler_off();
  gsl_function fn = {free_S, &par[0]};
  gsl_root_fsolver *rs = gsl_root_fsolver_alloc(gsl_root_fsolver_brent);
  gsl_root_fsolver_set(rs, &fn, 0.9, 1.0);
  double lam = 1;
  for (int it = 0; it < 200; it++) {
    gsl_root_fsolver_iterate(rs);
    lam = gsl_root_fsolver_root(rs);
    if (gsl_root_test_interval(gsl_root_fsolver_x_lower(rs), gsl_root_fsolver_x_upper(rs), 1e-14, 0) ==
        GSL_SUCCESS)
      break;
  }
  gsl_root_fsolver_free(rs);
  printf("reference patient, coarse: %lld DOFs, %d Newton iterations (%d factorisations); breast "
         "V/V0 = %.5f (free healthy tissue lambda^3 = %.5f), cavity V/V0 = %.5f\n",
         (long long)s.ndof, s.iterations, s.factorizations, Vb, lam * lam * lam, Vc);
  assert_true(s.converged);
  /* The breast is clamped only through the slab, so it contracts almost freely: within 0.5 %
   * of lambda^3 (measured 0.9739 vs 0.9745 on this mesh).  The cavity (no cells, 100x softer)
   * is pulled along: it must shrink, but by less than 10 %. */
  assert_true(fabs(Vb - lam * lam * lam) < 5e-3);
  assert_true(Vc < 1.0 && Vc > 0.9);
  free(cav);
  free(rho);
  free(c);
  free(u);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_reference_patient_t0)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
