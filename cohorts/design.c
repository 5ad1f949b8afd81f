/* design.c - a cohort design file -> its rows, each a patient file (JSON text): the fixed
 * values, the row's varied values, the command line's --until / --fidelity.  The format is
 * stated in bcs_cohort.h; validation of the values is the patient inputs' own
 * (bcs_patient_input_from_json, bcs_inputs_resolve_full), never a copy of their rules. */
#define _XOPEN_SOURCE 700 /* realpath */
#include <errno.h>
#include <sys/stat.h>
#include <json-c/json.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"
#include "bcs_pipeline.h"

static const char *DESIGN_KEYS[] = {"kind", "name", "description", "fixed", "until", "fidelity",
                                    "csv", "rows", "vary", "ranges", "samples", "seed",
                                    "maximin", "candidates"};

/* Shortest "%.*g" text that reads back as v. */
static void num_text(double v, char *buf, size_t n) {
  for (int p = 6; p <= 17; p++) {
    snprintf(buf, n, "%.*g", p, v);
    if (strtod(buf, NULL) == v) return;
  }
}

static json_object *json_num(double v) {
  char t[40];
  num_text(v, t, sizeof t);
  return json_object_new_double_s(v, t);
}

/* Text of a value for cohort.csv. */
static void value_text(json_object *v, char *buf, size_t n) {
  switch (json_object_get_type(v)) {
    case json_type_string: snprintf(buf, n, "%s", json_object_get_string(v)); break;
    case json_type_int: snprintf(buf, n, "%lld", (long long)json_object_get_int64(v)); break;
    case json_type_double: num_text(json_object_get_double(v), buf, n); break;
    case json_type_boolean: snprintf(buf, n, "%s", json_object_get_boolean(v) ? "true" : "false"); break;
    case json_type_null: buf[0] = '\0'; break;
    default: snprintf(buf, n, "%s", json_object_to_json_string_ext(v, JSON_C_TO_STRING_PLAIN)); break;
  }
}

/* Folder of the design file ("." if it has none), absolute when possible. */
static void design_folder(const char *path, char *out, size_t n) {
  const char *sl = path ? strrchr(path, '/') : NULL;
  char rel[4096];
  if (sl) snprintf(rel, sizeof rel, "%.*s", (int)(sl - path) ? (int)(sl - path) : 1, path);
  else snprintf(rel, sizeof rel, ".");
  char *abs = realpath(rel, NULL);
  snprintf(out, n, "%s", abs ? abs : rel);
  free(abs);
}

/* A "params" value naming a file relative to the design: made absolute (row folders live
 * elsewhere, and a row's patient file is read from its own folder). */
static json_object *params_value(json_object *v, const char *folder) {
  if (!json_object_is_type(v, json_type_string)) return json_object_get(v);
  const char *s = json_object_get_string(v);
  if (!bcs_paramset_is_file_spec(s) || s[0] == '/') return json_object_get(v);
  char buf[8300];
  snprintf(buf, sizeof buf, "%s/%s", folder, s);
  return json_object_new_string(buf);
}

/* 1 if key is a patient-file key naming a geometry file (relative to the design's folder). */
static int is_file_key(const char *key) {
  return !strcmp(key, "mesh") || !strcmp(key, "surface") || !strcmp(key, "cavity_surface");
}

/* A geometry file named relative to the design: made absolute, as for "params". */
static json_object *file_value(json_object *v, const char *folder) {
  if (!json_object_is_type(v, json_type_string)) return json_object_get(v);
  const char *s = json_object_get_string(v);
  if (!*s || s[0] == '/') return json_object_get(v);
  char buf[8300];
  snprintf(buf, sizeof buf, "%s/%s", folder, s);
  return json_object_new_string(buf);
}

/* The value of a patient key as a row holds it (file names absolute). */
static json_object *key_value(const char *key, json_object *v, const char *folder) {
  if (!strcmp(key, "params")) return params_value(v, folder);
  if (is_file_key(key)) return file_value(v, folder);
  return json_object_get(v);
}

typedef struct build {
  bcs_design *d;
  json_object *base;  /* fixed values of every row (a patient-file object) */
  char folder[4096];
  json_object **vals; /* [nrows * nvars] (NULL = not given), owned */
  int cap_rows;
} build;

/* Set a variable (patient key or parameter) of a patient-file object. */
static void set_var(json_object *row, const char *name, int is_param, json_object *v,
                    const char *folder) {
  if (!is_param) {
    json_object_object_add(row, name, key_value(name, v, folder));
    return;
  }
  json_object *set = NULL;
  if (!json_object_object_get_ex(row, "set", &set) || !json_object_is_type(set, json_type_object)) {
    set = json_object_new_object();
    json_object_object_add(row, "set", set);
  }
  json_object_object_add(set, name, json_object_get(v));
}

/* Classify and check a variable name: patient key, "params", or a model parameter. */
static int add_var(bcs_design *d, const char *name, const char *where, bcs_err *e) {
  for (int j = 0; j < d->nvars; j++)
    if (!strcmp(d->var[j].name, name))
      return bcs_fail(e, BCS_EINPUT, "%s: variable \"%s\" given twice", where, name);
  if (d->nvars >= BCS_COHORT_MAX_VARS)
    return bcs_fail(e, BCS_EINPUT, "%s: more than %d variables", where, BCS_COHORT_MAX_VARS);
  if (strlen(name) >= sizeof d->var[0].name || !name[0])
    return bcs_fail(e, BCS_EINPUT, "%s: variable name \"%.80s\" is empty or too long", where, name);
  if (!strcmp(name, "set"))
    return bcs_fail(e, BCS_EINPUT, "%s: \"set\" is not a variable: name the parameter itself "
                    "(e.g. \"t_rho\"), it goes into the row's \"set\"", where);
  bcs_cohort_var *v = &d->var[d->nvars];
  snprintf(v->name, sizeof v->name, "%s", name);
  v->is_param = !bcs_patient_key_known(name);
  if (v->is_param) {
    bcs_param_override o;
    int rc = bcs_param_override_make(name, 1.0, "design", &o, e);
    if (rc)
      return bcs_err_context(e, "%s: \"%s\" is neither a patient key (cbvp, location, clock, side, "
                             "distance, depth, density, fibroglandular, breast_volume, cavity, axes, "
                             "cavity_rotation, fidelity, until, max_dt, intact, params, mesh, region, "
                             "units, clamp_plane, fixed_region, remesh, surface, cavity_surface, "
                             "chest_point, chest_normal, cavity_centre, cavity_semi_axes) nor a "
                             "model parameter", where, name);
  }
  d->nvars++;
  return BCS_OK;
}

static int grow_rows(build *b, int nrows, bcs_err *e) {
  if (nrows > BCS_COHORT_MAX_ROWS)
    return bcs_fail(e, BCS_EINPUT, "design %s: %d rows, accepted at most %d", b->d->path, nrows,
                    BCS_COHORT_MAX_ROWS);
  json_object **v = calloc((size_t)nrows * BCS_COHORT_MAX_VARS, sizeof *v);
  if (!v) return bcs_fail(e, BCS_ENOMEM, "design: out of memory for %d rows", nrows);
  b->vals = v;
  b->cap_rows = nrows;
  b->d->nrows = nrows;
  return BCS_OK;
}

#define VAL(b, i, j) ((b)->vals[(size_t)(i) * BCS_COHORT_MAX_VARS + (j)])

/* A CSV cell as a JSON value: empty = not given, a number, true/false, else a string. */
static json_object *cell_value(const char *s) {
  if (!*s) return NULL;
  char *end;
  double x = strtod(s, &end);
  if (end != s && *end == '\0' && isfinite(x)) return json_num(x);
  if (!strcmp(s, "true")) return json_object_new_boolean(1);
  if (!strcmp(s, "false")) return json_object_new_boolean(0);
  return json_object_new_string(s);
}

static int table_csv(build *b, const char *csv, json_object *design, bcs_err *e) {
  bcs_design *d = b->d;
  char path[8300];
  if (csv[0] == '/') snprintf(path, sizeof path, "%s", csv);
  else snprintf(path, sizeof path, "%s/%s", b->folder, csv);
  snprintf(d->csv, sizeof d->csv, "%s", csv);
  char *text = NULL;
  size_t len;
  int rc = bcs_read_text(path, &text, &len, e);
  if (rc) return bcs_err_context(e, "design %s: \"csv\"", d->path);
  bcs_csv_table t;
  rc = bcs_csv_parse(text, csv, &t, e);
  free(text);
  if (rc) return rc;
  char where[4200];
  snprintf(where, sizeof where, "%s header (line %d)", csv, t.line[0]);
  for (int j = 0; j < t.ncols && !rc; j++) rc = add_var(d, bcs_csv_get(&t, 0, j), where, e);
  if (!rc && t.nrows == 0) rc = bcs_fail(e, BCS_EINPUT, "%s has a header but no rows", csv);
  if (!rc) rc = grow_rows(b, t.nrows, e);
  if (!rc && !(d->row_line = calloc((size_t)t.nrows, sizeof *d->row_line)))
    rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  json_object *rows = rc ? NULL : json_object_new_array();
  for (int i = 0; !rc && i < t.nrows; i++) {
    d->row_line[i] = t.line[i + 1];
    json_object *r = json_object_new_object();
    for (int j = 0; j < t.ncols; j++) {
      json_object *v = cell_value(bcs_csv_get(&t, i + 1, j));
      VAL(b, i, j) = v;
      /* empty cells stay as null, so the inlined table keeps the header's column order */
      json_object_object_add(r, d->var[j].name, v ? json_object_get(v) : NULL);
    }
    json_object_array_add(rows, r);
  }
  if (rows) { /* the self-contained design inlines the table */
    json_object_object_del(design, "csv");
    json_object_object_add(design, "rows", rows);
  }
  bcs_csv_free(&t);
  return rc;
}

static int table_rows(build *b, json_object *rows, bcs_err *e) {
  bcs_design *d = b->d;
  int n = (int)json_object_array_length(rows);
  if (n == 0) return bcs_fail(e, BCS_EINPUT, "design %s: \"rows\" is empty", d->path);
  for (int i = 0; i < n; i++) {
    json_object *r = json_object_array_get_idx(rows, i);
    if (!json_object_is_type(r, json_type_object))
      return bcs_fail(e, BCS_EINPUT, "design %s: \"rows\"[%d] must be an object {\"cbvp\": 4, ...}",
                      d->path, i);
    json_object_object_foreach(r, k, v) {
      (void)v;
      int found = 0;
      for (int j = 0; j < d->nvars; j++) found |= !strcmp(d->var[j].name, k);
      char where[128];
      snprintf(where, sizeof where, "design row %d", i);
      if (!found) BCS_TRY(add_var(d, k, where, e));
    }
  }
  BCS_TRY(grow_rows(b, n, e));
  for (int i = 0; i < n; i++) {
    json_object *r = json_object_array_get_idx(rows, i);
    for (int j = 0; j < d->nvars; j++) {
      json_object *v;
      if (json_object_object_get_ex(r, d->var[j].name, &v) && v) VAL(b, i, j) = json_object_get(v);
    }
  }
  return BCS_OK;
}

static int grid(build *b, json_object *vary, bcs_err *e) {
  bcs_design *d = b->d;
  json_object *lists[BCS_COHORT_MAX_VARS];
  long long n = 1;
  json_object_object_foreach(vary, k, v) {
    char where[4300];
    snprintf(where, sizeof where, "design %s: \"vary\"", d->path);
    BCS_TRY(add_var(d, k, where, e));
    if (!json_object_is_type(v, json_type_array) || json_object_array_length(v) == 0)
      return bcs_fail(e, BCS_EINPUT, "design %s: \"vary\".%s must be a non-empty list of values, "
                      "e.g. [1, 4, 8.7]", d->path, k);
    lists[d->nvars - 1] = v;
    n *= (long long)json_object_array_length(v);
    if (n > BCS_COHORT_MAX_ROWS)
      return bcs_fail(e, BCS_EINPUT, "design %s: the grid has more than %d rows", d->path,
                      BCS_COHORT_MAX_ROWS);
  }
  if (d->nvars == 0) return bcs_fail(e, BCS_EINPUT, "design %s: \"vary\" names no variable", d->path);
  BCS_TRY(grow_rows(b, (int)n, e));
  for (int i = 0; i < (int)n; i++) { /* the last variable varies fastest */
    long long rest = i;
    for (int j = d->nvars - 1; j >= 0; j--) {
      long long m = (long long)json_object_array_length(lists[j]);
      VAL(b, i, j) = json_object_get(json_object_array_get_idx(lists[j], (size_t)(rest % m)));
      rest /= m;
    }
  }
  return BCS_OK;
}

/* Round to 6 significant digits (readable inputs that cohort.csv shows exactly). */
static double round6(double x) {
  char t[32];
  snprintf(t, sizeof t, "%.6g", x);
  return strtod(t, NULL);
}

static int get_int(json_object *o, const char *key, long long lo, long long hi, long long def,
                   long long *out, const char *path, const char *why, bcs_err *e) {
  json_object *v;
  *out = def;
  if (!json_object_object_get_ex(o, key, &v)) return BCS_OK;
  if (!json_object_is_type(v, json_type_int) || json_object_get_int64(v) < lo ||
      json_object_get_int64(v) > hi)
    return bcs_fail(e, BCS_EINPUT, "design %s: \"%s\" must be an integer %lld-%lld (%s)", path,
                    key, lo, hi, why);
  *out = json_object_get_int64(v);
  return BCS_OK;
}

static int lhs(build *b, json_object *o, json_object *ranges, bcs_err *e) {
  bcs_design *d = b->d;
  long long samples, seed, cand;
  json_object *mm;
  int maximin = 0;
  if (json_object_object_get_ex(o, "maximin", &mm)) {
    if (!json_object_is_type(mm, json_type_boolean))
      return bcs_fail(e, BCS_EINPUT, "design %s: \"maximin\" must be true or false", d->path);
    maximin = json_object_get_boolean(mm);
  }
  if (!json_object_object_get_ex(o, "samples", &mm))
    return bcs_fail(e, BCS_EINPUT, "design %s: a Latin hypercube needs \"samples\" (the number "
                    "of rows)", d->path);
  BCS_TRY(get_int(o, "samples", 1, 100000, 0, &samples, d->path, "rows of the hypercube", e));
  BCS_TRY(get_int(o, "seed", 0, 4294967295LL, 1, &seed, d->path, "GSL mt19937 seed", e));
  BCS_TRY(get_int(o, "candidates", 1, 100000, maximin ? 100 : 1, &cand, d->path,
                  "hypercubes compared for maximin", e));
  json_object *spec[BCS_COHORT_MAX_VARS];
  json_object_object_foreach(ranges, k, v) {
    char where[4300];
    snprintf(where, sizeof where, "design %s: \"ranges\"", d->path);
    BCS_TRY(add_var(d, k, where, e));
    int ok = json_object_is_type(v, json_type_array) && json_object_array_length(v) >= 1;
    int nstr = 0, nnum = 0;
    for (size_t q = 0; ok && q < json_object_array_length(v); q++) {
      json_object *x = json_object_array_get_idx(v, q);
      if (json_object_is_type(x, json_type_string)) nstr++;
      else if (json_object_is_type(x, json_type_double) || json_object_is_type(x, json_type_int)) nnum++;
    }
    ok = ok && ((nnum == 2 && nstr == 0) || (nstr >= 1 && nnum == 0));
    if (ok && nnum == 2)
      ok = json_object_get_double(json_object_array_get_idx(v, 0)) <
           json_object_get_double(json_object_array_get_idx(v, 1));
    if (!ok)
      return bcs_fail(e, BCS_EINPUT, "design %s: \"ranges\".%s must be [lo, hi] with lo < hi (a "
                      "continuous range) or a list of strings (equally likely levels, e.g. "
                      "[\"UOQ\", \"LIQ\"])", d->path, k);
    spec[d->nvars - 1] = v;
  }
  if (d->nvars == 0) return bcs_fail(e, BCS_EINPUT, "design %s: \"ranges\" names no variable", d->path);
  BCS_TRY(grow_rows(b, (int)samples, e));
  double *u = malloc((size_t)samples * d->nvars * sizeof *u);
  if (!u) return bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  int rc = bcs_lhs((int)samples, d->nvars, (unsigned long)seed, (int)cand, u, &d->lhs_min_dist, e);
  for (int i = 0; !rc && i < samples; i++)
    for (int j = 0; j < d->nvars; j++) {
      json_object *s = spec[j];
      double x = u[i * d->nvars + j];
      json_object *a = json_object_array_get_idx(s, 0);
      if (json_object_is_type(a, json_type_string)) {
        size_t m = json_object_array_length(s), q = (size_t)(x * (double)m);
        if (q >= m) q = m - 1;
        VAL(b, i, j) = json_object_get(json_object_array_get_idx(s, q));
      } else {
        double lo = json_object_get_double(a), hi = json_object_get_double(json_object_array_get_idx(s, 1));
        double v = round6(lo + x * (hi - lo));
        if (v < lo) v = lo;
        if (v > hi) v = hi;
        VAL(b, i, j) = json_num(v);
      }
    }
  free(u);
  d->samples = (int)samples;
  d->seed = (unsigned long)seed;
  d->candidates = (int)cand;
  return rc;
}

/* The fixed part: "fixed" (patient keys, "params", "set", and parameter names, which move
 * into "set"), then "until" / "fidelity". */
static int fixed_part(build *b, json_object *o, const bcs_design_opts *opt, bcs_err *e) {
  bcs_design *d = b->d;
  b->base = json_object_new_object();
  json_object *f;
  if (json_object_object_get_ex(o, "fixed", &f)) {
    if (!json_object_is_type(f, json_type_object))
      return bcs_fail(e, BCS_EINPUT, "design %s: \"fixed\" must be an object of patient keys and "
                      "parameters, e.g. {\"density\": \"C\", \"t_rho\": 3e-7}", d->path);
    json_object_object_foreach(f, k, v) {
      if (!strcmp(k, "set")) {
        if (!json_object_is_type(v, json_type_object))
          return bcs_fail(e, BCS_EINPUT, "design %s: \"fixed\".set must be an object of parameter "
                          "values", d->path);
        json_object_object_foreach(v, pk, pv) set_var(b->base, pk, 1, pv, b->folder);
        continue;
      }
      int is_param = !bcs_patient_key_known(k);
      if (is_param) {
        bcs_param_override ov;
        if (bcs_param_override_make(k, 1.0, "design", &ov, e))
          return bcs_err_context(e, "design %s: \"fixed\".%s is neither a patient key nor a model "
                                 "parameter", d->path, k);
      }
      set_var(b->base, k, is_param, v, b->folder);
    }
  }
  /* the shorthands, each replaced by its command-line override (in the same place, so that
   * the self-contained design, which holds the override, gives the same row text) */
  static const char *shorthand[2] = {"until", "fidelity"};
  for (int s = 0; s < 2; s++) {
    json_object *v;
    if (s == 0 && opt && opt->has_until)
      json_object_object_add(b->base, "until", json_num(opt->until_h));
    else if (s == 1 && opt && opt->has_fidelity)
      json_object_object_add(b->base, "fidelity", json_object_new_string(opt->fidelity));
    else if (json_object_object_get_ex(o, shorthand[s], &v))
      json_object_object_add(b->base, shorthand[s], json_object_get(v));
  }
  return BCS_OK;
}

/* The content hashes of the geometry files a row names ("mesh", "surface", "cavity_surface"),
 * one line each ("mesh /abs/file.msh 0123456789abcdef"; "unreadable" for a file that cannot
 * be read, which the row's own run then reports), or "" for a parametric row.  Rows mostly
 * share their files: each file is read once per design (cache). */
typedef struct geom_cache {
  char path[8][4096];
  char hash[8][24];
  int n, next;
} geom_cache;

static char *geometry_key(json_object *row, geom_cache *gc) {
  bcs_sbuf b = {0};
  static const char *keys[3] = {"mesh", "surface", "cavity_surface"};
  for (int k = 0; k < 3; k++) {
    json_object *v;
    if (!json_object_object_get_ex(row, keys[k], &v) || !json_object_is_type(v, json_type_string))
      continue;
    const char *f = json_object_get_string(v);
    const char *h = NULL;
    for (int q = 0; q < gc->n && !h; q++)
      if (!strcmp(gc->path[q], f)) h = gc->hash[q];
    if (!h) {
      char *text = NULL;
      size_t n = 0;
      bcs_err ig;
      bcs_err_clear(&ig);
      int slot = gc->next;
      snprintf(gc->path[slot], sizeof gc->path[slot], "%s", f);
      struct stat sb;
      if (stat(f, &sb) == 0 && S_ISREG(sb.st_mode) && bcs_read_text(f, &text, &n, &ig) == BCS_OK)
        snprintf(gc->hash[slot], sizeof gc->hash[slot], "%016llx",
                 (unsigned long long)bcs_hash64(text, n, BCS_HASH_SEED));
      else
        snprintf(gc->hash[slot], sizeof gc->hash[slot], "unreadable");
      free(text);
      h = gc->hash[slot];
      gc->next = (gc->next + 1) % 8;
      if (gc->n < 8) gc->n++;
    }
    bcs_sb_printf(&b, "%s %s %s\n", keys[k], f, h);
  }
  if (!b.s) return strdup("");
  if (b.oom) {
    free(b.s);
    return NULL;
  }
  return b.s;
}

static int from_object(json_object *o, const char *path, const bcs_design_opts *opt,
                       bcs_design *d, bcs_err *e) {
  build b;
  memset(&b, 0, sizeof b);
  b.d = d;
  design_folder(path, b.folder, sizeof b.folder);
  const char *P = d->path;
  if (!json_object_is_type(o, json_type_object))
    return bcs_fail(e, BCS_EINPUT, "design %s: the top level must be an object {\"kind\": "
                    "\"grid\", ...}", P);
  json_object_object_foreach(o, key, val) {
    (void)val;
    int ok = 0;
    for (size_t i = 0; i < sizeof DESIGN_KEYS / sizeof *DESIGN_KEYS; i++) ok |= !strcmp(key, DESIGN_KEYS[i]);
    if (!ok)
      return bcs_fail(e, BCS_EINPUT, "design %s: unknown key \"%s\"; accepted: kind, name, "
                      "description, fixed, until, fidelity, csv or rows (table), vary (grid), "
                      "ranges, samples, seed, maximin, candidates (lhs)", P, key);
  }
  json_object *k, *v;
  if (!json_object_object_get_ex(o, "kind", &k) || !json_object_is_type(k, json_type_string))
    return bcs_fail(e, BCS_EINPUT, "design %s: \"kind\" must be \"table\", \"grid\" or \"lhs\"", P);
  snprintf(d->kind, sizeof d->kind, "%.7s", json_object_get_string(k));
  if (json_object_object_get_ex(o, "name", &v) && json_object_is_type(v, json_type_string))
    snprintf(d->name, sizeof d->name, "%s", json_object_get_string(v));
  int rc = fixed_part(&b, o, opt, e);
  /* the kind's own keys, and no other kind's */
  static const char *own[3][5] = {{"csv", "rows", NULL}, {"vary", NULL},
                                  {"ranges", "samples", "seed", "maximin", "candidates"}};
  int kind = !strcmp(d->kind, "table") ? 0 : !strcmp(d->kind, "grid") ? 1 : !strcmp(d->kind, "lhs") ? 2 : -1;
  if (!rc && (kind < 0 || strcmp(d->kind, json_object_get_string(k))))
    rc = bcs_fail(e, BCS_EINPUT, "design %s: \"kind\" \"%s\": accepted table (CSV or inline rows), "
                  "grid (product of value lists) or lhs (Latin hypercube)", P, json_object_get_string(k));
  for (int q = 0; !rc && q < 3; q++)
    for (int r = 0; r < 5 && own[q][r] && q != kind && !rc; r++)
      if (json_object_object_get_ex(o, own[q][r], &v))
        rc = bcs_fail(e, BCS_EINPUT, "design %s: \"%s\" belongs to a %s design, not to kind \"%s\"",
                      P, own[q][r], q == 0 ? "table" : q == 1 ? "grid" : "lhs", d->kind);
  json_object *copy = NULL;
  if (!rc) rc = json_object_deep_copy(o, &copy, NULL) ? bcs_fail(e, BCS_ENOMEM, "design: out of memory") : 0;
  d->row_line = NULL;
  if (!rc && kind == 0) {
    json_object *csv = NULL, *rows = NULL;
    int hc = json_object_object_get_ex(o, "csv", &csv), hr = json_object_object_get_ex(o, "rows", &rows);
    if (hc == hr)
      rc = bcs_fail(e, BCS_EINPUT, "design %s: a table gives either \"csv\" (a CSV file, one row per "
                    "patient) or \"rows\" (a list of objects)", P);
    else if (hc && !json_object_is_type(csv, json_type_string))
      rc = bcs_fail(e, BCS_EINPUT, "design %s: \"csv\" must be a file name", P);
    else if (hr && !json_object_is_type(rows, json_type_array))
      rc = bcs_fail(e, BCS_EINPUT, "design %s: \"rows\" must be a list of objects", P);
    if (!rc) {
      if (hc) {
        rc = table_csv(&b, json_object_get_string(csv), copy, e);
      } else {
        rc = table_rows(&b, rows, e);
      }
    }
  } else if (!rc && kind == 1) {
    if (!json_object_object_get_ex(o, "vary", &v) || !json_object_is_type(v, json_type_object))
      rc = bcs_fail(e, BCS_EINPUT, "design %s: a grid needs \"vary\": {\"cbvp\": [1, 4], ...}", P);
    else rc = grid(&b, v, e);
  } else if (!rc && kind == 2) {
    if (!json_object_object_get_ex(o, "ranges", &v) || !json_object_is_type(v, json_type_object))
      rc = bcs_fail(e, BCS_EINPUT, "design %s: a Latin hypercube needs \"ranges\": {\"cbvp\": "
                    "[0.43, 8.7], ...}", P);
    else rc = lhs(&b, o, v, e);
  }
  /* rows: base (with the command-line overrides) + varied values */
  for (int j = 0; !rc && j < d->nvars; j++)
    if ((opt && opt->has_until && !strcmp(d->var[j].name, "until")) ||
        (opt && opt->has_fidelity && !strcmp(d->var[j].name, "fidelity")))
      rc = bcs_fail(e, BCS_EINPUT, "design %s varies \"%s\": drop --%s from the command line "
                    "(it would replace every row's value)", P, d->var[j].name, d->var[j].name);
  if (!rc) {
    d->row_json = calloc((size_t)d->nrows, sizeof *d->row_json);
    d->row_geom = calloc((size_t)d->nrows, sizeof *d->row_geom);
    d->row_val = calloc((size_t)d->nrows * (d->nvars ? d->nvars : 1), sizeof *d->row_val);
    if (!d->row_line) d->row_line = calloc((size_t)d->nrows, sizeof *d->row_line);
    if (!d->row_json || !d->row_geom || !d->row_val || !d->row_line)
      rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  }
  geom_cache *gc = rc ? NULL : calloc(1, sizeof *gc);
  if (!rc && !gc) rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  for (int i = 0; !rc && i < d->nrows; i++) {
    json_object *row = NULL;
    if (json_object_deep_copy(b.base, &row, NULL)) {
      rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
      break;
    }
    for (int j = 0; j < d->nvars; j++) {
      json_object *x = VAL(&b, i, j);
      char t[1024] = "";
      if (x) {
        set_var(row, d->var[j].name, d->var[j].is_param, x, b.folder);
        value_text(x, t, sizeof t);
      }
      d->row_val[(size_t)i * d->nvars + j] = strdup(t);
    }
    d->row_json[i] = strdup(json_object_to_json_string_ext(row, JSON_C_TO_STRING_PRETTY |
                                                                JSON_C_TO_STRING_SPACED |
                                                                JSON_C_TO_STRING_NOSLASHESCAPE));
    d->row_geom[i] = geometry_key(row, gc);
    json_object_put(row);
    if (!d->row_json[i] || !d->row_geom[i]) rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  }
  free(gc);
  /* the self-contained design: overrides applied, "params" and geometry files absolute */
  if (!rc) {
    if (opt && opt->has_until) json_object_object_add(copy, "until", json_num(opt->until_h));
    if (opt && opt->has_fidelity) json_object_object_add(copy, "fidelity", json_object_new_string(opt->fidelity));
    json_object *f, *p;
    static const char *pkeys[4] = {"params", "mesh", "surface", "cavity_surface"};
    for (int w = 0; w < 4; w++) {
      const char *pk = pkeys[w];
      if (json_object_object_get_ex(copy, "fixed", &f) && json_object_object_get_ex(f, pk, &p))
        json_object_object_add(f, pk, key_value(pk, p, b.folder));
      static const char *lists[2] = {"vary", "ranges"};
      for (int q = 0; q < 2; q++)
        if (json_object_object_get_ex(copy, lists[q], &f) && json_object_object_get_ex(f, pk, &p) &&
            json_object_is_type(p, json_type_array)) {
          json_object *a = json_object_new_array();
          for (size_t r = 0; r < json_object_array_length(p); r++)
            json_object_array_add(a, key_value(pk, json_object_array_get_idx(p, r), b.folder));
          json_object_object_add(f, pk, a);
        }
      if (json_object_object_get_ex(copy, "rows", &f) && json_object_is_type(f, json_type_array))
        for (size_t r = 0; r < json_object_array_length(f); r++) {
          json_object *x = json_object_array_get_idx(f, r);
          if (json_object_object_get_ex(x, pk, &p) && p) json_object_object_add(x, pk, key_value(pk, p, b.folder));
        }
    }
    d->design_json = strdup(json_object_to_json_string_ext(copy, JSON_C_TO_STRING_PRETTY |
                                                                 JSON_C_TO_STRING_SPACED |
                                                                 JSON_C_TO_STRING_NOSLASHESCAPE));
    if (!d->design_json) rc = bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  }
  if (copy) json_object_put(copy);
  if (b.vals) {
    for (size_t q = 0; q < (size_t)b.cap_rows * BCS_COHORT_MAX_VARS; q++)
      if (b.vals[q]) json_object_put(b.vals[q]);
    free(b.vals);
  }
  if (b.base) json_object_put(b.base);
  return rc;
}

int bcs_design_parse(const char *text, const char *path, const bcs_design_opts *o, bcs_design *d,
                     bcs_err *e) {
  memset(d, 0, sizeof *d);
  snprintf(d->path, sizeof d->path, "%s", path ? path : "(inline)");
  enum json_tokener_error jerr;
  json_object *obj = json_tokener_parse_verbose(text, &jerr);
  if (!obj)
    return bcs_fail(e, BCS_EINPUT, "design %s is not valid JSON: %s", d->path,
                    json_tokener_error_desc(jerr));
  int rc = from_object(obj, path, o, d, e);
  json_object_put(obj);
  if (rc) bcs_design_free(d);
  return rc;
}

int bcs_design_load(const char *path, const bcs_design_opts *o, bcs_design *d, bcs_err *e) {
  memset(d, 0, sizeof *d);
  snprintf(d->path, sizeof d->path, "%s", path);
  void *vo = NULL;
  int rc = bcs_json_read_file(path, BCS_EINPUT, &vo, e);
  if (rc) {
    if (rc == BCS_EIO) rc = bcs_fail(e, BCS_EINPUT, "design file: %s", e->msg);
    return rc;
  }
  rc = from_object(vo, path, o, d, e);
  json_object_put(vo);
  if (rc) bcs_design_free(d);
  return rc;
}

void bcs_design_row_name(const bcs_design *d, int i, char *out, size_t n) {
  if (d->row_line && d->row_line[i] > 0)
    snprintf(out, n, "design row %d, %s line %d", i, d->csv, d->row_line[i]);
  else
    snprintf(out, n, "design row %d", i);
}

/* The parameter set of in as a text key: the set's name/file and every override in order. */
static void set_key(const bcs_patient_input *in, char *k, size_t n) {
  size_t w = (size_t)snprintf(k, n, "%s|", in->params);
  for (int q = 0; q < in->noverrides && w < n; q++)
    w += (size_t)snprintf(k + w, n - w, "%s=%.17g;", in->overrides[q].name, in->overrides[q].value);
}

#define SET_CACHE 4
int bcs_design_validate(const bcs_design *d, int i, bcs_err *e) {
  int lo = i < 0 ? 0 : i, hi = i < 0 ? d->nrows : i + 1;
  if (i >= d->nrows)
    return bcs_fail(e, BCS_EINPUT, "--row %d: the design has rows 0-%d", i, d->nrows - 1);
  /* rows mostly share a few parameter sets: each distinct set is resolved once */
  bcs_paramset *ps = malloc(SET_CACHE * sizeof *ps);
  bcs_patient_input *in = malloc(sizeof *in);
  char (*key)[8192] = calloc(SET_CACHE, sizeof *key), *k = malloc(8192);
  if (!ps || !in || !key || !k) {
    free(ps), free(in), free(key), free(k);
    return bcs_fail(e, BCS_ENOMEM, "design: out of memory");
  }
  int rc = BCS_OK, nkeys = 0, next = 0;
  for (int r = lo; r < hi && !rc; r++) {
    char where[160];
    bcs_design_row_name(d, r, where, sizeof where);
    json_object *o = json_tokener_parse(d->row_json[r]);
    if (!o) {
      rc = bcs_fail(e, BCS_ENOMEM, "%s: internal JSON error", where);
      break;
    }
    rc = bcs_patient_input_from_json(o, where, NULL, in, e);
    json_object_put(o);
    /* the import options' combination rules, and their files readable, before any row runs */
    double rot_axis[3] = {0, 0, 0}, rot_deg = 0;
    if (!rc) rc = bcs_import_inputs_check(in, rot_axis, &rot_deg, e);
    const char *fk[3] = {"mesh", "surface", "cavity_surface"};
    const char *fv[3] = {in->imp.mesh_file, in->imp.surface_file, in->imp.cavity_surface};
    for (int q = 0; q < 3 && !rc; q++) {
      if (!fv[q][0]) continue;
      struct stat sb;
      errno = 0;
      FILE *fp = stat(fv[q], &sb) == 0 && S_ISREG(sb.st_mode) ? fopen(fv[q], "rb") : NULL;
      if (!fp) rc = bcs_fail(e, BCS_EINPUT, "%s: \"%s\" %s cannot be read (%s)", where, fk[q],
                             fv[q], errno ? strerror(errno) : "not a regular file");
      else fclose(fp);
    }
    bcs_patient p;
    if (!rc) {
      set_key(in, k, 8192);
      int hit = -1;
      for (int q = 0; q < nkeys && hit < 0; q++)
        if (!strcmp(key[q], k)) hit = q;
      if (hit >= 0) {
        rc = bcs_inputs_resolve_with_set(in, &ps[hit], &p, e);
      } else {
        key[next][0] = '\0'; /* the slot is being replaced: no stale hit if this fails */
        rc = bcs_inputs_resolve_full(in, &p, &ps[next], e);
        if (!rc) {
          snprintf(key[next], sizeof key[next], "%s", k);
          if (nkeys < SET_CACHE) nkeys++;
          next = (next + 1) % SET_CACHE;
        }
      }
    }
    if (rc && !strstr(e->msg, where)) bcs_err_context(e, "%s", where);
  }
  free(ps), free(in), free(key), free(k);
  return rc;
}

void bcs_design_free(bcs_design *d) {
  for (int i = 0; d->row_json && i < d->nrows; i++) free(d->row_json[i]);
  for (int i = 0; d->row_geom && i < d->nrows; i++) free(d->row_geom[i]);
  free(d->row_geom);
  d->row_geom = NULL;
  for (size_t q = 0; d->row_val && q < (size_t)d->nrows * d->nvars; q++) free(d->row_val[q]);
  free(d->row_json);
  free(d->row_val);
  free(d->row_line);
  free(d->design_json);
  d->row_json = NULL;
  d->row_val = NULL;
  d->row_line = NULL;
  d->design_json = NULL;
}
