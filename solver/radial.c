/* radial.c - the radial reduced model (bcs_radial.h): discretisation, time loop. */
#include "bcs_radial.h"

#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static const double PI = 3.14159265358979323846;

/* 2-point Gauss on [0, 1] */
static const double GX[2] = {0.21132486540518711775, 0.78867513459481288225};

/* band storage for LAPACKE_dgbsv: unknowns interleaved (u_i, w_i), neighbours couple +-3 */
#define KL 3
#define KU 3
#define LDAB (2 * KL + KU + 1)

typedef struct rmodel {
  const bcs_params *p;
  const bcs_radial_opts *o;
  double H;
  int ne, nn, ne_cav;
  double *r;
  double *u, *w, *u0, *w0;   /* rho/rho_phys, c/c_max */
  double *phi, *phi0;        /* 2 per element */
  double *ab, *res, *du;
  lapack_int *ipiv;
} rmodel;

double bcs_radial_sphere_radius(double volume_mm3) {
  return cbrt(3.0 * volume_mm3 / (4.0 * PI));
}

int bcs_radial_opts_check(bcs_radial_opts *o, bcs_err *e) {
  if (!(o->R_cav > 0.0) || !isfinite(o->R_cav))
    return bcs_fail(e, BCS_EINPUT, "radial: cavity radius %g mm must be positive (from the "
                    "cavity volume)", o->R_cav);
  if (o->R_out == 0.0) o->R_out = o->R_cav + BCS_RADIAL_MARGIN_MM;
  if (!(o->R_out > o->R_cav) || !isfinite(o->R_out))
    return bcs_fail(e, BCS_EINPUT, "radial: outer radius %g mm must exceed the cavity radius "
                    "%g mm", o->R_out, o->R_cav);
  if (o->h == 0.0) o->h = BCS_RADIAL_H_MM;
  if (!(o->h > 0.0) || o->h > o->R_cav || (o->R_out - o->R_cav) / o->h > 1e6 || o->R_cav / o->h > 1e6)
    return bcs_fail(e, BCS_EINPUT, "radial: element size h %g mm must be in (0, R_cav = %g] "
                    "and give at most 1e6 elements per region", o->h, o->R_cav);
  if (o->dt == 0.0) o->dt = BCS_RADIAL_DT_H;
  if (!(o->until_h > 0.0) || !isfinite(o->until_h))
    return bcs_fail(e, BCS_EINPUT, "radial: end time %g h must be positive", o->until_h);
  if (!(o->dt > 0.0) || o->dt > o->until_h)
    return bcs_fail(e, BCS_EINPUT, "radial: time step %g h must be in (0, until = %g h]", o->dt,
                    o->until_h);
  if (o->save_every_h == 0.0) o->save_every_h = 12.0;
  if (!(o->save_every_h > 0.0))
    return bcs_fail(e, BCS_EINPUT, "radial: save interval %g h must be positive", o->save_every_h);
  if (o->tol == 0.0) o->tol = 1e-10;
  if (!(o->tol >= 1e-14) || o->tol > 1e-3)
    return bcs_fail(e, BCS_EINPUT, "radial: tolerance %g must be in [1e-14, 1e-3] (below 1e-14 "
                    "the scaled corrections are round-off)", o->tol);
  if (o->max_newton == 0) o->max_newton = 40;
  if (o->max_newton < 2 || o->max_newton > 1000)
    return bcs_fail(e, BCS_EINPUT, "radial: max_newton %d must be in [2, 1000]", o->max_newton);
  return BCS_OK;
}

static void ab_add(rmodel *m, int i, int j, double v) {
  m->ab[(KL + KU + i - j) + (size_t)j * LDAB] += v;
}

static void model_free(rmodel *m) {
  free(m->r), free(m->u), free(m->w), free(m->u0), free(m->w0);
  free(m->phi), free(m->phi0), free(m->ab), free(m->res), free(m->du), free(m->ipiv);
}

static int model_init(rmodel *m, const bcs_params *p, const bcs_radial_opts *o, bcs_err *e) {
  memset(m, 0, sizeof *m);
  m->p = p;
  m->o = o;
  m->H = bcs_H(p, 1.0, NULL);
  int nc = (int)lround(o->R_cav / o->h), nt = (int)lround((o->R_out - o->R_cav) / o->h);
  if (nc < 1) nc = 1;
  if (nt < 1) nt = 1;
  m->ne_cav = nc;
  m->ne = nc + nt;
  m->nn = m->ne + 1;
  size_t nn = (size_t)m->nn, n2 = 2 * nn;
  m->r = malloc(nn * sizeof(double));
  m->u = malloc(nn * sizeof(double));
  m->w = malloc(nn * sizeof(double));
  m->u0 = malloc(nn * sizeof(double));
  m->w0 = malloc(nn * sizeof(double));
  m->phi = malloc(2 * (size_t)m->ne * sizeof(double));
  m->phi0 = malloc(2 * (size_t)m->ne * sizeof(double));
  m->ab = malloc((size_t)LDAB * n2 * sizeof(double));
  m->res = malloc(n2 * sizeof(double));
  m->du = malloc(n2 * sizeof(double));
  m->ipiv = malloc(n2 * sizeof(lapack_int));
  if (!m->r || !m->u || !m->w || !m->u0 || !m->w0 || !m->phi || !m->phi0 || !m->ab || !m->res ||
      !m->du || !m->ipiv)
    return bcs_fail(e, BCS_ENOMEM, "radial: out of memory for %d nodes", m->nn);
  for (int i = 0; i <= nc; i++) m->r[i] = o->R_cav * i / nc;
  for (int i = 1; i <= nt; i++) m->r[nc + i] = o->R_cav + (o->R_out - o->R_cav) * i / nt;
  m->r[nc] = o->R_cav;
  for (int i = 0; i < m->nn; i++) {
    int cav = i <= nc; /* the node on the cavity surface counts as cavity (MODEL.md 6) */
    m->u[i] = cav ? p->rho_wound / p->rho_phys : 1.0;
    m->w[i] = cav ? 1.0 : 0.0;
    if (o->c_init) m->w[i] = o->c_init(m->r[i], o->c_init_ctx) / p->c_max;
    if (o->no_sources && o->c_init) m->u[i] = 1.0;
  }
  m->u[m->nn - 1] = 1.0; /* Dirichlet values */
  m->w[m->nn - 1] = o->c_init ? m->w[m->nn - 1] : 0.0;
  for (int k = 0; k < m->ne; k++)
    for (int q = 0; q < 2; q++) m->phi[2 * k + q] = k < nc ? p->phi_wound : 1.0;
  return BCS_OK;
}

/* Newton system J du = -R for R = M (U - U_old) + dt K(phi, c) U - dt M S(U), rows scaled by
 * 1/rho_phys, 1/c_max; Dirichlet rows at the outer node (value fixed at its initial one). */
static void assemble(rmodel *m, double dt, double ubc, double wbc) {
  const bcs_params *p = m->p;
  const double RS = p->rho_phys, CS = p->c_max;
  int n = 2 * m->nn;
  memset(m->ab, 0, sizeof(double) * (size_t)LDAB * (size_t)n);
  memset(m->res, 0, sizeof(double) * (size_t)n);
  for (int k = 0; k < m->ne; k++) {
    int a = k, b = k + 1, nd[2] = {a, b};
    double ra = m->r[a], rb = m->r[b], h = rb - ra;
    double gu = (m->u[b] - m->u[a]) / h; /* rho' (scaled) */
    double kr = 0.0, kc = 0.0, krc[2] = {0.0, 0.0};
    for (int q = 0; q < 2; q++) {
      double rq = ra + h * GX[q], wq = 0.5 * h * rq * rq;
      double cq = ((1.0 - GX[q]) * m->w[a] + GX[q] * m->w[b]) * CS;
      double dDdc = 0.0;
      double D = bcs_D_rho(p, m->phi[2 * k + q], cq > 0.0 ? cq : 0.0, NULL, &dDdc);
      if (!(cq > 0.0)) dDdc = 0.0;
      kr += wq * D;
      kc += wq * p->D_c;
      /* d(flux)/d w_j: dD/dc * CS * N_j(q) * gu */
      krc[0] += wq * dDdc * CS * (1.0 - GX[q]);
      krc[1] += wq * dDdc * CS * GX[q];
    }
    /* element diffusion: (int D r^2) / h^2 [1 -1; -1 1] */
    for (int i = 0; i < 2; i++) {
      double sgi = i == 0 ? -1.0 : 1.0; /* N_i' h */
      for (int j = 0; j < 2; j++) {
        double sg = i == j ? 1.0 : -1.0;
        ab_add(m, 2 * nd[i], 2 * nd[j], dt * kr * sg / (h * h));
        ab_add(m, 2 * nd[i] + 1, 2 * nd[j] + 1, dt * kc * sg / (h * h));
        m->res[2 * nd[i]] += dt * kr * sg / (h * h) * m->u[nd[j]];
        m->res[2 * nd[i] + 1] += dt * kc * sg / (h * h) * m->w[nd[j]];
        /* flux sensitivity to c: R_i = dt int D N_i' rho' r^2 -> dt krc_j gu N_i' */
        ab_add(m, 2 * nd[i], 2 * nd[j] + 1, dt * krc[j] * gu * sgi / h);
      }
    }
    /* lumped mass int N_i r^2 (the 2-point rule is exact: cubic integrand) */
    double Ml[2] = {0.0, 0.0};
    for (int q = 0; q < 2; q++) {
      double rq = ra + h * GX[q];
      Ml[0] += 0.5 * h * rq * rq * (1.0 - GX[q]);
      Ml[1] += 0.5 * h * rq * rq * GX[q];
    }
    for (int i = 0; i < 2; i++) {
      int ni = nd[i];
      double s[2] = {0.0, 0.0}, ds[4] = {0.0, 0.0, 0.0, 0.0};
      if (!m->o->no_sources) bcs_sources(p, m->u[ni] * RS, m->w[ni] * CS, m->H, s, ds);
      double M = Ml[i];
      m->res[2 * ni] += M * (m->u[ni] - m->u0[ni]) - dt * M * s[0] / RS;
      m->res[2 * ni + 1] += M * (m->w[ni] - m->w0[ni]) - dt * M * s[1] / CS;
      ab_add(m, 2 * ni, 2 * ni, M - dt * M * ds[0]);
      ab_add(m, 2 * ni, 2 * ni + 1, -dt * M * ds[1] * CS / RS);
      ab_add(m, 2 * ni + 1, 2 * ni, -dt * M * ds[2] * RS / CS);
      ab_add(m, 2 * ni + 1, 2 * ni + 1, M - dt * M * ds[3]);
    }
  }
  int D = m->nn - 1;
  for (int f = 0; f < 2; f++) {
    int row = 2 * D + f;
    for (int col = row - KU; col <= row + KL && col < n; col++)
      if (col >= 0) m->ab[(KL + KU + row - col) + (size_t)col * LDAB] = 0.0;
    m->ab[(KL + KU) + (size_t)row * LDAB] = 1.0;
    m->res[row] = f == 0 ? m->u[D] - ubc : m->w[D] - wbc;
  }
}

/* Local phi update at every Gauss point from the current (u, w); max change in *chg. */
static void update_phi(rmodel *m, double dt, double *chg) {
  const bcs_params *p = m->p;
  double mx = 0.0;
  if (m->o->no_sources) {
    *chg = 0.0;
    return;
  }
  for (int k = 0; k < m->ne; k++)
    for (int q = 0; q < 2; q++) {
      double u = (1.0 - GX[q]) * m->u[k] + GX[q] * m->u[k + 1];
      double w = (1.0 - GX[q]) * m->w[k] + GX[q] * m->w[k + 1];
      double pn = bcs_phi_step(p, dt, u * p->rho_phys, w * p->c_max, m->H, m->phi0[2 * k + q]);
      mx = fmax(mx, fabs(pn - m->phi[2 * k + q]));
      m->phi[2 * k + q] = pn;
    }
  *chg = mx;
}

/* One backward-Euler step of size dt from the saved old state; BCS_ENUM if not converged. */
static int be_step(rmodel *m, double dt, int *its, bcs_err *e) {
  int n = 2 * m->nn, D = m->nn - 1;
  double ubc = m->u0[D], wbc = m->w0[D];
  double dmax = NAN, chg = NAN;
  for (int it = 0; it < m->o->max_newton; it++) {
    assemble(m, dt, ubc, wbc);
    for (int i = 0; i < n; i++) m->du[i] = -m->res[i];
    lapack_int info = LAPACKE_dgbsv(LAPACK_COL_MAJOR, n, KL, KU, 1, m->ab, LDAB, m->ipiv, m->du, n);
    if (info != 0) return bcs_fail(e, BCS_ENUM, "radial: dgbsv info %d (singular step matrix)", (int)info);
    dmax = 0.0;
    for (int i = 0; i < m->nn; i++) {
      m->u[i] += m->du[2 * i];
      m->w[i] += m->du[2 * i + 1];
      dmax = fmax(dmax, fmax(fabs(m->du[2 * i]), fabs(m->du[2 * i + 1])));
    }
    (*its)++;
    if (!isfinite(dmax)) break;
    update_phi(m, dt, &chg);
    if (!isfinite(chg)) break;
    if (dmax < m->o->tol && chg < m->o->tol) return BCS_OK;
  }
  return bcs_fail(e, BCS_ENUM, "radial: Newton/phi iteration not converged in %d iterations "
                  "(last correction %.3g, phi change %.3g; tolerance %.3g)", m->o->max_newton,
                  dmax, chg, m->o->tol);
}

static void save_old(rmodel *m) {
  memcpy(m->u0, m->u, sizeof(double) * (size_t)m->nn);
  memcpy(m->w0, m->w, sizeof(double) * (size_t)m->nn);
  memcpy(m->phi0, m->phi, sizeof(double) * 2 * (size_t)m->ne);
}

static void restore_old(rmodel *m) {
  memcpy(m->u, m->u0, sizeof(double) * (size_t)m->nn);
  memcpy(m->w, m->w0, sizeof(double) * (size_t)m->nn);
  memcpy(m->phi, m->phi0, sizeof(double) * 2 * (size_t)m->ne);
}

/* A step of dt; a failed attempt is discarded and done as two halves (depth <= 12). */
static int step_split(rmodel *m, double dt, int depth, bcs_radial_out *out, bcs_err *e) {
  save_old(m);
  bcs_err le;
  bcs_err_clear(&le);
  if (be_step(m, dt, &out->newton_its, &le) == BCS_OK) {
    out->steps++; /* accepted (sub)steps */
    return BCS_OK;
  }
  restore_old(m);
  if (depth >= 12)
    return bcs_fail(e, BCS_ENUM, "%s; still after 12 halvings of the step (dt %g h)", le.msg, dt);
  out->cuts++;
  BCS_TRY(step_split(m, 0.5 * dt, depth + 1, out, e));
  return step_split(m, 0.5 * dt, depth + 1, out, e);
}

static int out_push(bcs_radial_out *out, int *cap, double t, const rmodel *m) {
  if (out->n >= *cap) {
    int nc = *cap ? 2 * *cap : 256;
    double *a[4] = {realloc(out->t, sizeof(double) * (size_t)nc), NULL, NULL, NULL};
    if (!a[0]) return BCS_ENOMEM;
    out->t = a[0];
    if (!(a[1] = realloc(out->rho0, sizeof(double) * (size_t)nc))) return BCS_ENOMEM;
    out->rho0 = a[1];
    if (!(a[2] = realloc(out->c0, sizeof(double) * (size_t)nc))) return BCS_ENOMEM;
    out->c0 = a[2];
    if (!(a[3] = realloc(out->phi0, sizeof(double) * (size_t)nc))) return BCS_ENOMEM;
    out->phi0 = a[3];
    *cap = nc;
  }
  out->t[out->n] = t;
  out->rho0[out->n] = m->u[0] * m->p->rho_phys;
  out->c0[out->n] = m->w[0] * m->p->c_max;
  out->phi0[out->n] = m->phi[0];
  out->n++;
  return BCS_OK;
}

static void track_extrema(bcs_radial_out *out, const rmodel *m) {
  for (int i = 0; i < m->nn; i++) {
    out->min_rho = fmin(out->min_rho, m->u[i] * m->p->rho_phys);
    out->max_rho = fmax(out->max_rho, m->u[i] * m->p->rho_phys);
    out->min_c = fmin(out->min_c, m->w[i] * m->p->c_max);
  }
  for (int k = 0; k < 2 * m->ne; k++) out->min_phi = fmin(out->min_phi, m->phi[k]);
}

static int final_profiles(bcs_radial_out *out, const rmodel *m) {
  size_t nn = (size_t)m->nn;
  out->nn = m->nn;
  out->r = malloc(nn * sizeof(double));
  out->rho = malloc(nn * sizeof(double));
  out->c = malloc(nn * sizeof(double));
  out->phi = malloc(nn * sizeof(double));
  if (!out->r || !out->rho || !out->c || !out->phi) return BCS_ENOMEM;
  for (int i = 0; i < m->nn; i++) {
    out->r[i] = m->r[i];
    out->rho[i] = m->u[i] * m->p->rho_phys;
    out->c[i] = m->w[i] * m->p->c_max;
    double s = 0.0;
    int cnt = 0;
    if (i > 0) s += m->phi[2 * (i - 1) + 1], cnt++;
    if (i < m->ne) s += m->phi[2 * i], cnt++;
    out->phi[i] = s / cnt;
  }
  return BCS_OK;
}

int bcs_radial_run(const bcs_params *p, const bcs_radial_opts *oin, bcs_radial_out *out,
                   bcs_err *e) {
  memset(out, 0, sizeof *out);
  bcs_radial_opts o = *oin;
  BCS_TRY(bcs_radial_opts_check(&o, e));
  clock_t c0 = clock();
  rmodel m;
  int rc = model_init(&m, p, &o, e);
  int init_ok = rc == BCS_OK, cap = 0;
  out->R_cav = o.R_cav, out->R_out = o.R_out, out->dt = o.dt;
  out->h_cav = o.R_cav / m.ne_cav;
  out->h_tis = (o.R_out - o.R_cav) / (m.ne - m.ne_cav > 0 ? m.ne - m.ne_cav : 1);
  out->r_phi0 = init_ok ? GX[0] * m.r[1] : 0.0;
  out->min_rho = out->min_c = out->min_phi = INFINITY;
  out->max_rho = -INFINITY;
  if (!rc) {
    track_extrema(out, &m);
    if (out_push(out, &cap, 0.0, &m)) rc = bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
  }
  /* fixed steps of dt; the last one shortened to land on until_h; centre values saved every
   * save_every_h (the step is cut to land on each save time) */
  double t = 0.0, next_save = o.save_every_h;
  while (!rc && t < o.until_h - 1e-9 * o.until_h) {
    double tgt = fmin(o.until_h, next_save), dt = fmin(o.dt, tgt - t);
    if (tgt - (t + dt) < 1e-9 * o.dt) dt = tgt - t; /* no sliver step */
    rc = step_split(&m, dt, 0, out, e);
    if (rc) {
      bcs_err_context(e, "radial model at t = %.6g h (step %g h, h %g mm)", t + dt, dt, o.h);
      break;
    }
    t = (tgt - (t + dt) < 1e-9 * o.dt) ? tgt : t + dt;
    track_extrema(out, &m);
    if (!isfinite(out->min_rho) || !isfinite(out->min_c) || !isfinite(out->min_phi)) {
      rc = bcs_fail(e, BCS_ENUM, "radial model: non-finite state at t = %.6g h", t);
      break;
    }
    if (t >= tgt && tgt == next_save) {
      if (out_push(out, &cap, t, &m)) rc = bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
      next_save += o.save_every_h;
    } else if (t >= o.until_h) {
      if (out_push(out, &cap, t, &m)) rc = bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
    }
  }
  if (init_ok && final_profiles(out, &m) && !rc) rc = bcs_fail(e, BCS_ENOMEM, "radial: out of memory");
  model_free(&m);
  out->cpu_s = (double)(clock() - c0) / CLOCKS_PER_SEC;
  return rc;
}

void bcs_radial_out_free(bcs_radial_out *out) {
  free(out->t), free(out->rho0), free(out->c0), free(out->phi0);
  free(out->r), free(out->rho), free(out->c), free(out->phi);
  memset(out, 0, sizeof *out);
}
