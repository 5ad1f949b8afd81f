/* transport.c - FE transport of rho and c: lumped mass, nodal sources, degree-2 diffusion,
 * backward Euler + Newton, UMFPACK (METIS ordering) with one symbolic analysis per mesh.
 * See bcs_transport.h.  (KLU was tried first: without supernodes its factorisation of a 3-D
 * mesh matrix is ~100x slower, 10 s for 10k DOFs.)
 *
 * Scaled unknowns u = (rho/rho_phys, c/c_max) at DOF 2a+f.  Residual of field f at node a
 * (equation divided by the field's scale):
 *   R_a = m_a (u_a - uold_a)/dt + sum_b K^f_ab u_b - m_a s_f(a)/scale_f
 * with K^f_ab = int D_f grad N_a . C^-1 grad N_b (4-point rule), m_a the lumped mass and s_f
 * evaluated at node a.  Since sum_b K_ab = 0, summing the free rows gives the discrete
 * balance  rate = source + (sum of the residuals of the Dirichlet rows)  exactly.
 */
#include "bcs_transport.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <umfpack.h>

#include "bcs_fem.h"
#include "bcs_fs.h"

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
  double *mass;                    /* [nn] lumped */
  double *melem;                   /* [ne*npe] element lumped masses */
  double *wdet;                    /* [ne*nqp] w * detJ */
  /* node graph (CSR, sorted rows, diagonal included) */
  int64_t *rp, *ci;
  int64_t nnzn;
  double *K[2];                    /* [nnzn] diffusion per field */
  /* Jacobian, CSC, ndof = 2 nn */
  int64_t ndof, nnz;
  SuiteSparse_long *Ap, *Ai;    /* int64 on LP64 (umfpack_dl_*) */
  double *Ax;
  int64_t *map[2];                 /* node-CSR k -> CSC index, field f */
  int64_t *xmap;                   /* [2nn]: CSC index of (row 2a+1-f, col 2a+f) */
  int64_t *diag;                   /* [2nn]: CSC index of (2a+f, 2a+f) */
  unsigned char *fix;              /* [2nn] */
  double *fixval;                  /* [2nn] scaled */
  /* workspace */
  double *u, *uold, *R, *du, *ut, *Hn, *ds;  /* ds [4nn] */
  double ctrl[UMFPACK_CONTROL], info[UMFPACK_INFO];
  void *sym, *num;
  int64_t nfactor;                 /* numeric factorisations so far */
};

void bcs_transport_opts_default(bcs_transport_opts *o) {
  o->max_iter = 20;
  o->rtol = 1e-10;
  o->verbose = 0;
}

/* ---------------------------------------------------------------- small helpers */

static int cmp_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

/* Position of column b in node-CSR row a (binary search; present by construction). */
static int64_t find_k(const bcs_transport *T, int64_t a, int64_t b) {
  int64_t lo = T->rp[a], hi = T->rp[a + 1] - 1;
  while (lo <= hi) {
    int64_t mid = (lo + hi) / 2;
    if (T->ci[mid] < b) lo = mid + 1;
    else if (T->ci[mid] > b) hi = mid - 1;
    else return mid;
  }
  return -1;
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

void bcs_transport_destroy(bcs_transport *T) {
  if (!T) return;
  if (T->num) umfpack_dl_free_numeric(&T->num);
  if (T->sym) umfpack_dl_free_symbolic(&T->sym);
  free(T->mass); free(T->melem); free(T->wdet);
  free(T->rp); free(T->ci);
  free(T->K[0]); free(T->K[1]);
  free(T->Ap); free(T->Ai); free(T->Ax);
  free(T->map[0]); free(T->map[1]); free(T->xmap); free(T->diag);
  free(T->fix); free(T->fixval);
  free(T->u); free(T->uold); free(T->R); free(T->du); free(T->ut); free(T->Hn); free(T->ds);
  free(T);
}

/* Node graph: nodes sharing an element, sorted rows, diagonal included. */
static int build_graph(bcs_transport *T, bcs_err *e) {
  const bcs_mesh *m = T->m;
  int64_t nn = T->nn, ne = T->ne;
  int npe = T->npe;
  int64_t *ep = calloc((size_t)nn + 1, sizeof *ep);
  int64_t *el = malloc(sizeof *el * (size_t)(ne * npe > 0 ? ne * npe : 1));
  int64_t *mark = malloc(sizeof *mark * (size_t)nn);
  T->rp = calloc((size_t)nn + 1, sizeof *T->rp);
  if (!ep || !el || !mark || !T->rp) {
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
      int64_t cnt = 0, base = pass ? T->rp[a] : 0;
      for (int64_t q = ep[a]; q < ep[a + 1]; q++) {
        const int64_t *cell = m->cells + npe * el[q];
        for (int j = 0; j < npe; j++) {
          int64_t b = cell[j];
          if (mark[b] != a) {
            mark[b] = a;
            if (pass) T->ci[base + cnt] = b;
            cnt++;
          }
        }
      }
      if (cnt == 0) { /* isolated node: keep a diagonal so the matrix stays regular */
        if (pass) T->ci[base] = a;
        cnt = 1;
      }
      if (!pass) T->rp[a + 1] = cnt;
      else qsort(T->ci + base, (size_t)cnt, sizeof *T->ci, cmp_i64);
    }
    if (!pass) {
      for (int64_t a = 0; a < nn; a++) T->rp[a + 1] += T->rp[a];
      T->nnzn = T->rp[nn];
      T->ci = malloc(sizeof *T->ci * (size_t)T->nnzn);
      if (!T->ci) {
        free(ep); free(el); free(mark);
        return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (node graph, %lld entries)",
                        (long long)T->nnzn);
      }
      for (int64_t a = 0; a < nn; a++) mark[a] = -1;
    }
  }
  free(ep); free(el); free(mark);
  return BCS_OK;
}

/* CSC pattern of the 2-field Jacobian and the maps from node-CSR entries. */
static int build_csc(bcs_transport *T, bcs_err *e) {
  int64_t nn = T->nn;
  T->ndof = 2 * nn;
  T->nnz = 2 * T->nnzn + 2 * nn;
  T->Ap = malloc(sizeof *T->Ap * (size_t)(T->ndof + 1));
  T->Ai = malloc(sizeof *T->Ai * (size_t)T->nnz);
  T->Ax = calloc((size_t)T->nnz, sizeof *T->Ax);
  T->map[0] = malloc(sizeof(int64_t) * (size_t)T->nnzn);
  T->map[1] = malloc(sizeof(int64_t) * (size_t)T->nnzn);
  T->xmap = malloc(sizeof *T->xmap * (size_t)T->ndof);
  T->diag = malloc(sizeof *T->diag * (size_t)T->ndof);
  if (!T->Ap || !T->Ai || !T->Ax || !T->map[0] || !T->map[1] || !T->xmap || !T->diag)
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (Jacobian pattern, %lld entries)",
                    (long long)T->nnz);
  int64_t pos = 0;
  for (int64_t b = 0; b < nn; b++) {
    for (int f = 0; f < 2; f++) {
      int64_t col = 2 * b + f;
      T->Ap[col] = pos;
      for (int64_t k = T->rp[b]; k < T->rp[b + 1]; k++) {
        int64_t a = T->ci[k];
        if (a != b) {
          T->Ai[pos] = 2 * a + f;
          T->map[f][k] = pos++;
        } else {
          for (int g = 0; g < 2; g++) {
            T->Ai[pos] = 2 * b + g;
            if (g == f) {
              T->map[f][k] = pos;
              T->diag[col] = pos;
            } else {
              T->xmap[col] = pos;
            }
            pos++;
          }
        }
      }
    }
  }
  T->Ap[T->ndof] = pos;
  if (pos != T->nnz)
    return bcs_fail(e, BCS_ENUM, "transport: internal error, Jacobian pattern has %lld entries, "
                    "expected %lld", (long long)pos, (long long)T->nnz);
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
  if ((st = build_mass(T, e)) || (st = build_graph(T, e)) || (st = build_csc(T, e))) {
    bcs_transport_destroy(T);
    return st;
  }
  T->K[0] = calloc((size_t)T->nnzn, sizeof(double));
  T->K[1] = calloc((size_t)T->nnzn, sizeof(double));
  if (!T->K[0] || !T->K[1]) {
    bcs_transport_destroy(T);
    return bcs_fail(e, BCS_ENOMEM, "transport: out of memory (diffusion matrices)");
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
  umfpack_dl_defaults(T->ctrl);
  T->ctrl[UMFPACK_ORDERING] = UMFPACK_ORDERING_METIS;
  T->ctrl[UMFPACK_STRATEGY] = UMFPACK_STRATEGY_SYMMETRIC; /* structurally symmetric pattern */
  st = (int)umfpack_dl_symbolic(T->ndof, T->ndof, T->Ap, T->Ai, NULL, &T->sym, T->ctrl, T->info);
  if (st != UMFPACK_OK) {
    bcs_transport_destroy(T);
    return bcs_fail(e, BCS_ELIB, "transport: UMFPACK symbolic analysis failed (status %d, %lld "
                    "DOFs)", st, (long long)(2 * nn));
  }
  *Tp = T;
  return BCS_OK;
}

void bcs_transport_set_params(bcs_transport *T, const bcs_params *p) { T->p = *p; }
void bcs_transport_set_opts(bcs_transport *T, const bcs_transport_opts *o) { T->o = *o; }

int bcs_transport_set_dirichlet(bcs_transport *T, const unsigned char *fixed,
                                const double *values, bcs_err *e) {
  (void)e;
  double sc[2] = {T->p.rho_phys, T->p.c_max};
  for (int64_t i = 0; i < 2 * T->nn; i++) {
    T->fix[i] = fixed ? (fixed[i] != 0) : 0;
    T->fixval[i] = values ? values[i] / sc[i & 1] : ((i & 1) ? 0.0 : 1.0);
  }
  return BCS_OK;
}

int bcs_transport_nqp(const bcs_transport *T) { return T->nqp; }
const double *bcs_transport_lumped_mass(const bcs_transport *T) { return T->mass; }

/* ---------------------------------------------------------------- assembly */

/* Diffusion matrices K[0] (D_rho(phi) C^-1), K[1] (D_c C^-1) in the node graph. */
static int assemble_K(bcs_transport *T, const double *C_qp, const double *phi_qp, bcs_err *e) {
  const bcs_mesh *m = T->m;
  int npe = T->npe, nqp = T->nqp;
  memset(T->K[0], 0, sizeof(double) * (size_t)T->nnzn);
  memset(T->K[1], 0, sizeof(double) * (size_t)T->nnzn);
  for (int64_t k = 0; k < T->ne; k++) {
    double X[10][3], dNdX[10][3], Ke[2][10][10];
    memset(Ke, 0, sizeof Ke);
    elem_coords(m, k, X);
    for (int g = 0; g < nqp; g++) {
      int64_t ig = (int64_t)nqp * k + g;
      bcs_grad_tet(npe, (const double(*)[3])X, (const double(*)[3])T->dN[g], dNdX);
      double Ci[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
      if (C_qp && inv3(C_qp + 9 * ig, Ci))
        return bcs_fail(e, BCS_ENUM, "transport: C at element %lld point %d (region %d) has "
                        "det <= 0 or is not finite: inverted element", (long long)k, g,
                        m->region[k]);
      double phi = phi_qp ? phi_qp[ig] : 1.0;
      double Dr = bcs_D_rho(&T->p, phi, NULL), Dc = T->p.D_c;
      double w = T->wdet[ig];
      for (int i = 0; i < npe; i++) {
        double v[3];
        for (int r = 0; r < 3; r++)
          v[r] = Ci[3 * r] * dNdX[i][0] + Ci[3 * r + 1] * dNdX[i][1] + Ci[3 * r + 2] * dNdX[i][2];
        for (int j = 0; j < npe; j++) {
          double kij = w * (v[0] * dNdX[j][0] + v[1] * dNdX[j][1] + v[2] * dNdX[j][2]);
          Ke[0][i][j] += Dr * kij;
          Ke[1][i][j] += Dc * kij;
        }
      }
    }
    const int64_t *cell = m->cells + (int64_t)npe * k;
    for (int i = 0; i < npe; i++)
      for (int j = 0; j < npe; j++) {
        int64_t kk = find_k(T, cell[i], cell[j]);
        T->K[0][kk] += Ke[0][i][j];
        T->K[1][kk] += Ke[1][i][j];
      }
  }
  return BCS_OK;
}

static void nodal_H(bcs_transport *T, const double *Je) {
  for (int64_t a = 0; a < T->nn; a++) T->Hn[a] = bcs_H(&T->p, Je ? Je[a] : 1.0, NULL);
}

/* Full residual R(u) (Dirichlet rows not modified) and nodal source Jacobians (scaled).
 * Returns per-field scaled residual max over free rows in res[2], the 2-norm^2 in *n2. */
static void residual(bcs_transport *T, double dt, const double *u, double res[2], double *n2) {
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  res[0] = res[1] = 0.0;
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

static void fill_jacobian(bcs_transport *T, double dt) {
  double *Ax = T->Ax;
  for (int f = 0; f < 2; f++)
    for (int64_t k = 0; k < T->nnzn; k++) Ax[T->map[f][k]] = T->K[f][k];
  for (int64_t a = 0; a < T->nn; a++) {
    double ma = T->mass[a];
    /* column 2a (d/d u_rho): rows 2a (rho eq), 2a+1 (c eq) */
    Ax[T->diag[2 * a]] += ma / dt - ma * T->ds[4 * a + 0];
    Ax[T->xmap[2 * a]] = -ma * T->ds[4 * a + 2];
    Ax[T->diag[2 * a + 1]] += ma / dt - ma * T->ds[4 * a + 3];
    Ax[T->xmap[2 * a + 1]] = -ma * T->ds[4 * a + 1];
  }
  /* Dirichlet rows -> identity */
  for (int64_t col = 0; col < T->ndof; col++)
    for (SuiteSparse_long q = T->Ap[col]; q < T->Ap[col + 1]; q++)
      if (T->fix[T->Ai[q]]) Ax[q] = (T->Ai[q] == col) ? 1.0 : 0.0;
}

static int factor(bcs_transport *T, bcs_err *e) {
  if (T->num) umfpack_dl_free_numeric(&T->num);
  int st = (int)umfpack_dl_numeric(T->Ap, T->Ai, T->Ax, T->sym, &T->num, T->ctrl, T->info);
  T->nfactor++;
  if (st != UMFPACK_OK) {
    if (T->num) umfpack_dl_free_numeric(&T->num);
    return bcs_fail(e, BCS_ENUM, "transport: UMFPACK numeric factorisation failed (status %d%s): "
                    "transport Jacobian singular or not finite; reduce the time step", st,
                    st == UMFPACK_WARNING_singular_matrix ? ", singular" : "");
  }
  return BCS_OK;
}

static int solve(bcs_transport *T, bcs_err *e) {
  /* b = -R on free rows (ut as right-hand side), x = du */
  for (int64_t i = 0; i < T->ndof; i++) T->ut[i] = T->fix[i] ? 0.0 : -T->R[i];
  int st = (int)umfpack_dl_solve(UMFPACK_A, T->Ap, T->Ai, T->Ax, T->du, T->ut, T->num, T->ctrl,
                                 T->info);
  if (st != UMFPACK_OK)
    return bcs_fail(e, BCS_ENUM, "transport: UMFPACK solve failed (status %d)", st);
  return BCS_OK;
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
  int s = assemble_K(T, C_qp, phi_qp, e);
  if (s) return bcs_err_context(e, "in transport step (dt = %g h)", dt);
  nodal_H(T, Je_nodal);
  double t_asm = bcs_wtime() - t0;

  double res[2], n2, dun[2] = {0.0, 0.0};
  residual(T, dt, T->u, res, &n2);
  int it = 0, conv = 0;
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
    /* Newton update */
    double t1 = bcs_wtime();
    fill_jacobian(T, dt);
    if ((s = factor(T, e))) {
      fill_stats(T, dt, st, it, 0, res, dun);
      return bcs_err_context(e, "in transport step (dt = %g h, Newton iteration %d)", dt, it + 1);
    }
    double t2 = bcs_wtime();
    if ((s = solve(T, e))) {
      fill_stats(T, dt, st, it, 0, res, dun);
      return bcs_err_context(e, "in transport step (dt = %g h, Newton iteration %d)", dt, it + 1);
    }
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
    st->t_assemble = t_asm;
    st->t_factor = t_fac;
    st->t_solve = t_sol;
  }
  if (!conv)
    return bcs_fail(e, BCS_ENUM, "transport: Newton did not converge in %d iterations (dt = %g h; "
                    "scaled residual rho %.3e, c %.3e, tolerance %.1e): reject the step and "
                    "retry with a smaller dt", it, dt, res[0], res[1], T->o.rtol);
  return BCS_OK;
}

int bcs_transport_boundary_flux(bcs_transport *T, double dt, const double *rho_old,
                                const double *c_old, const double *C_qp, const double *phi_qp,
                                const double *Je_nodal, const double *rho, const double *c,
                                double out[2], bcs_err *e) {
  const double sr = T->p.rho_phys, sc = T->p.c_max;
  if (!(dt > 0.0))
    return bcs_fail(e, BCS_EINPUT, "transport: boundary flux needs dt > 0 (dt = %g h)", dt);
  for (int64_t a = 0; a < T->nn; a++) {
    T->uold[2 * a] = rho_old[a] / sr;
    T->uold[2 * a + 1] = c_old[a] / sc;
    T->u[2 * a] = rho[a] / sr;
    T->u[2 * a + 1] = c[a] / sc;
  }
  BCS_TRY(assemble_K(T, C_qp, phi_qp, e));
  nodal_H(T, Je_nodal);
  double res[2], n2;
  residual(T, dt, T->u, res, &n2);
  out[0] = out[1] = 0.0;
  for (int64_t i = 0; i < 2 * T->nn; i++)
    if (T->fix[i]) out[i & 1] += T->R[i] * ((i & 1) ? sc : sr);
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
