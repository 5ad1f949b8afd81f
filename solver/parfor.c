/* parfor.c - the persistent thread team and the static-split loop (bcs_parfor.h). */
#include "bcs_parfor.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>

/* Waiting: a short spin (a partner on the other core usually arrives within microseconds),
 * then sleeping on the condition variable.  Spinning longer, or yielding in a loop, was
 * measured to be ruinous when the machine is oversubscribed (cohort jobs, other processes):
 * a coarse run took 10x its CPU time, every barrier waiting for a descheduled partner. */
#define SPIN_PAUSES 2000

static inline void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

typedef struct team {
  pthread_mutex_t start_mu; /* held by the member-0 caller for the whole run */
  pthread_mutex_t mu;       /* with cv: every sleeping wait */
  pthread_cond_t cv;
  atomic_int sleepers;      /* threads inside a sleeping wait */
  int failed;               /* a thread could not be created: do not try again */
  int nworkers;             /* started workers (tids 1..nworkers) */
  atomic_uint gen;          /* bumped once per run */
  atomic_int pending;       /* workers of this run not yet done */
  bcs_team_fn fn;
  void *ctx;
  int nt;
  atomic_int bar_count;
  atomic_uint bar_gen;
  unsigned born[BCS_PARFOR_MAX_THREADS]; /* T.gen when worker tid was created */
} team;

static team T = {.start_mu = PTHREAD_MUTEX_INITIALIZER, .mu = PTHREAD_MUTEX_INITIALIZER,
                 .cv = PTHREAD_COND_INITIALIZER, .nt = 1};
static _Thread_local int in_team; /* this thread is running a team member */

/* Wait until *a != v (unsigned) */
static void wait_change(atomic_uint *a, unsigned v) {
  for (int i = 0; i < SPIN_PAUSES; i++) {
    if (atomic_load_explicit(a, memory_order_acquire) != v) return;
    cpu_relax();
  }
  pthread_mutex_lock(&T.mu);
  atomic_fetch_add(&T.sleepers, 1);
  while (atomic_load(a) == v) pthread_cond_wait(&T.cv, &T.mu);
  atomic_fetch_sub(&T.sleepers, 1);
  pthread_mutex_unlock(&T.mu);
}

/* Wait until *a == 0 */
static void wait_zero(atomic_int *a) {
  for (int i = 0; i < SPIN_PAUSES; i++) {
    if (atomic_load_explicit(a, memory_order_acquire) == 0) return;
    cpu_relax();
  }
  pthread_mutex_lock(&T.mu);
  atomic_fetch_add(&T.sleepers, 1);
  while (atomic_load(a) != 0) pthread_cond_wait(&T.cv, &T.mu);
  atomic_fetch_sub(&T.sleepers, 1);
  pthread_mutex_unlock(&T.mu);
}

/* After changing a waited-on atomic: wake the sleepers (a sleeper registers under mu before
 * it re-checks, so taking mu here cannot miss one). */
static void wake_all(void) {
  if (atomic_load(&T.sleepers) == 0) return;
  pthread_mutex_lock(&T.mu);
  pthread_cond_broadcast(&T.cv);
  pthread_mutex_unlock(&T.mu);
}

static void *worker(void *arg) {
  int tid = (int)(intptr_t)arg;
  unsigned seen = T.born[tid]; /* the generation before the run that created it */
  for (;;) {
    wait_change(&T.gen, seen);
    seen = atomic_load(&T.gen);
    if (tid < T.nt) {
      in_team = 1;
      T.fn(T.ctx, tid, T.nt);
      in_team = 0;
    }
    if (atomic_fetch_sub(&T.pending, 1) == 1) wake_all();
  }
  return NULL;
}

/* Grow the team to n - 1 workers (called with start_mu held, no run in progress: every
 * existing worker has finished the last run and waits for the next generation). */
static void grow_workers(int n) {
  if (T.nworkers >= n - 1 || T.failed) return;
  pthread_attr_t at;
  pthread_attr_init(&at);
  pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
  for (int i = T.nworkers + 1; i < n; i++) {
    pthread_t th;
    T.born[i] = atomic_load(&T.gen);
    if (pthread_create(&th, &at, worker, (void *)(intptr_t)i) != 0) {
      T.failed = 1; /* the machine refuses threads: run with what exists */
      break;
    }
    T.nworkers = i;
  }
  pthread_attr_destroy(&at);
}

void bcs_team_run(int nthreads, bcs_team_fn fn, void *ctx) {
  if (nthreads > BCS_PARFOR_MAX_THREADS) nthreads = BCS_PARFOR_MAX_THREADS;
  if (nthreads < 2 || in_team) {
    fn(ctx, 0, 1);
    return;
  }
  if (pthread_mutex_trylock(&T.start_mu) != 0) {
    fn(ctx, 0, 1); /* the team is busy with another caller */
    return;
  }
  grow_workers(nthreads);
  if (T.nworkers < 1) {
    pthread_mutex_unlock(&T.start_mu);
    fn(ctx, 0, 1);
    return;
  }
  int nt = nthreads <= T.nworkers + 1 ? nthreads : T.nworkers + 1;
  T.fn = fn;
  T.ctx = ctx;
  T.nt = nt;
  atomic_store(&T.bar_count, 0);
  atomic_store(&T.pending, T.nworkers);
  atomic_fetch_add(&T.gen, 1); /* seq_cst: ordered before the sleepers check */
  wake_all();
  in_team = 1;
  fn(ctx, 0, nt);
  in_team = 0;
  wait_zero(&T.pending);
  pthread_mutex_unlock(&T.start_mu);
}

void bcs_team_barrier(void) {
  int nt = T.nt;
  if (!in_team || nt < 2) return;
  unsigned g = atomic_load_explicit(&T.bar_gen, memory_order_acquire);
  if (atomic_fetch_add_explicit(&T.bar_count, 1, memory_order_acq_rel) == nt - 1) {
    atomic_store_explicit(&T.bar_count, 0, memory_order_relaxed);
    atomic_fetch_add(&T.bar_gen, 1);
    wake_all();
    return;
  }
  wait_change(&T.bar_gen, g);
}

typedef struct {
  bcs_range_fn fn;
  void *ctx;
  int64_t n;
  int T;
} par_job;

static void par_member(void *a, int tid, int nt) {
  const par_job *j = a;
  for (int c = tid; c < j->T; c += nt) j->fn(j->ctx, j->n * c / j->T, j->n * (c + 1) / j->T, c);
}

/* Static split of [0, n) into nthreads contiguous chunks (deterministic). */
void bcs_parfor(int nthreads, int64_t n, bcs_range_fn fn, void *ctx) {
  if (nthreads < 2 || n < 256) {
    fn(ctx, 0, n, 0);
    return;
  }
  if (nthreads > BCS_PARFOR_MAX_THREADS) nthreads = BCS_PARFOR_MAX_THREADS;
  par_job j = {fn, ctx, n, nthreads};
  bcs_team_run(nthreads, par_member, &j);
}
