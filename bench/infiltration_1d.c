/* infiltration_1d.c - study program (not a test): how fast do fibroblasts invade the cavity?
 *
 * Model: MODEL.md section 4 transport of rho and c plus the local collagen ODE for phi, with
 * no mechanics (C = I, Je = 1, so H = H(1) everywhere), in a radially symmetric sphere:
 *   cavity  0 <= r <= R_c = 30.21096 mm: rho = 0, c = c_max, phi = 0.01 (the node at R_c is
 *           a cavity node, as MODEL.md section 6 says for the cavity surface);
 *   tissue  R_c < r <= R_o = 60 mm: rho = rho_phys, c = 0, phi = 1;
 *   Dirichlet rho = rho_phys, c = 0 at R_o; symmetry (natural) at r = 0.
 * Weak form with the r^2 weight:  int N rho_dot r^2 + int D_rho(phi) N' rho' r^2 = int N s r^2.
 * P1 elements in r; each of [0, R_c] and [R_c, R_o] is split into round(len/h) equal elements
 * so that R_c is a node.  Backward Euler; at every step a Picard loop over phi (phi only
 * enters through D_rho(phi)) merged with the Newton iterations of the coupled (rho, c)
 * system (banded LAPACKE_dgbsv, scaled unknowns rho/rho_phys and c/c_max): each iteration is
 * one Newton update at the current phi followed by the local phi update, until the (rho, c)
 * correction and the phi change are both below 1e-10; the local phi update is a scalar
 * backward-Euler Newton solve to round-off.  A step whose Newton does not
 * converge in 40 iterations is split in halves (counted as "cuts"; none occur in the
 * standard set).
 *
 * Two discretisations of the mass and reaction terms:
 *   lumped    lumped mass M_i = int N_i r^2 (exact), sources evaluated at the nodes
 *             (f_i = M_i s(rho_i, c_i)); phi lives at 2 Gauss points per element, driven by
 *             the interpolated rho, c (as our 3-D solver keeps phi at quadrature points);
 *             diffusion int D(phi) r^2 by the same 2-point Gauss rule.
 *   onepoint  consistent mass and reaction with ONE midpoint point per element (the 1-D
 *             radial analogue of the published tet4 centroid rule): M_e = h r_m^2 [1/4 1/4;
 *             1/4 1/4], f_e = h r_m^2 s(rho_m, c_m) [1/2; 1/2] with rho_m, c_m the nodal
 *             averages; phi lives at the element midpoint (driven by rho_m, c_m).  The
 *             diffusion term is integrated exactly (int r^2 over the element times
 *             D(phi_m)): in 3-D tet4 the one-point rule is exact for the stiffness, so only
 *             the mass/reaction terms carry the quadrature error.  The assembled mass matrix
 *             is rank-deficient by at most one mode before the Dirichlet row is removed; the
 *             global system M + dt K - dt J is regular through the diffusion term alone, no
 *             extra regularisation is added.
 *   consist   control: consistent mass and reaction with 2 Gauss points per element (exact
 *             mass), phi at the Gauss points; not positivity preserving either.
 * Why the one-point rule misbehaves in 1-D: for an alternating nodal vector z (+1, -1, ...)
 * every element average vanishes, so z is in the null space of every element's one-point
 * mass and reaction matrices; only the Dirichlet row pins it.  That mode is therefore
 * slaved to the diffusion operator (no inertia) and appears from the first step as a
 * zero-mean nodal checkerboard (rho < 0 at every other node).  The tet4 centroid rule has the
 * same exact null mode on Kuhn-type structured tet meshes; on unstructured meshes it has no
 * exact null mode (not measured here).
 *
 * Reported per run: centre-node rho (threshold times, peak), rho and phi at the innermost
 * phi point, "fronts" where rho = rho_phys/2 and rho = 1e3 on phi-point values inside the
 * cavity, the mean rho over the cavity, minima of rho, c, phi, Newton iterations per step.
 *
 * Usage:
 *   infiltration_1d                 the standard study set (table + Fisher-KPP estimate)
 *   infiltration_1d DISC H DT       one run (DISC lumped|onepoint), one table row
 *   infiltration_1d DISC H DT --profile T1,T2,...   also print r, rho, c, phi at those times
 * Units: mm, h, cells/mm^3, g/mm^3.
 * Parameters: the set named by the environment variable BCS_PARAMS (data/params), default
 * cbm2023-code (the 2023 code snapshot, the set the recorded study used).
 */
#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bcs_error.h"
#include "bcs_kernels.h"
#include "bcs_paramset.h"

static const char *bench_params(void) {
  const char *s = getenv("BCS_PARAMS");
  return s && *s ? s : "cbm2023-code";
}

#define R_CAV 30.21096
#define R_OUT 60.0
#define T_END 2688.0
#define TOL 1e-10
#define MAX_NEWTON 40
#define MAX_PROF 16

enum { DISC_LUMPED = 0, DISC_ONEPOINT = 1, DISC_CONSISTENT = 2 };
static const char *const DISC_NAME[3] = {"lumped", "onepoint", "consist"};

typedef struct run_cfg {
  int disc;
  double h, dt;
  int nprof;
  double tprof[MAX_PROF];
} run_cfg;

typedef struct run_res {
  double t_1e3, t_1e5;        /* first time rho(0) > 1e3, 1e5 (interpolated), -1 if never */
  double peak, t_peak;        /* max over t of rho(0) */
  double rho0_756;            /* rho(0) at 756 h = 4.5 weeks */
  double peak_q, t_peak_q, rhoq_756; /* the same for rho at the innermost phi point */
  double phi0_672, phi0_2688; /* phi at the innermost phi point */
  double r_phi0;              /* radius of that point */
  double front[3];            /* rho = rho_phys/2 at 168, 384, 672 h */
  double edge[3];             /* rho = 1e3 (leading edge) at the same times */
  double mean[3];             /* mean rho over the cavity at the same times (cells/mm^3) */
  double min_rho, min_c, min_phi;
  int cuts, newton_its, steps;
  double cpu;
} run_res;

typedef struct model {
  bcs_params p;
  double H;
  int disc;
  int ne, nn;   /* elements, nodes */
  int nq;       /* phi points per element */
  int ne_cav;   /* elements in the cavity */
  double *r;    /* nn node radii */
  double *u, *w, *u0, *w0; /* scaled rho, c: current iterate and old step */
  double *phi, *phi0;      /* ne*nq */
  double *ab;              /* band matrix */
  double *res, *du;
  lapack_int *ipiv;
} model;

/* 2-point Gauss on [0,1] */
static const double GX[2] = {0.21132486540518711775, 0.78867513459481288225};

static double xi_of(const model *m, int q) { return m->nq == 1 ? 0.5 : GX[q]; }

/* ------------------------------------------------------------------ banded system */

#define KL 3
#define KU 3
#define LDAB (2 * KL + KU + 1)

static void ab_add(model *m, int i, int j, double v) {
  m->ab[(KL + KU + i - j) + (size_t)j * LDAB] += v;
}

/* ------------------------------------------------------------------ setup */

static int model_init(model *m, int disc, double h, bcs_err *e) {
  memset(m, 0, sizeof *m);
  BCS_TRY(bcs_params_named(bench_params(), &m->p, e));
  m->H = bcs_H(&m->p, 1.0, NULL);
  m->disc = disc;
  m->nq = disc == DISC_ONEPOINT ? 1 : 2;
  int nc = (int)lround(R_CAV / h), nt = (int)lround((R_OUT - R_CAV) / h);
  if (nc < 1) nc = 1;
  if (nt < 1) nt = 1;
  m->ne_cav = nc;
  m->ne = nc + nt;
  m->nn = m->ne + 1;
  int n = 2 * m->nn;
  m->r = calloc((size_t)m->nn, sizeof *m->r);
  m->u = calloc((size_t)m->nn, sizeof(double));
  m->w = calloc((size_t)m->nn, sizeof(double));
  m->u0 = calloc((size_t)m->nn, sizeof(double));
  m->w0 = calloc((size_t)m->nn, sizeof(double));
  m->phi = calloc((size_t)(m->ne * m->nq), sizeof(double));
  m->phi0 = calloc((size_t)(m->ne * m->nq), sizeof(double));
  m->ab = calloc((size_t)LDAB * (size_t)n, sizeof(double));
  m->res = calloc((size_t)n, sizeof(double));
  m->du = calloc((size_t)n, sizeof(double));
  m->ipiv = calloc((size_t)n, sizeof(lapack_int));
  if (!m->r || !m->u || !m->w || !m->u0 || !m->w0 || !m->phi || !m->phi0 || !m->ab || !m->res ||
      !m->du || !m->ipiv)
    return bcs_fail(e, BCS_ENOMEM, "infiltration: out of memory for %d nodes", m->nn);
  for (int i = 0; i <= nc; i++) m->r[i] = R_CAV * i / nc;
  for (int i = 1; i <= nt; i++) m->r[nc + i] = R_CAV + (R_OUT - R_CAV) * i / nt;
  for (int i = 0; i < m->nn; i++) {
    int cav = i <= nc;
    m->u[i] = cav ? 0.0 : 1.0;
    m->w[i] = cav ? 1.0 : 0.0;
  }
  for (int k = 0; k < m->ne; k++)
    for (int q = 0; q < m->nq; q++) m->phi[k * m->nq + q] = k < nc ? 0.01 : 1.0;
  return BCS_OK;
}

static void model_free(model *m) {
  free(m->r); free(m->u); free(m->w); free(m->u0); free(m->w0);
  free(m->phi); free(m->phi0); free(m->ab); free(m->res); free(m->du); free(m->ipiv);
}

/* ------------------------------------------------------------------ physics pieces */

/* Backward-Euler update of phi at one point over dt at fixed (rho, c):
 * x = phi_old + dt (P/(K + x) - dd x), P = production numerator, dd = decay rate. */
static int phi_update(const bcs_params *p, double H, double dt, double rho, double c,
                      double phi_old, double *phi_new, bcs_err *e) {
  double P = bcs_phi_dot_plus(p, rho, c, H, 0.0) * p->K_phi_rho; /* = prod at phi = 0 * K */
  double dd = p->d_phi + c * rho * p->d_phi_c;
  double K = p->K_phi_rho, x = phi_old;
  for (int it = 0; it < 100; it++) {
    double g = x - phi_old - dt * (P / (K + x) - dd * x);
    double dg = 1.0 + dt * (P / ((K + x) * (K + x)) + dd);
    double dx = -g / dg;
    double xn = x + dx;
    if (xn <= -0.99 * K) xn = 0.5 * (x - 0.99 * K); /* stay right of the pole */
    if (fabs(xn - x) <= 1e-15 * (1.0 + fabs(x))) {
      *phi_new = xn;
      return BCS_OK;
    }
    x = xn;
  }
  return bcs_fail(e, BCS_ENUM, "infiltration: local phi update did not converge (rho %g, c %g, "
                  "phi_old %g, dt %g)", rho, c, phi_old, dt);
}

/* Assemble the Newton system  J du = -R  for the step residual
 *   R = M (U - U_old) + dt K(phi) U - dt F(U)   (rows scaled by 1/rho_phys or 1/c_max)
 * with Dirichlet rows at the outer node.  Returns max |R| in res norm via *rmax. */
static void assemble(model *m, double dt, double *rmax) {
  const bcs_params *p = &m->p;
  const double RS = p->rho_phys, CS = p->c_max;
  int n = 2 * m->nn;
  memset(m->ab, 0, sizeof(double) * (size_t)LDAB * (size_t)n);
  memset(m->res, 0, sizeof(double) * (size_t)n);
  for (int k = 0; k < m->ne; k++) {
    int a = k, b = k + 1;
    double ra = m->r[a], rb = m->r[b], h = rb - ra;
    /* diffusion: K_e = (int D r^2 dr) / h^2 [1 -1; -1 1] */
    double kr = 0.0, kc = 0.0;
    for (int q = 0; q < m->nq; q++) {
      double wq = m->nq == 1 ? 1.0 : 0.5;
      double rq = ra + h * xi_of(m, q);
      double phi = m->phi[k * m->nq + q];
      if (m->nq == 1) { /* exact int r^2 with D at the midpoint */
        kr += bcs_D_rho(p, phi, 0.0, NULL, NULL) * (rb * rb * rb - ra * ra * ra) / 3.0;
        kc += p->D_c * (rb * rb * rb - ra * ra * ra) / 3.0;
      } else {
        kr += wq * h * rq * rq * bcs_D_rho(p, phi, 0.0, NULL, NULL);
        kc += wq * h * rq * rq * p->D_c;
      }
    }
    kr /= h * h;
    kc /= h * h;
    int nd[2] = {a, b};
    for (int i = 0; i < 2; i++)
      for (int j = 0; j < 2; j++) {
        double sg = i == j ? 1.0 : -1.0;
        ab_add(m, 2 * nd[i], 2 * nd[j], dt * kr * sg);
        ab_add(m, 2 * nd[i] + 1, 2 * nd[j] + 1, dt * kc * sg);
        m->res[2 * nd[i]] += dt * kr * sg * m->u[nd[j]];
        m->res[2 * nd[i] + 1] += dt * kc * sg * m->w[nd[j]];
      }
    if (m->disc == DISC_LUMPED) {
      /* lumped mass int N_i r^2 (2-point Gauss is exact: cubic integrand), nodal sources */
      double Ml[2] = {0.0, 0.0};
      for (int q = 0; q < 2; q++) {
        double rq = ra + h * GX[q];
        Ml[0] += 0.5 * h * rq * rq * (1.0 - GX[q]);
        Ml[1] += 0.5 * h * rq * rq * GX[q];
      }
      for (int i = 0; i < 2; i++) {
        int ni = nd[i];
        double s[2], ds[4];
        bcs_sources(p, m->u[ni] * RS, m->w[ni] * CS, m->H, s, ds);
        double M = Ml[i];
        m->res[2 * ni] += M * (m->u[ni] - m->u0[ni]) - dt * M * s[0] / RS;
        m->res[2 * ni + 1] += M * (m->w[ni] - m->w0[ni]) - dt * M * s[1] / CS;
        ab_add(m, 2 * ni, 2 * ni, M - dt * M * ds[0]);
        ab_add(m, 2 * ni, 2 * ni + 1, -dt * M * ds[1] * CS / RS);
        ab_add(m, 2 * ni + 1, 2 * ni, -dt * M * ds[2] * RS / CS);
        ab_add(m, 2 * ni + 1, 2 * ni + 1, M - dt * M * ds[3]);
      }
    } else {
      /* consistent mass and reaction by quadrature: onepoint = the midpoint (N = 1/2, 1/2,
       * weight h r_m^2), consist = 2-point Gauss (exact mass) */
      for (int q = 0; q < m->nq; q++) {
        double xi = xi_of(m, q), N[2] = {1.0 - xi, xi};
        double rq = ra + h * xi, wq = (m->nq == 1 ? 1.0 : 0.5) * h * rq * rq;
        double uq = N[0] * m->u[a] + N[1] * m->u[b], wv = N[0] * m->w[a] + N[1] * m->w[b];
        double uq0 = N[0] * m->u0[a] + N[1] * m->u0[b], wq0 = N[0] * m->w0[a] + N[1] * m->w0[b];
        double s[2], ds[4];
        bcs_sources(p, uq * RS, wv * CS, m->H, s, ds);
        for (int i = 0; i < 2; i++) {
          int ni = nd[i];
          m->res[2 * ni] += wq * N[i] * ((uq - uq0) - dt * s[0] / RS);
          m->res[2 * ni + 1] += wq * N[i] * ((wv - wq0) - dt * s[1] / CS);
          for (int j = 0; j < 2; j++) {
            int nj = nd[j];
            double f = wq * N[i] * N[j];
            ab_add(m, 2 * ni, 2 * nj, f * (1.0 - dt * ds[0]));
            ab_add(m, 2 * ni, 2 * nj + 1, -f * dt * ds[1] * CS / RS);
            ab_add(m, 2 * ni + 1, 2 * nj, -f * dt * ds[2] * RS / CS);
            ab_add(m, 2 * ni + 1, 2 * nj + 1, f * (1.0 - dt * ds[3]));
          }
        }
      }
    }
  }
  /* Dirichlet at the outer node: rows replaced by identity, residual = U - U_bc */
  int D = m->nn - 1;
  for (int f = 0; f < 2; f++) {
    int row = 2 * D + f;
    for (int col = row - KU; col <= row + KL && col < n; col++) {
      if (col < 0) continue;
      /* clear row 'row' entry at column col: A(row, col) */
      m->ab[(KL + KU + row - col) + (size_t)col * LDAB] = 0.0;
    }
    m->ab[(KL + KU) + (size_t)row * LDAB] = 1.0;
    m->res[row] = f == 0 ? m->u[D] - 1.0 : m->w[D] - 0.0;
  }
  double mx = 0.0;
  for (int i = 0; i < n; i++) mx = fmax(mx, fabs(m->res[i]));
  *rmax = mx;
}

/* Local phi update at every phi point from the current (u, w); returns max change. */
static int update_phi(model *m, double dt, double *chg, bcs_err *e) {
  const bcs_params *p = &m->p;
  double mx = 0.0;
  for (int k = 0; k < m->ne; k++)
    for (int q = 0; q < m->nq; q++) {
      double xi = xi_of(m, q);
      double u = (1.0 - xi) * m->u[k] + xi * m->u[k + 1];
      double w = (1.0 - xi) * m->w[k] + xi * m->w[k + 1];
      double pn = 0.0;
      BCS_TRY(phi_update(p, m->H, dt, u * p->rho_phys, w * p->c_max, m->phi0[k * m->nq + q], &pn,
                         e));
      mx = fmax(mx, fabs(pn - m->phi[k * m->nq + q]));
      m->phi[k * m->nq + q] = pn;
    }
  *chg = mx;
  return BCS_OK;
}

/* One backward-Euler step from (u0, w0, phi0) (already saved) of size dt: Newton iterations
 * on (u, w) at the current phi, each followed by the local phi update (phi enters (u, w) only
 * through D_rho(phi), so the lagged coupling converges fast).  Converged when the (u, w)
 * correction (scaled units) and the phi change of the same iteration are both below 1e-10. */
static int be_step(model *m, double dt, int *its, bcs_err *e) {
  int n = 2 * m->nn;
  for (int it = 0; it < MAX_NEWTON; it++) {
    double rmax;
    assemble(m, dt, &rmax);
    for (int i = 0; i < n; i++) m->du[i] = -m->res[i];
    lapack_int info = LAPACKE_dgbsv(LAPACK_COL_MAJOR, n, KL, KU, 1, m->ab, LDAB, m->ipiv, m->du, n);
    if (info != 0)
      return bcs_fail(e, BCS_ENUM, "infiltration: dgbsv info %d (singular step matrix)", (int)info);
    double dmax = 0.0;
    for (int i = 0; i < m->nn; i++) {
      m->u[i] += m->du[2 * i];
      m->w[i] += m->du[2 * i + 1];
      dmax = fmax(dmax, fmax(fabs(m->du[2 * i]), fabs(m->du[2 * i + 1])));
    }
    (*its)++;
    if (!isfinite(dmax)) break;
    double chg;
    BCS_TRY(update_phi(m, dt, &chg, e));
    if (dmax < TOL && chg < TOL) return BCS_OK;
  }
  return bcs_fail(e, BCS_ENUM, "infiltration: Newton/phi iteration did not converge in %d "
                  "iterations", MAX_NEWTON);
}

static void save_old(model *m) {
  memcpy(m->u0, m->u, sizeof(double) * (size_t)m->nn);
  memcpy(m->w0, m->w, sizeof(double) * (size_t)m->nn);
  memcpy(m->phi0, m->phi, sizeof(double) * (size_t)(m->ne * m->nq));
}

static void restore_old(model *m) {
  memcpy(m->u, m->u0, sizeof(double) * (size_t)m->nn);
  memcpy(m->w, m->w0, sizeof(double) * (size_t)m->nn);
  memcpy(m->phi, m->phi0, sizeof(double) * (size_t)(m->ne * m->nq));
}

/* Step of size dt, split recursively into halves when a piece fails (depth <= 10). */
static int step_adaptive(model *m, double dt, int depth, run_res *rr, bcs_err *e) {
  save_old(m);
  bcs_err le;
  bcs_err_clear(&le);
  if (be_step(m, dt, &rr->newton_its, &le) == BCS_OK) return BCS_OK;
  restore_old(m);
  if (depth >= 10)
    return bcs_fail(e, BCS_ENUM, "infiltration: step failed after 10 halvings (dt %g): %s", dt,
                    le.msg);
  rr->cuts++;
  BCS_TRY(step_adaptive(m, 0.5 * dt, depth + 1, rr, e));
  return step_adaptive(m, 0.5 * dt, depth + 1, rr, e);
}

/* rho/rho_phys interpolated at phi point j (points are numbered in increasing r). */
static double u_at_point(const model *m, int j) {
  int k = j / m->nq;
  double xi = xi_of(m, j % m->nq);
  return (1.0 - xi) * m->u[k] + xi * m->u[k + 1];
}

static double r_at_point(const model *m, int j) {
  int k = j / m->nq;
  return m->r[k] + xi_of(m, j % m->nq) * (m->r[k + 1] - m->r[k]);
}

/* Radius inside the cavity where rho = thr (cells/mm^3), measured on the values at the phi
 * points (element midpoints for onepoint, Gauss points otherwise: the values that drive phi
 * and the active stress, and immune to the nodal checkerboard of the one-point scheme).
 * Scanning inwards from the first tissue point (just outside R_c), the first crossing below
 * thr (linear interpolation between points); 0 when rho stays above thr down to the centre.
 * Only cavity points are scanned, so oscillations in the tissue do not count. */
static double front_radius(const model *m, double thr) {
  double ut = thr / m->p.rho_phys;
  int jt = m->ne_cav * m->nq; /* first tissue point */
  for (int j = jt - 1; j >= 0; j--) {
    double ua = u_at_point(m, j), ub = u_at_point(m, j + 1);
    if (ua < ut && ub >= ut) {
      double ra = r_at_point(m, j), rb = r_at_point(m, j + 1);
      return ra + (ut - ua) / (ub - ua) * (rb - ra);
    }
  }
  return u_at_point(m, 0) >= ut ? 0.0 : r_at_point(m, jt);
}

/* Mean rho over the cavity, integrated with the discretisation's own quadrature (onepoint:
 * midpoint rule, the content its mass matrix carries; otherwise 2-point Gauss = exact for P1,
 * equal to the lumped total). */
static double cavity_mean_rho(const model *m) {
  double s = 0.0;
  for (int k = 0; k < m->ne_cav; k++) {
    double h = m->r[k + 1] - m->r[k];
    for (int q = 0; q < m->nq; q++) {
      double rq = r_at_point(m, k * m->nq + q);
      s += (m->nq == 1 ? 1.0 : 0.5) * h * rq * rq * u_at_point(m, k * m->nq + q);
    }
  }
  double rc = m->r[m->ne_cav];
  return s / (rc * rc * rc / 3.0) * m->p.rho_phys;
}

static void print_profile(const model *m, double t) {
  printf("# profile t = %g h (phi at the phi points, linearly mapped to nodes by averaging)\n", t);
  printf("# %9s %14s %14s %10s\n", "r_mm", "rho", "c", "phi");
  for (int i = 0; i < m->nn; i++) {
    /* phi near node i: mean of the adjacent phi points */
    double s = 0.0;
    int cnt = 0;
    for (int k = i - 1; k <= i; k++) {
      if (k < 0 || k >= m->ne) continue;
      int q = m->nq == 1 ? 0 : (k == i ? 0 : 1);
      s += m->phi[k * m->nq + q];
      cnt++;
    }
    printf("  %9.4f %14.6e %14.6e %10.6f\n", m->r[i], m->u[i] * m->p.rho_phys,
           m->w[i] * m->p.c_max, s / cnt);
  }
}

static int run_one(const run_cfg *cfg, run_res *rr, bcs_err *e) {
  model m;
  memset(rr, 0, sizeof *rr);
  rr->t_1e3 = rr->t_1e5 = -1.0;
  clock_t c0 = clock();
  int s = model_init(&m, cfg->disc, cfg->h, e);
  if (s) {
    model_free(&m);
    return s;
  }
  const double RS = m.p.rho_phys;
  int nsteps = (int)lround(T_END / cfg->dt);
  const double tfront[3] = {168.0, 384.0, 672.0};
  rr->min_rho = 0.0;
  rr->min_c = m.p.c_max;
  rr->min_phi = 1.0;
  rr->r_phi0 = m.r[0] + (m.r[1] - m.r[0]) * xi_of(&m, 0);
  double rho_prev = 0.0;
  for (int n = 1; n <= nsteps && !s; n++) {
    double t = n * cfg->dt, tp = (n - 1) * cfg->dt;
    s = step_adaptive(&m, cfg->dt, 0, rr, e);
    if (s) {
      bcs_err_context(e, "%s h %g dt %g at t = %g h", DISC_NAME[cfg->disc], cfg->h,
                      cfg->dt, t);
      break;
    }
    rr->steps++;
    double rho0 = m.u[0] * RS;
    if (rr->t_1e3 < 0 && rho0 > 1e3) rr->t_1e3 = tp + cfg->dt * (1e3 - rho_prev) / (rho0 - rho_prev);
    if (rr->t_1e5 < 0 && rho0 > 1e5) rr->t_1e5 = tp + cfg->dt * (1e5 - rho_prev) / (rho0 - rho_prev);
    if (rho0 > rr->peak) {
      rr->peak = rho0;
      rr->t_peak = t;
    }
    rho_prev = rho0;
    double rhoq = u_at_point(&m, 0) * RS;
    if (rhoq > rr->peak_q) {
      rr->peak_q = rhoq;
      rr->t_peak_q = t;
    }
    if (fabs(t - 756.0) < 1e-9) rr->rhoq_756 = rhoq;
    for (int i = 0; i < m.nn; i++) {
      rr->min_rho = fmin(rr->min_rho, m.u[i] * RS);
      rr->min_c = fmin(rr->min_c, m.w[i] * m.p.c_max);
    }
    for (int k = 0; k < m.ne * m.nq; k++) rr->min_phi = fmin(rr->min_phi, m.phi[k]);
    for (int j = 0; j < 3; j++)
      if (fabs(t - tfront[j]) < 1e-9) {
        rr->front[j] = front_radius(&m, 0.5 * RS);
        rr->edge[j] = front_radius(&m, 1e3);
        rr->mean[j] = cavity_mean_rho(&m);
      }
    if (fabs(t - 756.0) < 1e-9) rr->rho0_756 = rho0;
    if (fabs(t - 672.0) < 1e-9) rr->phi0_672 = m.phi[0];
    if (fabs(t - T_END) < 1e-9) rr->phi0_2688 = m.phi[0];
    for (int j = 0; j < cfg->nprof; j++)
      if (fabs(t - cfg->tprof[j]) < 1e-9) print_profile(&m, t);
  }
  rr->cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
  model_free(&m);
  return s;
}

/* ------------------------------------------------------------------ output */

static void print_header(void) {
  printf("%-8s %5s %4s %4s | %8s %8s | %9s %7s | %10s | %9s %7s %10s | %8s %8s | %6s %6s %6s | %6s %6s %6s | %9s %9s %9s |"
         " %10s %10s %9s | %4s %5s %5s\n",
         "disc", "h_mm", "dt_h", "r_q0", "t>1e3", "t>1e5", "rho0_peak", "t_peak", "rho0@756",
         "rhoq0_peak", "t_peak", "rhoq0@756",
         "phi0@672", "phi0@2688", "fr168", "fr384", "fr672", "ed168", "ed384", "ed672", "mean168", "mean384", "mean672", "min_rho", "min_c", "min_phi",
         "cuts", "nw/st", "cpu_s");
}

static void fmt_t(char *b, size_t n, double t) {
  if (t < 0) snprintf(b, n, "never");
  else snprintf(b, n, "%.1f", t);
}

static void print_row(const run_cfg *c, const run_res *r) {
  char a[32], b[32];
  fmt_t(a, sizeof a, r->t_1e3);
  fmt_t(b, sizeof b, r->t_1e5);
  printf("%-8s %5.3g %4.1f %4.2f | %8s %8s | %9.3e %7.1f | %10.3e | %9.3e %7.1f %10.3e |"
         " %8.5f %8.5f | %6.2f %6.2f %6.2f | %6.2f %6.2f %6.2f | %9.2e %9.2e %9.2e | %10.3e %10.3e %9.2e | %4d %5.1f %5.2f\n",
         DISC_NAME[c->disc], c->h, c->dt, r->r_phi0, a, b, r->peak, r->t_peak, r->rho0_756,
         r->peak_q, r->t_peak_q, r->rhoq_756, r->phi0_672, r->phi0_2688, r->front[0], r->front[1], r->front[2],
         r->edge[0], r->edge[1], r->edge[2], r->mean[0], r->mean[1], r->mean[2],
         r->min_rho, r->min_c, r->min_phi, r->cuts,
         (double)r->newton_its / (r->steps > 0 ? r->steps : 1), r->cpu);
  fflush(stdout);
}

/* Fisher-KPP estimate: linear growth rate at rho = 0 in the cavity, r(t) with the
 * cavity cytokine decaying as c_max exp(-d_c t) (production negligible, diffusion out of a
 * 30 mm sphere negligible at the centre), front speed 2 sqrt(D r(t)). */
static void print_fisher(void) {
  bcs_params p;
  bcs_err e;
  if (bcs_params_named(bench_params(), &p, &e)) {
    fprintf(stderr, "infiltration_1d: %s\n", e.msg);
    exit(1);
  }
  double H = bcs_H(&p, 1.0, NULL);
  double D1 = bcs_D_rho(&p, 0.01, 0.0, NULL, NULL);
  double Dmax = 0.0, phimax = 0.0;
  for (int i = 0; i <= 10000; i++) {
    double ph = i * 1e-4, D = bcs_D_rho(&p, ph, 0.0, NULL, NULL);
    if (D > Dmax) { Dmax = D; phimax = ph; }
  }
  double s[2], ds[4];
  bcs_sources(&p, 0.0, p.c_max, H, s, ds);
  double r0 = ds[0];
  printf("\n# Fisher-KPP estimate (linearised at rho = 0, H(Je = 1) = %.4g)\n", H);
  printf("#   growth rate r0 = ds_rho/drho(rho = 0, c = c_max) = %.4e /h (p_rho + p_rho_c "
         "c/(K+c) + p_rho_e H - d_rho)\n", r0);
  printf("#   D_rho(phi = 0.01) = %.4e mm^2/h, max D_rho = %.4e mm^2/h at phi = %.3f\n", D1, Dmax,
         phimax);
  printf("#   speed 2 sqrt(D r0): %.3e mm/h = %.3f mm/week (D(0.01)); %.3e mm/h = %.3f mm/week "
         "(max D)\n", 2 * sqrt(D1 * r0), 168 * 2 * sqrt(D1 * r0), 2 * sqrt(Dmax * r0),
         168 * 2 * sqrt(Dmax * r0));
  /* integrated distance with c(t) = c_max exp(-d_c t) */
  const double tt[4] = {168, 384, 672, 2688};
  printf("#   distance travelled with decaying cytokine, int_0^t 2 sqrt(D r(t')) dt' (mm):\n");
  printf("#   %8s %10s %10s\n", "t_h", "D(0.01)", "max D");
  for (int j = 0; j < 4; j++) {
    double d1 = 0.0, d2 = 0.0, dt = 0.05;
    for (double t = 0.5 * dt; t < tt[j]; t += dt) {
      double c = p.c_max * exp(-p.d_c * t);
      bcs_sources(&p, 0.0, c, H, s, ds);
      double r = ds[0] > 0 ? ds[0] : 0.0;
      d1 += 2 * sqrt(D1 * r) * dt;
      d2 += 2 * sqrt(Dmax * r) * dt;
    }
    printf("#   %8.0f %10.3f %10.3f\n", tt[j], d1, d2);
  }
  printf("#   cavity radius %.2f mm: even at max D the front covers < 1/3 of it by 2688 h\n",
         R_CAV);
  double Dt = bcs_D_rho(&p, 1.0, 0.0, NULL, NULL);
  printf("# Tissue side: D_rho(phi = 1) = %.3e mm^2/h, diffusion length sqrt(D t) = %.3f mm at "
         "168 h, %.3f mm at 672 h:\n#   the cell supply into the cavity comes from this "
         "boundary layer, which needs h << 0.1 mm to resolve.\n",
         Dt, sqrt(Dt * 168.0), sqrt(Dt * 672.0));
}

int main(int argc, char **argv) {
  bcs_err e;
  bcs_err_clear(&e);
  if (argc >= 4) {
    run_cfg c;
    memset(&c, 0, sizeof c);
    if (!strcmp(argv[1], "lumped")) c.disc = DISC_LUMPED;
    else if (!strcmp(argv[1], "onepoint")) c.disc = DISC_ONEPOINT;
    else if (!strcmp(argv[1], "consist")) c.disc = DISC_CONSISTENT;
    else {
      fprintf(stderr, "infiltration_1d: DISC must be lumped, onepoint or consist, got '%s'\n", argv[1]);
      return 2;
    }
    c.h = atof(argv[2]);
    c.dt = atof(argv[3]);
    if (!(c.h > 0) || !(c.dt > 0) || fabs(T_END / c.dt - lround(T_END / c.dt)) > 1e-9) {
      fprintf(stderr, "infiltration_1d: need h > 0 and dt > 0 dividing %g h\n", T_END);
      return 2;
    }
    if (argc >= 6 && !strcmp(argv[4], "--profile")) {
      char *sv = argv[5], *tok;
      while ((tok = strtok(sv, ",")) && c.nprof < MAX_PROF) {
        c.tprof[c.nprof++] = atof(tok);
        sv = NULL;
      }
    }
    run_res r;
    int s = run_one(&c, &r, &e);
    print_header();
    print_row(&c, &r);
    if (s) {
      fprintf(stderr, "infiltration_1d: %s\n", e.msg);
      return 1;
    }
    return 0;
  }
  if (argc != 1) {
    fprintf(stderr, "usage: infiltration_1d [DISC H DT [--profile T1,T2,...]]\n");
    return 2;
  }
  static const struct { int disc; double h, dt; } set[] = {
      {DISC_LUMPED, 0.03125, 4.0}, {DISC_LUMPED, 0.0625, 1.0}, {DISC_LUMPED, 0.125, 1.0},
      {DISC_LUMPED, 0.25, 0.2},    {DISC_LUMPED, 0.25, 1.0},  {DISC_LUMPED, 0.25, 4.0},
      {DISC_LUMPED, 1.0, 0.2},     {DISC_LUMPED, 2.5, 0.2},
      {DISC_LUMPED, 5.0, 0.2},     {DISC_LUMPED, 5.0, 4.0},
      {DISC_CONSISTENT, 0.25, 0.2}, {DISC_CONSISTENT, 1.0, 0.2}, {DISC_CONSISTENT, 2.5, 0.2},
      {DISC_CONSISTENT, 5.0, 0.2},
      {DISC_ONEPOINT, 0.25, 0.2}, {DISC_ONEPOINT, 1.0, 0.2}, {DISC_ONEPOINT, 2.5, 0.2},
      {DISC_ONEPOINT, 3.0, 0.2},  {DISC_ONEPOINT, 5.0, 0.2}, {DISC_ONEPOINT, 6.0, 0.2},
      {DISC_ONEPOINT, 1.0, 1.0},  {DISC_ONEPOINT, 2.5, 1.0}, {DISC_ONEPOINT, 5.0, 1.0},
      {DISC_ONEPOINT, 5.0, 4.0},
  };
  printf("# 1-D radial infiltration study: cavity r < %.5f mm, tissue to %.0f mm, run to %.0f h\n",
         R_CAV, R_OUT, T_END);
  printf("# columns: r_q0 = radius of the phi point reported as phi0 (innermost); t>1e3/t>1e5 = "
         "first time rho(r=0) exceeds 1e3/1e5 cells/mm^3;\n#   rho0_peak/t_peak = max of "
         "rho(0) over the run; rhoq0 = rho at the innermost phi point (what drives phi there);\n#   "
         "fr* / ed* = radius inside the cavity where rho = rho_phys/2 / 1e3 cells/mm^3 at "
         "168/384/672 h (on phi-point values);\n#   mean* = mean rho over the cavity (cells/mm^3);"
         " nw/st = Newton iterations per step; "
         "min_* over all nodes (phi: points) and steps; cuts = halved steps\n");
  print_header();
  int rc = 0;
  for (size_t i = 0; i < sizeof set / sizeof set[0]; i++) {
    run_cfg c;
    memset(&c, 0, sizeof c);
    c.disc = set[i].disc;
    c.h = set[i].h;
    c.dt = set[i].dt;
    run_res r;
    bcs_err_clear(&e);
    if (run_one(&c, &r, &e)) {
      printf("# FAILED: %s\n", e.msg);
      rc = 1;
      continue;
    }
    print_row(&c, &r);
  }
  print_fisher();
  return rc;
}
