/* radial_convergence.c - study program (not a test): the radial reduced model's centre rho and
 * phi at 1 / 4 / 16 weeks under refinement of h (at dt 0.25 h), of dt (at h 0.125 mm) and of
 * the outer radius (R_cav + 10 / 30 / 60 mm), on the reference cavity (R 30.21096 mm).
 * Usage: radial_convergence [SET [NAME=VALUE ...]]   (default harbin2023; overrides as --set)
 * README "Radial reduced model" quotes its output. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "bcs_paramset.h"
#include "bcs_radial.h"

static double at(const bcs_radial_out *o, const double *v, double t) {
  for (int i = 0; i < o->n; i++)
    if (fabs(o->t[i] - t) < 1e-9) return v[i];
  return NAN;
}

int main(int argc, char **argv) {
  static bcs_paramset ps;
  static bcs_param_override ov[32];
  bcs_params p;
  bcs_err e;
  bcs_err_clear(&e);
  int nov = 0;
  for (int i = 2; i < argc && nov < 32; i++)
    if (bcs_param_override_parse(argv[i], "command line", &ov[nov++], &e)) {
      fprintf(stderr, "radial_convergence: %s\n", e.msg);
      return 2;
    }
  if (bcs_paramset_resolve(argc > 1 ? argv[1] : "harbin2023", ov, nov, &ps, &e) ||
      bcs_paramset_to_params(&ps, 0.30, &p, &e)) {
    fprintf(stderr, "radial_convergence: %s\n", e.msg);
    return 1;
  }
  const double hs[] = {1.0, 0.5, 0.25, 0.125, 0.0625}, dts[] = {2, 1, 0.5, 0.25, 0.125};
  const double margin[] = {10, 30, 60};
  printf("# radial reduced model, set %s (%d overrides), reference cavity R 30.21096 mm, 16 weeks\n",
         ps.name, nov);
  printf("# %-4s %7s %6s %7s | %12s %12s %12s | %9s %9s %9s | %9s %9s %9s | %6s %4s\n", "case",
         "h_mm", "dt_h", "Rout", "rho_168h", "rho_672h", "rho_2688h", "phi_168h", "phi_672h",
         "phi_2688h", "min_rho", "min_c", "min_phi", "cpu_s", "cuts");
  int rc = 0;
  for (int mode = 0; mode < 3; mode++) {
    int n = mode == 2 ? 3 : 5;
    for (int i = 0; i < n; i++) {
      bcs_radial_opts o = {0};
      o.R_cav = 30.21096;
      o.until_h = 2688;
      if (mode == 0) o.h = hs[i], o.dt = 0.25;
      else if (mode == 1) o.h = 0.125, o.dt = dts[i];
      else o.h = 0.25, o.dt = 0.5, o.R_out = o.R_cav + margin[i];
      bcs_radial_out r;
      if (bcs_radial_run(&p, &o, &r, &e)) {
        printf("# FAILED: %s\n", e.msg);
        rc = 1;
      } else {
        printf("  %-4s %7.4g %6.4g %7.2f | %12.6e %12.6e %12.6e | %9.6f %9.6f %9.6f | %9.3g %9.3g "
               "%9.3g | %6.2f %4d\n", mode == 0 ? "h" : mode == 1 ? "dt" : "Rout", o.h, o.dt,
               r.R_out, at(&r, r.rho0, 168), at(&r, r.rho0, 672), at(&r, r.rho0, 2688),
               at(&r, r.phi0, 168), at(&r, r.phi0, 672), at(&r, r.phi0, 2688), r.min_rho,
               r.min_c, r.min_phi, r.cpu_s, r.cuts);
        fflush(stdout);
      }
      bcs_radial_out_free(&r);
    }
  }
  return rc;
}
