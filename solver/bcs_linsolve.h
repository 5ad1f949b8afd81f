/* bcs_linsolve.h - sparse direct solves for a fixed pattern (internal to solver/).
 *
 * The matrix is square n x n in compressed-column form with BOTH triangles stored, sorted
 * row indices, no duplicates (the layout assembly.c produces).  The pattern is given once;
 * bcs_linsolve_factor() is then called with new values as often as needed:
 *   - symmetric mode (the default): CHOLMOD supernodal LL^T with METIS ordering, using the
 *     upper triangle.  The symbolic analysis (ordering, elimination tree, supernodes) is done
 *     once, at the first factorisation, and reused for every later one.
 *   - if CHOLMOD reports the matrix not positive definite, the same values are factored by
 *     UMFPACK (LU with METIS ordering, its symbolic analysis also kept), and the object stays
 *     in LU mode until bcs_linsolve_reset_mode() is called (the next nonlinear solve does so),
 *     so a non-SPD tangent costs one failed Cholesky attempt per solve, not per iteration.
 * Deterministic: METIS and both factorisations are deterministic for a fixed pattern.
 */
#ifndef BCS_LINSOLVE_H
#define BCS_LINSOLVE_H

#include <stdint.h>

#include "bcs_error.h"

typedef struct bcs_linsolve bcs_linsolve;

enum bcs_linsolve_method { BCS_LS_NONE = 0, BCS_LS_CHOLMOD = 1, BCS_LS_UMFPACK = 2 };

typedef struct bcs_linsolve_stats {
  int method;           /* of the current factor (bcs_linsolve_method) */
  int n_chol, n_lu;     /* factorisations done with each */
  int n_not_posdef;     /* Cholesky attempts that found the matrix indefinite */
  double t_analyse;     /* seconds spent in symbolic analyses */
  double t_factor;      /* seconds in numeric factorisations (including failed attempts) */
  double t_solve;       /* seconds in triangular solves */
  double fl;            /* CHOLMOD flop count of the last factorisation (0 for LU) */
  double lnz;           /* nonzeros of L of the last Cholesky factor */
} bcs_linsolve_stats;

/* Pattern Ap[n+1], Ai[Ap[n]] is copied. */
int bcs_linsolve_create(bcs_linsolve **L, int n, const int *Ap, const int *Ai, bcs_err *e);
void bcs_linsolve_destroy(bcs_linsolve *L);

/* Numeric factorisation of the values Ax[Ap[n]] (not kept: the factor is).  Returns BCS_ELIB
 * if both factorisations fail (singular matrix). */
int bcs_linsolve_factor(bcs_linsolve *L, const double *Ax, bcs_err *e);
/* Solve A x = b with the current factor (x and b may alias). */
int bcs_linsolve_solve(bcs_linsolve *L, const double *b, double *x, bcs_err *e);
/* 1 if a factor is available. */
int bcs_linsolve_has_factor(const bcs_linsolve *L);
/* Go back to trying Cholesky first at the next factorisation. */
void bcs_linsolve_reset_mode(bcs_linsolve *L);
void bcs_linsolve_get_stats(const bcs_linsolve *L, bcs_linsolve_stats *s);

#endif
