/* bcs_parfor.h - internal to the solver: a parallel loop over an index range with a static
 * split over threads.
 *
 * bcs_parfor(nthreads, n, fn, ctx) calls fn(ctx, lo, hi, tid) on contiguous chunks that cover
 * [0, n) once each and returns when all are done.  With T = min(nthreads,
 * BCS_PARFOR_MAX_THREADS) chunk tid is [n tid / T, n (tid + 1) / T); with nthreads < 2 or
 * n < 256 the whole range is one chunk (tid 0) run in the caller.  Chunk 0 runs in the calling
 * thread, the others in threads of their own; a chunk whose thread cannot be started runs in
 * the calling thread after chunk 0.
 *
 * Determinism contract: the split depends on (nthreads, n) only, never on timing or on which
 * threads started.  A loop whose fn writes only outputs of its own indices [lo, hi) (or
 * per-tid slots, tid < BCS_PARFOR_MAX_THREADS) and whose reductions are done by the caller
 * afterwards, in index order, therefore gives bitwise the same results for a fixed thread
 * count, run after run.
 */
#ifndef BCS_PARFOR_H
#define BCS_PARFOR_H

#include <stdint.h>

#define BCS_PARFOR_MAX_THREADS 16 /* threads used at most; tid < this */

typedef void (*bcs_range_fn)(void *ctx, int64_t lo, int64_t hi, int tid);

void bcs_parfor(int nthreads, int64_t n, bcs_range_fn fn, void *ctx);

#endif
