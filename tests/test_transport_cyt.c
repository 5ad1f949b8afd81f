/* Transport with cytokine-enhanced migration (harbin2025, MODEL.md 5b, issue 8):
 * D_rho(phi, c) = D_rho(phi) + d_rho_cyt c/(K_rho_cyt + c) at the integration points.
 *   (a) kernel: dD_rho/dc against central finite differences;
 *   (b) the assembled Newton Jacobian (rho-rho, c-c, the nodal cross terms and the new
 *       d(R_rho)/dc block G) against finite differences of the transport residual, tet4,
 *       tet10 sub-tets and tet10 P2;
 *   (c) Newton convergence with harbin2025 against harbin2023 (residual histories);
 *   (d) d_rho_cyt = 0 through the c-dependent path gives the same bits as the default path;
 *   (e) harbin2025 fills a cytokine-rich cavity faster than harbin2023. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "test_transport_util.h"

static void load_set(const char *name, bcs_params *p) {
  bcs_err e;
  bcs_err_clear(&e);
  int s = bcs_params_named(name, p, &e);
  if (s) fprintf(stderr, "%s: %s\n", name, e.msg);
  assert_int_equal(s, 0);
}

/* Deterministic uniform numbers in [0, 1) (64-bit LCG, top 53 bits). */
static double urand(uint64_t *s) {
  *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
  return (double)(*s >> 11) * (1.0 / 9007199254740992.0);
}

static void make_box(bcs_mesh *m, double half, int n, int order) {
  bcs_err e;
  bcs_err_clear(&e);
  memset(m, 0, sizeof *m);
  double lo[3] = {-half, -half, -half}, hi[3] = {half, half, half};
  int nn[3] = {n, n, n};
  assert_int_equal(bcs_mesh_box(m, lo, hi, nn, order, &e), 0);
}

static bcs_transport *make_T(const bcs_mesh *m, const bcs_params *p, int p2) {
  bcs_err e;
  bcs_err_clear(&e);
  bcs_transport *T = NULL;
  int s = bcs_transport_create(&T, m, p, &e);
  if (s) fprintf(stderr, "%s\n", e.msg);
  assert_int_equal(s, 0);
  if (p2) {
    bcs_transport_opts o;
    bcs_transport_opts_default(&o);
    o.tet10_p2 = 1;
    bcs_transport_set_opts(T, &o);
  }
  return T;
}

/* ------------------------------------------------------------------ (a) kernel */

/* dD/dc of bcs_D_rho (harbin2025) against central differences at 2000 random (phi, c),
 * phi uniform in [0, 1.5] (across the switch at 1), c half uniform in (0, c_max], half
 * log-uniform in [1e-3 K_rho_cyt, c_max] (the steep part), step h = 1e-4 (K + c) (so
 * c - h > 0).  For f(c) = d c/(K + c) the central-difference truncation error relative to
 * f' is h^2/(K + c)^2 = 1e-8 exactly at leading order; rounding adds eps |D|/(h f') <=
 * 2.2e-16 * 0.028 * (K + c_max)/(1e-4 d K) ~ 1.1e-10.  Tolerance 1e-7 relative.
 * Also: D(phi, c) - D(phi, 0) = d c/(K + c) (the c term does not touch the phi part),
 * dD/dphi does not depend on c, c < 0 gives D(phi, 0) and dD/dc = 0 (the clip), c = 0
 * exactly gives the right derivative d K/K^2 = d/K (the c >= 0 branch: the transport Newton
 * starts from c = 0 outside the cavity, where the one-sided derivative into c > 0 is the one
 * that matters), and harbin2023 (d_rho_cyt = 0) has dD/dc = 0 and D independent of c, bit for
 * bit. */
static void test_kernel_dDdc(void **state) {
  (void)state;
  bcs_params p, p23;
  load_set("harbin2025", &p);
  load_set("harbin2023", &p23);
  assert_true(p.d_rho_cyt == 0.00612 && p.K_rho_cyt == 1e-5);
  assert_true(p23.d_rho_cyt == 0.0);
  const double K = p.K_rho_cyt, d = p.d_rho_cyt;
  uint64_t s = 12345;
  double worst = 0.0, worst_c = 0.0, worst_phi = 0.0, worst_split = 0.0;
  for (int i = 0; i < 2000; i++) {
    double phi = 1.5 * urand(&s);
    double c = (i & 1) ? p.c_max * (1.0 - urand(&s)) /* (0, c_max] */
                       : 1e-3 * K * pow(p.c_max / (1e-3 * K), urand(&s));
    double h = 1e-4 * (K + c);
    double dphi, dc, dphi0, dc0;
    double D = bcs_D_rho(&p, phi, c, &dphi, &dc);
    double D0 = bcs_D_rho(&p, phi, 0.0, &dphi0, &dc0);
    double fd = (bcs_D_rho(&p, phi, c + h, NULL, NULL) - bcs_D_rho(&p, phi, c - h, NULL, NULL)) /
                (2.0 * h);
    double rel = fabs(dc - fd) / fabs(fd);
    if (rel > worst) {
      worst = rel;
      worst_c = c;
      worst_phi = phi;
    }
    assert_true(dc > 0.0);
    assert_true(dphi == dphi0);
    assert_true(dc0 == d * K / (K * K)); /* right derivative at c = 0, as the kernel forms it */
    double split = fabs((D - D0) - d * c / (K + c)) / (d * c / (K + c));
    if (split > worst_split) worst_split = split;
    /* clip: c <= 0 is c = 0 */
    double dcn;
    assert_true(bcs_D_rho(&p, phi, -c, NULL, &dcn) == D0);
    assert_true(dcn == 0.0);
    /* harbin2023 */
    double dc23;
    assert_true(bcs_D_rho(&p23, phi, c, NULL, &dc23) == bcs_D_rho(&p23, phi, 0.0, NULL, NULL));
    assert_true(dc23 == 0.0);
  }
  printf("harbin2025 dD_rho/dc vs central FD (2000 points, h = 1e-4 (K + c)): max rel error "
         "%.3e at phi %.3f c %.3e (bound h^2/(K+c)^2 = 1e-8); D(phi,c) - D(phi,0) vs d c/(K+c): "
         "%.1e\n", worst, worst_phi, worst_c, worst_split);
  assert_true(worst < 1e-7);
  assert_true(worst_split < 1e-9); /* cancellation of D0 ~ 0.02 against a term >= 6e-6 */
  /* the derivative at the top of the range: d K/(K + c_max)^2 */
  double dcm;
  bcs_D_rho(&p, 0.3, p.c_max, NULL, &dcm);
  assert_true(fabs(dcm - d * K / ((K + p.c_max) * (K + p.c_max))) <= 1e-15 * dcm);
}

/* ------------------------------------------------------------------ (b) Jacobian vs FD */

typedef struct state {
  bcs_mesh m;
  int64_t nn, nq;
  double *C, *phi, *Je, *r0, *c0, *r, *c;
} state;

/* Random smooth-enough state on a box [-2,2]^3 with n^3 cubes: rho in [0.2, 1.2] rho_phys,
 * c in [0.5, 1] c_max (so c > 0 at every integration point, also for tet10 whose corner
 * shape functions are -0.1 there: the clip and the kernel's kink at c = 0 stay away), old
 * values likewise, phi in [0, 1.2] per point, C = I + a random symmetric perturbation
 * (|entries| <= 0.15: SPD), Je in [0.8, 2.6] (H varies). */
static void state_setup(state *S, int order, const bcs_params *p) {
  memset(S, 0, sizeof *S);
  make_box(&S->m, 2.0, 2, order);
  S->nn = S->m.nnodes;
  S->nq = S->m.nelem * 4;
  S->C = tt_alloc(9 * S->nq);
  S->phi = tt_alloc(S->nq);
  S->Je = tt_alloc(S->nn);
  S->r0 = tt_alloc(S->nn);
  S->c0 = tt_alloc(S->nn);
  S->r = tt_alloc(S->nn);
  S->c = tt_alloc(S->nn);
  uint64_t s = 777 + order;
  for (int64_t i = 0; i < S->nq; i++) {
    S->phi[i] = 1.2 * urand(&s);
    double A[9];
    for (int a = 0; a < 3; a++)
      for (int b = a; b < 3; b++) A[3 * a + b] = A[3 * b + a] = 0.15 * (2.0 * urand(&s) - 1.0) / (a == b ? 1.0 : 2.0);
    for (int r = 0; r < 9; r++) S->C[9 * i + r] = (r % 4 == 0 ? 1.0 : 0.0) + A[r];
  }
  for (int64_t a = 0; a < S->nn; a++) {
    S->Je[a] = 0.8 + 1.8 * urand(&s);
    S->r0[a] = p->rho_phys * (0.2 + urand(&s));
    S->c0[a] = p->c_max * (0.5 + 0.5 * urand(&s));
    S->r[a] = p->rho_phys * (0.2 + urand(&s));
    S->c[a] = p->c_max * (0.5 + 0.5 * urand(&s));
  }
}

static void state_free(state *S) {
  free(S->C); free(S->phi); free(S->Je); free(S->r0); free(S->c0); free(S->r); free(S->c);
  bcs_mesh_free(&S->m);
}

/* Block errors of J against FD on free rows/columns: err[b] = max |J - FD| / max |J| over
 * block b = 0 rho-rho, 1 rho-c, 2 c-rho, 3 c-c; gmax = max |entry| of the rho-c block. */
static void jac_vs_fd(bcs_transport *T, const state *S, const bcs_params *p, double dt,
                      int check_identity, double err[4], double scale[4]) {
  bcs_err e;
  bcs_err_clear(&e);
  int64_t nn = S->nn, N = 2 * nn;
  double *J = tt_alloc((size_t)(N * N)), *Rp = tt_alloc(N), *Rm = tt_alloc(N);
  double *rp = tt_alloc(nn), *cp = tt_alloc(nn);
  assert_int_equal(bcs_transport_test_linearize(T, dt, S->r0, S->c0, S->C, S->phi, S->Je, S->r,
                                                S->c, NULL, J, &e), 0);
  /* free DOFs: the Jacobian rows of Dirichlet DOFs are identity rows */
  unsigned char *fixed = calloc((size_t)N, 1);
  for (int64_t i = 0; i < N; i++) {
    int id = J[i * N + i] == 1.0;
    for (int64_t j = 0; j < N && id; j++)
      if (j != i && J[i * N + j] != 0.0) id = 0;
    fixed[i] = (unsigned char)id;
  }
  /* a free row is an identity row only by accident; the clamp nodes are those at z = -2 */
  for (int64_t a = 0; a < nn; a++) {
    int clamp = fabs(S->m.x[3 * a + 2] + 2.0) < 1e-12;
    if (check_identity) {
      assert_int_equal(fixed[2 * a], clamp);
      assert_int_equal(fixed[2 * a + 1], clamp);
    }
  }
  double emax[4] = {0, 0, 0, 0}, jmax[4] = {0, 0, 0, 0};
  for (int64_t j = 0; j < N; j++) {
    if (fixed[j]) continue;
    int fj = (int)(j & 1);
    /* rho columns: R is quadratic in rho (logistic source), so central differences are
     * exact up to rounding for any h: take h = 0.25 (rounding eps |R|/h); c columns:
     * h = 1e-6 (truncation (h/(K/c_max + u_c))^2 ~ 1e-11, rounding ~ 2e-10 |R|) */
    double h = fj ? 1e-6 : 0.25;
    for (int sgn = 0; sgn < 2; sgn++) {
      memcpy(rp, S->r, sizeof(double) * nn);
      memcpy(cp, S->c, sizeof(double) * nn);
      double dv = (sgn ? -h : h) * (fj ? p->c_max : p->rho_phys);
      if (fj) cp[j / 2] += dv;
      else rp[j / 2] += dv;
      assert_int_equal(bcs_transport_test_linearize(T, dt, S->r0, S->c0, S->C, S->phi, S->Je, rp,
                                                    cp, sgn ? Rm : Rp, NULL, &e), 0);
    }
    for (int64_t i = 0; i < N; i++) {
      if (fixed[i]) continue;
      int b = 2 * (int)(i & 1) + fj;
      double fd = (Rp[i] - Rm[i]) / (2.0 * h);
      double jv = J[i * N + j];
      if (fabs(jv - fd) > emax[b]) emax[b] = fabs(jv - fd);
      if (fabs(jv) > jmax[b]) jmax[b] = fabs(jv);
    }
  }
  for (int b = 0; b < 4; b++) {
    err[b] = emax[b] / jmax[b];
    scale[b] = jmax[b];
  }
  free(fixed); free(J); free(Rp); free(Rm); free(rp); free(cp);
}

/* max |G| = max |J(with G) - J(without G)| (test-only switch). */
static double g_max(bcs_transport *T, const state *S, double dt) {
  bcs_err e;
  int64_t N = 2 * S->nn;
  double *J1 = tt_alloc((size_t)(N * N)), *J0 = tt_alloc((size_t)(N * N)), g = 0.0;
  assert_int_equal(bcs_transport_test_linearize(T, dt, S->r0, S->c0, S->C, S->phi, S->Je, S->r,
                                                S->c, NULL, J1, &e), 0);
  bcs_transport_test_cyt_path(T, 0, 0);
  assert_int_equal(bcs_transport_test_linearize(T, dt, S->r0, S->c0, S->C, S->phi, S->Je, S->r,
                                                S->c, NULL, J0, &e), 0);
  bcs_transport_test_cyt_path(T, 0, 1);
  for (int64_t i = 0; i < N * N; i++) g = fmax(g, fabs(J1[i] - J0[i]));
  free(J1);
  free(J0);
  return g;
}

/* The Newton Jacobian of bcs_transport_step (bcs_transport_test_linearize: the blocks the
 * step factors and multiplies) against central differences of the residual, on a 2^3 box
 * with the default clamp Dirichlet (z = -2), random state (state_setup), dt = 24 h, for
 * harbin2025 and tet4 / tet10 sub-tets / tet10 P2.  Block errors relative to the block's
 * largest entry: <= 1e-6 for rho-rho, rho-c (D_rc + G), c-c, and c-rho (the cytokine
 * production, 1e-7 of the c row's scale; with h = 0.25 its rounding is ~1e-8 of itself).
 * G alone (J with G minus J without, test-only switch) to 1e-6 of its largest entry, and
 * without G the rho-c block misses by about |G|max (so the test sees G; the block's largest
 * entries are the nodal source terms -m ds_rho/dc, which G is ~10 % of here). */
static void test_jacobian_fd(void **state_) {
  (void)state_;
  bcs_params p;
  load_set("harbin2025", &p);
  const char *name[3] = {"tet4", "tet10 sub-tets", "tet10 P2"};
  const char *bn[4] = {"rho-rho", "rho-c", "c-rho", "c-c"};
  for (int mode = 0; mode < 3; mode++) {
    state S;
    state_setup(&S, mode == 0 ? 1 : 2, &p);
    bcs_transport *T = make_T(&S.m, &p, mode == 2);
    double err[4], sc[4], errn[4], scn[4];
    jac_vs_fd(T, &S, &p, 24.0, 1, err, sc);
    bcs_transport_test_cyt_path(T, 0, 0);
    jac_vs_fd(T, &S, &p, 24.0, 1, errn, scn);
    bcs_transport_test_cyt_path(T, 0, 1);
    double gmax = g_max(T, &S, 24.0);
    printf("%s (%lld nodes), harbin2025, Jacobian vs FD, max |J - FD| / max |J| per block:\n",
           name[mode], (long long)S.nn);
    for (int b = 0; b < 4; b++)
      printf("   %-8s %.2e (block max %.3e)%s", bn[b], err[b], sc[b], b == 1 ? "" : "\n");
    printf("   [G alone: max |G| = %.3e, its FD error %.2e |G|max; without G the rho-c "
           "error is %.2e |G|max]\n", gmax, err[1] * sc[1] / gmax, errn[1] * scn[1] / gmax);
    for (int b = 0; b < 4; b++) assert_true(err[b] <= 1e-6);
    assert_true(err[1] * sc[1] <= 1e-6 * gmax);   /* G itself to 1e-6 */
    assert_true(errn[1] * scn[1] >= 0.5 * gmax);  /* leaving G out is visible */
    bcs_transport_destroy(T);
    state_free(&S);
  }
}

/* ------------------------------------------------------------------ cavity problems */

typedef struct cavity {
  bcs_mesh m;
  bcs_params p;
  bcs_transport *T;
  int64_t nn, nq;
  double *C, *phi, *Je, *rho, *c, *rho1, *c1;
  int64_t centre;
} cavity;

/* Box [-half, half]^3 (n^3 cubes), ball of radius R: inside rho = rho_in, c = c_max, phi =
 * phi_wound; outside rho_phys, c = 0, phi = 1; C = diag(1 + 0.2 sin(x/8), 1 + 0.1 cos(y/8),
 * 0.9) (diagonal: M-matrix on Kuhn meshes), Je = 1 + 1.2 exp(-r^2/100) (H active at the
 * centre); clamp Dirichlet at z = -half (rho_phys, c = 0). */
static void cavity_setup(cavity *cv, const char *set, double half, double R, int n, int order,
                         int p2, double rho_in) {
  memset(cv, 0, sizeof *cv);
  make_box(&cv->m, half, n, order);
  load_set(set, &cv->p);
  cv->T = make_T(&cv->m, &cv->p, p2);
  int nqp = bcs_transport_nqp(cv->T);
  cv->nn = cv->m.nnodes;
  cv->nq = cv->m.nelem * nqp;
  cv->C = tt_alloc(9 * cv->nq);
  cv->phi = tt_alloc(cv->nq);
  cv->Je = tt_alloc(cv->nn);
  cv->rho = tt_alloc(cv->nn);
  cv->c = tt_alloc(cv->nn);
  cv->rho1 = tt_alloc(cv->nn);
  cv->c1 = tt_alloc(cv->nn);
  double *X = tt_alloc(3 * cv->nq);
  tt_qp_positions(&cv->m, X);
  for (int64_t i = 0; i < cv->nq; i++) {
    const double *x = X + 3 * i;
    double r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    cv->phi[i] = r2 < R * R ? cv->p.phi_wound : 1.0;
    cv->C[9 * i + 0] = 1.0 + 0.2 * sin(x[0] / 8.0);
    cv->C[9 * i + 4] = 1.0 + 0.1 * cos(x[1] / 8.0);
    cv->C[9 * i + 8] = 0.9;
  }
  free(X);
  cv->centre = -1;
  for (int64_t a = 0; a < cv->nn; a++) {
    const double *x = cv->m.x + 3 * a;
    double r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    int in = r2 <= R * R;
    cv->rho[a] = in ? rho_in : cv->p.rho_phys;
    cv->c[a] = in ? cv->p.c_max : 0.0;
    cv->Je[a] = 1.0 + 1.2 * exp(-r2 / 100.0);
    if (r2 < 1e-18) cv->centre = a;
  }
  assert_true(cv->centre >= 0);
}

static void cavity_free(cavity *cv) {
  free(cv->C); free(cv->phi); free(cv->Je); free(cv->rho); free(cv->c); free(cv->rho1);
  free(cv->c1);
  bcs_transport_destroy(cv->T);
  bcs_mesh_free(&cv->m);
}

static int cavity_step(cavity *cv, double dt, bcs_transport_stats *st, bcs_err *e) {
  memcpy(cv->rho1, cv->rho, sizeof(double) * cv->nn);
  memcpy(cv->c1, cv->c, sizeof(double) * cv->nn);
  return bcs_transport_step(cv->T, dt, cv->rho, cv->c, cv->C, cv->phi, cv->Je, cv->rho1, cv->c1,
                            st, e);
}

static void cavity_accept(cavity *cv) {
  memcpy(cv->rho, cv->rho1, sizeof(double) * cv->nn);
  memcpy(cv->c, cv->c1, sizeof(double) * cv->nn);
}

/* ------------------------------------------------------------------ (c) Newton convergence */

/* Scaled residual after k = 0, 1, ... Newton iterations of one step (max_iter = k: Newton
 * is deterministic and every call refactors, so the k-th call stops at the k-th iterate of
 * the full solve).  Returns the iteration count of the full solve; hist[k][f]. */
static int newton_history(cavity *cv, double dt, double hist[][2], int kmax) {
  bcs_err e;
  bcs_transport_opts o;
  bcs_transport_opts_default(&o);
  bcs_transport_stats st;
  assert_int_equal(cavity_step(cv, dt, &st, &e), 0);
  int n = st.iterations;
  assert_true(n < kmax);
  for (int k = 0; k <= n; k++) {
    o.max_iter = k;
    bcs_transport_set_opts(cv->T, &o);
    int s = cavity_step(cv, dt, &st, &e);
    assert_int_equal(s, k == n ? 0 : BCS_ENUM);
    hist[k][0] = st.res[0];
    hist[k][1] = st.res[1];
  }
  bcs_transport_opts_default(&o);
  bcs_transport_set_opts(cv->T, &o);
  assert_int_equal(cavity_step(cv, dt, &st, &e), 0); /* leaves rho1, c1 at the solution */
  return n;
}

/* Cavity on [-20,20]^3 (radius 12, rho = rho_wound, c = c_max inside), 4 steps of 24 h from
 * the sharp initial state, the same problem for five variants: harbin2023 and harbin2025 with
 * the default modified Newton (a factor is reused after an iteration that reduced the
 * residual >= 10x), and with plain Newton (test-only: refactor every iteration) harbin2023,
 * harbin2025, and harbin2025 without G (test-only).  Prints the residual history (max of the
 * two fields' scaled residuals) per step.  Asserts: (1) default harbin2025 converges in at
 * most the iterations of default harbin2023 + 1 at every step; (2) plain Newton harbin2025
 * converges quadratically: every iteration from a residual below 1e-2 on that does not end
 * below 1e-13 (rounding) has observed order log(r_k+1/r_k)/log(r_k/r_k-1) >= 1.6 (exactly
 * 2 for an exact Jacobian; 1.6 leaves room for the 1e-6-accurate Gauss-Seidel solve);
 * (3) without G the plain Newton needs more iterations in total (linear convergence).
 * tet4 and tet10 (sub-tets). */
#define NVAR 5
static void test_newton_convergence(void **state) {
  (void)state;
  const char *set[NVAR] = {"harbin2023", "harbin2025", "harbin2023", "harbin2025", "harbin2025"};
  const char *lab[NVAR] = {"harbin2023", "harbin2025", "2023 Newton", "2025 Newton",
                           "2025 Newton no G"};
  for (int order = 1; order <= 2; order++) {
    cavity cv[NVAR];
    int tot[NVAR] = {0};
    for (int v = 0; v < NVAR; v++) {
      cavity_setup(&cv[v], set[v], 20.0, 12.0, order == 1 ? 6 : 4, order, 0, 0.0);
      for (int64_t a = 0; a < cv[v].nn; a++)
        if (cv[v].rho[a] == 0.0) cv[v].rho[a] = cv[v].p.rho_wound;
      if (v >= 2) bcs_transport_test_full_newton(cv[v].T, 1);
    }
    bcs_transport_test_cyt_path(cv[4].T, 0, 0);
    double worst_order = INFINITY;
    for (int step = 0; step < 4; step++) {
      int its[NVAR];
      double hist[NVAR][40][2];
      for (int v = 0; v < NVAR; v++) {
        its[v] = newton_history(&cv[v], 24.0, hist[v], 40);
        tot[v] += its[v];
        printf("tet%d step %d %-16s %2d its: ", order == 1 ? 4 : 10, step, lab[v], its[v]);
        for (int k = 0; k <= its[v]; k++) printf(" %.1e", fmax(hist[v][k][0], hist[v][k][1]));
        printf("\n");
      }
      assert_true(its[1] <= its[0] + 1);
      for (int k = 2; k <= its[3]; k++) {
        double rm = fmax(hist[3][k - 2][0], hist[3][k - 2][1]);
        double r0 = fmax(hist[3][k - 1][0], hist[3][k - 1][1]);
        double r1 = fmax(hist[3][k][0], hist[3][k][1]);
        if (r0 < 1e-2 && r1 > 1e-13) {
          double q = log(r1 / r0) / log(r0 / rm);
          if (q < worst_order) worst_order = q;
          assert_true(q >= 1.6);
        }
      }
      for (int v = 0; v < NVAR; v++) cavity_accept(&cv[v]);
    }
    printf("tet%d total iterations over 4 steps:", order == 1 ? 4 : 10);
    for (int v = 0; v < NVAR; v++) printf("  %s %d", lab[v], tot[v]);
    printf("; worst observed order of plain Newton harbin2025 %.2f\n", worst_order);
    assert_true(tot[4] >= tot[3]);
    for (int v = 0; v < NVAR; v++) cavity_free(&cv[v]);
  }
}

/* ------------------------------------------------------------------ (d) same bits */

/* harbin2023 (d_rho_cyt = 0) on the cavity problem, 4 steps (24, 48, 48, 24 h): the default
 * path and the c-dependent path forced with amplitude 0 (K[0] re-assembled at every residual,
 * G = 0 multiplied in the Gauss-Seidel sweeps, octahedron diagonals from c_old) give the
 * same fields bit for bit (memcmp), the same iteration, factorisation and sweep counts and
 * the same residual bits; so does harbin2025 with d_rho_cyt overridden to 0.  tet4, tet10
 * sub-tets, tet10 P2. */
static void test_zero_amplitude_bits(void **state) {
  (void)state;
  const double dts[4] = {24.0, 48.0, 48.0, 24.0};
  for (int mode = 0; mode < 3; mode++) {
    cavity cv[3];
    for (int v = 0; v < 3; v++) {
      cavity_setup(&cv[v], v == 2 ? "harbin2025" : "harbin2023", 20.0, 12.0, 4,
                   mode == 0 ? 1 : 2, mode == 2, 0.0);
      for (int64_t a = 0; a < cv[v].nn; a++)
        if (cv[v].rho[a] == 0.0) cv[v].rho[a] = cv[v].p.rho_wound;
    }
    bcs_transport_test_cyt_path(cv[1].T, 1, 1);
    cv[2].p.d_rho_cyt = 0.0;
    bcs_transport_set_params(cv[2].T, &cv[2].p);
    int nsame = 0;
    for (int k = 0; k < 4; k++) {
      bcs_transport_stats st[3];
      bcs_err e;
      for (int v = 0; v < 3; v++) assert_int_equal(cavity_step(&cv[v], dts[k], &st[v], &e), 0);
      for (int v = 1; v < 3; v++) {
        assert_memory_equal(cv[0].rho1, cv[v].rho1, sizeof(double) * cv[0].nn);
        assert_memory_equal(cv[0].c1, cv[v].c1, sizeof(double) * cv[0].nn);
        assert_int_equal(st[0].iterations, st[v].iterations);
        assert_int_equal(st[0].factorizations, st[v].factorizations);
        assert_int_equal(st[0].gs_sweeps, st[v].gs_sweeps);
        assert_memory_equal(st[0].res, st[v].res, sizeof st[0].res);
        nsame++;
      }
      for (int v = 0; v < 3; v++) cavity_accept(&cv[v]);
    }
    printf("%s: default path == forced c-dependent path (amplitude 0) == harbin2025 with "
           "d_rho_cyt = 0, bit for bit, %d comparisons over 4 steps; centre rho %.6e\n",
           mode == 0 ? "tet4" : mode == 1 ? "tet10 sub-tets" : "tet10 P2", nsame,
           cv[0].rho[cv[0].centre]);
    for (int v = 0; v < 3; v++) cavity_free(&cv[v]);
  }
}

/* ------------------------------------------------------------------ (e) physics */

/* A small empty cavity (radius 2.5 mm in [-5,5]^3, 1 mm cubes; rho = 0, c = c_max, phi =
 * phi_wound inside), 14 daily steps (336 h), harbin2023 against harbin2025: with cytokine
 * in the cavity D_rho rises from D(phi_wound) = 4e-4 to about 6e-3 mm^2/h, so more cells
 * reach the centre and the cavity holds more cells (lumped integral over the cavity's nodes).
 * Asserts both larger with harbin2025, the centre by at least 2x (measured: see output), and
 * rho, c >= 0 throughout.  tet4 and tet10 (sub-tets, 2 mm cubes). */
static void test_cavity_faster(void **state) {
  (void)state;
  for (int order = 1; order <= 2; order++) {
    double centre[2], cells[2];
    int its[2] = {0, 0};
    for (int v = 0; v < 2; v++) {
      cavity cv;
      cavity_setup(&cv, v ? "harbin2025" : "harbin2023", 5.0, 2.5, order == 1 ? 10 : 5, order,
                   0, 0.0);
      bcs_err e;
      double mn = INFINITY;
      for (int k = 0; k < 14; k++) {
        bcs_transport_stats st;
        int s = cavity_step(&cv, 24.0, &st, &e);
        if (s) fprintf(stderr, "%s\n", e.msg);
        assert_int_equal(s, 0);
        its[v] += st.iterations;
        mn = fmin(mn, fmin(st.min_rho / cv.p.rho_phys, st.min_c / cv.p.c_max));
        cavity_accept(&cv);
      }
      const double *ms = bcs_transport_lumped_mass(cv.T);
      cells[v] = 0.0;
      for (int64_t a = 0; a < cv.nn; a++) {
        const double *x = cv.m.x + 3 * a;
        if (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < 2.5 * 2.5 - 1e-9)
          cells[v] += ms[a] * cv.rho[a];
      }
      centre[v] = cv.rho[cv.centre];
      printf("tet%d %s, 336 h: centre rho %.4e cells/mm^3, centre c %.3e g/mm^3, cells in the "
             "cavity %.4e, min scaled %.2e, %d Newton its\n", order == 1 ? 4 : 10,
             v ? "harbin2025" : "harbin2023", centre[v], cv.c[cv.centre], cells[v], mn, its[v]);
      assert_true(mn >= -1e-12);
      cavity_free(&cv);
    }
    printf("tet%d harbin2025 / harbin2023: centre %.2f, cavity cells %.2f\n", order == 1 ? 4 : 10,
           centre[1] / centre[0], cells[1] / cells[0]);
    assert_true(centre[1] > 2.0 * centre[0]);
    assert_true(cells[1] > cells[0]);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_kernel_dDdc),
      cmocka_unit_test(test_jacobian_fd),
      cmocka_unit_test(test_newton_convergence),
      cmocka_unit_test(test_zero_amplitude_bits),
      cmocka_unit_test(test_cavity_faster),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
