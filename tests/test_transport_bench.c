/* Timing of bcs_transport_step on a cube (not a test):
 *   test_transport_bench N order [tet10_p2 [reuse_factor [set]]]   (set: default cbm2023-code) */
#include "bcs_paramset.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "bcs_transport.h"
#include "bcs_fs.h"
#include "test_params_util.h"
int main(int argc, char **argv) {
  if (argc < 3) { fprintf(stderr, "usage: test_transport_bench N order [tet10_p2 [reuse_factor [set]]]\n"); return 2; }
  int N = atoi(argv[1]), order = atoi(argv[2]);
  bcs_err e; bcs_mesh m; memset(&m, 0, sizeof m);
  double lo[3] = {0,0,0}, hi[3] = {8,8,8}; int n[3] = {N,N,N};
  bcs_mesh_box(&m, lo, hi, n, order, &e);
  bcs_params p; test_params_cbm2023(&p);
  if (argc > 5 && bcs_params_named(argv[5], &p, &e)) { printf("%s\n", e.msg); return 1; }
  double t0 = bcs_wtime();
  bcs_transport *T; if (bcs_transport_create(&T, &m, &p, &e)) { printf("%s\n", e.msg); return 1; }
  if (argc > 3) { bcs_transport_opts o; bcs_transport_opts_default(&o); o.tet10_p2 = atoi(argv[3]); if (argc > 4) o.reuse_factor = atoi(argv[4]); bcs_transport_set_opts(T, &o); }
  double t1 = bcs_wtime();
  int64_t nn = m.nnodes;
  double *r0 = malloc(8*nn), *c0 = malloc(8*nn), *r = malloc(8*nn), *c = malloc(8*nn);
  for (int64_t a = 0; a < nn; a++) { double x = m.x[3*a]-4, y = m.x[3*a+1]-4, z = m.x[3*a+2]-4;
    int in = x*x+y*y+z*z < 9; r0[a] = in ? 0 : p.rho_phys; c0[a] = in ? p.c_max : 0; r[a]=r0[a]; c[a]=c0[a]; }
  bcs_transport_stats st;
  for (int s = 0; s < 5; s++) {
    double t2 = bcs_wtime();
    if (bcs_transport_step(T, 24, r0, c0, NULL, NULL, NULL, r, c, &st, &e)) { printf("%s\n", e.msg); return 1; }
    printf("step %d: %.3f s (asm %.3f fac %.3f sol %.3f) it %d facs %d min %g %g\n", s, bcs_wtime()-t2, st.t_assemble, st.t_factor, st.t_solve, st.iterations, st.factorizations, st.min_rho, st.min_c);
    memcpy(r0, r, 8*nn); memcpy(c0, c, 8*nn);
  }
  printf("nodes %lld create %.3f s\n", (long long)nn, t1-t0);
  return 0;
}
