/* test_transport_util.h - helpers shared by the transport tests (header-only, static). */
#ifndef TEST_TRANSPORT_UTIL_H
#define TEST_TRANSPORT_UTIL_H

#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fem.h"
#include "bcs_kernels.h"
#include "bcs_mesh.h"
#include "bcs_transport.h"
#include "test_params_util.h"

/* Reference parameters with every source rate zero and constant diffusivities. */
static inline void tt_params_pure_diffusion(bcs_params *p, double D_rho, double D_c) {
  test_params_cbm2023(p);
  p->p_rho = p->p_rho_c = p->p_rho_e = p->d_rho = 0.0;
  p->p_c_rho = p->p_c_e = p->d_c = 0.0;
  p->d_rho_phi = 0.0; /* D_rho(phi) = d_rho_0 */
  p->d_rho_0 = D_rho;
  p->D_c = D_c;
}

static inline double *tt_alloc(size_t n) {
  double *v = calloc(n ? n : 1, sizeof *v);
  if (!v) {
    fprintf(stderr, "test: out of memory\n");
  }
  return v;
}

/* Physical positions of the nqp (bcs_quad_tet(2)) integration points, [3*(k*nqp+g)]. */
static inline void tt_qp_positions(const bcs_mesh *m, double *X) {
  bcs_quad q;
  bcs_quad_tet(2, &q);
  for (int g = 0; g < q.n; g++) {
    double N[10], dN[10][3];
    bcs_shape_tet(m->npe, q.xi[g], N, dN);
    for (int64_t k = 0; k < m->nelem; k++) {
      double *x = X + 3 * (k * q.n + g);
      x[0] = x[1] = x[2] = 0.0;
      for (int i = 0; i < m->npe; i++) {
        const double *xa = m->x + 3 * m->cells[m->npe * k + i];
        for (int d = 0; d < 3; d++) x[d] += N[i] * xa[d];
      }
    }
  }
}

/* L2 norm over the mesh (degree-5 rule) of u_h - u_ex, with u_h the FE interpolant of the
 * nodal array u (scaled by 1/scale); ex(x, ctx) the exact scaled field.  Returns the RMS
 * (L2 norm / sqrt(volume)). */
static inline double tt_l2_error(const bcs_mesh *m, const double *u, double scale,
                                 double (*ex)(const double *x, void *ctx), void *ctx) {
  bcs_quad q;
  bcs_quad_tet(5, &q);
  double err = 0.0, vol = 0.0;
  for (int64_t k = 0; k < m->nelem; k++) {
    double X[10][3];
    for (int i = 0; i < m->npe; i++)
      for (int d = 0; d < 3; d++) X[i][d] = m->x[3 * m->cells[m->npe * k + i] + d];
    for (int g = 0; g < q.n; g++) {
      double N[10], dN[10][3], dNdX[10][3], x[3] = {0, 0, 0}, uh = 0.0;
      bcs_shape_tet(m->npe, q.xi[g], N, dN);
      double dj = bcs_grad_tet(m->npe, (const double(*)[3])X, (const double(*)[3])dN, dNdX);
      for (int i = 0; i < m->npe; i++) {
        uh += N[i] * u[m->cells[m->npe * k + i]] / scale;
        for (int d = 0; d < 3; d++) x[d] += N[i] * X[i][d];
      }
      double dv = uh - ex(x, ctx);
      err += q.w[g] * dj * dv * dv;
      vol += q.w[g] * dj;
    }
  }
  return sqrt(err / vol);
}

/* Rate log(e0/e1)/log(h0/h1). */
static inline double tt_rate(double e0, double e1, double h0, double h1) {
  return log(e0 / e1) / log(h0 / h1);
}

#endif
