/* mech_bench - t = 0+ equilibrium of the reference patient (MODEL.md section 6 fields) at a
 * given mesh fidelity; prints one table row.  Not a test: bench/mech_bench.sh runs it once per
 * fidelity (one process each, so the peak memory column is per fidelity).
 *
 *   mech_bench [--header] [--threads N] [--full-newton] [--fbar] [--box] FIDELITY
 *
 * Columns: setup_s = bcs_mech_create (quadrature data, pattern, colouring); assem_s, factor_s
 * (numeric + the one symbolic analysis), solve_s = Newton statistics; total_s = wall time of
 * bcs_mech_solve; cpu_s = its CPU time (user + system, all threads): on a shared machine the
 * wall times depend on the load, compare cpu_s.
 *
 * FIDELITY: coarse | standard | fine [-p2].  The mesh comes from bcs_mesher_mesh (gmsh); with
 * --box, or if the mesher fails, a box mesh with about as many nodes as the mesher's
 * standard sizes would give is used instead (marked "box" in the table).
 * Fields: cavity elements get bcs_ipstate_cavity, others bcs_ipstate_healthy; nodes of cavity
 * elements get rho = 0, c = c_max, others rho = rho_phys, c = 0.  Dirichlet: clamp faces.
 * Parameters: the set named by the environment variable BCS_PARAMS (data/params), default
 * cbm2023-code (the set the recorded table used).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include "bcs_fs.h"
#include "bcs_kernels.h"
#include "bcs_mech.h"
#include "bcs_mesh.h"
#include "bcs_mesher.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"

static void header(void) {
  printf("%-12s %-4s %8s %9s %8s %8s %8s %8s %8s %6s %5s %8s %8s %9s %10s %10s %s\n", "fidelity",
         "mesh", "elements", "DOFs", "nnz/1e6", "setup_s", "assem_s", "factor_s", "solve_s",
         "newton", "facts", "total_s", "cpu_s", "peak_MB", "V_cav/V0", "V_brst/V0", "status");
}

int main(int argc, char **argv) {
  int nthreads = 0, full = 0, force_box = 0, fbar = 0;
  const char *fid = NULL;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--header")) header();
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) nthreads = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--full-newton")) full = 1;
    else if (!strcmp(argv[i], "--box")) force_box = 1;
    else if (!strcmp(argv[i], "--fbar")) fbar = 1;
    else fid = argv[i];
  }
  if (!fid) return 0;
  bcs_err e;
  bcs_err_clear(&e);
  bcs_patient p;
  bcs_patient_reference(&p);
  snprintf(p.fidelity, sizeof p.fidelity, "%s", fid);
  bcs_mesh m;
  const char *kind = "gmsh";
  int rc = force_box ? 1 : bcs_mesher_mesh(&p, 0, NULL, &m, NULL, &e);
  if (rc) {
    if (!force_box) fprintf(stderr, "mech_bench: mesher failed (%s); using a box mesh\n", e.msg);
    kind = "box";
    int order = strstr(fid, "-p2") ? 2 : 1;
    int nc = strncmp(fid, "coarse", 6) == 0 ? 20 : strncmp(fid, "fine", 4) == 0 ? 46 : 30;
    if (order == 2) nc /= 2; /* about the same node count as tet4 at twice the size */
    double lo[3] = {-90, -90, -20}, hi[3] = {90, 90, 60};
    int n[3] = {nc, nc, nc * 4 / 9 + 1};
    if (bcs_mesh_box(&m, lo, hi, n, order, &e)) {
      fprintf(stderr, "mech_bench: %s\n", e.msg);
      return 1;
    }
    /* a spherical "cavity" region at the reference centre */
    for (int64_t k = 0; k < m.nelem; k++) {
      double c[3] = {0, 0, 0};
      for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++) c[i] += m.x[3 * m.cells[k * m.npe + a] + i] / 4;
      double d2 = (c[0] + 17.5) * (c[0] + 17.5) + (c[1] - 22.5) * (c[1] - 22.5) +
                  (c[2] - 35.5) * (c[2] - 35.5);
      m.region[k] = d2 < 30.2 * 30.2 ? BCS_REGION_CAVITY : c[2] < 0 ? BCS_REGION_CHEST
                                                                    : BCS_REGION_BREAST;
    }
  }
  double t0 = bcs_wtime();
  bcs_params par[3];
  const char *pset = getenv("BCS_PARAMS");
  for (int r = 0; r < 3; r++)
    if (bcs_params_named(pset && *pset ? pset : "cbm2023-code", &par[r], &e)) {
      fprintf(stderr, "mech_bench: %s\n", e.msg);
      return 1;
    }
  bcs_mech *M;
  if (bcs_mech_create(&M, &m, par, nthreads, &e)) {
    fprintf(stderr, "mech_bench: %s\n", e.msg);
    return 1;
  }
  if (fbar && bcs_mech_set_fbar(M, 1, &e)) {
    fprintf(stderr, "mech_bench: %s\n", e.msg);
    return 1;
  }
  double t_setup = bcs_wtime() - t0;
  int nqp = bcs_mech_nqp(M);
  bcs_ipstate *q = malloc(sizeof *q * (size_t)(m.nelem * nqp));
  for (int64_t k = 0; k < m.nelem; k++)
    for (int g = 0; g < nqp; g++) {
      if (m.region[k] == BCS_REGION_CAVITY) bcs_ipstate_cavity(&par[1], &q[k * nqp + g]);
      else bcs_ipstate_healthy(&q[k * nqp + g]);
    }
  unsigned char *cav = NULL;
  bcs_mesh_node_in_region(&m, BCS_REGION_CAVITY, &cav, &e);
  double *rho = malloc(sizeof(double) * (size_t)m.nnodes), *c = malloc(sizeof(double) * (size_t)m.nnodes);
  for (int64_t a = 0; a < m.nnodes; a++) {
    rho[a] = cav[a] ? 0.0 : par[0].rho_phys;
    c[a] = cav[a] ? par[0].c_max : 0.0;
  }
  double *u = calloc((size_t)(3 * m.nnodes), sizeof(double));
  bcs_newton_opts o;
  bcs_newton_opts_default(&o);
  o.reuse_factor = !full;
  o.verbose = getenv("BCS_BENCH_VERBOSE") != NULL;
  bcs_newton_stats st;
  struct rusage r0, r1;
  getrusage(RUSAGE_SELF, &r0);
  double t1 = bcs_wtime();
  rc = bcs_mech_solve(M, q, rho, c, u, &o, &st, &e);
  double t_solve_all = bcs_wtime() - t1;
  getrusage(RUSAGE_SELF, &r1);
  double cpu = (r1.ru_utime.tv_sec - r0.ru_utime.tv_sec) + 1e-6 * (r1.ru_utime.tv_usec - r0.ru_utime.tv_usec) +
               (r1.ru_stime.tv_sec - r0.ru_stime.tv_sec) + 1e-6 * (r1.ru_stime.tv_usec - r0.ru_stime.tv_usec);
  double Vc0 = bcs_mech_ref_volume(M, BCS_REGION_CAVITY), Vc = bcs_mech_volume(M, u, BCS_REGION_CAVITY);
  double Vb0 = bcs_mech_ref_volume(M, BCS_REGION_BREAST) + Vc0;
  double Vb = bcs_mech_volume(M, u, BCS_REGION_BREAST) + Vc;
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  printf("%-12s %-4s %8lld %9lld %8.2f %8.2f %8.2f %8.2f %8.2f %6d %5d %8.2f %8.2f %9.0f %10.5f %10.5f %s\n",
         fid, kind, (long long)m.nelem, (long long)st.ndof, st.nnz / 1e6, t_setup, st.t_assemble,
         st.t_factor, st.t_solve, st.iterations, st.factorizations, t_solve_all, cpu,
         ru.ru_maxrss / 1024.0, Vc0 > 0 ? Vc / Vc0 : 0.0, Vb / Vb0,
         rc ? "FAILED" : (st.lu_fallback ? "ok(LU)" : "ok"));
  if (rc) fprintf(stderr, "mech_bench: %s\n", e.msg);
  free(u);
  free(rho);
  free(c);
  free(cav);
  free(q);
  bcs_mech_destroy(M);
  bcs_mesh_free(&m);
  return rc ? 1 : 0;
}
