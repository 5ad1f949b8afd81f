/* parfor.c - the static-split thread loop (bcs_parfor.h). */
#include "bcs_parfor.h"

#include <pthread.h>
#include <stddef.h>

typedef struct {
  bcs_range_fn fn;
  void *ctx;
  int64_t lo, hi;
  int tid;
} par_job;

static void *par_main(void *a) {
  par_job *j = a;
  j->fn(j->ctx, j->lo, j->hi, j->tid);
  return NULL;
}

/* Static split of [0, n) into nthreads contiguous chunks (deterministic). */
void bcs_parfor(int nthreads, int64_t n, bcs_range_fn fn, void *ctx) {
  if (nthreads < 2 || n < 256) {
    fn(ctx, 0, n, 0);
    return;
  }
  if (nthreads > BCS_PARFOR_MAX_THREADS) nthreads = BCS_PARFOR_MAX_THREADS;
  pthread_t th[BCS_PARFOR_MAX_THREADS];
  par_job job[BCS_PARFOR_MAX_THREADS];
  int started[BCS_PARFOR_MAX_THREADS] = {0};
  for (int i = 0; i < nthreads; i++) {
    job[i].fn = fn;
    job[i].ctx = ctx;
    job[i].lo = n * i / nthreads;
    job[i].hi = n * (i + 1) / nthreads;
    job[i].tid = i;
  }
  for (int i = 1; i < nthreads; i++)
    started[i] = pthread_create(&th[i], NULL, par_main, &job[i]) == 0;
  par_main(&job[0]);
  for (int i = 1; i < nthreads; i++) {
    if (started[i]) pthread_join(th[i], NULL);
    else par_main(&job[i]); /* could not start a thread: do its share here */
  }
}
