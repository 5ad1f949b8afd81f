/* report_model.c - what the report says about the model behind a run: the parameter set of
 * DIR/params.json (name, base set, overrides, warnings; calibrated or not), the comparison of
 * the predicted curves with the calibration targets and the porcine histology, the citations
 * of the data files, and the removal of absolute paths from every text the report writes. */
#define _XOPEN_SOURCE 700 /* realpath */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "report_internal.h"

/* ---------------------------------------------------------------- parameter sets */
/* The named sets of MODEL.md section 5 that carry the paper's calibrated values (Table 1):
 * harbin2023 and its follow-up variant harbin2025.  cbm2023-code (the 2023 code snapshot) and
 * anything else is not a calibrated set. */
static const char *const calibrated_sets[] = {"harbin2023", "harbin2025"};

int rp_set_is_calibrated(const char *base) {
  if (!base) return 0;
  for (size_t i = 0; i < sizeof calibrated_sets / sizeof calibrated_sets[0]; i++)
    if (strcmp(base, calibrated_sets[i]) == 0) return 1;
  return 0;
}

static const char *basename_of(const char *s) {
  const char *b = strrchr(s, '/');
  return b && b[1] ? b + 1 : s;
}

static const char *jstr(json_object *o, const char *k) {
  json_object *v;
  if (o && json_object_object_get_ex(o, k, &v) && json_object_is_type(v, json_type_string))
    return json_object_get_string(v);
  return NULL;
}

static int jnum(json_object *o, const char *k, double *out) {
  json_object *v;
  if (o && json_object_object_get_ex(o, k, &v) &&
      (json_object_is_type(v, json_type_double) || json_object_is_type(v, json_type_int))) {
    *out = json_object_get_double(v);
    return 1;
  }
  return 0;
}

static void model_status(rp_model *m) {
  if (!m->present) {
    m->basis = RP_MODEL_UNCALIBRATED;
    snprintf(m->status, sizeof m->status, "parameter set: unknown (%s)",
             m->unreadable[0] ? m->unreadable : "run folder predates parameter sets");
    return;
  }
  m->calibrated = rp_set_is_calibrated(m->base);
  if (!m->calibrated) {
    m->basis = RP_MODEL_UNCALIBRATED;
    snprintf(m->status, sizeof m->status, "model: %s (based on %s, not a calibrated parameter set)", m->name,
             m->base[0] ? m->base : "an unknown set");
  } else if (m->n_override > 0) {
    m->basis = RP_MODEL_CALIBRATED_MODIFIED;
    snprintf(m->status, sizeof m->status, "model: %s (calibrated set %s with %d overridden value%s)", m->name,
             m->base, m->n_override, m->n_override == 1 ? "" : "s");
  } else {
    m->basis = RP_MODEL_CALIBRATED;
    snprintf(m->status, sizeof m->status, "model: %s (calibrated parameter set%s%s)", m->name,
             strcmp(m->name, m->base) ? ", based on " : "", strcmp(m->name, m->base) ? m->base : "");
  }
}

int rp_model_read(const char *path, rp_model *m, rp_msgs *warn) {
  memset(m, 0, sizeof *m);
  if (!bcs_exists(path)) {
    model_status(m);
    return 0;
  }
  char *text = NULL;
  size_t len = 0;
  bcs_err e;
  json_object *o = NULL;
  if (bcs_read_text(path, &text, &len, &e) == BCS_OK) o = json_tokener_parse(text);
  free(text);
  if (!o || !json_object_is_type(o, json_type_object)) {
    if (o) json_object_put(o);
    snprintf(m->unreadable, sizeof m->unreadable, "params.json is unreadable or not a JSON object");
    rp_msg(warn, "params.json is unreadable or not a JSON object: the parameter set of this run is unknown");
    model_status(m);
    return 0;
  }
  m->present = 1;
  const char *s = jstr(o, "name");
  snprintf(m->name, sizeof m->name, "%s", s ? basename_of(s) : "unnamed");
  s = jstr(o, "base");
  if (!s && rp_set_is_calibrated(m->name)) s = m->name;
  if (!s && strcmp(m->name, "cbm2023-code") == 0) s = m->name;
  snprintf(m->base, sizeof m->base, "%s", s ? s : "");
  if (!s) rp_msg(warn, "params.json has no \"base\": the parameter set's origin is unknown");
  s = jstr(o, "hash");
  snprintf(m->hash, sizeof m->hash, "%s", s ? s : "");
  json_object *params = NULL, *ov = NULL, *wa = NULL;
  json_object_object_get_ex(o, "parameters", &params);
  m->n_parameters = params && json_object_is_type(params, json_type_object) ? json_object_object_length(params) : 0;
  if (json_object_object_get_ex(o, "overrides", &ov) && json_object_is_type(ov, json_type_array)) {
    size_t n = json_object_array_length(ov);
    for (size_t i = 0; i < n; i++) {
      json_object *x = json_object_array_get_idx(ov, i);
      const char *nm = jstr(x, "name");
      if (!nm) continue;
      if (m->n_override >= RP_MAXOVR) {
        m->n_override_dropped++;
        continue;
      }
      rp_override *r = &m->ovr[m->n_override++];
      snprintf(r->name, sizeof r->name, "%s", nm);
      r->value = NAN;
      jnum(x, "value", &r->value);
      const char *org = jstr(x, "origin");
      snprintf(r->origin, sizeof r->origin, "%s", org ? basename_of(org) : "?");
      json_object *pp = NULL;
      const char *unit = NULL;
      if (params && json_object_object_get_ex(params, nm, &pp)) unit = jstr(pp, "unit");
      snprintf(r->unit, sizeof r->unit, "%s", unit ? unit : "");
    }
  }
  if (json_object_object_get_ex(o, "warnings", &wa) && json_object_is_type(wa, json_type_array)) {
    size_t n = json_object_array_length(wa);
    for (size_t i = 0; i < n && m->n_warning < RP_MAXMODELWARN; i++) {
      json_object *x = json_object_array_get_idx(wa, i);
      if (json_object_is_type(x, json_type_string))
        snprintf(m->warning[m->n_warning++], sizeof m->warning[0], "%s", json_object_get_string(x));
    }
  }
  json_object_put(o);
  model_status(m);
  return 0;
}

void rp_override_text(const rp_override *r, char *out, size_t n) {
  char v[40];
  if (isfinite(r->value)) snprintf(v, sizeof v, "%g", r->value);
  else snprintf(v, sizeof v, "?");
  int unit = r->unit[0] && strcmp(r->unit, "1") != 0 && strcmp(r->unit, "-") != 0; /* "1": dimensionless */
  snprintf(out, n, "%s overridden to %s%s%s (%s)", r->name, v, unit ? " " : "", unit ? r->unit : "", r->origin);
}

const char *rp_model_basis_name(int basis) {
  switch (basis) {
    case RP_MODEL_CALIBRATED: return "calibrated";
    case RP_MODEL_CALIBRATED_MODIFIED: return "calibrated set with overrides";
    default: return "uncalibrated";
  }
}

/* ---------------------------------------------------------------- curves vs references */
double rp_curve_at(const rp_curves *cv, int col, double tq, int *exact) {
  if (exact) *exact = 0;
  if (!cv || cv->n == 0 || !cv->have[col]) return NAN;
  const double *t = cv->v[RC_T];
  for (int i = 0; i < cv->n; i++)
    if (fabs(t[i] - tq) <= RP_EXACT_H) {
      if (exact) *exact = 1;
      return cv->v[col][i];
    }
  if (tq < t[0] || tq > t[cv->n - 1]) return NAN;
  for (int i = 1; i < cv->n; i++)
    if (t[i - 1] <= tq && tq <= t[i]) {
      double a = (tq - t[i - 1]) / (t[i] - t[i - 1]);
      return (1 - a) * cv->v[col][i - 1] + a * cv->v[col][i];
    }
  return NAN;
}

int rp_within_sd(double pred, double mean, double sd) {
  if (!isfinite(pred) || !isfinite(mean) || !isfinite(sd) || sd < 0) return -1;
  return fabs(pred - mean) <= sd ? 1 : 0;
}

int rp_targets_compare(const rp_curves *cv, const double *tt, const double *tv, int n, rp_target_row *out) {
  int k = 0;
  for (int i = 0; i < n; i++) {
    if (!(tt[i] > 0)) continue; /* the t = 0 point V/V0 = 1 is the definition, not a target */
    rp_target_row *r = &out[k++];
    r->t_h = tt[i];
    r->target = tv[i];
    r->predicted = rp_curve_at(cv, RC_VF, tt[i], &r->exact);
    r->reached = isfinite(r->predicted);
    r->diff = r->predicted - r->target;
  }
  return k;
}

int rp_histology_compare(const rp_curves *cv, const double *ht, const double *rm, const double *rs,
                         const double *pm, const double *ps, int n, rp_hist_row *out) {
  for (int i = 0; i < n; i++) {
    rp_hist_row *r = &out[i];
    memset(r, 0, sizeof *r);
    r->t_h = ht[i];
    int e1 = 0, e2 = 0;
    r->rho = rp_curve_at(cv, RC_RHO, ht[i], &e1);
    r->phi = rp_curve_at(cv, RC_PHI, ht[i], &e2);
    r->reached = isfinite(r->rho) || isfinite(r->phi);
    r->exact = e1 || e2;
    r->rho_mean = rm[i], r->rho_sd = rs[i], r->phi_mean = pm[i], r->phi_sd = ps[i];
    r->rho_within = rp_within_sd(r->rho, rm[i], rs[i]);
    r->phi_within = rp_within_sd(r->phi, pm[i], ps[i]);
  }
  return n;
}

int rp_curve_peak(const rp_curves *cv, int col, double *peak, double *t_peak, int *at_last) {
  *peak = *t_peak = NAN;
  *at_last = 0;
  if (!cv || cv->n == 0 || !cv->have[col]) return 0;
  int k = -1;
  for (int i = 0; i < cv->n; i++)
    if (isfinite(cv->v[col][i]) && (k < 0 || cv->v[col][i] > cv->v[col][k])) k = i;
  if (k < 0) return 0;
  *peak = cv->v[col][k];
  *t_peak = cv->v[RC_T][k];
  *at_last = k == cv->n - 1;
  return 1;
}

/* ---------------------------------------------------------------- citations */
static char *trim(char *s) {
  while (*s == ' ' || *s == '\t') s++;
  size_t n = strlen(s);
  while (n > 0 && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r' || s[n - 1] == '\n')) s[--n] = '\0';
  return s;
}

/* The row of the README table "| file | what | source |" for file (0 if none). */
static int readme_row(const char *datadir, const char *file, char *what, size_t nw, char *src, size_t ns) {
  char path[4096];
  char *text = NULL;
  size_t len = 0;
  bcs_err e;
  if (bcs_read_text(bcs_path(path, sizeof path, datadir, "README.md"), &text, &len, &e) != BCS_OK) return 0;
  int found = 0;
  for (char *line = strtok(text, "\n"); line && !found; line = strtok(NULL, "\n")) {
    if (line[0] != '|') continue;
    char *cell[8];
    int nc = 0;
    for (char *p = line + 1; nc < 8;) {
      char *bar = strchr(p, '|');
      if (!bar) break;
      *bar = '\0';
      cell[nc++] = trim(p);
      p = bar + 1;
    }
    if (nc >= 2 && strcmp(cell[0], file) == 0) {
      snprintf(src, ns, "%s", cell[nc - 1]);
      snprintf(what, nw, "%s", nc >= 3 ? cell[1] : "");
      found = src[0] != '\0';
    }
  }
  free(text);
  return found;
}

/* The comment block at the top of a CSV file, joined into one line. */
static int csv_comments(const char *path, char *out, size_t n) {
  char *text = NULL;
  size_t len = 0;
  bcs_err e;
  out[0] = '\0';
  if (bcs_read_text(path, &text, &len, &e) != BCS_OK) return 0;
  size_t k = 0;
  for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
    char *t = trim(line);
    if (t[0] != '#') break;
    t = trim(t + 1);
    if (!*t) continue;
    int w = snprintf(out + k, n - k, "%s%s", k ? " " : "", t);
    if (w < 0 || (size_t)w >= n - k) break;
    k += (size_t)w;
  }
  free(text);
  return out[0] != '\0';
}

void rp_source_cite(rp_source *s, const char *datadir) {
  char path[4096];
  bcs_path(path, sizeof path, datadir, s->file);
  if (readme_row(datadir, s->file, s->what, sizeof s->what, s->citation, sizeof s->citation)) {
    snprintf(s->citation_from, sizeof s->citation_from, "README.md");
  } else if (csv_comments(path, s->citation, sizeof s->citation)) {
    snprintf(s->citation_from, sizeof s->citation_from, "header of %s", s->file);
  } else {
    snprintf(s->citation, sizeof s->citation, "no citation found (README.md row or file header)");
    snprintf(s->citation_from, sizeof s->citation_from, "-");
  }
}

/* ---------------------------------------------------------------- paths out of the texts */
static int path_char(char ch) {
  return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' ||
         ch == '_' || ch == '-' || ch == '~' || ch == '+' || ch == '@' || ch == '%' || ch == '/';
}

static void replace_span(char *s, size_t cap, size_t at, size_t len, const char *with) {
  size_t sl = strlen(s), wl = strlen(with);
  if (sl - len + wl + 1 > cap) wl = cap - 1 - (sl - len); /* cannot grow past cap: shorten */
  memmove(s + at + wl, s + at + len, sl - at - len + 1);
  memcpy(s + at, with, wl);
}

void rp_scrub_paths(char *s, size_t cap, const char *const *prefix, int np) {
  if (!s || !*s) return;
  /* 1. the known folders (the run folder, the data folder, as given and resolved), longest first:
   *    "PREFIX/name" -> "name", "PREFIX" alone -> its last component */
  int order[8], no = 0;
  for (int i = 0; i < np && no < 8; i++) {
    const char *p = prefix[i];
    if (!p || strlen(p) < 2 || strcmp(p, "..") == 0 || strcmp(p, "./") == 0) continue;
    order[no++] = i;
  }
  for (int a = 0; a < no; a++)
    for (int b = a + 1; b < no; b++)
      if (strlen(prefix[order[b]]) > strlen(prefix[order[a]])) {
        int t = order[a];
        order[a] = order[b], order[b] = t;
      }
  for (int k = 0; k < no; k++) {
    char p[4096];
    snprintf(p, sizeof p, "%s", prefix[order[k]]);
    size_t pl = strlen(p);
    while (pl > 1 && p[pl - 1] == '/') p[--pl] = '\0';
    char last[4096];
    snprintf(last, sizeof last, "%s", basename_of(p));
    for (char *h = strstr(s, p); h; h = strstr(h, p)) {
      size_t at = (size_t)(h - s);
      if (at > 0 && path_char(s[at - 1])) {
        h++;
        continue;
      }
      char nx = s[at + pl];
      if (nx == '/') replace_span(s, cap, at, pl + 1, "");
      else if (!path_char(nx)) {
        replace_span(s, cap, at, pl, last);
        h = s + at + strlen(last);
      } else h++;
    }
  }
  /* 2. any other absolute path of a file, "/a/b.ext" (two or more components, the last with a
   *    dot) starting at a word boundary -> its file name; a unit such as " /h" (one component)
   *    and an HDF5 dataset path such as "/intact/u" (no dot) are left alone */
  for (size_t i = 0; s[i]; i++) {
    if (s[i] != '/') continue;
    if (i > 0 && (path_char(s[i - 1]) || s[i - 1] == '^' || s[i - 1] == '*')) continue;
    size_t j = i, ncomp = 0;
    while (s[j] && path_char(s[j])) {
      if (s[j] != '/' && (j == i || s[j - 1] == '/')) ncomp++;
      j++;
    }
    char tok[4096];
    size_t tl = j - i < sizeof tok ? j - i : sizeof tok - 1;
    memcpy(tok, s + i, tl);
    tok[tl] = '\0';
    if (ncomp < 2 || tok[tl - 1] == '/' || !strchr(basename_of(tok), '.')) {
      i = j - 1;
      continue;
    }
    char rep[4096];
    snprintf(rep, sizeof rep, "%s", basename_of(tok));
    replace_span(s, cap, i, j - i, rep);
    i += strlen(rep) - 1;
  }
}

void rp_scrub_json(json_object *o, const char *const *prefix, int np) {
  if (!o) return;
  if (json_object_is_type(o, json_type_object)) {
    json_object_object_foreach(o, k, v) {
      (void)k;
      if (v && json_object_is_type(v, json_type_string)) {
        char b[4096];
        snprintf(b, sizeof b, "%s", json_object_get_string(v));
        rp_scrub_paths(b, sizeof b, prefix, np);
        if (strcmp(b, json_object_get_string(v)) != 0) json_object_set_string(v, b);
      } else rp_scrub_json(v, prefix, np);
    }
  } else if (json_object_is_type(o, json_type_array)) {
    size_t n = json_object_array_length(o);
    for (size_t i = 0; i < n; i++) {
      json_object *v = json_object_array_get_idx(o, i);
      if (v && json_object_is_type(v, json_type_string)) {
        char b[4096];
        snprintf(b, sizeof b, "%s", json_object_get_string(v));
        rp_scrub_paths(b, sizeof b, prefix, np);
        if (strcmp(b, json_object_get_string(v)) != 0) json_object_set_string(v, b);
      } else rp_scrub_json(v, prefix, np);
    }
  }
}

char *rp_realpath(const char *p) { return p ? realpath(p, NULL) : NULL; }
