/* healing_box.c - experiment/benchmark helper (not a test): run the coupled simulation on a
 * box with a spherical cavity.
 *   healing_box DIR [until_h] [nx ny nz] [order] [max_dt] [fidelity] [verbose]
 *   healing_box --run DIR [until_h] [max_dt] [verbose] [resume]   (existing run folder)
 */
#include "test_healing_util.h"

/* Radial profiles of rho, c (nodal) and phi, Jp (cells) around the patient centre at every
 * saved time: mean over shells of 4 mm of the reference distance. */
static int probe(const char *dir) {
  char h5[4200], pj[4200];
  snprintf(h5, sizeof h5, "%s/fields.h5", dir);
  snprintf(pj, sizeof pj, "%s/patient.json", dir);
  bcs_patient p;
  bcs_err e;
  if (bcs_patient_read_json(&p, pj, &e)) return fprintf(stderr, "%s\n", e.msg), 1;
  double *x = NULL, *t = NULL, *cells = NULL;
  int64_t N = read_h5_doubles(h5, "/mesh/nodes", &x) / 3;
  int64_t K = read_h5_doubles(h5, "/times", &t);
  if (N <= 0 || K <= 0) return fprintf(stderr, "cannot read %s\n", h5), 1;
  double *r = malloc(sizeof(double) * N);
  for (int64_t a = 0; a < N; a++) {
    double d = 0;
    for (int i = 0; i < 3; i++) d += pow(x[3 * a + i] - p.centre_mm[i], 2);
    r[a] = sqrt(d);
  }
  double R = p.semi_axes_mm[0];
  printf("cavity radius %.2f mm; shells of 4 mm around the centre (rho/rho_phys, c/c_max)\n", R);
  for (int64_t k = 0; k < K; k++) {
    char nm[64];
    double *rho = NULL, *c = NULL;
    snprintf(nm, sizeof nm, "/step_%06d/rho", (int)k);
    read_h5_doubles(h5, nm, &rho);
    snprintf(nm, sizeof nm, "/step_%06d/c", (int)k);
    read_h5_doubles(h5, nm, &c);
    printf("t = %6.0f h:", t[k]);
    for (double s = 0; s < R + 16; s += 4) {
      double sr = 0, sc = 0;
      int n = 0;
      for (int64_t a = 0; a < N; a++)
        if (r[a] >= s && r[a] < s + 4) {
          sr += rho[a];
          sc += c[a];
          n++;
        }
      if (n) printf(" [%2.0f,%2.0f) %.3f/%.3f", s, s + 4, sr / n / 55051.26, sc / n / 1e-4);
    }
    printf("\n");
    free(rho);
    free(c);
  }
  (void)cells;
  free(x);
  free(t);
  free(r);
  return 0;
}

int main(int argc, char **argv) {
  if (argc > 2 && !strcmp(argv[1], "--probe")) return probe(argv[2]);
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
