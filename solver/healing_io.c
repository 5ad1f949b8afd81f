/* healing_io.c - what the healing time loop writes and reads: the rows of curves.csv, the saved
 * fields (fields.h5), solve.json, the checkpoint (complete state at a step boundary, for
 * --resume) and the progress lines on stderr. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "healing_internal.h"

/* ------------------------------------------------------------------ curves */

static int curves_append(hctx *H, const char *line) {
  size_t n = strlen(line);
  if (H->clen + n + 1 > H->ccap) {
    size_t nc = H->ccap ? 2 * H->ccap : 65536;
    while (nc < H->clen + n + 1) nc *= 2;
    char *b = realloc(H->curves, nc);
    if (!b) return -1;
    H->curves = b;
    H->ccap = nc;
  }
  memcpy(H->curves + H->clen, line, n + 1);
  H->clen += n;
  return 0;
}

static const char *CURVES_HEADER =
    "time_h,dt_h,cavity_volume_fraction,breast_volume_fraction,rho_centre,c_centre,phi_centre,"
    "jp_cavity_mean,newton_iterations,stagger_iterations,jp_wall_mean\n";

int hl_curves_start(hctx *H) { return curves_append(H, CURVES_HEADER); }

static double jp_cavity_mean(const hctx *H, const bcs_ipstate *qs) {
  double w = 0, s = 0;
  for (int64_t k = 0; k < H->E; k++) {
    if (H->m->region[k] != BCS_REGION_CAVITY) continue;
    for (int g = 0; g < H->nqp; g++) {
      int64_t i = k * H->nqp + g;
      w += H->qw[i];
      s += H->qw[i] * qs[i].lp[0] * qs[i].lp[1] * qs[i].lp[2];
    }
  }
  return w > 0 ? s / w : NAN;
}

/* Volume-weighted mean J^p over the elements with a face on the cavity surface (both sides:
 * the wall of the healing cavity, where the paper reports J^p ~ 0.85 at 1 week). */
static double jp_wall_mean(const hctx *H, const bcs_ipstate *qs) {
  double w = 0, s = 0;
  for (int64_t k = 0; k < H->E; k++) {
    if (!H->wall_elem[k]) continue;
    for (int g = 0; g < H->nqp; g++) {
      int64_t i = k * H->nqp + g;
      w += H->qw[i];
      s += H->qw[i] * qs[i].lp[0] * qs[i].lp[1] * qs[i].lp[2];
    }
  }
  return w > 0 ? s / w : NAN;
}

int hl_write_curve_row(hctx *H, double dt, int newton, int stagger) {
  double vc = H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) / H->V0_cav : NAN;
  double vb = (bcs_mech_volume(H->M, H->u, BCS_REGION_BREAST) +
               (H->has_cavity ? bcs_mech_volume(H->M, H->u, BCS_REGION_CAVITY) : 0.0)) /
              H->V0_breast;
  double rc = H->rho[H->centre_node], cc = H->c[H->centre_node];
  double pc = 0, w = 0;
  for (int g = 0; g < H->nqp; g++) {
    int64_t i = H->centre_elem * H->nqp + g;
    pc += H->qw[i] * H->q[i].phi;
    w += H->qw[i];
  }
  pc = w > 0 ? pc / w : NAN;
  if (rc > H->rho_peak) {
    H->rho_peak = rc;
    H->rho_peak_t = H->t;
  }
  char line[512];
  snprintf(line, sizeof line, "%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%.12g,%d,%d,%.12g\n",
           H->t, dt, vc, vb, rc, cc, pc, jp_cavity_mean(H, H->q), newton, stagger,
           jp_wall_mean(H, H->q));
  return curves_append(H, line) ? -1 : 0;
}

static int write_text_file(const char *dir, const char *name, const char *text, bcs_err *e) {
  char path[4200];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  return bcs_write_text(path, text, e);
}

int hl_write_curves(hctx *H, bcs_err *e) {
  return write_text_file(H->dir, "curves.csv", H->curves, e);
}

/* ------------------------------------------------------------------ fields */

/* Element averages (quadrature weights) of phi, kappa, Jp, Je, a0 for state qs at C. */
static void element_fields(hctx *H, const bcs_ipstate *qs) {
  int nqp = H->nqp;
  for (int64_t k = 0; k < H->E; k++) {
    double w = 0, sp = 0, sk = 0, sj = 0, se = 0, a[3] = {0, 0, 0};
    const bcs_ipstate *q0 = &qs[k * nqp];
    for (int g = 0; g < nqp; g++) {
      int64_t i = k * nqp + g;
      double wi = H->qw[i];
      const bcs_ipstate *qi = &qs[i];
      w += wi;
      sp += wi * qi->phi;
      sk += wi * qi->kappa;
      sj += wi * qi->lp[0] * qi->lp[1] * qi->lp[2];
      se += wi * H->Je_qp[i];
      /* a0 and -a0 are the same fibre: align with the element's first point */
      double sg = qi->a0[0] * q0->a0[0] + qi->a0[1] * q0->a0[1] + qi->a0[2] * q0->a0[2];
      sg = sg < 0 ? -1.0 : 1.0;
      for (int d = 0; d < 3; d++) a[d] += wi * sg * qi->a0[d];
    }
    if (w <= 0) w = 1;
    H->ephi[k] = sp / w;
    H->ekap[k] = sk / w;
    H->eJp[k] = sj / w;
    H->eJe[k] = se / w;
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int d = 0; d < 3; d++) H->ea0[3 * k + d] = na > 0 ? a[d] / na : q0->a0[d];
  }
}

int hl_save_fields(hctx *H, bcs_err *e) {
  /* Je of the accepted state */
  if (bcs_mech_qp_C(H->M, H->u, H->C, e)) return bcs_err_context(e, "saving fields at t = %g h", H->t);
  hl_compute_kin(H, H->q);
  element_fields(H, H->q);
  bcs_result_fields f = {H->u, H->rho, H->c, H->ephi, H->ekap, H->eJp, H->eJe, H->ea0};
  return bcs_results_write_step(H->R, H->t, &f, e);
}

/* ------------------------------------------------------------------ solve.json */

static double curve_value_at(const hctx *H, double t, int col, int *found) {
  /* value of column col in the curves row with time_h == t (exact save times) */
  const char *s = H->curves;
  *found = 0;
  while (s && *s) {
    const char *nl = strchr(s, '\n');
    if (*s >= '0' && *s <= '9') {
      double v[10];
      if (sscanf(s, "%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3], &v[4],
                 &v[5], &v[6], &v[7], &v[8], &v[9]) >= col + 1 &&
          fabs(v[0] - t) < 1e-9) {
        *found = 1;
        return v[col];
      }
    }
    if (!nl) break;
    s = nl + 1;
  }
  return NAN;
}

int hl_write_solve_json(hctx *H, const char *status, bcs_err *e) {
  char buf[8192], pname[160];
  /* the set's name may be a user's file name: keep it a plain JSON string */
  snprintf(pname, sizeof pname, "%s", H->o->params_name ? H->o->params_name : "(test hook)");
  for (char *c = pname; *c; c++)
    if (*c == '"' || *c == '\\' || (unsigned char)*c < 0x20) *c = '_';
  int n = 0;
  double wall = H->wall_before + (bcs_wtime() - H->wall0);
  n += snprintf(buf + n, sizeof buf - n,
                "{\n  \"status\": \"%s\",\n  \"t_reached_h\": %.12g,\n  \"until_h\": %.12g,\n"
                "  \"steps\": %.0f,\n  \"rejected_steps\": %.0f,\n  \"cuts_by_reason\": {",
                status, H->t, H->until, H->steps, H->rejected);
  for (int r = 0; r < BCS_CUT_NREASONS; r++)
    n += snprintf(buf + n, sizeof buf - n, "%s\"%s\": %.0f", r ? ", " : "", bcs_cut_reason_name(r),
                  H->cuts[r]);
  int f1, f2, f3;
  double v168 = curve_value_at(H, 168, 2, &f1), v384 = curve_value_at(H, 384, 2, &f2),
         v672 = curve_value_at(H, 672, 2, &f3);
  n += snprintf(buf + n, sizeof buf - n,
                "},\n  \"newton_iterations\": %.0f,\n  \"stagger_iterations\": %.0f,\n"
                "  \"factorizations\": %.0f,\n  \"transport_iterations\": %.0f,\n"
                "  \"wall_s\": %.3f,\n  \"wall_s_local_update\": %.3f,\n"
                "  \"wall_s_transport\": %.3f,\n  \"wall_s_mechanics\": %.3f,\n"
                "  \"fidelity\": \"%s\",\n  \"nnodes\": %lld,\n"
                "  \"nelem\": %lld,\n  \"ndof\": %lld,\n  \"order\": %d,\n  \"fbar\": %s,\n"
                "  \"nthreads\": %d,\n  \"params\": \"%s\",\n  \"params_hash\": \"%016llx\",\n",
                H->newton, H->stagger, H->factorizations, H->tr_iters, wall, H->t_local,
                H->t_transport, H->t_mech, H->fidelity,
                (long long)H->N, (long long)H->E, (long long)(5 * H->N), H->m->order,
                H->fbar ? "true" : "false", H->nthreads,
                pname, H->o->params_hash);
  char tmp[64];
#define JNUM(x, f) (f && isfinite(x) ? (snprintf(tmp, sizeof tmp, "%.8g", x), tmp) : "null")
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_168h\": %s,\n",
                JNUM(v168, f1));
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_384h\": %s,\n",
                JNUM(v384, f2));
  n += snprintf(buf + n, sizeof buf - n, "  \"cavity_volume_fraction_672h\": %s,\n",
                JNUM(v672, f3));
  n += snprintf(buf + n, sizeof buf - n, "  \"time_order\": %d,\n", H->order);
  n += snprintf(buf + n, sizeof buf - n, "  \"clamped_max\": %.3g,\n", H->clamped_max);
  double skipped = 0;
  for (int i = 0; i < BCS_PARFOR_MAX_THREADS; i++) skipped += H->lu_skipped[i];
  n += snprintf(buf + n, sizeof buf - n, "  \"local_update_skipped_fraction\": %.4f,\n",
                H->lu_evals > 0 ? skipped / H->lu_evals : 0.0);
  n += snprintf(buf + n, sizeof buf - n, "  \"local_update_frozen_points\": %.0f,\n",
                H->frozen_points);
  n += snprintf(buf + n, sizeof buf - n, "  \"stagger_stalled_accepted\": %.0f,\n"
                "  \"stagger_stalled_max\": %.3g,\n", H->stalled_n, H->stalled_max);
  n += snprintf(buf + n, sizeof buf - n, "  \"rho_centre_peak\": %s,\n", JNUM(H->rho_peak, 1));
  n += snprintf(buf + n, sizeof buf - n, "  \"rho_centre_peak_time_h\": %s\n}\n",
                JNUM(H->rho_peak_t, 1));
#undef JNUM
  return write_text_file(H->dir, "solve.json", buf, e);
}

/* ------------------------------------------------------------------ checkpoint */

static void pack_q(const bcs_ipstate *q, int64_t n, double *out) {
  for (int64_t i = 0; i < n; i++) {
    double *o = out + NQV * i;
    o[0] = q[i].phi;
    o[1] = q[i].kappa;
    for (int d = 0; d < 3; d++) {
      o[2 + d] = q[i].lp[d];
      o[5 + d] = q[i].a0[d];
      o[8 + d] = q[i].s0[d];
      o[11 + d] = q[i].n0[d];
    }
  }
}

static void unpack_q(const double *in, int64_t n, bcs_ipstate *q) {
  for (int64_t i = 0; i < n; i++) {
    const double *o = in + NQV * i;
    q[i].phi = o[0];
    q[i].kappa = o[1];
    for (int d = 0; d < 3; d++) {
      q[i].lp[d] = o[2 + d];
      q[i].a0[d] = o[5 + d];
      q[i].s0[d] = o[8 + d];
      q[i].n0[d] = o[11 + d];
    }
  }
}

/* The scalars of the checkpoint, in the order ckpt_get_scalars reads them. */
static void ckpt_put_scalars(const hctx *H, double *sc) {
  int j = 0;
  sc[j++] = H->t;
  sc[j++] = H->dt;
  sc[j++] = H->dt_prev;
  sc[j++] = H->Vc;
  sc[j++] = H->Vc1;
  sc[j++] = H->have_prev;
  sc[j++] = H->after_cut;
  sc[j++] = H->steps;
  sc[j++] = H->rejected;
  sc[j++] = H->newton;
  sc[j++] = H->stagger;
  sc[j++] = H->factorizations;
  sc[j++] = H->tr_iters;
  sc[j++] = H->wall_before + (bcs_wtime() - H->wall0);
  sc[j++] = H->rho_peak;
  sc[j++] = H->rho_peak_t;
  sc[j++] = H->clamped_max;
  sc[j++] = (double)H->N;
  sc[j++] = (double)H->E;
  for (int r = 0; r < BCS_CUT_NREASONS; r++) sc[j++] = H->cuts[r];
  sc[j++] = H->fbar + 1; /* 0 in checkpoints older than the F-bar option */
  /* parameter-set hash in two exact 32-bit halves, +1 so that 0 means "not recorded" */
  sc[j++] = (double)(H->o->params_hash >> 32) + 1.0;
  sc[j++] = (double)(H->o->params_hash & 0xffffffffULL) + 1.0;
  sc[j++] = H->frozen_points;
  sc[j++] = H->stalled_n;
  sc[j++] = H->stalled_max;
  sc[j++] = H->omega_last;
  sc[j++] = H->dt_failed;
  sc[j++] = H->failed_left;
  /* the run's end time and step cap (0 in older checkpoints): a resume without --until /
   * --max-dt continues the interrupted run to its own end, not to patient.json's */
  sc[j++] = H->until;
  sc[j++] = H->max_dt;
  /* the lazy-update statistics of solve.json, so that a resumed run reports the whole run's */
  double skipped = 0;
  for (int i = 0; i < BCS_PARFOR_MAX_THREADS; i++) skipped += H->lu_skipped[i];
  sc[j++] = skipped;
  sc[j++] = H->lu_evals;
  /* time order (0 in older checkpoints: 1) and the BDF2 history scalars */
  sc[j++] = H->order;
  sc[j++] = H->dt_prev2;
  sc[j++] = H->Vc2;
  sc[j++] = H->have_prev2;
}

/* Restores the scalars of the checkpoint; fails if it belongs to another mesh, F-bar setting or
 * parameter set. */
static int ckpt_get_scalars(hctx *H, const double *sc, bcs_err *e) {
  int rc = BCS_OK;
  int j = 0;
  H->t = sc[j++];
  H->dt = sc[j++];
  H->dt_prev = sc[j++];
  H->Vc = sc[j++];
  H->Vc1 = sc[j++];
  H->have_prev = (int)sc[j++];
  H->after_cut = (int)sc[j++];
  H->steps = sc[j++];
  H->rejected = sc[j++];
  H->newton = sc[j++];
  H->stagger = sc[j++];
  H->factorizations = sc[j++];
  H->tr_iters = sc[j++];
  H->wall_before = sc[j++];
  H->rho_peak = sc[j++];
  H->rho_peak_t = sc[j++];
  H->clamped_max = sc[j++];
  if ((int64_t)sc[j] != H->N || (int64_t)sc[j + 1] != H->E)
    rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' is for another mesh; start again "
                  "without --resume", H->dir);
  j += 2;
  for (int r = 0; r < BCS_CUT_NREASONS; r++) H->cuts[r] = sc[j++];
  if (!rc && sc[j] != 0 && (int)sc[j] != H->fbar + 1)
    rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with F-bar %s; resume with "
                  "the same setting (BCS_FBAR=%d) or start again without --resume", H->dir,
                  (int)sc[j] == 2 ? "on" : "off", (int)sc[j] - 1);
  j++;
  if (!rc && sc[j] != 0) {
    unsigned long long h = ((unsigned long long)(sc[j] - 1.0) << 32) |
                           (unsigned long long)(sc[j + 1] - 1.0);
    if (h != H->o->params_hash)
      rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with another parameter "
                    "set (hash %016llx, this run %s %016llx); start again without --resume",
                    H->dir, h, H->o->params_name ? H->o->params_name : "(unnamed)",
                    H->o->params_hash);
  }
  j += 2;
  H->frozen_points = sc[j++];
  H->stalled_n = sc[j++];
  H->stalled_max = sc[j++];
  H->omega_last = sc[j++];
  H->dt_failed = sc[j++];
  H->failed_left = (int)sc[j++];
  if (sc[j] > 0 && H->o->until_h <= 0) H->until = sc[j];
  if (sc[j] > 0 && H->o->max_dt_h <= 0) H->max_dt = sc[j + 1];
  j += 2;
  for (int i = 0; i < BCS_PARFOR_MAX_THREADS; i++) H->lu_skipped[i] = 0;
  H->lu_skipped[0] = sc[j++];
  H->lu_evals = sc[j++];
  int order = sc[j] > 0 ? (int)sc[j] : 1;
  if (!rc && order != H->order)
    rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with time order %d; resume "
                  "with the same order (--time-order %d) or start again without --resume",
                  H->dir, order, order);
  j++;
  H->dt_prev2 = sc[j++];
  H->Vc2 = sc[j++];
  H->have_prev2 = (int)sc[j++];
  return rc;
}

int hl_checkpoint_io(hctx *H, int write, bcs_err *e) {
  double sc[NSCAL];
  memset(sc, 0, sizeof sc);
  double *qa = malloc((size_t)H->nq * NQV * sizeof(double));
  double *qb = malloc((size_t)H->nq * NQV * sizeof(double));
  if (!qa || !qb) {
    free(qa);
    free(qb);
    return bcs_fail(e, BCS_ENOMEM, "out of memory for the checkpoint");
  }
  double *qc = H->order == 2 ? malloc((size_t)H->nq * NQV * sizeof(double)) : NULL;
  if (H->order == 2 && !qc) {
    free(qa);
    free(qb);
    return bcs_fail(e, BCS_ENOMEM, "out of memory for the checkpoint");
  }
  if (write) {
    ckpt_put_scalars(H, sc);
    pack_q(H->q, H->nq, qa);
    pack_q(H->q1, H->nq, qb);
    if (qc) pack_q(H->q2, H->nq, qc);
  }
  bcs_ckpt_var v[] = {{"scalars", sc, NSCAL},          {"u", H->u, 3 * H->N},
                      {"rho", H->rho, H->N},           {"c", H->c, H->N},
                      {"q", qa, NQV * H->nq},          {"u_prev", H->u1, 3 * H->N},
                      {"rho_prev", H->rho1, H->N},     {"c_prev", H->c1, H->N},
                      {"q_prev", qb, NQV * H->nq},
                      /* BDF2 only (time_order 2): the state before the previous one */
                      {"rho_prev2", H->rho2, H->N},    {"c_prev2", H->c2, H->N},
                      {"q_prev2", qc, NQV * H->nq}};
  int nv = (int)(sizeof v / sizeof v[0]) - (H->order == 2 ? 0 : 3);
  int rc;
  if (write) {
    rc = bcs_checkpoint_write(H->dir, v, nv, H->curves, H->R, e);
  } else {
    char *cv = NULL;
    rc = bcs_checkpoint_read(H->dir, v, nv, &cv, H->R, e);
    /* a BDF2 run on a backward-Euler checkpoint: the state variables are read first and in
     * order (nothing else is touched before they all succeed), so the first missing one is
     * the BDF2 history */
    if (rc && H->order == 2 && strstr(e->msg, "cannot read /state/rho_prev2"))
      rc = bcs_fail(e, BCS_ESTATE, "checkpoint of '%s' was written with time order 1 (backward "
                    "Euler); resume with the same order (--time-order 1) or start again without "
                    "--resume", H->dir);
    if (!rc) {
      free(H->curves);
      H->curves = cv;
      H->clen = strlen(cv);
      H->ccap = H->clen + 1;
      rc = ckpt_get_scalars(H, sc, e);
      unpack_q(qa, H->nq, H->q);
      unpack_q(qb, H->nq, H->q1);
      if (qc) unpack_q(qc, H->nq, H->q2);
    }
  }
  free(qa);
  free(qb);
  free(qc);
  return rc;
}

/* ------------------------------------------------------------------ progress */

void hl_progress(hctx *H, int final) {
  if (!H->o->progress) return;
  double wall = bcs_wtime() - H->wall0;
  double done = H->t - H->t_session0, left = H->until - H->t;
  double eta = done > 0 ? wall / done * left : 0;
  fprintf(stderr,
          "\r\033[Kbcsplan solve: t = %7.1f h (%5.2f wk) of %.0f h  dt = %7.3g h  stagger %2d  "
          "newton %3d  steps %.0f (%.0f cut)  wall %.0f s  ETA %.0f s",
          H->t, H->t / 168.0, H->until, H->dt_prev, H->last_stagger, H->last_newton, H->steps,
          H->rejected, wall, eta);
  if (final) fputc('\n', stderr);
  fflush(stderr);
  H->progress_shown = 1;
}

void hl_report_cut(hctx *H, double dt, int reason, const char *why) {
  if (!H->o->progress && !H->o->verbose) return;
  fprintf(stderr, "%sbcsplan solve: step t = %.4g h, dt = %.4g h cut (%s): %s\n",
          H->progress_shown ? "\r\033[K" : "", H->t, dt, bcs_cut_reason_name(reason), why);
}
