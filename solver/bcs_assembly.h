/* bcs_assembly.h - sparsity pattern and lock-free threaded element loop (internal to solver/).
 *
 * Pattern: the 3-DOF-per-node matrix of a tet mesh in compressed-column form with both
 * triangles stored and sorted rows (DOF 3*a+i).  Built once per mesh.  For node b with sorted
 * neighbour list nbr(b) (nodes sharing an element with b, b included) of length deg[b]
 * starting at nstart[b] in the concatenated lists, column 3b+j starts at
 * 9*nstart[b] + 3*j*deg[b] and holds rows 3a+i in neighbour order.  emap gives, for each
 * element and local node pair (a, b), the position of entry (3*node_a, 3*node_b) so that
 * entry (3*node_a+i, 3*node_b+j) is at emap + 3*j*deg[node_b] + i.
 *
 * Threading: elements are greedily coloured (in element order) so that no two elements of one
 * colour share a node; colours are processed one after the other, each split statically between
 * the threads, with a barrier in between.  Every matrix/vector entry therefore receives its
 * element contributions in the same order (colour order, at most one element per colour)
 * whatever the number of threads: results are bitwise identical for 1 or N threads, and no
 * lock or private copy of the matrix is needed.
 */
#ifndef BCS_ASSEMBLY_H
#define BCS_ASSEMBLY_H

#include <stdint.h>

#include "bcs_error.h"
#include "bcs_mesh.h"

typedef struct bcs_pattern {
  int64_t nnodes, nelem; /* nelem = number of node sets (elements, or element patches) */
  int npe;               /* nodes per set when uniform (sptr == NULL), else 0 */
  const int64_t *sptr;   /* [nelem+1] set offsets into snodes, NULL for uniform sets */
  const int64_t *snodes; /* set node lists (not owned: mesh cells or caller's patch lists) */
  int64_t *eoff;         /* [nelem+1] offsets of each set's len*len block in emap */
  int n;             /* number of DOFs = 3*nnodes */
  int64_t nnz;
  int *Ap, *Ai;      /* [n+1], [nnz] */
  int64_t *nstart;   /* [nnodes+1] */
  int *deg;          /* [nnodes] */
  int *emap;         /* [sum len^2] */
  int ncolor;
  int64_t *cptr;     /* [ncolor+1] into celem */
  int64_t *celem;    /* elements grouped by colour, increasing index inside a colour */
} bcs_pattern;

int bcs_pattern_build(bcs_pattern *P, const bcs_mesh *m, bcs_err *e);
/* General form: nsets node sets, set s = snodes[sptr[s] .. sptr[s+1]) (sptr NULL: uniform sets
 * of npe nodes).  Colouring uses the first ncolour nodes of each set (0 = all; a tet10 needs only
 * its corners).  snodes/sptr must outlive P. */
int bcs_pattern_build_sets(bcs_pattern *P, int64_t nnodes, int64_t nsets, int npe,
                           const int64_t *sptr, const int64_t *snodes, int ncolour, bcs_err *e);
void bcs_pattern_free(bcs_pattern *P);

static inline int64_t bcs_pattern_setlen(const bcs_pattern *P, int64_t k) {
  return P->sptr ? P->sptr[k + 1] - P->sptr[k] : P->npe;
}
static inline const int64_t *bcs_pattern_setnodes(const bcs_pattern *P, int64_t k) {
  return P->snodes + (P->sptr ? P->sptr[k] : k * P->npe);
}
/* Position of DOF pair (3*na+i, 3*nb+j) for local nodes a, b of set k. */
static inline int64_t bcs_pattern_pos(const bcs_pattern *P, int64_t k, int a, int b, int i,
                                      int j) {
  int64_t len = bcs_pattern_setlen(P, k);
  int64_t nb = bcs_pattern_setnodes(P, k)[b];
  return (int64_t)P->emap[P->eoff[k] + a * len + b] + 3 * j * (int64_t)P->deg[nb] + i;
}

/* Element callback: returns 0 or a nonzero status for element k (the loop goes on; the
 * failure with the smallest element index is reported).  tid in [0, nthreads). */
typedef int (*bcs_elem_fn)(void *ctx, int64_t k, int tid);

/* Run fn over every element, colour by colour, on nthreads threads (1 = caller only).
 * Returns 0 or the status of the failing element with the smallest index (*bad = that index,
 * else -1). */
int bcs_assembly_run(const bcs_pattern *P, int nthreads, bcs_elem_fn fn, void *ctx,
                     int64_t *bad, bcs_err *e);

#endif
