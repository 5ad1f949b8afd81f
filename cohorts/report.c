/* report.c - DIR/cohort.html: the study's self-contained report, drawn with the patient
 * report's plotting (report/report_plot.c rp_plot_xy, PNG as data: URIs, no scripts), from
 * DIR/cohort.csv and each complete row's curves.csv only:
 *   contraction curves V/V0(t) of every complete row, coloured by the first numeric variable;
 *   V/V0 at 1 and 4 weeks against CBVP (when the design varies cbvp, or else against the
 *   resolved CBVP of cohort.csv when it differs between complete rows: imported geometry);
 *   V/V0 at 4 weeks and dent depth against the fibroglandular percentage, BI-RADS band edges
 *   (25, 50, 75 %) dashed (when it varies fibroglandular);
 *   for a design of two variables: over two numeric ones on a full grid, a contour map of V/V0
 *   at 4 weeks (as the paper's Figures 7-9; rp_plot_contour); and a heat-map table of the risk
 *   category with V/V0 at 4 weeks, rows the categorical variable (e.g. location), columns the
 *   numeric one (e.g. CBVP);
 *   the published trends and whether this study reproduces them (Spearman rank correlation
 *   over the complete rows; "not testable" when the rows end before 4 weeks or fewer than 3
 *   are complete).
 * Deterministic: depends only on those files (no clock, no host, no absolute paths). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_paramset.h"
#include "report_internal.h"

typedef struct cr_rows {
  bcs_csv_table t;
  int c_status, c_vv168, c_vv672, c_dent, c_risk, c_var[BCS_COHORT_MAX_VARS];
} cr_rows;

static int col(const bcs_csv_table *t, const char *name) {
  for (int j = 0; j < t->ncols; j++)
    if (!strcmp(bcs_csv_get(t, 0, j), name)) return j;
  return -1;
}

static double cell_num(const cr_rows *r, int i, int c) {
  const char *s = c >= 0 ? bcs_csv_get(&r->t, i + 1, c) : "";
  char *end;
  double v = strtod(s, &end);
  return *s && !*end ? v : NAN;
}

static int complete(const cr_rows *r, int i) {
  return !strcmp(bcs_csv_get(&r->t, i + 1, r->c_status), "complete");
}

/* Spearman rank correlation of the pairs where both are finite (NAN if fewer than 3). */
static void ranks(const double *v, int n, double *r) {
  for (int i = 0; i < n; i++) {
    double less = 0, eq = 0;
    for (int k = 0; k < n; k++) less += v[k] < v[i], eq += v[k] == v[i];
    r[i] = less + (eq + 1) / 2.0;
  }
}
static double spearman(const double *x, const double *y, int n) {
  double *a = malloc(4 * (size_t)(n ? n : 1) * sizeof *a);
  if (!a) return NAN;
  double *b = a + n, *ra = b + n, *rb = ra + n;
  int m = 0;
  for (int i = 0; i < n; i++)
    if (isfinite(x[i]) && isfinite(y[i])) a[m] = x[i], b[m] = y[i], m++;
  double rho = NAN;
  if (m >= 3) {
    ranks(a, m, ra);
    ranks(b, m, rb);
    double ma = 0, mb = 0, sab = 0, saa = 0, sbb = 0;
    for (int i = 0; i < m; i++) ma += ra[i] / m, mb += rb[i] / m;
    for (int i = 0; i < m; i++) {
      sab += (ra[i] - ma) * (rb[i] - mb);
      saa += (ra[i] - ma) * (ra[i] - ma);
      sbb += (rb[i] - mb) * (rb[i] - mb);
    }
    rho = saa > 0 && sbb > 0 ? sab / sqrt(saa * sbb) : NAN;
  }
  free(a);
  return rho;
}

/* Blue (lo) -> red (hi). */
static void ramp(double t, double rgb[3]) {
  if (!isfinite(t)) t = 0.5;
  rgb[0] = 0.1 + 0.8 * t;
  rgb[1] = 0.25 + 0.35 * (1 - fabs(2 * t - 1));
  rgb[2] = 0.9 - 0.8 * t;
}

static int figure(rp_buf *b, rp_png *png, const char *caption) {
  char *b64 = bcs_base64(png->data, png->n);
  if (!b64) return BCS_ENOMEM;
  rp_buf_printf(b, "<figure><img alt=\"");
  rp_buf_html(b, png->alt);
  rp_buf_printf(b, "\" src=\"data:image/png;base64,%s\"><figcaption>", b64);
  rp_buf_html(b, caption);
  rp_buf_printf(b, "</figcaption></figure>\n");
  free(b64);
  free(png->data);
  png->data = NULL;
  return BCS_OK;
}

/* Scatter (markers) of column cy against variable column cx over the complete rows. */
static int scatter(rp_buf *b, const cr_rows *r, int n, int cx, const int *cy, const char **ylab,
                   int ny, const char *title, const char *xlabel, const char *ylabel,
                   const double *bands, int nbands, const char *caption, bcs_err *e) {
  int any = 0;
  for (int i = 0; i < n; i++)
    for (int q = 0; q < ny; q++) any |= complete(r, i) && isfinite(cell_num(r, i, cy[q])) && isfinite(cell_num(r, i, cx));
  if (!any) {
    rp_buf_printf(b, "<p><b>%s</b>: no complete row has these values (", title);
    for (int q = 0; q < ny; q++) rp_buf_printf(b, "%s%s", q ? ", " : "", ylab[q]);
    rp_buf_printf(b, "); the rows end before that time or have not finished.</p>\n");
    return BCS_OK;
  }
  double *x = calloc((size_t)n * (ny + 1) + 8, sizeof *x);
  if (!x) return bcs_fail(e, BCS_ENOMEM, "cohort report: out of memory");
  double *y = x + n;
  rp_series s[8];
  int ns = 0;
  static const double col3[3][3] = {{0.1, 0.35, 0.75}, {0.8, 0.3, 0.1}, {0.2, 0.6, 0.2}};
  double ylo = INFINITY, yhi = -INFINITY;
  for (int i = 0; i < n; i++) x[i] = complete(r, i) ? cell_num(r, i, cx) : NAN;
  for (int q = 0; q < ny && q < 3; q++) {
    for (int i = 0; i < n; i++) {
      y[q * n + i] = complete(r, i) ? cell_num(r, i, cy[q]) : NAN;
      if (isfinite(y[q * n + i]) && isfinite(x[i])) {
        if (y[q * n + i] < ylo) ylo = y[q * n + i];
        if (y[q * n + i] > yhi) yhi = y[q * n + i];
      }
    }
    rp_series t = {x, y + q * n, NULL, NULL, n, {col3[q][0], col3[q][1], col3[q][2]}, 1, ylab[q]};
    s[ns++] = t;
  }
  double bx[2 * 3], by[2 * 3];
  for (int k = 0; k < nbands && k < 3 && isfinite(ylo); k++) {
    bx[2 * k] = bx[2 * k + 1] = bands[k];
    by[2 * k] = ylo, by[2 * k + 1] = yhi;
    rp_series t = {bx + 2 * k, by + 2 * k, NULL, NULL, 2, {0.5, 0.5, 0.5}, 2,
                   k == 0 ? "BI-RADS band edges (25, 50, 75 %)" : NULL};
    s[ns++] = t;
  }
  rp_png png;
  memset(&png, 0, sizeof png);
  snprintf(png.name, sizeof png.name, "cohort.png");
  snprintf(png.alt, sizeof png.alt, "%s", title);
  int rc = rp_plot_xy(&png, 760, 420, title, xlabel, ylabel, s, ns, NAN, NAN, e);
  if (!rc) rc = figure(b, &png, caption);
  free(x);
  return rc;
}

/* Axis label of a design variable with its unit: the patient keys' units, a model parameter's
 * from the first complete row's params.json (the resolved set), else the bare name. */
static void var_label(const bcs_design *d, int v, const cr_rows *r, int n, const char *out_dir,
                      char *out, size_t cap) {
  static const char *const units[][2] = {{"cbvp", "CBVP (%)"}, {"fibroglandular", "fibroglandular (%)"},
                                         {"distance", "distance (mm)"}, {"depth", "depth (mm)"},
                                         {"clock", "clock position (h)"}, {"breast_volume", "breast volume (cm^3)"},
                                         {"until", "until (h)"}, {"max_dt", "max_dt (h)"}};
  for (size_t k = 0; k < sizeof units / sizeof units[0]; k++)
    if (!strcmp(d->var[v].name, units[k][0])) {
      snprintf(out, cap, "%s", units[k][1]);
      return;
    }
  snprintf(out, cap, "%s", d->var[v].name);
  if (!d->var[v].is_param) return;
  for (int i = 0; i < n; i++) {
    if (!complete(r, i)) continue;
    char row[4200], p[4400];
    bcs_row_dir(out_dir, i, n, row, sizeof row);
    bcs_paramset *ps = malloc(sizeof *ps);
    bcs_err ce;
    bcs_err_clear(&ce);
    if (ps && !bcs_paramset_read_json(bcs_path(p, sizeof p, row, "params.json"), ps, &ce)) {
      const bcs_ps_value *pv = bcs_paramset_find(ps, d->var[v].name);
      if (pv && pv->unit[0] && strcmp(pv->unit, "1"))
        snprintf(out, cap, "%s (%s)", d->var[v].name, pv->unit);
    }
    free(ps);
    return;
  }
}

/* The distinct values of variable column c in design order, sorted by value when numeric;
 * returns how many (at most n). */
static int distinct(const cr_rows *r, int n, int c, int numeric, char (*u)[64]) {
  int m = 0;
  for (int i = 0; i < n; i++) {
    const char *v = bcs_csv_get(&r->t, i + 1, c);
    int found = 0;
    for (int k = 0; k < m && !found; k++) found = !strcmp(u[k], v);
    if (!found) snprintf(u[m++], 64, "%s", v);
  }
  for (int k = 1; numeric && k < m; k++) /* insertion sort by value */
    for (int q = k; q > 0 && strtod(u[q - 1], NULL) > strtod(u[q], NULL); q--) {
      char t[64];
      memcpy(t, u[q], 64), memcpy(u[q], u[q - 1], 64), memcpy(u[q - 1], t, 64);
    }
  return m;
}

/* The row with values va of variable column ca and vb of cb, -1 if none. */
static int row_at(const cr_rows *r, int n, int ca, const char *va, int cb, const char *vb) {
  for (int i = 0; i < n; i++)
    if (!strcmp(bcs_csv_get(&r->t, i + 1, ca), va) && !strcmp(bcs_csv_get(&r->t, i + 1, cb), vb))
      return i;
  return -1;
}

/* Two numeric variables on a full grid: the contour map of V/V0 at 4 weeks (or at the rows'
 * common last time when they end earlier) from each row's curves.csv. */
static int contour_map(rp_buf *b, const bcs_design *d, const cr_rows *r, int n, const rp_curves *cvs,
                       const char *out_dir, char (*ux)[64], int nx, char (*uy)[64], int ny, bcs_err *e) {
  const int cx = r->c_var[0], cy = r->c_var[1];
  double tq = 672;
  int c_tend = col(&r->t, "t_end_h"), ncomp = 0;
  for (int i = 0; i < n; i++)
    if (complete(r, i) && cvs[i].n > 0) {
      ncomp++;
      double te = cell_num(r, i, c_tend);
      if (isfinite(te) && te < tq) tq = te;
    }
  if (ncomp < 4) {
    rp_buf_printf(b, "<p><b>Contour map</b>: fewer than 4 complete rows; drawn when the grid has "
                     "finished.</p>\n");
    return BCS_OK;
  }
  double *x = malloc(((size_t)nx + ny + (size_t)nx * ny) * sizeof *x);
  if (!x) return bcs_fail(e, BCS_ENOMEM, "cohort report: out of memory");
  double *y = x + nx, *f = y + ny;
  for (int i = 0; i < nx; i++) x[i] = strtod(ux[i], NULL);
  for (int j = 0; j < ny; j++) y[j] = strtod(uy[j], NULL);
  for (int j = 0; j < ny; j++)
    for (int i = 0; i < nx; i++) {
      int k = row_at(r, n, cx, ux[i], cy, uy[j]), ex;
      f[j * nx + i] = k >= 0 && complete(r, k) && cvs[k].n > 0 ? rp_curve_at(&cvs[k], RC_VF, tq, &ex) : NAN;
    }
  char xl[160], yl[160], when[32], title[224], cap[768];
  var_label(d, 0, r, n, out_dir, xl, sizeof xl);
  var_label(d, 1, r, n, out_dir, yl, sizeof yl);
  if (tq >= 672) snprintf(when, sizeof when, "4 weeks");
  else snprintf(when, sizeof when, "%g h", tq);
  snprintf(title, sizeof title, "V/V0 at %s over %s x %s", when, d->var[0].name, d->var[1].name);
  rp_png png;
  memset(&png, 0, sizeof png);
  snprintf(png.name, sizeof png.name, "contour.png");
  snprintf(png.alt, sizeof png.alt, "contour map of V/V0 at %s over %s and %s", when,
           d->var[0].name, d->var[1].name);
  char cb[96];
  snprintf(cb, sizeof cb, "V/V0 at %s", when);
  int rc = rp_plot_contour(&png, 760, 480, title, xl, yl, x, nx, y, ny, f, cb, e);
  snprintf(cap, sizeof cap, "Cavity volume V/V0 at %s%s over the %d x %d grid of %s and %s (as "
           "the paper's Figures 7-9): colour bilinear between the grid rows (dots; a ring: the row "
           "has not completed, its cells grey), contour lines by linear interpolation along the "
           "cell edges (marching squares).", when, tq >= 672 ? "" : " (the rows' common last time; "
           "they end before 4 weeks)", nx, ny, d->var[0].name, d->var[1].name);
  if (!rc) rc = figure(b, &png, cap);
  free(x);
  return rc;
}

/* "(Spearman 0.71)" or "" */
static const char *rho_text(double rho, char *buf, size_t n) {
  if (isfinite(rho)) snprintf(buf, n, " (Spearman %.2f)", rho);
  else buf[0] = '\0';
  return buf;
}

static const char *trend_word(double rho, int want_sign) {
  if (!isfinite(rho)) return "not testable here";
  return rho * want_sign > 0 ? "holds" : "does not hold";
}

int bcs_cohort_report(const bcs_design *d, const char *out_dir, bcs_err *e) {
  cr_rows r;
  memset(&r, 0, sizeof r);
  char path[4300], *text = NULL;
  size_t len;
  BCS_TRY(bcs_read_text(bcs_path(path, sizeof path, out_dir, "cohort.csv"), &text, &len, e));
  int rc = bcs_csv_parse(text, "cohort.csv", &r.t, e);
  free(text);
  if (rc) return rc;
  int n = r.t.nrows;
  r.c_status = col(&r.t, "status");
  r.c_vv168 = col(&r.t, "vv0_168h");
  r.c_vv672 = col(&r.t, "vv0_672h");
  r.c_dent = col(&r.t, "dent_depth_mm");
  r.c_risk = col(&r.t, "risk");
  for (int v = 0; v < d->nvars; v++) r.c_var[v] = col(&r.t, d->var[v].name);
  int ncomplete = 0;
  for (int i = 0; i < n; i++) ncomplete += complete(&r, i);
  rp_buf b = {0};
  rp_buf_printf(&b, "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
                    "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
                    "img-src data:; style-src 'unsafe-inline'\">\n<title>");
  rp_buf_html(&b, d->name[0] ? d->name : "bcsplan cohort");
  rp_buf_printf(&b, "</title><style>body{font-family:sans-serif;max-width:60em;margin:1em auto;"
                    "padding:0 1em}table{border-collapse:collapse}td,th{border:1px solid #bbb;"
                    "padding:2px 6px}td.n{text-align:right}.low{background:#d8f0d8}.moderate"
                    "{background:#f8ecc0}.high{background:#f4c8c0}img{max-width:100%%}"
                    ".small{font-size:85%%;color:#444}</style></head><body>\n<h1>");
  rp_buf_html(&b, d->name[0] ? d->name : "bcsplan cohort study");
  rp_buf_printf(&b, "</h1>\n<p>%s design, %d rows: %d complete. Variables: ", d->kind, n, ncomplete);
  for (int v = 0; v < d->nvars; v++) {
    rp_buf_printf(&b, "%s<b>", v ? ", " : "");
    rp_buf_html(&b, d->var[v].name);
    rp_buf_printf(&b, "</b>%s", d->var[v].is_param ? " (model parameter)" : "");
  }
  rp_buf_printf(&b, ". Every row is an ordinary run folder (rows/NNNN, with its own report.html); "
                    "the numbers are in cohort.csv.</p>\n");
  /* the first numeric variable colours the curves */
  int cv = -1;
  double vlo = INFINITY, vhi = -INFINITY;
  for (int v = 0; v < d->nvars && cv < 0; v++) {
    int numeric = 0;
    for (int i = 0; i < n; i++)
      if (isfinite(cell_num(&r, i, r.c_var[v]))) numeric = 1;
    if (numeric) cv = v;
  }
  for (int i = 0; cv >= 0 && i < n; i++) {
    double x = cell_num(&r, i, r.c_var[cv]);
    if (isfinite(x)) vlo = fmin(vlo, x), vhi = fmax(vhi, x);
  }
  /* contraction curves */
  rp_series *s = calloc((size_t)(n ? n : 1), sizeof *s);
  rp_curves *cvs = calloc((size_t)(n ? n : 1), sizeof *cvs);
  double **tw = calloc((size_t)(n ? n : 1), sizeof *tw);
  char (*lab)[96] = calloc((size_t)(n ? n : 1), sizeof *lab);
  if (!s || !cvs || !tw || !lab) rc = bcs_fail(e, BCS_ENOMEM, "cohort report: out of memory");
  int ns = 0, ilo = -1, ihi = -1, lv = cv >= 0 ? cv : d->nvars > 0 ? 0 : -1;
  /* hours for short studies, weeks from 2 weeks on */
  double tmax = 0;
  int c_tend = col(&r.t, "t_end_h");
  for (int i = 0; i < n; i++)
    if (complete(&r, i) && cell_num(&r, i, c_tend) > tmax) tmax = cell_num(&r, i, c_tend);
  double tunit = tmax >= 336 ? 168.0 : 1.0;
  for (int i = 0; !rc && i < n; i++) {
    if (!complete(&r, i)) continue;
    char row[4200], cp[4400];
    bcs_row_dir(out_dir, i, n, row, sizeof row);
    rp_msgs warn;
    memset(&warn, 0, sizeof warn);
    bcs_err ce;
    bcs_err_clear(&ce);
    if (rp_curves_read(bcs_path(cp, sizeof cp, row, "curves.csv"), &cvs[i], &warn, &ce)) continue;
    tw[i] = malloc((size_t)(cvs[i].n ? cvs[i].n : 1) * sizeof **tw);
    if (!tw[i]) continue;
    for (int k = 0; k < cvs[i].n; k++) tw[i][k] = cvs[i].v[RC_T][k] / tunit;
    /* colour: the numeric variable's value, else the row's place in the design */
    double x = cv >= 0 ? cell_num(&r, i, r.c_var[cv]) : (double)i;
    double xl = cv >= 0 ? vlo : 0, xh = cv >= 0 ? vhi : n - 1;
    rp_series t = {tw[i], cvs[i].v[RC_VF], NULL, NULL, cvs[i].n, {0, 0, 0}, 0, NULL};
    ramp(xh > xl ? (x - xl) / (xh - xl) : 0.5, t.rgb);
    double xlo = ilo < 0 ? INFINITY : cv >= 0 ? cell_num(&r, ilo, r.c_var[cv]) : ilo;
    double xhi = ihi < 0 ? -INFINITY : cv >= 0 ? cell_num(&r, ihi, r.c_var[cv]) : ihi;
    if (x < xlo) ilo = i;
    if (x > xhi) ihi = i;
    size_t w = (size_t)snprintf(lab[i], sizeof lab[i], "row %d", i);
    for (int v = 0; v < d->nvars && w < sizeof lab[i]; v++) /* the colouring variable first */
      w += (size_t)snprintf(lab[i] + w, sizeof lab[i] - w, "%s%.24s = %.24s", v ? ", " : ": ",
                            d->var[v == 0 ? lv : v == lv ? 0 : v].name,
                            bcs_csv_get(&r.t, i + 1, r.c_var[v == 0 ? lv : v == lv ? 0 : v]));
    t.label = n <= 8 ? lab[i] : NULL;
    s[ns++] = t;
  }
  if (!rc && ns > 0) {
    if (n > 8) /* label only the extremes of the colouring variable */
      for (int q = 0; q < ns; q++)
        for (int i = 0; i < n; i++)
          if (s[q].x == tw[i] && (i == ihi || i == ilo))
            s[q].label = lab[i];
    rp_png png;
    memset(&png, 0, sizeof png);
    snprintf(png.name, sizeof png.name, "curves.png");
    snprintf(png.alt, sizeof png.alt, "cavity volume V/V0 against time for every complete row");
    char cap[512];
    snprintf(cap, sizeof cap, "Cavity volume V/V0 against time, one curve per complete row, "
             "coloured by %s (blue: smallest, red: largest).", cv >= 0 ? d->var[cv].name
             : "the row number");
    rc = rp_plot_xy(&png, 760, 420, "Contraction curves", tunit > 1 ? "time (weeks)" : "time (h)",
                    "V/V0", s, ns, 0, 1.05, e);
    if (!rc) rc = figure(&b, &png, cap);
  }
  /* against CBVP and against the fibroglandular percentage */
  int vc = -1, vf = -1, vloc = -1;
  for (int v = 0; v < d->nvars; v++) {
    if (!strcmp(d->var[v].name, "cbvp")) vc = v;
    if (!strcmp(d->var[v].name, "fibroglandular")) vf = v;
    if (!strcmp(d->var[v].name, "location") || !strcmp(d->var[v].name, "clock")) vloc = v;
  }
  /* the CBVP axis: the varied input, or else the resolved CBVP of cohort.csv when it differs
   * between complete rows (imported geometry: computed from each row's mesh, e.g. when the
   * design varies cavity_semi_axes or the geometry file) */
  int ccbvp = vc >= 0 ? r.c_var[vc] : -1, cbvp_computed = 0;
  if (ccbvp < 0) {
    int cc = col(&r.t, "cbvp_pct");
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; cc >= 0 && i < n; i++)
      if (complete(&r, i) && isfinite(cell_num(&r, i, cc))) {
        lo = fmin(lo, cell_num(&r, i, cc));
        hi = fmax(hi, cell_num(&r, i, cc));
      }
    if (hi > lo) ccbvp = cc, cbvp_computed = 1;
  }
  if (!rc && ccbvp >= 0) {
    int cy[2] = {r.c_vv168, r.c_vv672};
    const char *yl[2] = {"V/V0 at 1 week (168 h)", "V/V0 at 4 weeks (672 h)"};
    rc = scatter(&b, &r, n, ccbvp, cy, yl, 2, "Cavity volume against CBVP",
                 cbvp_computed ? "CBVP computed from the mesh (%)" : "CBVP (%)", "V/V0", NULL, 0,
                 cbvp_computed ? "V/V0 at 1 and 4 weeks against the cavity-to-breast volume "
                 "percentage computed from each row's imported geometry (column cbvp_pct; the "
                 "paper's range is 0.43-8.7 %)." : "V/V0 at 1 and 4 weeks against the "
                 "cavity-to-breast volume percentage (the paper's range is 0.43-8.7 %).", e);
  }
  if (!rc && vf >= 0) {
    static const double bands[3] = {25, 50, 75};
    int cy[2] = {r.c_vv672, r.c_dent};
    const char *yl[2] = {"V/V0 at 4 weeks (672 h)", "dent depth at the last time (mm)"};
    rc = scatter(&b, &r, n, r.c_var[vf], cy, yl, 1, "Cavity volume against fibroglandular fraction",
                 "fibroglandular (%)", "V/V0 at 4 weeks", bands, 3, "V/V0 at 4 weeks against the "
                 "fibroglandular percentage; dashed: BI-RADS band edges (A < 25 %, B 25-50 %, C "
                 "51-75 %, D > 75 %).", e);
    if (!rc)
      rc = scatter(&b, &r, n, r.c_var[vf], cy + 1, yl + 1, 1, "Dent depth against fibroglandular "
                   "fraction", "fibroglandular (%)", "dent depth (mm)", bands, 3,
                   "Largest inward skin displacement at the last time against the fibroglandular "
                   "percentage.", e);
  }
  /* two-variable designs: a contour map over two numeric inputs on a full grid; the risk
   * category (with V/V0 at 4 weeks) as a heat-map table, rows the categorical input if one is
   * (e.g. location), columns the numeric one (e.g. CBVP) in increasing order */
  if (!rc && d->nvars == 2) {
    int num[2] = {1, 1};
    for (int v = 0; v < 2; v++)
      for (int i = 0; i < n; i++)
        if (!isfinite(cell_num(&r, i, r.c_var[v]))) num[v] = 0;
    const int a = !num[0] && num[1] ? 0 : num[0] && !num[1] ? 1 : 0, c = 1 - a;
    char (*ua)[64] = calloc((size_t)(n ? n : 1), sizeof *ua), (*uc)[64] = calloc((size_t)(n ? n : 1), sizeof *uc);
    if (!ua || !uc) rc = bcs_fail(e, BCS_ENOMEM, "cohort report: out of memory");
    int na = rc ? 0 : distinct(&r, n, r.c_var[a], num[a], ua);
    int nc = rc ? 0 : distinct(&r, n, r.c_var[c], num[c], uc);
    int full = na >= 2 && nc >= 2;
    for (int p = 0; full && p < na; p++)
      for (int k = 0; full && k < nc; k++) full = row_at(&r, n, r.c_var[a], ua[p], r.c_var[c], uc[k]) >= 0;
    if (!rc && num[0] && num[1]) {
      if (full) /* x: the first variable, y: the second */
        rc = contour_map(&b, d, &r, n, cvs, out_dir, a == 0 ? ua : uc, a == 0 ? na : nc,
                         a == 0 ? uc : ua, a == 0 ? nc : na, e);
      else
        rp_buf_printf(&b, "<p><b>Contour map</b>: drawn for a full grid of the two variables; this "
                          "design does not hold every combination of their values.</p>\n");
    }
    char la[160], lc[160];
    var_label(d, a, &r, n, out_dir, la, sizeof la);
    var_label(d, c, &r, n, out_dir, lc, sizeof lc);
    rp_buf_printf(&b, "<h2>Risk category over ");
    rp_buf_html(&b, lc);
    rp_buf_printf(&b, " x ");
    rp_buf_html(&b, la);
    rp_buf_printf(&b, "</h2>\n<table class=\"riskmap\"><tr><th>");
    rp_buf_html(&b, d->var[a].name);
    rp_buf_printf(&b, " \\ ");
    rp_buf_html(&b, lc);
    rp_buf_printf(&b, "</th>");
    for (int k = 0; k < nc; k++) {
      rp_buf_printf(&b, "<th>");
      rp_buf_html(&b, uc[k]);
      rp_buf_printf(&b, "</th>");
    }
    rp_buf_printf(&b, "</tr>\n");
    for (int p = 0; p < na; p++) {
      rp_buf_printf(&b, "<tr><th>");
      rp_buf_html(&b, ua[p]);
      rp_buf_printf(&b, "</th>");
      for (int k = 0; k < nc; k++) {
        int hit = row_at(&r, n, r.c_var[a], ua[p], r.c_var[c], uc[k]);
        if (hit < 0 || !complete(&r, hit)) {
          rp_buf_printf(&b, "<td>%s</td>", hit < 0 ? "" : bcs_csv_get(&r.t, hit + 1, r.c_status));
          continue;
        }
        const char *risk = bcs_csv_get(&r.t, hit + 1, r.c_risk);
        double v = cell_num(&r, hit, r.c_vv672);
        rp_buf_printf(&b, "<td class=\"n ");
        rp_buf_html(&b, risk);
        rp_buf_printf(&b, "\"><b>");
        rp_buf_html(&b, risk);
        rp_buf_printf(&b, "</b>");
        if (isfinite(v)) rp_buf_printf(&b, " %.3f", v);
        rp_buf_printf(&b, "</td>");
      }
      rp_buf_printf(&b, "</tr>\n");
    }
    rp_buf_printf(&b, "</table>\n<p class=\"small\">Cell colour and word: the patient report's "
                      "cosmetic-risk category (green low, yellow moderate, red high); the number: "
                      "V/V0 at 4 weeks (absent when the rows end earlier).</p>\n");
    free(ua);
    free(uc);
  }
  /* published trends */
  if (!rc) {
    rp_buf_printf(&b, "<h2>Published trends in this study</h2>\n<ul>\n");
    double *x = malloc((size_t)(n ? n : 1) * 3 * sizeof *x);
    char t1[48], t2[48];
    if (x && ccbvp >= 0) {
      double *y1 = x + n, *y4 = y1 + n;
      for (int i = 0; i < n; i++) {
        x[i] = complete(&r, i) ? cell_num(&r, i, ccbvp) : NAN;
        y1[i] = cell_num(&r, i, r.c_vv168);
        y4[i] = cell_num(&r, i, r.c_vv672);
      }
      double r1 = spearman(x, y1, n), r4 = spearman(x, y4, n);
      rp_buf_printf(&b, "<li>Larger CBVP contracts more slowly at first (V/V0 at 1 week rises with "
                        "CBVP): <b>%s</b>%s.</li>\n", trend_word(r1, +1), rho_text(r1, t1, sizeof t1));
      rp_buf_printf(&b, "<li>Larger CBVP contracts further by 4 weeks (V/V0 at 4 weeks falls with "
                        "CBVP): <b>%s</b>%s.</li>\n", trend_word(r4, -1), rho_text(r4, t2, sizeof t2));
    }
    if (x && vf >= 0) {
      double *y4 = x + n, *dd = y4 + n;
      for (int i = 0; i < n; i++) {
        x[i] = complete(&r, i) ? cell_num(&r, i, r.c_var[vf]) : NAN;
        y4[i] = cell_num(&r, i, r.c_vv672);
        dd[i] = cell_num(&r, i, r.c_dent);
      }
      double r4 = spearman(x, y4, n), rd = spearman(x, dd, n);
      rp_buf_printf(&b, "<li>Softer (less fibroglandular) breasts contract more (V/V0 at 4 weeks "
                        "rises with the fibroglandular fraction): <b>%s</b>%s.</li>\n",
                    trend_word(r4, +1), rho_text(r4, t1, sizeof t1));
      rp_buf_printf(&b, "<li>Softer breasts deform more (dent depth falls with the fibroglandular "
                        "fraction): <b>%s</b>%s.</li>\n", trend_word(rd, -1), rho_text(rd, t2, sizeof t2));
    }
    if (ccbvp < 0 && vf < 0)
      rp_buf_printf(&b, "<li>This design varies neither cbvp nor fibroglandular: the published "
                        "trends are not tested.</li>\n");
    (void)vloc;
    rp_buf_printf(&b, "</ul>\n<p class=\"small\">A trend is tested over the complete rows by the sign "
                      "of the Spearman rank correlation; \"not testable here\" when fewer than 3 "
                      "complete rows reach the time it needs.</p>\n");
    free(x);
  }
  rp_buf_printf(&b, "</body></html>\n");
  if (!rc) rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "cohort.html: out of memory")
                      : bcs_write_text(bcs_path(path, sizeof path, out_dir, "cohort.html"), b.s, e);
  for (int i = 0; i < n; i++) {
    if (cvs && cvs[i].n) rp_curves_free(&cvs[i]);
    if (tw) free(tw[i]);
  }
  free(s), free(cvs), free(tw), free(lab), free(b.s);
  bcs_csv_free(&r.t);
  return rc;
}
