/* bcs_parfor.h - internal to the solver: parallel loops on one persistent thread team.
 *
 * bcs_team_run(nthreads, fn, ctx) calls fn(ctx, tid, nt) once for every tid in [0, nt) at
 * the same time and returns when all have returned; tid 0 runs in the calling thread.  nt is
 * min(nthreads, BCS_PARFOR_MAX_THREADS) when the team's worker threads exist and the team is
 * free, else smaller (down to 1: a nested call, a concurrent call from another thread, or
 * workers that could not be started all run on the caller alone).  Inside fn,
 * bcs_team_barrier() waits for the other nt - 1 members (colour-by-colour assembly).
 * Every worker acknowledges every run (so a run cannot end before each worker has seen it;
 * members with tid >= nt only acknowledge).  The team grows to the largest nthreads asked
 * for; the solver asks for the same count throughout.
 * The workers are started on first use and stay for the life of the process, waiting for
 * work (a short spin, then a condition variable), so a loop costs a wake-up, not a thread
 * creation (measured: thread creation and per-colour futex barriers were 7 % of a coarse
 * 16-week run).
 *
 * bcs_parfor(nthreads, n, fn, ctx) calls fn(ctx, lo, hi, tid) on contiguous chunks that cover
 * [0, n) once each and returns when all are done.  With T = min(nthreads,
 * BCS_PARFOR_MAX_THREADS) chunk tid is [n tid / T, n (tid + 1) / T); with nthreads < 2 or
 * n < 256 the whole range is one chunk (tid 0) run in the caller.  Team member m runs the
 * chunks m, m + nt, m + 2 nt, ... (all of them when the team has one member).
 *
 * Determinism contract: the split depends on (nthreads, n) only, never on timing or on how
 * many team members ran.  A loop whose fn writes only outputs of its own indices [lo, hi) (or
 * per-tid slots, tid < BCS_PARFOR_MAX_THREADS) and whose reductions are done by the caller
 * afterwards, in index order, therefore gives bitwise the same results for a fixed thread
 * count, run after run.
 */
#ifndef BCS_PARFOR_H
#define BCS_PARFOR_H

#include <stdint.h>

#define BCS_PARFOR_MAX_THREADS 16 /* threads used at most; tid < this */

typedef void (*bcs_range_fn)(void *ctx, int64_t lo, int64_t hi, int tid);
typedef void (*bcs_team_fn)(void *ctx, int tid, int nt);

void bcs_parfor(int nthreads, int64_t n, bcs_range_fn fn, void *ctx);
void bcs_team_run(int nthreads, bcs_team_fn fn, void *ctx);
void bcs_team_barrier(void);

#endif
