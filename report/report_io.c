/* report_io.c - tolerant readers of the run folder (curves.csv, patient.json, fields.h5) and
 * small string utilities for the report stage. */
#include <errno.h>
#include <hdf5.h>
#include <json-c/json.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "report_internal.h"

/* ---------------------------------------------------------------- strings */
void rp_buf_puts(rp_buf *b, const char *s) { bcs_sb_printf(b, "%s", s); }

void rp_buf_html(rp_buf *b, const char *s) {
  for (; *s; s++) {
    switch (*s) {
      case '<': rp_buf_puts(b, "&lt;"); break;
      case '>': rp_buf_puts(b, "&gt;"); break;
      case '&': rp_buf_puts(b, "&amp;"); break;
      case '"': rp_buf_puts(b, "&quot;"); break;
      default: {
        char c[2] = {*s, 0};
        rp_buf_puts(b, c);
      }
    }
  }
}

void rp_buf_free(rp_buf *b) {
  free(b->s);
  memset(b, 0, sizeof *b);
}

void rp_msg(rp_msgs *l, const char *fmt, ...) {
  if (l->n >= RP_MAXMSG) return;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(l->m[l->n], sizeof l->m[0], fmt, ap);
  va_end(ap);
  l->n++;
}

/* ---------------------------------------------------------------- CSV */
static char *trim(char *s) {
  while (*s == ' ' || *s == '\t') s++;
  size_t n = strlen(s);
  while (n > 0 && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r')) s[--n] = '\0';
  return s;
}

/* split line in place at commas (no quoting needed for bcsplan files; quoted fields with
 * commas are kept together) */
static int split_fields(char *line, char **f, int maxf) {
  int n = 0, q = 0;
  char *start = line;
  for (char *p = line;; p++) {
    if (*p == '"') q = !q;
    if ((*p == ',' && !q) || *p == '\0') {
      int end = *p == '\0';
      *p = '\0';
      if (n < maxf) {
        char *t = trim(start);
        size_t k = strlen(t);
        if (k >= 2 && t[0] == '"' && t[k - 1] == '"') {
          t[k - 1] = '\0';
          t++;
        }
        f[n] = t;
      }
      n++;
      if (end) break;
      start = p + 1;
    }
  }
  return n;
}

void rp_csv_free(rp_csv *c) {
  if (c->head) {
    for (int j = 0; j < c->ncol; j++) free(c->head[j]);
    free(c->head);
  }
  if (c->cell) {
    for (int i = 0; i < c->nrow; i++) {
      for (int j = 0; j < c->ncol; j++) free(c->cell[i][j]);
      free(c->cell[i]);
    }
    free(c->cell);
  }
  memset(c, 0, sizeof *c);
}

int rp_csv_col(const rp_csv *c, const char *name) {
  for (int j = 0; j < c->ncol; j++)
    if (strcmp(c->head[j], name) == 0) return j;
  return -1;
}

#define CSV_MAXF 256
int rp_csv_read(const char *path, rp_csv *c, bcs_err *e) {
  memset(c, 0, sizeof *c);
  char *text = NULL;
  size_t len = 0;
  BCS_TRY(bcs_read_text(path, &text, &len, e));
  int cap = 0;
  char *f[CSV_MAXF];
  char *p = text;
  while (*p) {
    char *nl = strchr(p, '\n');
    int last_incomplete = nl == NULL;
    if (nl) *nl = '\0';
    char *line = trim(p);
    p = nl ? nl + 1 : p + strlen(p);
    if (*line == '\0' || *line == '#') continue;
    int nf = split_fields(line, f, CSV_MAXF);
    if (nf > CSV_MAXF) nf = CSV_MAXF;
    if (!c->head) {
      c->ncol = nf;
      c->head = calloc((size_t)nf, sizeof(char *));
      if (!c->head) goto oom;
      for (int j = 0; j < nf; j++)
        if (!(c->head[j] = strdup(f[j]))) goto oom;
      continue;
    }
    if (nf != c->ncol) {
      /* a short final line is what an interrupted writer leaves */
      if (last_incomplete || *p == '\0') c->truncated = 1;
      else c->short_rows++;
      continue;
    }
    if (last_incomplete) c->last_no_newline = 1;
    if (c->nrow == cap) {
      cap = cap ? 2 * cap : 64;
      char ***nc = realloc(c->cell, sizeof(char **) * (size_t)cap);
      if (!nc) goto oom;
      c->cell = nc;
    }
    char **row = calloc((size_t)c->ncol, sizeof(char *));
    if (!row) goto oom;
    c->cell[c->nrow++] = row;
    for (int j = 0; j < c->ncol; j++)
      if (!(row[j] = strdup(f[j]))) goto oom;
  }
  free(text);
  if (!c->head) return bcs_fail(e, BCS_ESTATE, "'%s' is empty (no header line)", path);
  return BCS_OK;
oom:
  free(text);
  rp_csv_free(c);
  return bcs_fail(e, BCS_ENOMEM, "out of memory reading '%s'", path);
}

/* ---------------------------------------------------------------- curves.csv */
const char *const rp_curve_cols[RC_NCOL] = {
    "time_h", "dt_h", "cavity_volume_fraction", "breast_volume_fraction", "rho_centre",
    "c_centre", "phi_centre", "jp_cavity_mean", "newton_iterations", "stagger_iterations"};

void rp_curves_free(rp_curves *cv) {
  for (int j = 0; j < RC_NCOL; j++) free(cv->v[j]);
  memset(cv, 0, sizeof *cv);
}

static int parse_num(const char *s, double *v) {
  char *end;
  errno = 0;
  double x = strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE) return -1;
  *v = x;
  return 0;
}

int rp_curves_read(const char *path, rp_curves *cv, rp_msgs *warn, bcs_err *e) {
  memset(cv, 0, sizeof *cv);
  rp_csv c;
  BCS_TRY(rp_csv_read(path, &c, e));
  int col[RC_NCOL];
  for (int j = 0; j < RC_NCOL; j++) {
    col[j] = rp_csv_col(&c, rp_curve_cols[j]);
    cv->have[j] = col[j] >= 0;
  }
  if (col[RC_T] < 0) {
    rp_csv_free(&c);
    return bcs_fail(e, BCS_ESTATE, "'%s' has no column time_h (header must start with "
                    "time_h,dt_h,cavity_volume_fraction,...)", path);
  }
  for (int j = 0; j < RC_NCOL; j++) {
    cv->v[j] = malloc(sizeof(double) * (size_t)(c.nrow + 1));
    if (!cv->v[j]) {
      rp_csv_free(&c);
      rp_curves_free(cv);
      return bcs_fail(e, BCS_ENOMEM, "out of memory reading '%s'", path);
    }
  }
  int n = 0, nrow = c.nrow;
  if (c.last_no_newline && nrow > 0) { /* the writer ends every row with a newline */
    nrow--;
    c.truncated = 1;
  }
  for (int i = 0; i < nrow; i++) {
    double row[RC_NCOL];
    int ok = 1;
    for (int j = 0; j < RC_NCOL; j++) {
      row[j] = NAN;
      if (col[j] >= 0 && parse_num(c.cell[i][col[j]], &row[j]) != 0) {
        if (j == RC_T) ok = 0;
        row[j] = NAN;
      }
    }
    if (!ok || !isfinite(row[RC_T]) || (n > 0 && row[RC_T] <= cv->v[RC_T][n - 1])) {
      cv->skipped++;
      continue;
    }
    for (int j = 0; j < RC_NCOL; j++) cv->v[j][n] = row[j];
    n++;
  }
  cv->n = n;
  cv->truncated = c.truncated;
  cv->skipped += c.short_rows;
  if (c.truncated) rp_msg(warn, "curves.csv: the last line is incomplete (interrupted write); it was ignored");
  if (cv->skipped) rp_msg(warn, "curves.csv: %d malformed or non-increasing rows were skipped", cv->skipped);
  for (int j = 0; j < RC_NCOL; j++)
    if (!cv->have[j]) rp_msg(warn, "curves.csv: column %s is missing", rp_curve_cols[j]);
  rp_csv_free(&c);
  return BCS_OK;
}

/* ---------------------------------------------------------------- patient.json */
static double jnum(json_object *o, const char *k, double dflt, int *found) {
  json_object *v;
  if (json_object_object_get_ex(o, k, &v) &&
      (json_object_is_type(v, json_type_double) || json_object_is_type(v, json_type_int))) {
    if (found) *found = 1;
    return json_object_get_double(v);
  }
  if (found) *found = 0;
  return dflt;
}
static const char *jstr(json_object *o, const char *k) {
  json_object *v;
  if (json_object_object_get_ex(o, k, &v) && json_object_is_type(v, json_type_string))
    return json_object_get_string(v);
  return NULL;
}
static int jvec3(json_object *o, const char *k, double out[3]) {
  json_object *v;
  if (!json_object_object_get_ex(o, k, &v) || !json_object_is_type(v, json_type_array) ||
      json_object_array_length(v) != 3)
    return 0;
  for (int i = 0; i < 3; i++) {
    json_object *x = json_object_array_get_idx(v, (size_t)i);
    if (!json_object_is_type(x, json_type_double) && !json_object_is_type(x, json_type_int)) return 0;
    out[i] = json_object_get_double(x);
  }
  return 1;
}

int rp_patient_read(const char *path, rp_patient *rp, rp_msgs *warn, bcs_err *e) {
  memset(rp, 0, sizeof *rp);
  if (!bcs_exists(path))
    return bcs_fail(e, BCS_ESTATE, "'%s' not found: the run folder has no patient description "
                    "(create it with `bcsplan plan --out DIR` or `bcsplan mesh`)", path);
  char *text = NULL;
  size_t len = 0;
  BCS_TRY(bcs_read_text(path, &text, &len, e));
  json_tokener *tok = json_tokener_new();
  json_object *o = tok ? json_tokener_parse_ex(tok, text, (int)len) : NULL;
  enum json_tokener_error jerr = tok ? json_tokener_get_error(tok) : json_tokener_error_depth;
  if (tok) json_tokener_free(tok);
  free(text);
  if (!o || jerr != json_tokener_success || !json_object_is_type(o, json_type_object)) {
    if (o) json_object_put(o);
    return bcs_fail(e, BCS_ESTATE, "'%s' is not a valid JSON object (%s): re-create it with "
                    "`bcsplan plan`", path, json_tokener_error_desc(jerr));
  }
  bcs_patient *p = &rp->p;
  p->cbvp_pct = jnum(o, "cbvp_pct", NAN, NULL);
  const char *s = jstr(o, "side");
  p->side = s && strcmp(s, "left") == 0 ? BCS_SIDE_LEFT : BCS_SIDE_RIGHT;
  if (!s) rp_msg(warn, "patient.json: no \"side\"; right assumed");
  s = jstr(o, "location");
  snprintf(p->location, sizeof p->location, "%s", s ? s : "");
  p->clock_h = jnum(o, "clock_h", NAN, NULL);
  p->distance_mm = jnum(o, "distance_mm", NAN, NULL);
  p->height_mm = jnum(o, "height_mm", NAN, NULL);
  p->depth_mm = jnum(o, "depth_mm", NAN, NULL);
  s = jstr(o, "birads");
  p->birads = s && s[0] ? s[0] : '?';
  p->fibro_frac = jnum(o, "fibro_frac", NAN, NULL);
  p->breast_volume_mm3 = jnum(o, "breast_volume_mm3", NAN, NULL);
  s = jstr(o, "cavity_shape");
  p->cavity_shape = s && strcmp(s, "ellipsoid") == 0 ? BCS_CAVITY_ELLIPSOID : BCS_CAVITY_SPHERE;
  if (!jvec3(o, "axes_ratio", p->axes_ratio)) p->axes_ratio[0] = p->axes_ratio[1] = p->axes_ratio[2] = NAN;
  s = jstr(o, "fidelity");
  snprintf(p->fidelity, sizeof p->fidelity, "%s", s ? s : "");
  s = jstr(o, "mesh_file"); /* imported geometry (its frame: report.c chest_frame) */
  snprintf(p->mesh_file, sizeof p->mesh_file, "%s", s ? s : "");
  int f = 0;
  p->breast_radius_mm = jnum(o, "breast_radius_mm", NAN, &f);
  rp->have_radius = f;
  if (!f) rp_msg(warn, "patient.json: no \"breast_radius_mm\"; the nipple is taken as the highest skin node");
  p->cavity_volume_mm3 = jnum(o, "cavity_volume_mm3", NAN, NULL);
  if (!jvec3(o, "semi_axes_mm", p->semi_axes_mm)) p->semi_axes_mm[0] = p->semi_axes_mm[1] = p->semi_axes_mm[2] = NAN;
  rp->have_centre = jvec3(o, "centre_mm", p->centre_mm);
  if (!rp->have_centre) {
    p->centre_mm[0] = p->centre_mm[1] = p->centre_mm[2] = NAN;
    rp_msg(warn, "patient.json: no \"centre_mm\"; cavity location unknown");
  }
  p->E_MPa = jnum(o, "E_MPa", NAN, NULL);
  p->nu = jnum(o, "nu", NAN, NULL);
  p->k0_MPa = jnum(o, "k0_MPa", NAN, NULL);
  p->k1_MPa = jnum(o, "k1_MPa", NAN, NULL);
  p->until_h = jnum(o, "until_h", NAN, NULL);
  p->max_dt_h = jnum(o, "max_dt_h", NAN, NULL);
  json_object *v;
  p->intact = json_object_object_get_ex(o, "intact", &v) && json_object_get_boolean(v);
  s = jstr(o, "bcsplan_version");
  snprintf(rp->version, sizeof rp->version, "%s", s ? s : "unknown");
  s = jstr(o, "input_hash");
  snprintf(rp->input_hash, sizeof rp->input_hash, "%s", s ? s : "unknown");
  if (!isfinite(p->cbvp_pct)) rp_msg(warn, "patient.json: no \"cbvp_pct\"; CBVP risk not assessed");
  json_object_put(o);
  return BCS_OK;
}

/* ---------------------------------------------------------------- fields.h5 */
typedef struct step_list {
  int n, cap;
  char (*name)[32];
} step_list;

static herr_t step_cb(hid_t g, const char *name, const H5L_info_t *info, void *data) {
  (void)g;
  (void)info;
  step_list *L = data;
  if (strncmp(name, "step_", 5) != 0 || strlen(name) >= 32) return 0;
  if (L->n == L->cap) {
    int cap = L->cap ? 2 * L->cap : 32;
    void *nn = realloc(L->name, sizeof *L->name * (size_t)cap);
    if (!nn) return -1;
    L->name = nn;
    L->cap = cap;
  }
  snprintf(L->name[L->n++], 32, "%s", name);
  return 0;
}

void rp_fields_close(rp_fields *F) {
  if (F->hid > 0) H5Fclose((hid_t)F->hid);
  free(F->name);
  free(F->time);
  memset(F, 0, sizeof *F);
}

int rp_fields_open(const char *path, rp_fields *F, bcs_err *e) {
  memset(F, 0, sizeof *F);
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  if (!bcs_exists(path)) return bcs_fail(e, BCS_EIO, "'%s' not found", path);
  hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return bcs_fail(e, BCS_EIO, "'%s' is not a readable HDF5 file (truncated or corrupt?)", path);
  F->hid = f;
  step_list L = {0, 0, NULL};
  if (H5Literate(f, H5_INDEX_NAME, H5_ITER_INC, NULL, step_cb, &L) < 0) {
    free(L.name);
    rp_fields_close(F);
    return bcs_fail(e, BCS_EIO, "cannot list the groups of '%s'", path);
  }
  F->name = L.name;
  F->time = malloc(sizeof(double) * (size_t)(L.n + 1));
  if (!F->time) {
    rp_fields_close(F);
    return bcs_fail(e, BCS_ENOMEM, "out of memory reading '%s'", path);
  }
  int n = 0;
  for (int k = 0; k < L.n; k++) {
    double t = NAN;
    hid_t g = H5Gopen2(f, L.name[k], H5P_DEFAULT);
    if (g < 0) continue;
    if (H5Aexists(g, "time_h") > 0) {
      hid_t a = H5Aopen(g, "time_h", H5P_DEFAULT);
      if (a >= 0) {
        if (H5Aread(a, H5T_NATIVE_DOUBLE, &t) < 0) t = NAN;
        H5Aclose(a);
      }
    }
    H5Gclose(g);
    if (!isfinite(t)) continue;
    memmove(F->name[n], L.name[k], 32);
    F->time[n++] = t;
  }
  /* insertion sort by time (names are zero-padded so this is normally a no-op) */
  for (int i = 1; i < n; i++)
    for (int j = i; j > 0 && F->time[j] < F->time[j - 1]; j--) {
      double t = F->time[j];
      F->time[j] = F->time[j - 1];
      F->time[j - 1] = t;
      char tmp[32];
      memcpy(tmp, F->name[j], 32);
      memcpy(F->name[j], F->name[j - 1], 32);
      memcpy(F->name[j - 1], tmp, 32);
    }
  F->nsteps = n;
  F->have_intact = H5Lexists(f, "intact", H5P_DEFAULT) > 0 && H5Lexists(f, "intact/u", H5P_DEFAULT) > 0;
  return BCS_OK;
}

int rp_fields_read(const rp_fields *F, int k, const char *ds, double *buf, int64_t n, bcs_err *e) {
  char name[96];
  if (k < 0) snprintf(name, sizeof name, "intact/%s", ds);
  else snprintf(name, sizeof name, "%s/%s", F->name[k], ds);
  hid_t f = (hid_t)F->hid;
  if (H5Lexists(f, k < 0 ? "intact" : F->name[k], H5P_DEFAULT) <= 0 || H5Lexists(f, name, H5P_DEFAULT) <= 0)
    return bcs_fail(e, BCS_ESTATE, "fields.h5: dataset /%s is missing", name);
  hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
  if (d < 0) return bcs_fail(e, BCS_ESTATE, "fields.h5: cannot open /%s", name);
  hid_t sp = H5Dget_space(d);
  hssize_t np = H5Sget_simple_extent_npoints(sp);
  H5Sclose(sp);
  if (np != (hssize_t)n) {
    H5Dclose(d);
    return bcs_fail(e, BCS_ESTATE, "fields.h5: /%s has %lld values, the mesh needs %lld "
                    "(fields.h5 and mesh.h5 are from different runs?)", name, (long long)np, (long long)n);
  }
  herr_t st = H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf);
  H5Dclose(d);
  if (st < 0) return bcs_fail(e, BCS_EIO, "fields.h5: reading /%s failed (file truncated?)", name);
  return BCS_OK;
}
