/* lhs.c - Latin hypercube samples in [0, 1)^d, optionally maximin (best of several). */
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"

double bcs_lhs_min_distance(const double *u, int n, int d) {
  double best = INFINITY;
  for (int a = 0; a < n; a++)
    for (int b = a + 1; b < n; b++) {
      double s = 0;
      for (int j = 0; j < d; j++) {
        double x = u[a * d + j] - u[b * d + j];
        s += x * x;
      }
      if (s < best) best = s;
    }
  return isfinite(best) ? sqrt(best) : best;
}

/* One hypercube: column j is a random permutation of the strata, each point uniform in its
 * stratum. */
static void one_design(gsl_rng *r, int n, int d, int *perm, double *u) {
  for (int j = 0; j < d; j++) {
    for (int k = 0; k < n; k++) perm[k] = k;
    gsl_ran_shuffle(r, perm, (size_t)n, sizeof *perm);
    for (int i = 0; i < n; i++) {
      double x = (perm[i] + gsl_rng_uniform(r)) / n;
      if (x >= 1.0) x = nextafter(1.0, 0.0);
      u[i * d + j] = x;
    }
  }
}

int bcs_lhs(int n, int d, unsigned long seed, int candidates, double *u, double *min_dist,
            bcs_err *e) {
  if (n < 1 || d < 1)
    return bcs_fail(e, BCS_EINPUT, "Latin hypercube: %d samples in %d dimensions (need >= 1 each)", n, d);
  if (candidates < 1) candidates = 1;
  gsl_rng *r = gsl_rng_alloc(gsl_rng_mt19937);
  int *perm = malloc((size_t)n * sizeof *perm);
  double *trial = candidates > 1 ? malloc((size_t)n * d * sizeof *trial) : NULL;
  if (!r || !perm || (candidates > 1 && !trial)) {
    if (r) gsl_rng_free(r);
    free(perm), free(trial);
    return bcs_fail(e, BCS_ENOMEM, "Latin hypercube of %d x %d: out of memory", n, d);
  }
  gsl_rng_set(r, seed);
  one_design(r, n, d, perm, u);
  double best = candidates > 1 || min_dist ? bcs_lhs_min_distance(u, n, d) : 0;
  for (int c = 1; c < candidates; c++) {
    one_design(r, n, d, perm, trial);
    double m = bcs_lhs_min_distance(trial, n, d);
    if (m > best) {
      best = m;
      memcpy(u, trial, (size_t)n * d * sizeof *u);
    }
  }
  if (min_dist) *min_dist = best;
  gsl_rng_free(r);
  free(perm);
  free(trial);
  return BCS_OK;
}
