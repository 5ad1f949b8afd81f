/* assembly.c - sparsity pattern (once per mesh), element colouring and the threaded,
 * lock-free, thread-count-independent element loop.  See bcs_assembly.h. */
#include "bcs_assembly.h"
#include "bcs_parfor.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

void bcs_pattern_free(bcs_pattern *P) {
  if (!P) return;
  free(P->Ap);
  free(P->Ai);
  free(P->nstart);
  free(P->deg);
  free(P->emap);
  free(P->eoff);
  free(P->cptr);
  free(P->celem);
  memset(P, 0, sizeof *P);
}

static int cmp_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

/* Greedy colouring with up to 64*NW colours, conflicts through shared corner nodes (an edge
 * node is shared only if its two corners are). */
#define NW 8
static int colour_elements(bcs_pattern *P, int ncolour, bcs_err *e) {
  int64_t nn = P->nnodes, ne = P->nelem;
  uint64_t *mask = calloc((size_t)(nn * NW + 1), sizeof(uint64_t));
  int *col = malloc(sizeof(int) * (size_t)(ne + 1));
  if (!mask || !col) {
    free(mask);
    free(col);
    return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory colouring %lld elements", (long long)ne);
  }
  int ncol = 0;
  for (int64_t k = 0; k < ne; k++) {
    uint64_t used[NW] = {0};
    const int64_t *c = bcs_pattern_setnodes(P, k);
    int nc = (int)bcs_pattern_setlen(P, k);
    if (ncolour > 0 && ncolour < nc) nc = ncolour;
    for (int a = 0; a < nc; a++)
      for (int w = 0; w < NW; w++) used[w] |= mask[c[a] * NW + w];
    int cc = -1;
    for (int w = 0; w < NW && cc < 0; w++)
      if (~used[w]) cc = w * 64 + __builtin_ctzll(~used[w]);
    if (cc < 0) {
      free(mask);
      free(col);
      return bcs_fail(e, BCS_EMESH, "assembly: element %lld needs more than %d colours (a node "
                      "shared by too many elements?)", (long long)k, 64 * NW);
    }
    col[k] = cc;
    if (cc + 1 > ncol) ncol = cc + 1;
    for (int a = 0; a < nc; a++) mask[c[a] * NW + cc / 64] |= (uint64_t)1 << (cc % 64);
  }
  free(mask);
  P->ncolor = ncol;
  P->cptr = calloc((size_t)ncol + 1, sizeof(int64_t));
  P->celem = malloc(sizeof(int64_t) * (size_t)(ne + 1));
  if (!P->cptr || !P->celem) {
    free(col);
    return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory for the colour lists");
  }
  for (int64_t k = 0; k < ne; k++) P->cptr[col[k] + 1]++;
  for (int c = 0; c < ncol; c++) P->cptr[c + 1] += P->cptr[c];
  int64_t *fill = malloc(sizeof(int64_t) * (size_t)(ncol + 1));
  if (!fill) {
    free(col);
    return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory for the colour lists");
  }
  memcpy(fill, P->cptr, sizeof(int64_t) * (size_t)ncol);
  for (int64_t k = 0; k < ne; k++) P->celem[fill[col[k]]++] = k;
  free(fill);
  free(col);
  return BCS_OK;
}

int bcs_pattern_build(bcs_pattern *P, const bcs_mesh *m, bcs_err *e) {
  return bcs_pattern_build_sets(P, m->nnodes, m->nelem, m->npe, NULL, m->cells, 4, e);
}

int bcs_pattern_build_sets(bcs_pattern *P, int64_t nnodes, int64_t nsets, int npe,
                           const int64_t *sptr, const int64_t *snodes, int ncolour, bcs_err *e) {
  memset(P, 0, sizeof *P);
  int64_t nn = nnodes, ne = nsets;
  P->nnodes = nn;
  P->nelem = ne;
  P->npe = sptr ? 0 : npe;
  P->sptr = sptr;
  P->snodes = snodes;
  int64_t tot = sptr ? sptr[ne] : ne * npe; /* total set entries */
  if (3 * nn > 2147483600LL)
    return bcs_fail(e, BCS_EINPUT, "assembly: %lld nodes exceed the 32-bit DOF index range",
                    (long long)nn);
  P->n = (int)(3 * nn);
  /* node -> elements */
  int64_t *n2e_ptr = calloc((size_t)(nn + 1), sizeof(int64_t));
  int64_t *n2e = malloc(sizeof(int64_t) * (size_t)(tot + 1));
  if (!n2e_ptr || !n2e) {
    free(n2e_ptr);
    free(n2e);
    return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory (node-element map)");
  }
  for (int64_t i = 0; i < tot; i++) n2e_ptr[snodes[i] + 1]++;
  for (int64_t a = 0; a < nn; a++) n2e_ptr[a + 1] += n2e_ptr[a];
  {
    int64_t *fill = malloc(sizeof(int64_t) * (size_t)(nn + 1));
    if (!fill) {
      free(n2e_ptr);
      free(n2e);
      return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory (node-element map)");
    }
    memcpy(fill, n2e_ptr, sizeof(int64_t) * (size_t)nn);
    for (int64_t k = 0; k < ne; k++) {
      const int64_t *c = bcs_pattern_setnodes(P, k);
      for (int64_t a = 0; a < bcs_pattern_setlen(P, k); a++) n2e[fill[c[a]]++] = k;
    }
    free(fill);
  }
  /* neighbour lists: two passes (count, then fill) with a scratch buffer per node */
  P->nstart = calloc((size_t)(nn + 1), sizeof(int64_t));
  P->deg = calloc((size_t)(nn + 1), sizeof(int));
  int64_t maxbuf = 0, maxlen = 0, nemap = 0;
  P->eoff = malloc(sizeof(int64_t) * (size_t)(ne + 1));
  if (!P->eoff) {
    free(n2e_ptr);
    free(n2e);
    return bcs_fail(e, BCS_ENOMEM, "assembly: out of memory (set offsets)");
  }
  for (int64_t k = 0; k < ne; k++) {
    int64_t l = bcs_pattern_setlen(P, k);
    if (l > maxlen) maxlen = l;
    P->eoff[k] = nemap;
    nemap += l * l;
  }
  P->eoff[ne] = nemap;
  for (int64_t a = 0; a < nn; a++) {
    int64_t c = 1;
    for (int64_t q = n2e_ptr[a]; q < n2e_ptr[a + 1]; q++) c += bcs_pattern_setlen(P, n2e[q]);
    if (c > maxbuf) maxbuf = c;
  }
  int64_t *buf = malloc(sizeof(int64_t) * (size_t)(maxbuf + 1));
  int64_t *nbr = NULL;
  int rc = BCS_OK;
  if (!P->nstart || !P->deg || !buf) {
    rc = bcs_fail(e, BCS_ENOMEM, "assembly: out of memory (neighbour lists)");
    goto done;
  }
  for (int pass = 0; pass < 2; pass++) {
    for (int64_t a = 0; a < nn; a++) {
      int64_t cnt = 0;
      buf[cnt++] = a; /* the diagonal is always in the pattern (also for unused nodes) */
      for (int64_t q = n2e_ptr[a]; q < n2e_ptr[a + 1]; q++) {
        const int64_t *c = bcs_pattern_setnodes(P, n2e[q]);
        for (int64_t b = 0; b < bcs_pattern_setlen(P, n2e[q]); b++) buf[cnt++] = c[b];
      }
      qsort(buf, (size_t)cnt, sizeof(int64_t), cmp_i64);
      int64_t u = 0;
      for (int64_t i = 0; i < cnt; i++)
        if (u == 0 || buf[i] != buf[u - 1]) buf[u++] = buf[i];
      if (pass == 0) {
        P->deg[a] = (int)u;
      } else {
        memcpy(nbr + P->nstart[a], buf, sizeof(int64_t) * (size_t)u);
      }
    }
    if (pass == 0) {
      for (int64_t a = 0; a < nn; a++) P->nstart[a + 1] = P->nstart[a] + P->deg[a];
      P->nnz = 9 * P->nstart[nn];
      if (P->nnz > 2147483600LL) {
        rc = bcs_fail(e, BCS_EINPUT, "assembly: %lld nonzeros exceed the 32-bit index range of "
                      "the solver; use a coarser mesh", (long long)P->nnz);
        goto done;
      }
      nbr = malloc(sizeof(int64_t) * (size_t)(P->nstart[nn] + 1));
      if (!nbr) {
        rc = bcs_fail(e, BCS_ENOMEM, "assembly: out of memory (neighbour lists)");
        goto done;
      }
    }
  }
  /* CSC arrays */
  P->Ap = malloc(sizeof(int) * (size_t)(P->n + 1));
  P->Ai = malloc(sizeof(int) * (size_t)(P->nnz + 1));
  P->emap = malloc(sizeof(int) * (size_t)(nemap + 1));
  if (!P->Ap || !P->Ai || !P->emap) {
    rc = bcs_fail(e, BCS_ENOMEM, "assembly: out of memory for a pattern of %lld nonzeros",
                  (long long)P->nnz);
    goto done;
  }
  for (int64_t b = 0; b < nn; b++) {
    int d = P->deg[b];
    for (int j = 0; j < 3; j++) {
      int64_t start = 9 * P->nstart[b] + 3 * (int64_t)j * d;
      P->Ap[3 * b + j] = (int)start;
      for (int q = 0; q < d; q++)
        for (int i = 0; i < 3; i++) P->Ai[start + 3 * q + i] = (int)(3 * nbr[P->nstart[b] + q] + i);
    }
  }
  P->Ap[P->n] = (int)P->nnz;
  for (int64_t k = 0; k < ne; k++) {
    const int64_t *c = bcs_pattern_setnodes(P, k);
    int len = (int)bcs_pattern_setlen(P, k);
    for (int a = 0; a < len; a++)
      for (int b = 0; b < len; b++) {
        const int64_t *lst = nbr + P->nstart[c[b]];
        int lo = 0, hi = P->deg[c[b]] - 1;
        while (lo < hi) { /* binary search of node c[a] in nbr(c[b]) */
          int mid = (lo + hi) / 2;
          if (lst[mid] < c[a]) lo = mid + 1;
          else hi = mid;
        }
        P->emap[P->eoff[k] + a * len + b] = (int)(9 * P->nstart[c[b]] + 3 * lo);
      }
  }
  (void)maxlen;
  rc = colour_elements(P, ncolour, e);
done:
  free(buf);
  free(nbr);
  free(n2e);
  free(n2e_ptr);
  if (rc) bcs_pattern_free(P);
  return rc;
}

/* ---------------------------------------------------------------- threaded loop */

/* One colour is one parallel region: its elements share no node, so the threads write
 * disjoint entries.  The members of the solver's persistent thread team (bcs_parfor.h) step
 * through the colours together, separated by a team barrier; member t of nt takes the
 * slice [len t / nt, len (t + 1) / nt) of each colour.  Every matrix entry receives at most one
 * contribution per colour, in colour order, so the result does not depend on how many
 * members ran. */
typedef struct run_ctx {
  const bcs_pattern *P;
  bcs_elem_fn fn;
  void *ctx;
  int64_t bad[BCS_PARFOR_MAX_THREADS];
  int status[BCS_PARFOR_MAX_THREADS];
} run_ctx;

static void run_member(void *arg, int t, int nt) {
  run_ctx *R = arg;
  const bcs_pattern *P = R->P;
  for (int c = 0; c < P->ncolor; c++) {
    int64_t c0 = P->cptr[c], len = P->cptr[c + 1] - c0;
    for (int64_t i = c0 + len * t / nt; i < c0 + len * (t + 1) / nt; i++) {
      int64_t k = P->celem[i];
      int s = R->fn(R->ctx, k, t);
      if (s && (R->bad[t] < 0 || k < R->bad[t])) {
        R->bad[t] = k;
        R->status[t] = s;
      }
    }
    bcs_team_barrier();
  }
}

int bcs_assembly_run(const bcs_pattern *P, int nthreads, bcs_elem_fn fn, void *ctx,
                     int64_t *bad, bcs_err *e) {
  (void)e;
  if (nthreads < 1) nthreads = 1;
  if (P->nelem < 256) nthreads = 1; /* tiny meshes: not worth a thread */
  run_ctx R;
  R.P = P;
  R.fn = fn;
  R.ctx = ctx;
  for (int t = 0; t < BCS_PARFOR_MAX_THREADS; t++) {
    R.bad[t] = -1;
    R.status[t] = 0;
  }
  bcs_team_run(nthreads, run_member, &R);
  int64_t kb = -1;
  int st = 0;
  for (int t = 0; t < BCS_PARFOR_MAX_THREADS; t++)
    if (R.bad[t] >= 0 && (kb < 0 || R.bad[t] < kb)) {
      kb = R.bad[t];
      st = R.status[t];
    }
  if (bad) *bad = kb;
  return st;
}
