/* transport.c - FE transport of rho and c: lumped mass, nodal sources, degree-2 diffusion,
 * backward Euler + Newton; D_rho(phi, c) on the harbin2025 path.  See bcs_transport.h.
 *
 * Linear algebra.  The Newton Jacobian is
 *     [ J_rr  D_rc ]   J_ff = M/dt + K_f - M diag(ds_ff)   (symmetric: K_f is)
 *     [ D_cr  J_cc ]   D_fg = -M diag(ds_fg)               (nodal, diagonal)
 * so each diagonal block lives on the node graph and is symmetric (SPD while
 * dt * ds_ff < 1).  Each block is factored by bcs_linsolve (CHOLMOD supernodal + METIS,
 * symbolic analysis once per mesh, UMFPACK fallback if not SPD) and the coupled Newton
 * system is solved by block Gauss-Seidel sweeps (c first: D_cr = -M ds_c/drho is ~1e-9/h
 * for the reference constants, so the sweeps converge at a rate ~ dt^2 |ds_rc ds_cr|).
 * The block factors are reused over the Newton iterations of a step while the residual
 * falls by at least 10x per iteration (a modified Newton; convergence is always judged on
 * the true residual), and are refreshed at every step (so results depend only on the step's
 * inputs: reproducible after a restart).
 * History: KLU on the interleaved 2-field system took 10 s per factorisation for 10k DOFs
 * (no supernodes), UMFPACK 0.4-0.9 s; the two CHOLMOD blocks take a few ms.
 *
 * Scaled unknowns u = (rho/rho_phys, c/c_max) at DOF 2a+f.  Residual of field f at node a
 * (equation divided by the field's scale):
 *   R_a = m_a (u_a - uold_a)/dt + sum_b K^f_ab u_b - m_a s_f(a)/scale_f
 * with K^f_ab = int D_f grad N_a . C^-1 grad N_b (4-point rule), m_a the lumped mass and s_f
 * evaluated at node a.  Since sum_b K_ab = 0, summing the free rows gives the discrete
 * balance  rate = source + (sum of the residuals of the Dirichlet rows)  exactly.
 *
 * Cytokine-enhanced migration (harbin2025, MODEL.md 5b: d_rho_cyt != 0).  D_rho(phi, c) is
 * evaluated at each integration point with c_g = max(0, sum_b N_b(xi_g) c_b) from the current
 * Newton iterate, so K^rho = K^rho(c) and R_rho is nonlinear in c.  On this path residual()
 * re-assembles K^rho (and nothing else: K^c, the sources' nodal quadrature and the factor
 * policy are unchanged) at every evaluation, together with
 *     G_ab = d R_rho,a / d u_c,b = sum_g w_g (dD/dc)(xi_g) c_max N_b(xi_g) (C_g^-1 grad u_rho . grad N_a)
 * (non-symmetric, on the full element graph; tet10 sub-tets: see assemble()).  G joins the
 * off-diagonal block of the Gauss-Seidel sweep, D_rc = -M diag(ds_rc) + G (only the rho
 * right-hand side sees it: the c block is solved first, and G is multiplied, never
 * factored), so the Newton update is exact: plain Newton converges quadratically (the
 * default factor reuse below is unchanged).  With d_rho_cyt == 0 (harbin2023, the default)
 * none of this runs and the step gives the same bits as before the term existed (checked
 * against the previous transport.c; forcing the path with amplitude 0 also gives the same
 * bits: tests/test_transport_cyt.c).  Cost of the path: one assembly of
 * K^rho + G per residual evaluation (about one step-level assembly each), G's storage
 * (nnz of the element graph) and one sparse product per sweep.
 */
#include "bcs_transport.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fem.h"
#include "bcs_fs.h"
#include "bcs_linsolve.h"

#define NQP_MAX 4

struct bcs_transport {
  const bcs_mesh *m;
  bcs_params p;
  bcs_transport_opts o;
  int npe, nqp;
  int64_t nn, ne;
  double qw[NQP_MAX];              /* reference weights */
  double N[NQP_MAX][10];           /* shape functions at qp */
  double dN[NQP_MAX][10][3];       /* reference gradients at qp */
  double E[10][NQP_MAX];           /* qp -> element node linear extrapolation */
  int gcorner[4];                  /* qp nearest to each corner (tet10 sub-tet diffusion) */
  int have_factor;                 /* block factors valid for dt_factor (opts.reuse_factor) */
  double dt_factor;
  int pattern_full;                /* graph couples all element nodes (tet4, tet10 P2); 0:
                                      tet10 sub-tet couplings only (sparser factors) */
  double *mass;                    /* [nn] lumped */
  double *melem;                   /* [ne*npe] element lumped masses */
  double *wdet;                    /* [ne*nqp] w * detJ */
  /* node graph (CSR, sorted rows, diagonal included) */
  int64_t *rp, *ci;
  int64_t nnzn;
  double *K[2];                    /* [nnzn] diffusion per field */
  int64_t upwinded[2];             /* entries moved by bcs_transport_dmp_fix at the last
                                      assembly (opts.dmp) */
  int64_t *dk;                     /* [nn] position of the diagonal in row a */
  /* Jacobian blocks J_ff on the node graph (int copy of the pattern for bcs_linsolve) */
  int64_t ndof;
  int *Ap, *Ai;
  double *J[2];
  bcs_linsolve *L[2];
  unsigned char *fix;              /* [2nn] */
  double *fixval;                  /* [2nn] scaled */
  /* c-dependent D_rho(phi, c) (harbin2025: d_rho_cyt != 0).  K[0] then depends on the c
   * iterate: residual() re-assembles it with G = d(R_rho)/d(u_c) at every evaluation. */
  int cyt;                         /* the current call takes the c-dependent path */
  int force_cyt, use_G;            /* test-only knobs (bcs_transport_test_cyt_path) */
  int full_newton;                 /* test-only: refactor at every iteration */
  const double *Cq, *phiq;         /* the call's C_qp, phi_qp (valid during one call) */
  int64_t *rpG, *ciG, nnzG;        /* graph of G: the full element graph (aliases rp/ci
                                      when pattern_full) */
  double *G;                       /* [nnzG] */
  unsigned char *diag;             /* [ne] tet10 sub-tets: octahedron diagonal of the step */
  int32_t *posK, *posG;            /* [ne*npe*npe] positions of element entries in K (node
                                      graph; -1 if not coupled) and G (NULL if the same) */
  double t_reasm;                  /* re-assembly time of the current call */
  /* workspace */
  double *u, *uold, *R, *du, *ut, *Hn, *ds;  /* ds [4nn] */
  double *b, *x, *xo;              /* [nn] block right-hand side, solution, previous sweep */
};

void bcs_transport_opts_default(bcs_transport_opts *o) {
  o->max_iter = 20;
  o->tet10_p2 = 0;
  o->reuse_factor = 0;
  const char *dm = getenv("BCS_TRANSPORT_DMP"); /* 0: the plain discretisation (measuring) */
  o->dmp = (dm && dm[0] >= '0' && dm[0] <= '3' && !dm[1]) ? dm[0] - '0' : 0;
  o->rtol = 1e-10;
  o->verbose = getenv("BCS_TRANSPORT_VERBOSE") ? 1 : 0;
}

/* ---------------------------------------------------------------- small helpers */

static int cmp_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

/* Position of column b in CSR row a (binary search; present by construction). */
static int64_t find_in(const int64_t *rp, const int64_t *ci, int64_t a, int64_t b) {
  int64_t lo = rp[a], hi = rp[a + 1] - 1;
  while (lo <= hi) {
    int64_t mid = (lo + hi) / 2;
    if (ci[mid] < b) lo = mid + 1;
    else if (ci[mid] > b) hi = mid - 1;
    else return mid;
  }
  return -1;
}

/* Position of column b in node-graph row a. */
static int64_t find_k(const bcs_transport *T, int64_t a, int64_t b) {
  return find_in(T->rp, T->ci, a, b);
}

static void elem_coords(const bcs_mesh *m, int64_t k, double X[10][3]) {
  for (int i = 0; i < m->npe; i++) {
    int64_t a = m->cells[(int64_t)m->npe * k + i];
    for (int d = 0; d < 3; d++) X[i][d] = m->x[3 * a + d];
  }
}

static int inv3(const double A[9], double B[9]) {
  double det = A[0] * (A[4] * A[8] - A[5] * A[7]) - A[1] * (A[3] * A[8] - A[5] * A[6]) +
               A[2] * (A[3] * A[7] - A[4] * A[6]);
  if (!(det > 0.0) || !isfinite(det)) return -1;
  double id = 1.0 / det;
  B[0] = (A[4] * A[8] - A[5] * A[7]) * id;
  B[1] = (A[2] * A[7] - A[1] * A[8]) * id;
  B[2] = (A[1] * A[5] - A[2] * A[4]) * id;
  B[3] = (A[5] * A[6] - A[3] * A[8]) * id;
  B[4] = (A[0] * A[8] - A[2] * A[6]) * id;
  B[5] = (A[2] * A[3] - A[0] * A[5]) * id;
  B[6] = (A[3] * A[7] - A[4] * A[6]) * id;
  B[7] = (A[1] * A[6] - A[0] * A[7]) * id;
  B[8] = (A[0] * A[4] - A[1] * A[3]) * id;
  return 0;
}

/* Barycentric coordinates of the reference nodes (VTK order). */
static void node_bary(int i, double L[4]) {
  static const int edge[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  for (int j = 0; j < 4; j++) L[j] = 0.0;
  if (i < 4) {
    L[i] = 1.0;
  } else {
    L[edge[i - 4][0]] = 0.5;
    L[edge[i - 4][1]] = 0.5;
  }
}

/* Solve the 4x4 system A x = b in place (partial pivoting); returns -1 if singular. */
static int solve4(double A[4][4], double b[4]) {
  for (int c = 0; c < 4; c++) {
    int piv = c;
    for (int r = c + 1; r < 4; r++)
      if (fabs(A[r][c]) > fabs(A[piv][c])) piv = r;
    if (fabs(A[piv][c]) < 1e-14) return -1;
    if (piv != c) {
      for (int j = 0; j < 4; j++) {
        double t = A[c][j]; A[c][j] = A[piv][j]; A[piv][j] = t;
      }
      double t = b[c]; b[c] = b[piv]; b[piv] = t;
    }
    for (int r = c + 1; r < 4; r++) {
      double f = A[r][c] / A[c][c];
      for (int j = c; j < 4; j++) A[r][j] -= f * A[c][j];
      b[r] -= f * b[c];
    }
  }
  for (int c = 3; c >= 0; c--) {
    for (int j = c + 1; j < 4; j++) b[c] -= A[c][j] * b[j];
    b[c] /= A[c][c];
  }
  return 0;
}

/* ---------------------------------------------------------------- create / destroy */

static void free_pattern(bcs_transport *T);

void bcs_transport_destroy(bcs_transport *T) {
  if (!T) return;
  free_pattern(T);
  free(T->mass); free(T->melem); free(T->wdet);
  free(T->b); free(T->x); free(T->xo);
  free(T->fix); free(T->fixval);
  free(T->u); free(T->uold); free(T->R); free(T->du); free(T->ut); free(T->Hn); free(T->ds);
  free(T);
}

/* Local couplings of the tet10 sub-tet diffusion: a corner with itself and its 3 edge nodes,
 * every pair of edge nodes (the octahedron, all 3 diagonals so the pattern does not depend
 * on the diagonal chosen from the data). */
static int subtet_coupled(int i, int j) {
  static const int edge[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {1, 3}, {2, 3}};
  if (i == j || (i >= 4 && j >= 4)) return 1;
  if (i >= 4) {
    int t = i; i = j; j = t;
  }
  if (j < 4) return 0; /* corner-corner */
  return edge[j - 4][0] == i || edge[j - 4][1] == i;
}

/* Node graph: nodes sharing an element (coupled in it: all element nodes when full, else
 * the tet10 sub-tet couplings), sorted rows, diagonal included, into *rpo, *cio, *nnzo. */
static int build_graph_into(bcs_transport *T, int full, int64_t **rpo, int64_t **cio,
                            int64_t *nnzo, bcs_err *e) {
  const bcs_mesh *m = T->m;
  int64_t nn = T->nn, ne = T->ne;
  int npe = T->npe;
  int64_t *ep = calloc((size_t)nn + 1, sizeof *ep);
  int64_t *el = malloc(sizeof *el * (size_t)(ne * npe > 0 ? ne * npe : 1));
  int64_t *mark = malloc(sizeof *mark * (size_t)nn);
  int64_t *rp = calloc((size_t)nn + 1, sizeof *rp), *ci = NULL;
  *rpo = rp;
  *cio = NULL;
  if (!ep || !el || !mark || !rp) {
    free(ep); free(el); free(mark);
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory building the node graph (%lld nodes)",
                    (long long)nn);
  }
  for (int64_t k = 0; k < ne; k++)
    for (int i = 0; i < npe; i++) ep[m->cells[npe * k + i] + 1]++;
  for (int64_t a = 0; a < nn; a++) ep[a + 1] += ep[a];
  {
    int64_t *fill = malloc(sizeof *fill * (size_t)(nn > 0 ? nn : 1));
    if (!fill) {
      free(ep); free(el); free(mark);
      return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (node graph)");
    }
    memcpy(fill, ep, sizeof *fill * (size_t)nn);
    for (int64_t k = 0; k < ne; k++)
      for (int i = 0; i < npe; i++) el[fill[m->cells[npe * k + i]]++] = k;
    free(fill);
  }
  for (int64_t a = 0; a < nn; a++) mark[a] = -1;
  for (int pass = 0; pass < 2; pass++) {
    for (int64_t a = 0; a < nn; a++) {
      int64_t cnt = 0, base = pass ? rp[a] : 0;
      for (int64_t q = ep[a]; q < ep[a + 1]; q++) {
        const int64_t *cell = m->cells + npe * el[q];
        int ia = 0;
        while (ia < npe - 1 && cell[ia] != a) ia++;
        for (int j = 0; j < npe; j++) {
          int64_t b = cell[j];
          if (!full && !subtet_coupled(ia, j)) continue;
          if (mark[b] != a) {
            mark[b] = a;
            if (pass) ci[base + cnt] = b;
            cnt++;
          }
        }
      }
      if (cnt == 0) { /* isolated node: keep a diagonal so the matrix stays regular */
        if (pass) ci[base] = a;
        cnt = 1;
      }
      if (!pass) rp[a + 1] = cnt;
      else qsort(ci + base, (size_t)cnt, sizeof *ci, cmp_i64);
    }
    if (!pass) {
      for (int64_t a = 0; a < nn; a++) rp[a + 1] += rp[a];
      *nnzo = rp[nn];
      ci = malloc(sizeof *ci * (size_t)*nnzo);
      *cio = ci;
      if (!ci) {
        free(ep); free(el); free(mark);
        return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (node graph, %lld entries)",
                        (long long)*nnzo);
      }
      for (int64_t a = 0; a < nn; a++) mark[a] = -1;
    }
  }
  free(ep); free(el); free(mark);
  return BCS_OK;
}

static int build_graph(bcs_transport *T, bcs_err *e) {
  return build_graph_into(T, T->pattern_full, &T->rp, &T->ci, &T->nnzn, e);
}

/* int pattern of the node graph for bcs_linsolve (symmetric: CSR == CSC), diagonal map. */
static int build_blocks(bcs_transport *T, bcs_err *e) {
  int64_t nn = T->nn;
  T->ndof = 2 * nn;
  if (T->nnzn > 2147483647 || nn > 2147483646)
    return bcs_fail(e, BCS_EINPUT, "transport: mesh too large for 32-bit sparse indices "
                    "(%lld graph entries)", (long long)T->nnzn);
  T->Ap = malloc(sizeof *T->Ap * (size_t)(nn + 1));
  T->Ai = malloc(sizeof *T->Ai * (size_t)T->nnzn);
  T->dk = malloc(sizeof *T->dk * (size_t)nn);
  T->J[0] = calloc((size_t)T->nnzn, sizeof(double));
  T->J[1] = calloc((size_t)T->nnzn, sizeof(double));
  T->b = malloc(sizeof(double) * (size_t)nn);
  T->x = malloc(sizeof(double) * (size_t)nn);
  T->xo = malloc(sizeof(double) * (size_t)nn);
  if (!T->Ap || !T->Ai || !T->dk || !T->J[0] || !T->J[1] || !T->b || !T->x || !T->xo)
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (Jacobian blocks, %lld entries)",
                    (long long)T->nnzn);
  for (int64_t a = 0; a <= nn; a++) T->Ap[a] = (int)T->rp[a];
  for (int64_t k = 0; k < T->nnzn; k++) T->Ai[k] = (int)T->ci[k];
  for (int64_t a = 0; a < nn; a++) T->dk[a] = find_k(T, a, a);
  for (int f = 0; f < 2; f++) BCS_TRY(bcs_linsolve_create(&T->L[f], (int)nn, T->Ap, T->Ai, e));
  return BCS_OK;
}

/* Storage of the c-dependent path (G and its graph, the sub-tet diagonals). */
static void free_cyt(bcs_transport *T) {
  if (T->rpG != T->rp) free(T->rpG);
  if (T->ciG != T->ci) free(T->ciG);
  free(T->G);
  free(T->diag);
  free(T->posK);
  free(T->posG);
  T->rpG = T->ciG = NULL;
  T->G = NULL;
  T->diag = NULL;
  T->posK = T->posG = NULL;
  T->nnzG = 0;
}

static void free_pattern(bcs_transport *T) {
  free_cyt(T); /* first: G's graph may alias rp/ci */
  bcs_linsolve_destroy(T->L[0]);
  bcs_linsolve_destroy(T->L[1]);
  T->L[0] = T->L[1] = NULL;
  T->have_factor = 0;
  free(T->rp); free(T->ci); free(T->K[0]); free(T->K[1]);
  free(T->dk); free(T->Ap); free(T->Ai); free(T->J[0]); free(T->J[1]);
  /* build_blocks allocates the work vectors too: a re-pattern (mode switch) must not leak
   * them (found by LeakSanitizer, test_transport_space tet10 P2) */
  free(T->b); free(T->x); free(T->xo);
  T->b = T->x = T->xo = NULL;
  T->rp = T->ci = T->dk = NULL;
  T->K[0] = T->K[1] = T->J[0] = T->J[1] = NULL;
  T->Ap = T->Ai = NULL;
}

/* (Re)build graph, diffusion arrays and block solvers for the current diffusion mode. */
static int setup_pattern(bcs_transport *T, bcs_err *e) {
  free_pattern(T);
  T->pattern_full = (T->npe == 4 || T->o.tet10_p2);
  BCS_TRY(build_graph(T, e));
  BCS_TRY(build_blocks(T, e));
  T->K[0] = calloc((size_t)T->nnzn, sizeof(double));
  T->K[1] = calloc((size_t)T->nnzn, sizeof(double));
  if (!T->K[0] || !T->K[1])
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (diffusion matrices)");
  return BCS_OK;
}

static int ensure_pattern(bcs_transport *T, bcs_err *e) {
  int want = (T->npe == 4 || T->o.tet10_p2);
  if (T->rp && want == T->pattern_full) return BCS_OK;
  return setup_pattern(T, e);
}

/* Allocate the c-dependent path's storage on first use (after ensure_pattern): G lives on
 * the full element graph (every node of an element depends on every c of it through the
 * shape functions at the integration points), which for the tet10 sub-tet diffusion is
 * wider than the node graph of the factored blocks; G is only multiplied, never factored. */
static int ensure_cyt(bcs_transport *T, bcs_err *e) {
  if (T->G) return BCS_OK;
  if (T->pattern_full) {
    T->rpG = T->rp;
    T->ciG = T->ci;
    T->nnzG = T->nnzn;
  } else {
    int s = build_graph_into(T, 1, &T->rpG, &T->ciG, &T->nnzG, e);
    if (s) {
      free_cyt(T);
      return s;
    }
  }
  if (T->nnzG > 2147483647) {
    free_cyt(T);
    return bcs_fail(e, BCS_EINPUT, "transport: mesh too large for 32-bit sparse indices "
                    "(%lld element-graph entries)", (long long)T->nnzG);
  }
  size_t npe2 = (size_t)T->npe * (size_t)T->npe;
  T->G = calloc((size_t)T->nnzG, sizeof *T->G);
  T->diag = calloc((size_t)T->ne, 1);
  T->posK = malloc(sizeof *T->posK * npe2 * (size_t)T->ne);
  if (!T->pattern_full) T->posG = malloc(sizeof *T->posG * npe2 * (size_t)T->ne);
  if (!T->G || !T->diag || !T->posK || (!T->pattern_full && !T->posG)) {
    free_cyt(T);
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (cytokine-migration block, "
                    "%lld entries)", (long long)T->nnzG);
  }
  /* the re-assembly runs at every Newton residual: no binary searches there */
  const bcs_mesh *m = T->m;
  for (int64_t k = 0; k < T->ne; k++) {
    const int64_t *cell = m->cells + (int64_t)T->npe * k;
    int32_t *pk = T->posK + npe2 * (size_t)k, *pg = T->posG ? T->posG + npe2 * (size_t)k : NULL;
    for (int i = 0; i < T->npe; i++)
      for (int j = 0; j < T->npe; j++) {
        int coupled = T->pattern_full || subtet_coupled(i, j);
        pk[T->npe * i + j] = coupled ? (int32_t)find_k(T, cell[i], cell[j]) : -1;
        if (pg) pg[T->npe * i + j] = (int32_t)find_in(T->rpG, T->ciG, cell[i], cell[j]);
      }
  }
  return BCS_OK;
}

/* Lumped masses (row-sum tet4, HRZ tet10), w*detJ at the diffusion points. */
static int build_mass(bcs_transport *T, bcs_err *e) {
  const bcs_mesh *m = T->m;
  int npe = T->npe;
  bcs_quad qm;
  if (bcs_quad_tet(npe == 4 ? 2 : 5, &qm))
    return bcs_fail(e, BCS_ENUM, "transport: no quadrature rule for the mass matrix");
  double Nm[64][10], dNm[64][10][3];
  if (qm.n > 64) return bcs_fail(e, BCS_ENUM, "transport: mass rule has too many points");
  for (int g = 0; g < qm.n; g++) bcs_shape_tet(npe, qm.xi[g], Nm[g], dNm[g]);
  for (int64_t k = 0; k < T->ne; k++) {
    double X[10][3], dNdX[10][3];
    elem_coords(m, k, X);
    double me[10] = {0}, vol = 0.0, sum = 0.0;
    for (int g = 0; g < qm.n; g++) {
      double dj = bcs_grad_tet(npe, (const double(*)[3])X, (const double(*)[3])dNm[g], dNdX);
      if (!(dj > 0.0))
        return bcs_fail(e, BCS_EMESH, "transport: element %lld (region %d) is inverted or "
                        "degenerate (det J = %g): fix the mesh", (long long)k, m->region[k], dj);
      double w = qm.w[g] * dj;
      vol += w;
      for (int i = 0; i < npe; i++) me[i] += (npe == 4 ? Nm[g][i] : Nm[g][i] * Nm[g][i]) * w;
    }
    for (int i = 0; i < npe; i++) sum += me[i];
    for (int i = 0; i < npe; i++) {
      double mi = npe == 4 ? me[i] : me[i] * vol / sum;
      T->melem[npe * k + i] = mi;
      T->mass[m->cells[npe * k + i]] += mi;
    }
    for (int g = 0; g < T->nqp; g++) {
      double dj = bcs_grad_tet(npe, (const double(*)[3])X, (const double(*)[3])T->dN[g], dNdX);
      if (!(dj > 0.0))
        return bcs_fail(e, BCS_EMESH, "transport: element %lld (region %d) is inverted at an "
                        "integration point (det J = %g): fix the mesh", (long long)k,
                        m->region[k], dj);
      T->wdet[T->nqp * k + g] = T->qw[g] * dj;
    }
  }
  return BCS_OK;
}

int bcs_transport_create(bcs_transport **Tp, const bcs_mesh *m, const bcs_params *p, bcs_err *e) {
  *Tp = NULL;
  if (!m || (m->npe != 4 && m->npe != 10) || m->nnodes <= 0 || m->nelem <= 0)
    return bcs_fail(e, BCS_EINPUT, "transport: mesh must be non-empty tet4 or tet10 (npe = %d)",
                    m ? m->npe : -1);
  if (!(p->rho_phys > 0.0) || !(p->c_max > 0.0))
    return bcs_fail(e, BCS_EINPUT, "transport: rho_phys (%g) and c_max (%g) must be positive "
                    "(they scale the unknowns)", p->rho_phys, p->c_max);
  bcs_transport *T = calloc(1, sizeof *T);
  if (!T) return bcs_fail(e, BCS_ENOMEM, "transport: out of memory");
  T->m = m;
  T->p = *p;
  bcs_transport_opts_default(&T->o);
  T->use_G = 1;
  T->npe = m->npe;
  T->nn = m->nnodes;
  T->ne = m->nelem;
  int st;
  bcs_quad q;
  if (bcs_quad_tet(2, &q) || q.n > NQP_MAX) {
    bcs_transport_destroy(T);
    return bcs_fail(e, BCS_ENUM, "transport: degree-2 tet rule unavailable or has > %d points",
                    NQP_MAX);
  }
  T->nqp = q.n;
  for (int g = 0; g < q.n; g++) {
    T->qw[g] = q.w[g];
    bcs_shape_tet(T->npe, q.xi[g], T->N[g], T->dN[g]);
  }
  for (int i = 0; i < 4; i++) {
    double best = -1.0;
    for (int g = 0; g < q.n; g++) {
      double Lg[4] = {1.0 - q.xi[g][0] - q.xi[g][1] - q.xi[g][2], q.xi[g][0], q.xi[g][1],
                      q.xi[g][2]};
      if (Lg[i] > best) {
        best = Lg[i];
        T->gcorner[i] = g;
      }
    }
  }
  /* qp -> node extrapolation: linear field through the 4 points, in barycentrics */
  if (q.n == 4) {
    for (int i = 0; i < T->npe; i++) {
      double Ln[4];
      node_bary(i, Ln);
      /* E[i][g] = sum_j Ln[j] (A^-1)[j][g] with A[g][j] = L_j(xi_g): solve A^T y = Ln */
      double At[4][4];
      for (int g = 0; g < 4; g++) {
        double Lg[4] = {1.0 - q.xi[g][0] - q.xi[g][1] - q.xi[g][2], q.xi[g][0], q.xi[g][1],
                        q.xi[g][2]};
        for (int j = 0; j < 4; j++) At[j][g] = Lg[j];
      }
      double y[4] = {Ln[0], Ln[1], Ln[2], Ln[3]};
      if (solve4(At, y)) {
        bcs_transport_destroy(T);
        return bcs_fail(e, BCS_ENUM, "transport: degree-2 rule points are coplanar");
      }
      for (int g = 0; g < 4; g++) T->E[i][g] = y[g];
    }
  } else {
    for (int i = 0; i < T->npe; i++)
      for (int g = 0; g < q.n; g++) T->E[i][g] = 1.0 / q.n;
  }
  size_t nn = (size_t)T->nn;
  T->mass = calloc(nn, sizeof *T->mass);
  T->melem = calloc((size_t)(T->ne * T->npe), sizeof *T->melem);
  T->wdet = calloc((size_t)(T->ne * T->nqp), sizeof *T->wdet);
  T->fix = calloc(2 * nn, 1);
  T->fixval = calloc(2 * nn, sizeof *T->fixval);
  T->u = malloc(2 * nn * sizeof *T->u);
  T->uold = malloc(2 * nn * sizeof *T->uold);
  T->R = malloc(2 * nn * sizeof *T->R);
  T->du = malloc(2 * nn * sizeof *T->du);
  T->ut = malloc(2 * nn * sizeof *T->ut);
  T->Hn = malloc(nn * sizeof *T->Hn);
  T->ds = malloc(4 * nn * sizeof *T->ds);
  if (!T->mass || !T->melem || !T->wdet || !T->fix || !T->fixval || !T->u || !T->uold || !T->R ||
      !T->du || !T->ut || !T->Hn || !T->ds) {
    bcs_transport_destroy(T);
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (%lld nodes)", (long long)nn);
  }
  if ((st = build_mass(T, e)) || (st = setup_pattern(T, e))) {
    bcs_transport_destroy(T);
    return st;
  }
  /* default Dirichlet: clamp nodes, rho = rho_phys, c = 0 */
  for (int64_t t = 0; t < m->ntri; t++) {
    if (m->tri_tag[t] != BCS_FACE_CLAMP) continue;
    for (int i = 0; i < m->tri_npe; i++) {
      int64_t a = m->tris[(int64_t)m->tri_npe * t + i];
      T->fix[2 * a] = T->fix[2 * a + 1] = 1;
      T->fixval[2 * a] = 1.0;
      T->fixval[2 * a + 1] = 0.0;
    }
  }
  *Tp = T;
  return BCS_OK;
}

void bcs_transport_set_params(bcs_transport *T, const bcs_params *p) {
  T->p = *p;
  T->have_factor = 0;
}
void bcs_transport_set_opts(bcs_transport *T, const bcs_transport_opts *o) {
  T->o = *o;
  T->have_factor = 0;
}
void bcs_transport_drop_factor(bcs_transport *T) { T->have_factor = 0; }

int bcs_transport_set_dirichlet(bcs_transport *T, const unsigned char *fixed,
                                const double *values, bcs_err *e) {
  (void)e;
  double sc[2] = {T->p.rho_phys, T->p.c_max};
  T->have_factor = 0;
  for (int64_t i = 0; i < 2 * T->nn; i++) {
    T->fix[i] = fixed ? (fixed[i] != 0) : 0;
    T->fixval[i] = values ? values[i] / sc[i & 1] : ((i & 1) ? 0.0 : 1.0);
  }
  return BCS_OK;
}

int bcs_transport_nqp(const bcs_transport *T) { return T->nqp; }
const double *bcs_transport_lumped_mass(const bcs_transport *T) { return T->mass; }

/* ---------------------------------------------------------------- assembly */

/* Sub-tetrahedra of a tet10 (VTK order) for the P1-on-sub-tets diffusion: 4 corner tets
 * and the inner octahedron (midpoints 4..9) cut along one of its 3 diagonals (4-9, 5-7,
 * 6-8: the shortest, first on ties), 4 tets around it. */
static const int SUB_CORNER[4][4] = {{0, 4, 6, 7}, {4, 1, 5, 8}, {6, 5, 2, 9}, {7, 8, 9, 3}};
static const int OCT_DIAG[3][2] = {{4, 9}, {5, 7}, {6, 8}};
static const int OCT_RING[3][4] = {{5, 6, 7, 8}, {4, 6, 9, 8}, {4, 5, 9, 7}};

/* Add the P1 stiffness of sub-tet nodes sub[4] with coefficient tensors A[f][9] into Ke,
 * for the fields f < nf. */
static int subtet_add(const double X[10][3], const int sub[4], const double A[2][9], int nf,
                      double Ke[2][10][10]) {
  static const double dL[4][3] = {{-1, -1, -1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  double Xs[4][3], G[4][3];
  for (int i = 0; i < 4; i++)
    for (int d = 0; d < 3; d++) Xs[i][d] = X[sub[i]][d];
  double dj = bcs_grad_tet(4, (const double(*)[3])Xs, dL, G);
  if (!(fabs(dj) > 0.0) || !isfinite(dj)) return -1;
  double w = fabs(dj) / 6.0;
  for (int f = 0; f < nf; f++)
    for (int i = 0; i < 4; i++) {
      double v[3];
      for (int r = 0; r < 3; r++)
        v[r] = A[f][3 * r] * G[i][0] + A[f][3 * r + 1] * G[i][1] + A[f][3 * r + 2] * G[i][2];
      for (int j = 0; j < 4; j++)
        Ke[f][sub[i]][sub[j]] += w * (v[0] * G[j][0] + v[1] * G[j][1] + v[2] * G[j][2]);
    }
  return 0;
}

/* The P1 diffusion of the sub-tet sub[4] applied to the element-local field ul[10] with the
 * (symmetric) tensor A: out[sub[i]] += w_s (A grad_s u) . grad_s L_i, i.e. the sub-tet's
 * part of (K(A) u)_a.  Used for d(R_rho)/dc (the coefficient D multiplies it). */
static void subtet_flux(const double X[10][3], const int sub[4], const double A[9],
                        const double ul[10], double out[10]) {
  static const double dL[4][3] = {{-1, -1, -1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  double Xs[4][3], G[4][3];
  for (int i = 0; i < 4; i++)
    for (int d = 0; d < 3; d++) Xs[i][d] = X[sub[i]][d];
  double dj = bcs_grad_tet(4, (const double(*)[3])Xs, dL, G);
  double w = fabs(dj) / 6.0, gu[3] = {0.0, 0.0, 0.0}, v[3];
  for (int i = 0; i < 4; i++)
    for (int d = 0; d < 3; d++) gu[d] += G[i][d] * ul[sub[i]];
  for (int r = 0; r < 3; r++) v[r] = A[3 * r] * gu[0] + A[3 * r + 1] * gu[1] + A[3 * r + 2] * gu[2];
  for (int i = 0; i < 4; i++) out[sub[i]] += w * (v[0] * G[i][0] + v[1] * G[i][1] + v[2] * G[i][2]);
}

/* What assemble() builds: both diffusion matrices (once per call of the step), or K[0] and
 * G at a Newton iterate (the c-dependent path, from residual()). */
enum { ASM_BOTH = 0, ASM_RHO_G = 1 };

/* Diffusion matrices K[0] (D_rho(phi, c) C^-1), K[1] (D_c C^-1) in the node graph, from the
 * call's C (T->Cq) and phi (T->phiq) at the integration points.
 *   u == NULL: D_rho(phi) = bcs_D_rho(phi, c = 0) (d_rho_cyt == 0: the default path);
 *   u != NULL: D_rho(phi, c_g) with c_g = max(0, sum_b N_b(xi_g) c_b) interpolated from
 *              the scaled iterate u (interleaved, 2 nn) with the element's shape functions.
 *   what == ASM_RHO_G (needs u): K[0] only, and G = d(R_rho)/d(u_c) on the full element
 *              graph: G_ab = sum_g dD/dc(xi_g) c_max N_b(xi_g) [(K_g(C^-1) u_rho)]_a, where
 *              K_g(C^-1) u_rho is the element's diffusion at g with unit coefficient.
 * tet4, and tet10 with opts.tet10_p2: Galerkin with the 4-point rule.  tet10 default: P1
 * on the 8 sub-tets through the 10 nodes (an M-matrix on non-obtuse sub-tets, so rho, c
 * stay non-negative; P2 Galerkin has positive off-diagonal entries and undershoots
 * unresolved fronts by several % of rho_phys), with D C^-1 of the nearest integration
 * point on each corner sub-tet and the weighted mean of the 4 points on the octahedron;
 * c enters D the same way (c at the nearest point on a corner sub-tet, D(phi_g, c_g) C_g^-1
 * averaged on the octahedron), so G couples each sub-tet node with all 10 element nodes.
 * The octahedron diagonal is chosen from the rho coefficient: with u == NULL from D(phi);
 * with u != NULL at ASM_BOTH (called with u = the step's old values) from D(phi, c_old),
 * stored per element and reused by every ASM_RHO_G of the step, so that the residual stays
 * smooth in c within a step (a data-dependent diagonal switching between Newton iterates
 * would make it discontinuous).  With d_rho_cyt = 0 every path gives the same bits. */
static int assemble(bcs_transport *T, const double *u, int what, bcs_err *e) {
  const bcs_mesh *m = T->m;
  const double *C_qp = T->Cq, *phi_qp = T->phiq;
  const double sc = T->p.c_max;
  int npe = T->npe, nqp = T->nqp;
  int subtet = (npe == 10 && !T->o.tet10_p2);
  int nf = what == ASM_RHO_G ? 1 : 2; /* fields assembled */
  int wantG = what == ASM_RHO_G;
  memset(T->K[0], 0, sizeof(double) * (size_t)T->nnzn);
  if (nf == 2) memset(T->K[1], 0, sizeof(double) * (size_t)T->nnzn);
  if (wantG) memset(T->G, 0, sizeof(double) * (size_t)T->nnzG);
  for (int64_t k = 0; k < T->ne; k++) {
    double X[10][3], dNdX[10][3], Ke[2][10][10], Aq[NQP_MAX][2][9];
    double Ci[NQP_MAX][9], dDc[NQP_MAX], ur[10], Ge[10][10];
    const int64_t *cell = m->cells + (int64_t)npe * k;
    int anyG = 0;
    if (npe == 4) { /* only the 4x4 part is used */
      for (int f = 0; f < 2; f++)
        for (int i = 0; i < 4; i++)
          for (int j = 0; j < 4; j++) Ke[f][i][j] = 0.0;
    } else {
      memset(Ke, 0, sizeof Ke);
    }
    elem_coords(m, k, X);
    if (wantG) {
      for (int i = 0; i < npe; i++)
        for (int j = 0; j < npe; j++) Ge[i][j] = 0.0;
      for (int i = 0; i < npe; i++) ur[i] = u[2 * cell[i]];
    }
    for (int g = 0; g < nqp; g++) {
      int64_t ig = (int64_t)nqp * k + g;
      double *Cig = Ci[g];
      for (int r = 0; r < 9; r++) Cig[r] = (r % 4 == 0) ? 1.0 : 0.0;
      if (C_qp && inv3(C_qp + 9 * ig, Cig))
        return bcs_fail(e, BCS_ENUM, "transport: C at element %lld point %d (region %d) has "
                        "det <= 0 or is not finite: inverted element", (long long)k, g,
                        m->region[k]);
      double phi = phi_qp ? phi_qp[ig] : 1.0;
      double Dr, Dc = T->p.D_c;
      dDc[g] = 0.0;
      if (u) {
        double cg = 0.0;
        for (int i = 0; i < npe; i++) cg += T->N[g][i] * u[2 * cell[i] + 1];
        cg *= sc;
        if (cg < 0.0) cg = 0.0;
        Dr = bcs_D_rho(&T->p, phi, cg, NULL, &dDc[g]);
        dDc[g] *= sc; /* per scaled c */
        if (dDc[g] != 0.0) anyG = 1;
      } else {
        Dr = bcs_D_rho(&T->p, phi, 0.0, NULL, NULL);
      }
      if (!isfinite(Dr) || Dr < 0.0)
        return bcs_fail(e, BCS_ENUM, "transport: D_rho(phi = %g) = %g at element %lld point %d "
                        "is negative or not finite", phi, Dr, (long long)k, g);
      for (int r = 0; r < 9; r++) Aq[g][0][r] = Dr * Cig[r];
      if (nf == 2)
        for (int r = 0; r < 9; r++) Aq[g][1][r] = Dc * Cig[r];
      if (subtet) continue;
      /* tet4: constant gradients (dN[g] is the same for every g: same bits) */
      if (npe != 4 || g == 0)
        bcs_grad_tet(npe, (const double(*)[3])X, (const double(*)[3])T->dN[g], dNdX);
      double w = T->wdet[ig];
      for (int f = 0; f < nf; f++)
        for (int i = 0; i < npe; i++) {
          const double *A = Aq[g][f];
          double v[3];
          for (int r = 0; r < 3; r++)
            v[r] = A[3 * r] * dNdX[i][0] + A[3 * r + 1] * dNdX[i][1] + A[3 * r + 2] * dNdX[i][2];
          for (int j = 0; j < npe; j++)
            Ke[f][i][j] += w * (v[0] * dNdX[j][0] + v[1] * dNdX[j][1] + v[2] * dNdX[j][2]);
        }
      if (wantG && dDc[g] != 0.0) {
        double gu[3] = {0.0, 0.0, 0.0}, v[3];
        for (int j = 0; j < npe; j++)
          for (int d = 0; d < 3; d++) gu[d] += dNdX[j][d] * ur[j];
        for (int r = 0; r < 3; r++)
          v[r] = Cig[3 * r] * gu[0] + Cig[3 * r + 1] * gu[1] + Cig[3 * r + 2] * gu[2];
        for (int i = 0; i < npe; i++) {
          double fa = w * dDc[g] * (v[0] * dNdX[i][0] + v[1] * dNdX[i][1] + v[2] * dNdX[i][2]);
          for (int j = 0; j < npe; j++) Ge[i][j] += fa * T->N[g][j];
        }
      }
    }
    if (subtet) {
      int bad = 0;
      for (int i = 0; i < 4; i++)
        bad |= subtet_add((const double(*)[3])X, SUB_CORNER[i],
                          (const double(*)[9])Aq[T->gcorner[i]], nf, Ke);
      double Am[2][9] = {{0}}, ws = 0.0;
      for (int g = 0; g < nqp; g++) ws += T->wdet[(int64_t)nqp * k + g];
      for (int g = 0; g < nqp; g++) {
        double wg = T->wdet[(int64_t)nqp * k + g] / ws;
        for (int f = 0; f < nf; f++)
          for (int r = 0; r < 9; r++) Am[f][r] += wg * Aq[g][f][r];
      }
      /* diagonal: the one whose octahedron stiffness (field rho) has the smallest positive
       * off-diagonal entry (most M-matrix-like; on Kuhn meshes it restores the congruent
       * red refinement), then the shortest, then the first; at ASM_RHO_G the step's */
      double Ko[3][2][10][10];
      int dbest = 0, d0 = 0, d1 = 3;
      if (what == ASM_RHO_G) {
        dbest = d0 = T->diag[k];
        d1 = d0 + 1;
      }
      double pbest = INFINITY, lbest = INFINITY;
      for (int d = d0; d < d1; d++) {
        memset(Ko[d], 0, sizeof Ko[d]);
        for (int r = 0; r < 4; r++) {
          int sub[4] = {OCT_DIAG[d][0], OCT_DIAG[d][1], OCT_RING[d][r], OCT_RING[d][(r + 1) % 4]};
          bad |= subtet_add((const double(*)[3])X, sub, (const double(*)[9])Am, nf, Ko[d]);
        }
        if (what == ASM_RHO_G) continue;
        double pos = 0.0, dscale = 0.0, l2 = 0.0;
        for (int i = 4; i < 10; i++) {
          if (Ko[d][0][i][i] > dscale) dscale = Ko[d][0][i][i];
          for (int j = 4; j < 10; j++)
            if (j != i && Ko[d][0][i][j] > pos) pos = Ko[d][0][i][j];
        }
        pos = pos > 1e-12 * dscale ? pos : 0.0;
        for (int c = 0; c < 3; c++) {
          double dx = X[OCT_DIAG[d][0]][c] - X[OCT_DIAG[d][1]][c];
          l2 += dx * dx;
        }
        if (pos < pbest || (pos == pbest && l2 < lbest * (1.0 - 1e-12))) {
          pbest = pos;
          lbest = l2;
          dbest = d;
        }
      }
      if (u && what == ASM_BOTH) T->diag[k] = (unsigned char)dbest;
      for (int f = 0; f < nf; f++)
        for (int i = 4; i < 10; i++)
          for (int j = 4; j < 10; j++) Ke[f][i][j] += Ko[dbest][f][i][j];
      if (bad)
        return bcs_fail(e, BCS_EMESH, "transport: element %lld (region %d) has a degenerate "
                        "sub-tetrahedron: fix the mesh", (long long)k, m->region[k]);
      if (wantG && anyG) {
        /* corner sub-tets: coefficient of point gcorner[i] */
        for (int i = 0; i < 4; i++) {
          int g = T->gcorner[i];
          if (dDc[g] == 0.0) continue;
          double rv[10] = {0};
          subtet_flux((const double(*)[3])X, SUB_CORNER[i], Ci[g], ur, rv);
          for (int a = 0; a < 10; a++) {
            if (rv[a] == 0.0) continue;
            double fa = dDc[g] * rv[a];
            for (int b = 0; b < 10; b++) Ge[a][b] += fa * T->N[g][b];
          }
        }
        /* octahedron: weighted mean of the 4 points */
        for (int g = 0; g < nqp; g++) {
          if (dDc[g] == 0.0) continue;
          double wg = T->wdet[(int64_t)nqp * k + g] / ws, rv[10] = {0};
          for (int r = 0; r < 4; r++) {
            int sub[4] = {OCT_DIAG[dbest][0], OCT_DIAG[dbest][1], OCT_RING[dbest][r],
                          OCT_RING[dbest][(r + 1) % 4]};
            subtet_flux((const double(*)[3])X, sub, Ci[g], ur, rv);
          }
          for (int a = 4; a < 10; a++) {
            double fa = wg * dDc[g] * rv[a];
            for (int b = 0; b < 10; b++) Ge[a][b] += fa * T->N[g][b];
          }
        }
      }
    }
    int Gsame = wantG && anyG && T->pattern_full; /* G on the node graph: same positions */
    const int32_t *pk = T->posK ? T->posK + (int64_t)npe * npe * k : NULL;
    for (int i = 0; i < npe; i++)
      for (int j = 0; j < npe; j++) {
        if (!T->pattern_full && !subtet_coupled(i, j)) continue; /* Ke is 0 there */
        int64_t kk = pk ? pk[npe * i + j] : find_k(T, cell[i], cell[j]);
        T->K[0][kk] += Ke[0][i][j];
        if (nf == 2) T->K[1][kk] += Ke[1][i][j];
        if (Gsame) T->G[kk] += Ge[i][j];
      }
    if (wantG && anyG && !Gsame) {
      const int32_t *pg = T->posG + (int64_t)npe * npe * k;
      for (int i = 0; i < npe; i++)
        for (int j = 0; j < npe; j++) T->G[pg[npe * i + j]] += Ge[i][j];
    }
  }
  return BCS_OK;
}

/* Per call: the diffusion matrices from the call's C and phi (and, on the c-dependent path,
 * with c from the old values, which fixes the tet10 octahedron diagonals of the step). */
static int assemble_K(bcs_transport *T, const double *C_qp, const double *phi_qp, bcs_err *e) {
  T->Cq = C_qp;
  T->phiq = phi_qp;
  T->cyt = (T->p.d_rho_cyt != 0.0 || T->force_cyt);
  if (T->cyt) BCS_TRY(ensure_cyt(T, e));
  BCS_TRY(assemble(T, T->cyt ? T->uold : NULL, ASM_BOTH, e));
  if (T->o.dmp && (T->npe == 4 || !T->o.tet10_p2)) { /* P1 (sub-)tets only: P2 Galerkin
                                                          has positive entries by design */
    /* K_rho (opts.dmp bit 1) only where it does not depend on c: on the c-dependent path it
     * is re-assembled at every residual and G would have to follow the sign pattern */
    T->upwinded[0] = T->upwinded[1] = 0;
    if ((T->o.dmp & 1) && !T->cyt)
      T->upwinded[0] = bcs_transport_dmp_fix(T->rp, T->ci, T->nn, T->K[0]);
    if (T->o.dmp & 2) T->upwinded[1] = bcs_transport_dmp_fix(T->rp, T->ci, T->nn, T->K[1]);
    if (T->o.verbose)
      fprintf(stderr, "transport: discrete upwinding moved %lld (rho) and %lld (c) of %lld "
              "entries\n", (long long)T->upwinded[0], (long long)T->upwinded[1],
              (long long)T->nnzn);
  }
  return BCS_OK;
}

/* Discrete upwinding of a symmetric diffusion matrix (Kuzmin, "On the design of general-
 * purpose flux limiters for finite element schemes", J. Comput. Phys. 219, 2006; the "L = K
 * + D" of algebraic flux correction): every positive off-diagonal K_ab (an edge whose
 * element angles are obtuse, or C^-1 strongly anisotropic) is moved onto the diagonals,
 * K_ab = K_ba = 0, K_aa += K_ab, K_bb += K_ab.  Row sums (and, K symmetric, column sums)
 * are unchanged, so mass is conserved and constants stay in the kernel; the result has
 * non-positive off-diagonals, so M/dt + K is an M-matrix with the lumped mass and backward
 * Euler keeps rho, c non-negative under non-negative data (a discrete maximum principle).
 * The added operator is the graph Laplacian of the removed entries: diffusion of order
 * K_ab h^2 along those edges only; where K already has the sign pattern nothing changes
 * (Kuhn meshes, the convergence tests).  Returns the number of entries moved (both
 * triangles). */
int64_t bcs_transport_dmp_fix(const int64_t *rp, const int64_t *ci, int64_t nn, double *K) {
  int64_t moved = 0;
  for (int64_t a = 0; a < nn; a++) {
    int64_t kd = -1;
    double add = 0.0;
    for (int64_t k = rp[a]; k < rp[a + 1]; k++) {
      if (ci[k] == a) {
        kd = k;
      } else if (K[k] > 0.0) {
        add += K[k];
        K[k] = 0.0;
        moved++;
      }
    }
    if (kd >= 0) K[kd] += add;
  }
  return moved;
}

static void nodal_H(bcs_transport *T, const double *Je) {
  for (int64_t a = 0; a < T->nn; a++) T->Hn[a] = bcs_H(&T->p, Je ? Je[a] : 1.0, NULL);
}

/* Full residual R(u) (Dirichlet rows not modified) and nodal source Jacobians (scaled).
 * Returns per-field scaled residual max over free rows in res[2], the 2-norm^2 in *n2. */
static void residual(bcs_transport *T, double dt, const double *u, double res[2], double *n2) {
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  res[0] = res[1] = 0.0;
  if (T->cyt) { /* K[0] = K_rho(c(u)) and G at this iterate */
    double t0 = bcs_wtime();
    int s = assemble(T, u, ASM_RHO_G, NULL); /* cannot fail after the call's ASM_BOTH
                                                  (same C, phi; D(phi, c) >= D(phi, 0)) */
    T->t_reasm += bcs_wtime() - t0;
    if (s) {
      res[0] = res[1] = *n2 = NAN; /* the Newton loop stops on NaN */
      return;
    }
  }
  double s2 = 0.0;
  for (int64_t a = 0; a < T->nn; a++) {
    double s[2], ds[4];
    bcs_sources(&T->p, u[2 * a] * sr, u[2 * a + 1] * sc, T->Hn[a], s, ds);
    double ma = T->mass[a];
    for (int f = 0; f < 2; f++) {
      double Ku = 0.0;
      const double *K = T->K[f];
      for (int64_t k = T->rp[a]; k < T->rp[a + 1]; k++) Ku += K[k] * u[2 * T->ci[k] + f];
      double r = ma * (u[2 * a + f] - T->uold[2 * a + f]) / dt + Ku -
                 ma * s[f] / (f ? sc : sr);
      T->R[2 * a + f] = r;
      if (!T->fix[2 * a + f]) {
        double rs = fabs(r) * dt / ma;
        if (!(rs <= res[f])) res[f] = rs; /* propagates NaN */
        s2 += rs * rs;
      }
    }
    /* scaled Jacobian of -m s/scale: [[drr, drc sc/sr], [dcr sr/sc, dcc]] */
    T->ds[4 * a + 0] = ds[0];
    T->ds[4 * a + 1] = ds[1] * sc / sr;
    T->ds[4 * a + 2] = ds[2] * sr / sc;
    T->ds[4 * a + 3] = ds[3];
  }
  *n2 = s2;
}

/* Diagonal blocks J_ff = M/dt + K_f - M ds_ff; Dirichlet rows AND columns -> identity
 * (exact: the Newton update vanishes at fixed DOFs), keeping the blocks symmetric. */
static void fill_jacobian(bcs_transport *T, double dt) {
  for (int f = 0; f < 2; f++) {
    double *J = T->J[f];
    memcpy(J, T->K[f], sizeof(double) * (size_t)T->nnzn);
    for (int64_t a = 0; a < T->nn; a++) {
      double ma = T->mass[a];
      J[T->dk[a]] += ma / dt - ma * T->ds[4 * a + 3 * f];
    }
    for (int64_t a = 0; a < T->nn; a++) {
      if (T->fix[2 * a + f]) {
        for (int64_t k = T->rp[a]; k < T->rp[a + 1]; k++) J[k] = 0.0;
        J[T->dk[a]] = 1.0;
      } else {
        for (int64_t k = T->rp[a]; k < T->rp[a + 1]; k++)
          if (T->fix[2 * T->ci[k] + f]) J[k] = 0.0;
      }
    }
  }
}

static int factor(bcs_transport *T, bcs_err *e) {
  for (int f = 0; f < 2; f++) {
    int st = bcs_linsolve_factor(T->L[f], T->J[f], e);
    if (st)
      return bcs_err_context(e, "transport: %s Jacobian block (reduce the time step)",
                             f ? "cytokine" : "fibroblast");
  }
  return BCS_OK;
}

/* Solve J du = -R by block Gauss-Seidel (c block first).  Returns the number of sweeps, or
 * -1 with e set on failure. */
static int solve(bcs_transport *T, double dt, bcs_err *e) {
  const int64_t nn = T->nn;
  double *du = T->du, *b = T->b, *x = T->x;
  for (int64_t i = 0; i < 2 * nn; i++) du[i] = 0.0;
  int sweep;
  double chg = INFINITY;
  for (sweep = 1; sweep <= 30; sweep++) {
    /* c: J_cc x_c = -R_c - D_cr x_r */
    for (int64_t a = 0; a < nn; a++)
      b[a] = T->fix[2 * a + 1] ? 0.0
                               : -T->R[2 * a + 1] + T->mass[a] * T->ds[4 * a + 2] * du[2 * a];
    if (bcs_linsolve_solve(T->L[1], b, x, e)) return -1;
    chg = 0.0;
    for (int64_t a = 0; a < nn; a++) {
      double d = fabs(x[a] - du[2 * a + 1]);
      if (d > chg) chg = d;
      du[2 * a + 1] = x[a];
    }
    /* rho: J_rr x_r = -R_r - D_rc x_c,  D_rc = -M ds_rc (+ G on the c-dependent path) */
    for (int64_t a = 0; a < nn; a++)
      b[a] = T->fix[2 * a] ? 0.0 : -T->R[2 * a] + T->mass[a] * T->ds[4 * a + 1] * du[2 * a + 1];
    if (T->cyt && T->use_G)
      for (int64_t a = 0; a < nn; a++) {
        if (T->fix[2 * a]) continue;
        double gx = 0.0;
        for (int64_t k = T->rpG[a]; k < T->rpG[a + 1]; k++) gx += T->G[k] * du[2 * T->ciG[k] + 1];
        b[a] -= gx;
      }
    if (bcs_linsolve_solve(T->L[0], b, x, e)) return -1;
    /* The c equation is now violated only by D_cr (x_r - x_r,prev); relative to its mass
     * diagonal that is delta = max dt |ds_cr| |change of x_r|, which bounds the next c
     * correction (J_cc = M/dt + K_c - M ds_cc is an M-matrix-like SPD block, ds_cc < 0). */
    double delta = 0.0, dmax = 0.0;
    for (int64_t a = 0; a < nn; a++) {
      double d = fabs(x[a] - du[2 * a]);
      if (d > chg) chg = d;
      double dl = dt * fabs(T->ds[4 * a + 2]) * d;
      if (dl > delta) delta = dl;
      du[2 * a] = x[a];
      if (fabs(x[a]) > dmax) dmax = fabs(x[a]);
      if (fabs(du[2 * a + 1]) > dmax) dmax = fabs(du[2 * a + 1]);
    }
    if (!isfinite(chg)) break;
    /* inexact Newton: the linear solve only needs to be accurate to a small fraction of the
     * update (the Newton loop judges convergence on the true residual) */
    if (delta <= 1e-6 * dmax || delta <= 1e-15) {
      chg = delta;
      break;
    }
    chg = delta;
  }
  if (!(chg <= 1e-3)) {
    bcs_fail(e, BCS_ENUM, "transport: block Gauss-Seidel for the rho-c coupling did not "
             "converge (last change %.3e): the cross-source Jacobian is too strong for dt; "
             "reduce the time step", chg);
    return -1;
  }
  return sweep;
}

static void fill_stats(bcs_transport *T, double dt, bcs_transport_stats *st, int it, int conv,
                       const double res[2], const double dun[2]) {
  if (!st) return;
  const double sc[2] = {T->p.rho_phys, T->p.c_max};
  st->iterations = it;
  st->converged = conv;
  st->min_rho = st->min_c = INFINITY;
  st->max_rho = st->max_c = -INFINITY;
  for (int f = 0; f < 2; f++) {
    st->res[f] = res[f];
    st->du[f] = dun[f];
    st->dchange[f] = 0.0;
    st->rate[f] = st->source[f] = st->inflow[f] = 0.0;
  }
  for (int64_t a = 0; a < T->nn; a++) {
    double s[2], ds[4];
    bcs_sources(&T->p, T->u[2 * a] * sc[0], T->u[2 * a + 1] * sc[1], T->Hn[a], s, ds);
    for (int f = 0; f < 2; f++) {
      int64_t i = 2 * a + f;
      double d = fabs(T->u[i] - T->uold[i]);
      if (d > st->dchange[f]) st->dchange[f] = d;
      st->rate[f] += T->mass[a] * (T->u[i] - T->uold[i]) * sc[f] / dt;
      st->source[f] += T->mass[a] * s[f];
      if (T->fix[i]) st->inflow[f] += T->R[i] * sc[f];
    }
    double r = T->u[2 * a] * sc[0], c = T->u[2 * a + 1] * sc[1];
    if (r < st->min_rho) st->min_rho = r;
    if (r > st->max_rho) st->max_rho = r;
    if (c < st->min_c) st->min_c = c;
    if (c > st->max_c) st->max_c = c;
  }
}

int bcs_transport_step(bcs_transport *T, double dt, const double *rho_old, const double *c_old,
                       const double *C_qp, const double *phi_qp, const double *Je_nodal,
                       double *rho, double *c, bcs_transport_stats *st, bcs_err *e) {
  if (st) memset(st, 0, sizeof *st); /* defined even when failing before the iteration */
  if (!(dt > 0.0) || !isfinite(dt))
    return bcs_fail(e, BCS_EINPUT, "transport: time step must be positive (dt = %g h)", dt);
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  const int64_t nn = T->nn;
  double t0 = bcs_wtime();
  double t_fac = 0.0, t_sol = 0.0;
  for (int64_t a = 0; a < nn; a++) {
    T->uold[2 * a] = rho_old[a] / sr;
    T->uold[2 * a + 1] = c_old[a] / sc;
    T->u[2 * a] = rho[a] / sr;
    T->u[2 * a + 1] = c[a] / sc;
  }
  for (int64_t i = 0; i < 2 * nn; i++)
    if (T->fix[i]) T->u[i] = T->fixval[i];
  T->t_reasm = 0.0;
  int s = ensure_pattern(T, e);
  if (!s) s = assemble_K(T, C_qp, phi_qp, e);
  if (s) return bcs_err_context(e, "in transport step (dt = %g h)", dt);
  nodal_H(T, Je_nodal);
  double t_asm = bcs_wtime() - t0;

  double res[2], n2, dun[2] = {0.0, 0.0};
  residual(T, dt, T->u, res, &n2);
  int it = 0, conv = 0, nfac = 0, sweeps = 0, fresh = 0;
  int need_factor = !(T->o.reuse_factor && T->have_factor && T->dt_factor == dt);
  if (need_factor) {
    bcs_linsolve_reset_mode(T->L[0]);
    bcs_linsolve_reset_mode(T->L[1]);
  }
  for (;;) {
    double umax[2] = {1.0, 1.0};
    for (int64_t i = 0; i < 2 * nn; i++)
      if (fabs(T->u[i]) > umax[i & 1]) umax[i & 1] = fabs(T->u[i]);
    if (!isfinite(res[0]) || !isfinite(res[1])) break;
    if (res[0] <= T->o.rtol * umax[0] && res[1] <= T->o.rtol * umax[1]) {
      conv = 1;
      break;
    }
    if (it >= T->o.max_iter) break;
    /* Newton update (Jacobian at the current iterate, or the step's last one if the
     * previous iteration reduced the residual 10x) */
    double t1 = bcs_wtime();
    if (need_factor) {
      fill_jacobian(T, dt);
      T->have_factor = 0;
      if ((s = factor(T, e))) {
        fill_stats(T, dt, st, it, 0, res, dun);
        return bcs_err_context(e, "in transport step (dt = %g h, Newton iteration %d)", dt,
                               it + 1);
      }
      nfac++;
      T->have_factor = 1;
      T->dt_factor = dt;
      need_factor = 0;
      fresh = 1;
    } else {
      fresh = 0;
    }
    double t2 = bcs_wtime();
    int ns = solve(T, dt, e);
    if (ns < 0) {
      fill_stats(T, dt, st, it, 0, res, dun);
      return bcs_err_context(e, "in transport step (dt = %g h, Newton iteration %d)", dt, it + 1);
    }
    sweeps += ns;
    t_sol += bcs_wtime() - t2;
    t_fac += t2 - t1;
    it++;
    dun[0] = dun[1] = 0.0;
    for (int64_t i = 0; i < 2 * nn; i++)
      if (fabs(T->du[i]) > dun[i & 1]) dun[i & 1] = fabs(T->du[i]);
    /* backtracking on the scaled residual 2-norm (guards the c/(K + c) poles) */
    double alpha = 1.0, res_t[2], n2t = 0.0;
    int ok = 0;
    for (int ls = 0; ls < 12; ls++) {
      for (int64_t i = 0; i < 2 * nn; i++) T->ut[i] = T->u[i] + alpha * T->du[i];
      residual(T, dt, T->ut, res_t, &n2t);
      if (isfinite(n2t) && (n2t <= n2 * (1.0 - 1e-4 * alpha) || n2t < 1e-28)) {
        ok = 1;
        break;
      }
      alpha *= 0.5;
    }
    if (!ok && !fresh) { /* stale Jacobian: refresh it and retry from the same iterate */
      residual(T, dt, T->u, res, &n2);
      need_factor = 1;
      continue;
    }
    if (!ok) {
      residual(T, dt, T->u, res, &n2); /* restore R at the last iterate */
      if (T->o.verbose)
        fprintf(stderr, "transport: Newton %d line search failed (res %.3e %.3e)\n", it, res[0],
                res[1]);
      break;
    }
    memcpy(T->u, T->ut, sizeof(double) * (size_t)(2 * nn));
    res[0] = res_t[0];
    res[1] = res_t[1];
    if (!(n2t <= 0.01 * n2) || alpha < 1.0 || T->full_newton)
      need_factor = 1; /* < 10x in the 2-norm */
    n2 = n2t;
    if (T->o.verbose)
      fprintf(stderr, "transport: Newton %d  res rho %.3e c %.3e  |du| rho %.3e c %.3e  alpha %g\n",
              it, res[0], res[1], dun[0], dun[1], alpha);
  }
  for (int64_t a = 0; a < nn; a++) {
    rho[a] = T->u[2 * a] * sr;
    c[a] = T->u[2 * a + 1] * sc;
  }
  fill_stats(T, dt, st, it, conv, res, dun);
  if (st) {
    st->factorizations = nfac;
    st->gs_sweeps = sweeps;
    st->t_assemble = t_asm + T->t_reasm; /* c-dependent path: + the re-assemblies */
    st->t_factor = t_fac;
    st->t_solve = t_sol;
  }
  if (!conv)
    return bcs_fail(e, BCS_ENUM, "transport: Newton did not converge in %d iterations (dt = %g h; "
                    "scaled residual rho %.3e, c %.3e, tolerance %.1e): reject the step and "
                    "retry with a smaller dt", it, dt, res[0], res[1], T->o.rtol);
  return BCS_OK;
}

/* The scaled residual T->R of the step from (rho_old, c_old) at the state (rho, c). */
static int residual_at(bcs_transport *T, const char *what, double dt, const double *rho_old,
                       const double *c_old, const double *C_qp, const double *phi_qp,
                       const double *Je_nodal, const double *rho, const double *c, bcs_err *e) {
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  if (!(dt > 0.0))
    return bcs_fail(e, BCS_EINPUT, "transport: %s needs dt > 0 (dt = %g h)", what, dt);
  for (int64_t a = 0; a < T->nn; a++) {
    T->uold[2 * a] = rho_old[a] / sr;
    T->uold[2 * a + 1] = c_old[a] / sc;
    T->u[2 * a] = rho[a] / sr;
    T->u[2 * a + 1] = c[a] / sc;
  }
  BCS_TRY(ensure_pattern(T, e));
  BCS_TRY(assemble_K(T, C_qp, phi_qp, e));
  nodal_H(T, Je_nodal);
  double res[2], n2;
  residual(T, dt, T->u, res, &n2);
  return BCS_OK;
}

int bcs_transport_boundary_flux(bcs_transport *T, double dt, const double *rho_old,
                                const double *c_old, const double *C_qp, const double *phi_qp,
                                const double *Je_nodal, const double *rho, const double *c,
                                double out[2], bcs_err *e) {
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  BCS_TRY(residual_at(T, "boundary flux", dt, rho_old, c_old, C_qp, phi_qp, Je_nodal, rho, c, e));
  out[0] = out[1] = 0.0;
  for (int64_t i = 0; i < 2 * T->nn; i++)
    if (T->fix[i]) out[i & 1] += T->R[i] * ((i & 1) ? sc : sr);
  return BCS_OK;
}

/* ---------------------------------------------------------------- test-only access */

void bcs_transport_test_cyt_path(bcs_transport *T, int force, int offdiag) {
  T->force_cyt = force != 0;
  T->use_G = offdiag != 0;
  T->have_factor = 0;
}

void bcs_transport_test_full_newton(bcs_transport *T, int on) { T->full_newton = on != 0; }

int bcs_transport_test_linearize(bcs_transport *T, double dt, const double *rho_old,
                                 const double *c_old, const double *C_qp, const double *phi_qp,
                                 const double *Je_nodal, const double *rho, const double *c,
                                 double *R, double *Jd, bcs_err *e) {
  const int64_t nn = T->nn, N = 2 * nn;
  BCS_TRY(residual_at(T, "linearize", dt, rho_old, c_old, C_qp, phi_qp, Je_nodal, rho, c, e));
  if (R) memcpy(R, T->R, sizeof(double) * (size_t)N);
  if (!Jd) return BCS_OK;
  fill_jacobian(T, dt);
  memset(Jd, 0, sizeof(double) * (size_t)(N * N));
  for (int f = 0; f < 2; f++)
    for (int64_t a = 0; a < nn; a++)
      for (int64_t k = T->rp[a]; k < T->rp[a + 1]; k++)
        Jd[(2 * a + f) * N + 2 * T->ci[k] + f] = T->J[f][k];
  for (int64_t a = 0; a < nn; a++) {
    if (T->fix[2 * a] || T->fix[2 * a + 1]) continue;
    Jd[(2 * a) * N + 2 * a + 1] = -T->mass[a] * T->ds[4 * a + 1];
    Jd[(2 * a + 1) * N + 2 * a] = -T->mass[a] * T->ds[4 * a + 2];
  }
  if (T->cyt && T->use_G)
    for (int64_t a = 0; a < nn; a++) {
      if (T->fix[2 * a]) continue;
      for (int64_t k = T->rpG[a]; k < T->rpG[a + 1]; k++)
        if (!T->fix[2 * T->ciG[k] + 1]) Jd[(2 * a) * N + 2 * T->ciG[k] + 1] += T->G[k];
    }
  return BCS_OK;
}

/* ---------------------------------------------------------------- projections, integrals */

void bcs_transport_qp_to_nodes(const bcs_transport *T, int ncomp, const double *qp,
                               int extrapolate, double *nodal) {
  const bcs_mesh *m = T->m;
  int npe = T->npe, nqp = T->nqp;
  double *wsum = T->ut; /* workspace (2 nn doubles) */
  memset(nodal, 0, sizeof(double) * (size_t)(T->nn * ncomp));
  memset(wsum, 0, sizeof(double) * (size_t)T->nn);
  for (int64_t k = 0; k < T->ne; k++) {
    const double *v = qp + (int64_t)nqp * ncomp * k;
    const double *wq = T->wdet + (int64_t)nqp * k;
    double ws = 0.0;
    for (int g = 0; g < nqp; g++) ws += wq[g];
    for (int i = 0; i < npe; i++) {
      int64_t a = m->cells[(int64_t)npe * k + i];
      double w = T->melem[(int64_t)npe * k + i];
      wsum[a] += w;
      for (int cc = 0; cc < ncomp; cc++) {
        double val = 0.0;
        for (int g = 0; g < nqp; g++)
          val += (extrapolate ? T->E[i][g] : wq[g] / ws) * v[g * ncomp + cc];
        nodal[a * ncomp + cc] += w * val;
      }
    }
  }
  for (int64_t a = 0; a < T->nn; a++)
    if (wsum[a] > 0.0)
      for (int cc = 0; cc < ncomp; cc++) nodal[a * ncomp + cc] /= wsum[a];
}

void bcs_transport_nodes_to_qp(const bcs_transport *T, const double *nodal, int clamp_zero,
                               double *qp) {
  const bcs_mesh *m = T->m;
  int npe = T->npe, nqp = T->nqp;
  for (int64_t k = 0; k < T->ne; k++) {
    const int64_t *cell = m->cells + (int64_t)npe * k;
    for (int g = 0; g < nqp; g++) {
      double v = 0.0;
      for (int i = 0; i < npe; i++) v += T->N[g][i] * nodal[cell[i]];
      if (clamp_zero && v < 0.0) v = 0.0;
      qp[(int64_t)nqp * k + g] = v;
    }
  }
}

double bcs_transport_integral(const bcs_transport *T, const double *f) {
  double s = 0.0;
  for (int64_t a = 0; a < T->nn; a++) s += T->mass[a] * f[a];
  return s;
}

void bcs_transport_source_integral(const bcs_transport *T, const double *rho, const double *c,
                                   const double *Je_nodal, double out[2]) {
  out[0] = out[1] = 0.0;
  for (int64_t a = 0; a < T->nn; a++) {
    double s[2], ds[4];
    double H = bcs_H(&T->p, Je_nodal ? Je_nodal[a] : 1.0, NULL);
    bcs_sources(&T->p, rho[a], c[a], H, s, ds);
    out[0] += T->mass[a] * s[0];
    out[1] += T->mass[a] * s[1];
  }
}
