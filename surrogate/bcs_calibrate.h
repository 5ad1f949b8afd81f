/* bcs_calibrate.h - two-stage calibration by GP surrogates with active learning (issue 11);
 * see surrogate/calibrate.c for the procedure. */
#ifndef BCS_CALIBRATE_H
#define BCS_CALIBRATE_H

#include <stddef.h>

#include "bcs_error.h"
#include "bcs_gp.h"

#define BCS_CAL_MAXP 4
#define BCS_CAL_MAXT 8
#define BCS_CAL_MAXRUN 400

typedef struct bcs_cal_par {
  char name[32];
  double raw_lo, raw_hi; /* published range (a ratio for ratio_of >= 0) */
  int log;               /* modelled in log10 (range wider than 20:1) */
  int ratio_of;          /* >= 0: the value is this ratio times parameter ratio_of */
  double lo, hi;         /* box in GP coordinates */
} bcs_cal_par;

typedef struct bcs_cal_tgt {
  char metric[48]; /* cohort.csv column */
  double time_h, mean, sd;
} bcs_cal_tgt;

typedef struct bcs_cal_stage {
  int id, np, nt;
  bcs_cal_par p[BCS_CAL_MAXP];
  bcs_cal_tgt t[BCS_CAL_MAXT];
  double until_h;
} bcs_cal_stage;

typedef struct bcs_cal_opts {
  int stage;
  char out[4096], base[4096], name[128], fidelity[24];
  char converged[24]; /* --converged L: check (and correct) the set at this fidelity; "" none */
  int conv_rounds;    /* --converged-rounds: corrections after the first converged run */
  int samples, rounds, per_round, jobs, candidates;
  double ei_tol;
  unsigned long seed;
  int nrange;                      /* --range NAME=LO:HI (raw units; a ratio for t_rho_c) */
  char range_name[BCS_CAL_MAXP][32];
  double range_lo[BCS_CAL_MAXP], range_hi[BCS_CAL_MAXP];
} bcs_cal_opts;

typedef struct bcs_cal_data {
  int n;
  double g[BCS_CAL_MAXRUN][BCS_CAL_MAXP];
  double y[BCS_CAL_MAXRUN][BCS_CAL_MAXT];
  double misfit[BCS_CAL_MAXRUN];
  int round[BCS_CAL_MAXRUN];
  int nf;                                   /* runs that failed (the model broke down) */
  double gf[BCS_CAL_MAXRUN][BCS_CAL_MAXP];
  /* the confirmation only: 1 when the GP optimum's own run fitted worse than an earlier run,
   * which then became the set (row 0, round[0] its round); the GP optimum's run is row 1 */
  int gp_run;
} bcs_cal_data;

/* The set at a converged discretisation (--converged L): the runs at L, in order. */
enum { BCS_CAL_MAXCONV = 6 };
typedef struct bcs_cal_conv {
  int n;                                   /* runs at L made (0: no check) */
  double g[BCS_CAL_MAXCONV][BCS_CAL_MAXP]; /* their points */
  int done[BCS_CAL_MAXCONV];               /* 1 completed, 0 failed */
  double y[BCS_CAL_MAXCONV][BCS_CAL_MAXT]; /* FE outputs at L */
  double gp[BCS_CAL_MAXCONV][BCS_CAL_MAXT]; /* GP (cheap fidelity) means at the same point */
  double misfit[BCS_CAL_MAXCONV];
  int chosen;                              /* the set's run, -1 when none completed */
} bcs_cal_conv;

/* Output space mapping (additive bias correction) for one step: with delta = y_L - gp at the
 * last converged run, the targets the cheap model must hit are mean - delta.  Writes the
 * shifted stage into *shifted. */
void bcs_cal_shift_targets(const bcs_cal_stage *st, const double *y_conv, const double *gp_cheap,
                           bcs_cal_stage *shifted);

/* Which run the calibrated set is, after the confirmation run at the GP optimum (conf, n 1
 * when it completed, 0 when it failed): -1 keeps it; otherwise the index into d of the best
 * completed run, when the confirmation failed or fitted worse than that run (a strictly
 * smaller misfit), copied into conf row 0 (with its round), the GP optimum's own run moved to
 * row 1 and conf->gp_run set (not when it failed); -2 when it failed and no run completed. */
int bcs_cal_settle(const bcs_cal_data *d, int np, bcs_cal_data *conf);

/* Stage 1 or 2: parameters, ranges (data/params/calibration_ranges.json), targets. */
int bcs_cal_stage_init(int id, bcs_cal_stage *st, bcs_err *e);
void bcs_cal_to_raw(const bcs_cal_stage *st, const double *g, double *raw);
int bcs_cal_from_raw(const bcs_cal_stage *st, const double *raw, double *g);
/* sqrt(mean(((pred - mean) / sd)^2)) over the stage's targets. */
double bcs_cal_misfit(const bcs_cal_stage *st, const double *pred);

/* GP-side pieces (surrogate/cal_search.c). */
typedef struct bcs_cal_model {
  const bcs_cal_stage *st;
  bcs_gp gp[BCS_CAL_MAXT];
  /* feasibility: a GP on +1 (run completed) / -1 (run failed) labels when some runs failed;
   * P(feasible) = Phi(mean / sd).  The search multiplies the expected improvement by it
   * (constrained EI, Gardner et al. 2014) and keeps the optimum where P >= 1/2. */
  int have_feas;
  bcs_gp feas;
} bcs_cal_model;
/* Probability that a run at g completes (1 when no run has failed). */
double bcs_cal_model_pfeas(const bcs_cal_model *m, const double *g);
int bcs_cal_model_fit(const bcs_cal_stage *st, const bcs_cal_data *d, unsigned long seed,
                      bcs_cal_model *m, bcs_err *e);
void bcs_cal_model_free(bcs_cal_model *m);
/* Misfit of the GP means at g; sd_out (may be NULL) receives each target's latent sd. */
double bcs_cal_model_misfit(const bcs_cal_model *m, const double *g, double *pred, double *sd);
/* Minimise the GP-mean misfit: the best of ncand Latin-hypercube points refined by
 * Nelder-Mead inside the box.  g_best[np], returns the misfit. */
double bcs_cal_model_minimise(const bcs_cal_model *m, int ncand, unsigned long seed,
                              double *g_best);
/* Expected improvement below best of the misfit at g (Monte Carlo with fixed draws z[ns * nt]). */
double bcs_cal_model_ei(const bcs_cal_model *m, const double *g, double best, const double *z,
                        int ns);

/* Outputs (surrogate/cal_out.c): DIR/calibration.json (+ the provenance object as JSON text
 * in prov) and the calibrated parameter-set file (extends the base set, or copies a base
 * file's values; t_rho_c as a ratio formula), checked to load. */
int bcs_cal_write_report(const bcs_cal_opts *o, const bcs_cal_stage *st, const bcs_cal_data *d,
                         const double *gopt, double gp_misfit, const double *gp_pred,
                         const double *gp_sd, const bcs_cal_data *conf,
                         const bcs_cal_conv *cv, const char *path, char *prov, size_t nprov,
                         bcs_err *e);
int bcs_cal_write_set(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *g,
                      const char *prov_json, const char *path, bcs_err *e);

/* Parameter samples consistent with the data: ncand Latin-hypercube points weighted by the
 * Gaussian likelihood of the targets, exp(-r^2 / 2 (obs_sd^2 + gp_var)) per target, then k of
 * them by systematic resampling (g_out[k * np], their weights w_out[k], may be NULL).
 * Returns the effective sample size of the weights. */
double bcs_cal_posterior(const bcs_cal_model *m, const double *obs_sd, int ncand, int k,
                         unsigned long seed, double *g_out, double *w_out);

/* Sensitivity on every run of DIR/round0..nrounds-1 (surrogate/cal_sens.c): DIR/surrogate.json,
 * Sobol pictures and JSON, the pair maps at the calibrated set set_path; and calibration.html. */
int bcs_cal_sensitivity(const bcs_cal_opts *o, int nrounds, const char *set_path, bcs_err *e);
int bcs_cal_html(const bcs_cal_opts *o, const bcs_cal_stage *st, const double *gopt,
                 double gp_misfit, const bcs_cal_data *d, const bcs_cal_data *conf,
                 const bcs_cal_conv *cv, bcs_err *e);

int bcs_calibrate_main(int argc, char **argv, bcs_err *e);

#endif
