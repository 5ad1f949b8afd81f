/* report_internal.h - internal to report/: run-folder readers, figures, HTML. */
#ifndef BCS_REPORT_INTERNAL_H
#define BCS_REPORT_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "bcs_strbuf.h"

#include "bcs_error.h"
#include "bcs_mesh.h"
#include "bcs_patient.h"
#include "bcs_report.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* growable string: the common text buffer (common/bcs_strbuf.h) */
typedef bcs_sbuf rp_buf;
#define rp_buf_printf bcs_sb_printf
void rp_buf_puts(rp_buf *b, const char *s);
void rp_buf_html(rp_buf *b, const char *s); /* HTML-escaped */
void rp_buf_free(rp_buf *b);

/* list of messages (warnings, partial reasons) */
#define RP_MAXMSG 64
typedef struct rp_msgs {
  int n;
  char m[RP_MAXMSG][512];
} rp_msgs;
void rp_msg(rp_msgs *l, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* generic CSV (comment lines starting with '#' and blank lines skipped; first other line is
 * the header).  A last line with a wrong field count is reported as truncated (not stored);
 * a complete last row without a final newline is stored and flagged. */
typedef struct rp_csv {
  int ncol, nrow;
  char **head;   /* [ncol] */
  char ***cell;  /* [nrow][ncol] */
  int truncated; /* 1 if the last line was incomplete */
  int short_rows;/* rows (not last) with a wrong field count, skipped */
  int last_no_newline; /* the last stored row had no final newline */
} rp_csv;
int rp_csv_read(const char *path, rp_csv *c, bcs_err *e);
int rp_csv_col(const rp_csv *c, const char *name); /* -1 if absent */
void rp_csv_free(rp_csv *c);

/* curves.csv */
enum { RC_T, RC_DT, RC_VF, RC_BVF, RC_RHO, RC_C, RC_PHI, RC_JP, RC_NEWTON, RC_STAGGER, RC_NCOL };
extern const char *const rp_curve_cols[RC_NCOL];
typedef struct rp_curves {
  int n;
  double *v[RC_NCOL]; /* [n] each, NaN where the column is absent */
  int have[RC_NCOL];
  int truncated, skipped;
} rp_curves;
int rp_curves_read(const char *path, rp_curves *cv, rp_msgs *warn, bcs_err *e);
void rp_curves_free(rp_curves *cv);

/* patient.json read tolerantly (missing keys -> defaults with a warning) */
typedef struct rp_patient {
  bcs_patient p;
  char version[64], input_hash[64];
  int have_centre, have_radius;
} rp_patient;
int rp_patient_read(const char *path, rp_patient *rp, rp_msgs *warn, bcs_err *e);

/* fields.h5 */
typedef struct rp_fields {
  int64_t hid;     /* hid_t of the open file */
  int nsteps;
  char (*name)[32];
  double *time;    /* sorted increasing */
  int have_intact;
} rp_fields;
int rp_fields_open(const char *path, rp_fields *F, bcs_err *e);
/* Read dataset `ds` of step k (k = -1: the /intact group) with n doubles expected. */
int rp_fields_read(const rp_fields *F, int k, const char *ds, double *buf, int64_t n, bcs_err *e);
void rp_fields_close(rp_fields *F);

/* figures: PNG in memory */
typedef struct rp_png {
  unsigned char *data;
  size_t n;
  char name[64];    /* file name under figures/ */
  char alt[256];
  char caption[1024];
} rp_png;

/* Uncertainty band of a run (report_band.c; written by `bcsplan band`). */
typedef struct rp_band {
  int n, nsamples, nfailed;  /* completed sample runs, failed ones (not in the band) */
  double *t, *lo, *med, *hi; /* V/V0 over the samples at time t (h) */
  double dent[2], nipple[2]; /* intervals (mm), NaN if absent */
  char definition[512];
} rp_band;
/* 1 if DIR/band.csv holds a band (b filled), else 0 (b empty). */
int rp_band_read(const char *dir, rp_band *b);
void rp_band_free(rp_band *b);

typedef struct rp_series {
  const double *x, *y, *ylo, *yhi; /* ylo/yhi: error bars (may be NULL) */
  int n;
  double rgb[3];
  int style;   /* 0 line, 1 markers (circles) with error bars, 2 dashed line */
  const char *label;
} rp_series;

/* Line plot with axes, ticks, labels, legend.  NaN values are skipped. */
int rp_plot_xy(rp_png *out, int w, int h, const char *title, const char *xlabel,
               const char *ylabel, const rp_series *s, int ns, double ymin_hint,
               double ymax_hint, bcs_err *e);

/* Contour lines (report_contour.c): the segments of the line f = level over the rectilinear
 * grid x[nx] by y[ny] (each increasing), f[j * nx + i] the value at (x[i], y[j]).  Marching
 * squares: a corner is above when f >= level; the crossing on an edge is linear between its
 * corners; a saddle cell is resolved by the mean of its corners; a cell with a non-finite corner
 * has no line.  Writes at most cap segments (seg may be NULL when cap is 0) and returns how
 * many there are in all. */
typedef struct rp_seg {
  double x0, y0, x1, y1;
} rp_seg;
int rp_contour_segments(const double *x, int nx, const double *y, int ny, const double *f,
                        double level, rp_seg *seg, int cap);

/* Contour map of that grid field: colour (sequential map, bilinear between the grid values)
 * with the contour lines at nice levels (labelled), the grid points as dots, axes labelled
 * xlabel/ylabel, and a colour bar labelled cbar_label.  Cells with a non-finite corner are
 * grey. */
int rp_plot_contour(rp_png *out, int w, int h, const char *title, const char *xlabel,
                    const char *ylabel, const double *x, int nx, const double *y, int ny,
                    const double *f, const char *cbar_label, bcs_err *e);

/* A map panel: the grid field as rp_plot_contour, greyed out where the bilinear value of grey
 * (same grid; NULL: nowhere) is above grey_above or not finite (no contour line enters a cell
 * with a greyed node), the point (mark_x, mark_y) marked (NaN: none), grid points as dots if
 * dots, title above the panel. */
typedef struct rp_contour_panel {
  const char *title, *xlabel, *ylabel;
  const double *x, *y, *f;
  int nx, ny;
  const double *grey;
  double grey_above;
  double mark_x, mark_y;
  int dots;
} rp_contour_panel;
/* np panels in ncol columns, each pw x ph pixels, under a title row (if title is not empty),
 * with one colour scale over the values not greyed out and one colour bar (cbar_label) on the
 * right, the grey swatch under it labelled grey_label.  Picture: ncol pw + 150 wide,
 * (title ? 30 : 0) + rows ph high. */
int rp_plot_contour_panels(rp_png *out, int ncol, int pw, int ph, const char *title,
                           const rp_contour_panel *p, int np, const char *cbar_label,
                           const char *grey_label, bcs_err *e);
/* The plot box (x0, y0, x1, y1 in pixels) of panel k in that picture. */
void rp_contour_panels_box(int ncol, int pw, int ph, int k, int has_title, double box[4]);

/* Bar chart (report_bars.c): ng groups (labels group[ng] under the axis) of ns bars each,
 * series s's value v[g] with the whisker lo[g]..hi[g] (lo/hi may be NULL; NaN: no whisker),
 * legend on the right, y from min(0, values) to the largest value or whisker. */
typedef struct rp_bars {
  const double *v, *lo, *hi;
  double rgb[3];
  const char *label;
} rp_bars;
int rp_plot_bars(rp_png *out, int w, int h, const char *title, const char *ylabel,
                 const char *const *group, int ng, const rp_bars *s, int ns, bcs_err *e);

/* Surface picture of the skin (linear triangles over skin-node positions xd), coloured by
 * value w (diverging map symmetric about 0), with the outline of xi (intact) drawn dashed.
 * view 0: frontal (from +z: +x right, +y up); view 1: lateral for `side` (from the outer
 * side; +z pointing right on a right breast). */
int rp_plot_surface(rp_png *out, int w, int h, const char *title, const double *xi,
                    const double *xd, const double *wv, int64_t nn, const int64_t *tri,
                    int64_t nt, int view, int side, const char *cbar_label, bcs_err *e);

/* Cross-section of the mesh at positions X + u through point c, in the plane containing the
 * z axis and c (x = 0 plane if c is on the axis), elements coloured by val[E] (sequential
 * map), with the intact skin (X + ui) trace dashed. */
int rp_plot_section(rp_png *out, int w, int h, const char *title, const bcs_mesh *m,
                    const double *u, const double *ui, const double *val, const double c[3],
                    const char *cbar_label, bcs_err *e);


/* Skin positions (intact xi, deformed xd, [3*nn]) and inward displacement w[nn] (see
 * bcs_report.h); arrays malloc'd, caller frees. */
int rp_skin_state(const bcs_mesh *m, const bcs_skin *skin, const double *u_intact, const double *u,
                  double **xi, double **xd, double **w, bcs_err *e);

/* ---- the model behind the run (report_model.c) ---- */

/* DIR/params.json (written by the input stage): name, base set, hash, overrides, warnings. */
#define RP_MAXOVR 32
#define RP_MAXMODELWARN 16
enum { RP_MODEL_UNCALIBRATED = 0, RP_MODEL_CALIBRATED = 1, RP_MODEL_CALIBRATED_MODIFIED = 2 };
typedef struct rp_override {
  char name[64];
  double value;
  char unit[64];
  char origin[128]; /* "--set", "patient file" or a file name (never its path) */
} rp_override;
typedef struct rp_model {
  int present;        /* params.json found and readable */
  char unreadable[128];
  char name[128];     /* set name or user file name (basename) */
  char base[128];     /* the named set it starts from ("" unknown) */
  char hash[40];
  int calibrated;     /* base is a calibrated named set (rp_set_is_calibrated) */
  int basis;          /* RP_MODEL_*: calibrated, calibrated with overrides, uncalibrated */
  int n_parameters;
  int n_override, n_override_dropped;
  rp_override ovr[RP_MAXOVR];
  int n_warning;
  char warning[RP_MAXMODELWARN][512];
  char status[512];   /* one line: "model: harbin2023 (calibrated parameter set)", or "parameter
                         set: unknown (run folder predates parameter sets)" */
} rp_model;
/* Read path (absent: m->present = 0, status "unknown (run folder predates parameter sets)";
 * unreadable: the same with a warning).  Never fails. */
int rp_model_read(const char *path, rp_model *m, rp_msgs *warn);
/* 1 for the named sets that carry the paper's calibrated values (harbin2023, harbin2025). */
int rp_set_is_calibrated(const char *base);
/* "t_rho overridden to 3e-07 MPa mm^3/cell (--set)" */
void rp_override_text(const rp_override *r, char *out, size_t n);
const char *rp_model_basis_name(int basis);

/* Value of curves column col at time tq: the row at tq (within RP_EXACT_H; *exact = 1) if
 * there is one, else linear interpolation between the rows around tq (*exact = 0); NaN
 * outside the rows or if the column is absent. */
#define RP_EXACT_H 1e-6
double rp_curve_at(const rp_curves *cv, int col, double tq, int *exact);
/* 1 if |pred - mean| <= sd, 0 if not, -1 if any is not finite (or sd < 0). */
int rp_within_sd(double pred, double mean, double sd);

/* Predicted V/V0 at the calibration target times tt[n] > 0 (the t = 0 point is skipped). */
typedef struct rp_target_row {
  double t_h, predicted, target, diff; /* diff = predicted - target (NaN if not reached) */
  int reached, exact;                  /* exact: curves.csv has a row at t_h */
} rp_target_row;
int rp_targets_compare(const rp_curves *cv, const double *tt, const double *tv, int n, rp_target_row *out);

/* Predicted centre rho and phi at the histology times ht[n] against mean +- SD. */
typedef struct rp_hist_row {
  double t_h;
  double rho, rho_mean, rho_sd;
  double phi, phi_mean, phi_sd;
  int rho_within, phi_within; /* rp_within_sd */
  int reached, exact;
} rp_hist_row;
int rp_histology_compare(const rp_curves *cv, const double *ht, const double *rm, const double *rs,
                         const double *pm, const double *ps, int n, rp_hist_row *out);
/* Largest value of column col over the rows and its time; *at_last = 1 if it is the last row
 * (still rising when the run ended).  0 if the column has no finite value. */
int rp_curve_peak(const rp_curves *cv, int col, double *peak, double *t_peak, int *at_last);

/* A data file the report uses, named by its file name and cited from data/README.md (the row
 * of its table) or, failing that, the comment header of the file. */
typedef struct rp_source {
  char file[64];       /* basename */
  char used_for[160];
  char what[256];
  char citation[768];
  char citation_from[96];
  int loaded;
} rp_source;
void rp_source_cite(rp_source *s, const char *datadir);

/* Replace absolute paths in s (capacity cap) by file names: first the known folders prefix[np]
 * ("PREFIX/x" -> "x", "PREFIX" -> its last component), then any other file path "/a/b.ext"
 * (two or more components, the last with a dot) that starts a word (-> "b.ext").  Units such
 * as "/h" and HDF5 dataset paths such as "/intact/u" stay. */
void rp_scrub_paths(char *s, size_t cap, const char *const *prefix, int np);
struct json_object;
void rp_scrub_json(struct json_object *o, const char *const *prefix, int np);
/* realpath(p, NULL) (malloc'd, NULL on failure). */
char *rp_realpath(const char *p);

#endif
