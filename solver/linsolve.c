/* linsolve.c - CHOLMOD supernodal LL^T (METIS) with UMFPACK fallback; see bcs_linsolve.h. */
#include "bcs_linsolve.h"

#include <cholmod.h>
#include <dlfcn.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <umfpack.h>

#include "bcs_fs.h"

struct bcs_linsolve {
  int n;
  int *Ap, *Ai;
  double *Ax;   /* pointer to the caller's values during factor (CHOLMOD view) */
  cholmod_common cc;
  int cc_started;
  cholmod_sparse A; /* view on Ap/Ai/Ax, stype = 1 (upper triangle used) */
  cholmod_factor *Lf;
  int chol_ok;      /* current CHOLMOD factor valid */
  int lu_mode;      /* 1: skip Cholesky until reset */
  void *usym, *unum;
  int lu_ok;
  double *ucopy;    /* UMFPACK keeps pointers to nothing; values copy not needed */
  bcs_linsolve_stats st;
};

/* Debian's CHOLMOD is built with OpenMP: cholmod_super_numeric opens parallel regions with a
 * compile-time num_threads (4) around its copy and clear loops, on top of our own two-thread
 * assembly, so the cores spend their time in libgomp barriers and futex wake-ups (measured,
 * quick-p2 to 336 h, tet10 38,545 DOFs: 61 CPU s with OpenMP teams, 37 CPU s serial;
 * bitwise-identical results, since those loops only move data).  A max-active-levels of 0
 * makes every OpenMP region a team of one (OMP_NUM_THREADS cannot, as the clause overrides it;
 * OMP_THREAD_LIMIT=1 in the environment does the same).  Looked up at run time so a CHOLMOD
 * without OpenMP (no libgomp in the process) needs nothing.  BCS_CHOLMOD_OPENMP=1 keeps the
 * library's teams (for measuring). */
static void serial_openmp(void) {
  const char *keep = getenv("BCS_CHOLMOD_OPENMP");
  if (keep && !strcmp(keep, "1")) return;
  void (*set_levels)(int) = NULL;
  void *sym = dlsym(RTLD_DEFAULT, "omp_set_max_active_levels");
  memcpy(&set_levels, &sym, sizeof set_levels);
  if (set_levels) set_levels(0);
}

int bcs_linsolve_create(bcs_linsolve **out, int n, const int *Ap, const int *Ai, bcs_err *e) {
  static pthread_once_t once = PTHREAD_ONCE_INIT;
  pthread_once(&once, serial_openmp);
  *out = NULL;
  bcs_linsolve *L = calloc(1, sizeof *L);
  if (!L) return bcs_fail(e, BCS_ENOMEM, "linsolve: out of memory for the solver object");
  L->n = n;
  int64_t nnz = Ap[n];
  L->Ap = malloc(sizeof(int) * (size_t)(n + 1));
  L->Ai = malloc(sizeof(int) * (size_t)(nnz > 0 ? nnz : 1));
  if (!L->Ap || !L->Ai) {
    bcs_linsolve_destroy(L);
    return bcs_fail(e, BCS_ENOMEM, "linsolve: out of memory copying a pattern of %lld nonzeros",
                    (long long)nnz);
  }
  memcpy(L->Ap, Ap, sizeof(int) * (size_t)(n + 1));
  memcpy(L->Ai, Ai, sizeof(int) * (size_t)nnz);
  cholmod_start(&L->cc);
  L->cc_started = 1;
  L->cc.print = 0;
  L->cc.error_handler = NULL;
  L->cc.supernodal = CHOLMOD_SUPERNODAL;
  L->cc.nmethods = 1;
  L->cc.method[0].ordering = CHOLMOD_METIS;
  L->cc.postorder = 1;
  L->cc.quick_return_if_not_posdef = 1;
  memset(&L->A, 0, sizeof L->A);
  L->A.nrow = (size_t)n;
  L->A.ncol = (size_t)n;
  L->A.nzmax = (size_t)nnz;
  L->A.p = L->Ap;
  L->A.i = L->Ai;
  L->A.stype = 1;
  L->A.itype = CHOLMOD_INT;
  L->A.xtype = CHOLMOD_REAL;
  L->A.dtype = CHOLMOD_DOUBLE;
  L->A.sorted = 1;
  L->A.packed = 1;
  *out = L;
  return BCS_OK;
}

static void free_lu(bcs_linsolve *L) {
  if (L->unum) umfpack_di_free_numeric(&L->unum);
  L->unum = NULL;
  L->lu_ok = 0;
}

void bcs_linsolve_destroy(bcs_linsolve *L) {
  if (!L) return;
  if (L->Lf) cholmod_free_factor(&L->Lf, &L->cc);
  if (L->cc_started) cholmod_finish(&L->cc);
  free_lu(L);
  if (L->usym) umfpack_di_free_symbolic(&L->usym);
  free(L->Ap);
  free(L->Ai);
  free(L->ucopy);
  free(L);
}

static int factor_lu(bcs_linsolve *L, const double *Ax, bcs_err *e) {
  double ctrl[UMFPACK_CONTROL], info[UMFPACK_INFO];
  umfpack_di_defaults(ctrl);
  ctrl[UMFPACK_ORDERING] = UMFPACK_ORDERING_METIS;
  ctrl[UMFPACK_PRL] = 0;
  free_lu(L);
  if (!L->usym) {
    double t0 = bcs_wtime();
    int s = umfpack_di_symbolic(L->n, L->n, L->Ap, L->Ai, Ax, &L->usym, ctrl, info);
    L->st.t_analyse += bcs_wtime() - t0;
    if (s != UMFPACK_OK)
      return bcs_fail(e, BCS_ELIB,
                      "linsolve: UMFPACK symbolic analysis failed (status %d) on %d equations",
                      s, L->n);
  }
  double t0 = bcs_wtime();
  int s = umfpack_di_numeric(L->Ap, L->Ai, Ax, L->usym, &L->unum, ctrl, info);
  L->st.t_factor += bcs_wtime() - t0;
  if (s != UMFPACK_OK) {
    free_lu(L);
    return bcs_fail(e, BCS_ELIB,
                    "linsolve: UMFPACK LU failed (status %d%s) on %d equations: the tangent "
                    "is singular (missing Dirichlet conditions or a rigid-body mode?)",
                    s, s == UMFPACK_WARNING_singular_matrix ? ", singular matrix" : "", L->n);
  }
  L->lu_ok = 1;
  L->st.method = BCS_LS_UMFPACK;
  L->st.n_lu++;
  L->st.fl = 0;
  return BCS_OK;
}

int bcs_linsolve_factor(bcs_linsolve *L, const double *Ax, bcs_err *e) {
  L->chol_ok = 0;
  free_lu(L);
  L->st.method = BCS_LS_NONE;
  if (!L->lu_mode) {
    L->A.x = (void *)Ax;
    if (!L->Lf) {
      double t0 = bcs_wtime();
      L->Lf = cholmod_analyze(&L->A, &L->cc);
      L->st.t_analyse += bcs_wtime() - t0;
      if (!L->Lf)
        return bcs_fail(e, BCS_ELIB, "linsolve: CHOLMOD analysis failed (status %d) on %d equations",
                        L->cc.status, L->n);
    }
    double t0 = bcs_wtime();
    int ok = cholmod_factorize(&L->A, L->Lf, &L->cc);
    L->st.t_factor += bcs_wtime() - t0;
    L->A.x = NULL;
    if (ok && L->cc.status == CHOLMOD_OK) {
      L->chol_ok = 1;
      L->st.method = BCS_LS_CHOLMOD;
      L->st.n_chol++;
      L->st.fl = L->cc.fl;
      L->st.lnz = L->cc.lnz;
      return BCS_OK;
    }
    if (L->cc.status == CHOLMOD_NOT_POSDEF) {
      L->st.n_not_posdef++;
      L->lu_mode = 1;
    } else {
      return bcs_fail(e, BCS_ELIB, "linsolve: CHOLMOD factorisation failed (status %d) on %d "
                      "equations (out of memory?)", L->cc.status, L->n);
    }
  }
  return factor_lu(L, Ax, e);
}

int bcs_linsolve_solve(bcs_linsolve *L, const double *b, double *x, bcs_err *e) {
  double t0 = bcs_wtime();
  if (L->chol_ok) {
    cholmod_dense B;
    memset(&B, 0, sizeof B);
    B.nrow = (size_t)L->n;
    B.ncol = 1;
    B.nzmax = (size_t)L->n;
    B.d = (size_t)L->n;
    B.x = (void *)b;
    B.xtype = CHOLMOD_REAL;
    B.dtype = CHOLMOD_DOUBLE;
    cholmod_dense *X = cholmod_solve(CHOLMOD_A, L->Lf, &B, &L->cc);
    if (!X) return bcs_fail(e, BCS_ELIB, "linsolve: CHOLMOD solve failed (status %d)", L->cc.status);
    memcpy(x, X->x, sizeof(double) * (size_t)L->n);
    cholmod_free_dense(&X, &L->cc);
  } else if (L->lu_ok) {
    double info[UMFPACK_INFO], ctrl[UMFPACK_CONTROL];
    umfpack_di_defaults(ctrl);
    double *tmp = NULL;
    const double *bb = b;
    if (x == b) {
      tmp = malloc(sizeof(double) * (size_t)L->n);
      if (!tmp) return bcs_fail(e, BCS_ENOMEM, "linsolve: out of memory in solve");
      memcpy(tmp, b, sizeof(double) * (size_t)L->n);
      bb = tmp;
    }
    /* The stored matrix is symmetric, so A x = b and A^T x = b coincide; the values array is
     * needed only for iterative refinement, which is switched off. */
    ctrl[UMFPACK_IRSTEP] = 0;
    int s = umfpack_di_solve(UMFPACK_A, L->Ap, L->Ai, NULL, x, bb, L->unum, ctrl, info);
    free(tmp);
    if (s != UMFPACK_OK) return bcs_fail(e, BCS_ELIB, "linsolve: UMFPACK solve failed (status %d)", s);
  } else {
    return bcs_fail(e, BCS_ESTATE, "linsolve: solve called without a factorisation");
  }
  L->st.t_solve += bcs_wtime() - t0;
  return BCS_OK;
}

int bcs_linsolve_has_factor(const bcs_linsolve *L) { return L->chol_ok || L->lu_ok; }

void bcs_linsolve_reset_mode(bcs_linsolve *L) { L->lu_mode = 0; }

void bcs_linsolve_get_stats(const bcs_linsolve *L, bcs_linsolve_stats *s) { *s = L->st; }
