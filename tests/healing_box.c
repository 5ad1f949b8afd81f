/* healing_box.c - experiment/benchmark helper (not a test): run the coupled simulation on a
 * box with a spherical cavity.
 *   healing_box DIR [until_h] [nx ny nz] [order] [max_dt] [fidelity] [verbose]
 *   healing_box --run DIR [until_h] [max_dt] [verbose] [resume]   (existing run folder)
 */
#include "test_healing_util.h"

int main(int argc, char **argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: healing_box DIR [until_h] [nx ny nz] [order] [max_dt] [fidelity] [verbose]\n");
    return 2;
  }
  if (!strcmp(argv[1], "--run") && argc > 2) { /* solve an existing run folder */
    bcs_solve_opts o;
    bcs_solve_opts_default(&o);
    o.until_h = argc > 3 ? atof(argv[3]) : 0;
    o.max_dt_h = argc > 4 ? atof(argv[4]) : 0;
    o.verbose = argc > 5 ? atoi(argv[5]) : 1;
    o.resume = argc > 6 ? atoi(argv[6]) : 0;
    o.progress = 0;
    bcs_err e;
    bcs_err_clear(&e);
    double t0 = bcs_wtime();
    int rc = bcs_solver_run(argv[2], &o, &e);
    fprintf(stderr, "rc %d (%s) %.2f s\n", rc, e.msg, bcs_wtime() - t0);
    return rc ? 1 : 0;
  }
  box_case b;
  box_case_default(&b);
  if (argc > 5) {
    b.n[0] = atoi(argv[3]);
    b.n[1] = atoi(argv[4]);
    b.n[2] = atoi(argv[5]);
  }
  if (argc > 6) b.order = atoi(argv[6]);
  if (box_run_folder(argv[1], &b) < 0) return 1;
  bcs_solve_opts o;
  bcs_solve_opts_default(&o);
  o.until_h = argc > 2 ? atof(argv[2]) : 400;
  if (argc > 7) o.max_dt_h = atof(argv[7]);
  if (argc > 8) o.fidelity = argv[8];
  o.verbose = argc > 9 ? atoi(argv[9]) : 1;
  o.progress = 0;
  bcs_err e;
  bcs_err_clear(&e);
  double t0 = bcs_wtime();
  int rc = bcs_solver_run(argv[1], &o, &e);
  fprintf(stderr, "rc %d (%s) %.2f s\n", rc, e.msg, bcs_wtime() - t0);
  return rc ? 1 : 0;
}
