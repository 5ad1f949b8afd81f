/* test_parfor.c - the solver's persistent thread team (solver/parfor.c, bcs_parfor.h):
 * every index of a parallel loop is visited exactly once with the documented static split,
 * for thread counts 1..BCS_PARFOR_MAX_THREADS and sizes around the serial cut-off; the team
 * barrier separates phases (every member sees all writes of the phase before); a nested call
 * runs on its caller; thousands of back-to-back runs neither deadlock nor lose a member. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "bcs_parfor.h"

typedef struct {
  int *hits;
  int *chunk;
  int T;
  int64_t n;
  int bad;
} cover_ctx;

static void cover(void *vc, int64_t lo, int64_t hi, int tid) {
  cover_ctx *c = vc;
  /* the chunk must be exactly the documented one for its tid */
  if (c->T > 1 && c->n >= 256 && (lo != c->n * tid / c->T || hi != c->n * (tid + 1) / c->T))
    c->bad = 1;
  for (int64_t i = lo; i < hi; i++) {
    __atomic_fetch_add(&c->hits[i], 1, __ATOMIC_RELAXED);
    c->chunk[i] = tid;
  }
}

static void test_parfor_cover(void **st) {
  (void)st;
  static const int64_t sizes[] = {0, 1, 255, 256, 257, 1000, 100003};
  for (int T = 1; T <= BCS_PARFOR_MAX_THREADS + 2; T++)
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
      int64_t n = sizes[s];
      cover_ctx c = {calloc((size_t)n + 1, sizeof(int)), calloc((size_t)n + 1, sizeof(int)),
                     T > BCS_PARFOR_MAX_THREADS ? BCS_PARFOR_MAX_THREADS : T, n, 0};
      bcs_parfor(T, n, cover, &c);
      for (int64_t i = 0; i < n; i++) assert_int_equal(c.hits[i], 1);
      assert_int_equal(c.bad, 0);
      if (T == 1 || n < 256)
        for (int64_t i = 0; i < n; i++) assert_int_equal(c.chunk[i], 0);
      free(c.hits);
      free(c.chunk);
    }
}

#define NPH 50
typedef struct {
  int vals[BCS_PARFOR_MAX_THREADS];
  int seen_bad;
  int members;
} phase_ctx;

static void phases(void *vc, int tid, int nt) {
  phase_ctx *P = vc;
  if (tid == 0) P->members = nt;
  for (int ph = 1; ph <= NPH; ph++) {
    P->vals[tid] = ph;
    bcs_team_barrier();
    for (int t = 0; t < nt; t++)
      if (__atomic_load_n(&P->vals[t], __ATOMIC_ACQUIRE) < ph) P->seen_bad = 1;
    bcs_team_barrier();
  }
}

static void test_team_barrier(void **st) {
  (void)st;
  for (int T = 1; T <= 4; T++)
    for (int rep = 0; rep < 200; rep++) {
      phase_ctx P;
      memset(&P, 0, sizeof P);
      bcs_team_run(T, phases, &P);
      assert_int_equal(P.seen_bad, 0);
      assert_true(P.members >= 1 && P.members <= T);
    }
}

typedef struct {
  int inner_members[BCS_PARFOR_MAX_THREADS];
  int64_t sum[BCS_PARFOR_MAX_THREADS];
} nest_ctx;

static void inner_range(void *vc, int64_t lo, int64_t hi, int tid) {
  int64_t *s = vc;
  (void)tid;
  for (int64_t i = lo; i < hi; i++) *s += i;
}

static void nest(void *vc, int tid, int nt) {
  nest_ctx *N = vc;
  (void)nt;
  bcs_parfor(2, 1000, inner_range, &N->sum[tid]); /* nested: runs on this member alone */
}

static void test_nested(void **st) {
  (void)st;
  nest_ctx N;
  memset(&N, 0, sizeof N);
  bcs_team_run(2, nest, &N);
  assert_int_equal(N.sum[0], 999 * 1000 / 2);
}

static void test_many_runs(void **st) {
  (void)st;
  int64_t n = 4096;
  int *hits = calloc((size_t)n, sizeof(int)), *chunk = calloc((size_t)n, sizeof(int));
  for (int r = 0; r < 3000; r++) {
    cover_ctx c = {hits, chunk, 2, n, 0};
    bcs_parfor(2, n, cover, &c);
    assert_int_equal(c.bad, 0);
  }
  for (int64_t i = 0; i < n; i++) assert_int_equal(hits[i], 3000);
  free(hits);
  free(chunk);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      /* small teams first: the coverage test grows the team to its largest size */
      cmocka_unit_test(test_team_barrier),
      cmocka_unit_test(test_nested),
      cmocka_unit_test(test_many_runs),
      cmocka_unit_test(test_parfor_cover),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
