/* bcs_patient.c - the reference patient, DIR/patient.json write/read (json-c) and the
 * geometry hash.
 *
 * patient.json is written by hand (fixed key order, doubles as %.17g so that reading it
 * back gives the identical bits) and read with json-c.  "input_hash" is the FNV-1a hash of
 * the canonical text of every field (the file body without the two trailer keys), so a
 * hand-edited file is detected on read; delete the "input_hash" key to accept edits.
 */
#include "bcs_patient.h"

#include <json-c/json.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_strbuf.h"

#ifndef BCS_VERSION
#define BCS_VERSION "unknown"
#endif

static const double PI = 3.14159265358979323846;

int bcs_fidelity_valid(const char *s) {
  static const char *lv[] = {"quick", "coarse", "standard", "fine"};
  if (!s) return 0;
  if (strcmp(s, "radial") == 0) return 1; /* the radial reduced model (solver/bcs_radial.h) */
  for (int i = 0; i < 4; i++) {
    size_t n = strlen(lv[i]);
    if (strncmp(s, lv[i], n) == 0 && (s[n] == '\0' || strcmp(s + n, "-p2") == 0)) return 1;
  }
  return 0;
}

char bcs_birads_band(double f) {
  if (f < 0.25) return 'A';
  if (f <= 0.50) return 'B';
  if (f <= 0.75) return 'C';
  return 'D';
}

void bcs_material_rule_eval(const bcs_material_rule *r, double f, double *E, double *nu,
                            double *k0, double *k1) {
  double Ev, nv, g, K;
  if (r->fixed) {
    g = r->k0;
    K = r->k1;
    Ev = 9.0 * K * g / (3.0 * K + g);
    nv = (3.0 * K - 2.0 * g) / (2.0 * (3.0 * K + g));
  } else {
    Ev = (1.0 - f) * r->E_fat + f * r->E_fibro;
    nv = r->nu;
    g = Ev / (2.0 * (1.0 + nv));       /* shear modulus */
    K = Ev / (3.0 * (1.0 - 2.0 * nv)); /* bulk modulus */
  }
  if (E) *E = Ev;
  if (nu) *nu = nv;
  if (k0) *k0 = g;
  if (k1) *k1 = K;
}

int bcs_material_rule_default(bcs_material_rule *r, bcs_err *e) {
  char path[4200];
  snprintf(path, sizeof path, "%s/params/harbin2023.json", bcs_data_dir());
  memset(r, 0, sizeof *r);
  void *vo = NULL;
  BCS_TRY(bcs_json_read_file(path, BCS_EIO, &vo, e));
  json_object *o = vo, *ps, *x, *v;
  static const char *names[3] = {"E_fat", "E_fibro", "nu"};
  double val[3];
  int ok = !json_object_object_get_ex(o, "extends", &x) &&
           json_object_object_get_ex(o, "parameters", &ps);
  for (int i = 0; ok && i < 3; i++) {
    ok = json_object_object_get_ex(ps, names[i], &x) &&
         json_object_object_get_ex(x, "value", &v) &&
         (json_object_is_type(v, json_type_double) || json_object_is_type(v, json_type_int));
    if (ok) val[i] = json_object_get_double(v);
  }
  json_object_put(o);
  if (!ok)
    return bcs_fail(e, BCS_EIO, "%s: the default set must give parameters.E_fat, E_fibro and nu "
                    "as {\"value\": number} itself (no \"extends\")", path);
  r->fixed = 0;
  r->E_fat = val[0];
  r->E_fibro = val[1];
  r->nu = val[2];
  return BCS_OK;
}

void bcs_patient_set_material(bcs_patient *p, double f, const bcs_material_rule *r) {
  p->fibro_frac = f;
  p->birads = bcs_birads_band(f);
  bcs_material_rule_eval(r, f, &p->E_MPa, &p->nu, &p->k0_MPa, &p->k1_MPa);
}

void bcs_rotation_matrix(const double axis[3], double deg, double Q[9]) {
  double n = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  for (int i = 0; i < 9; i++) Q[i] = (i % 4 == 0) ? 1.0 : 0.0;
  if (deg == 0.0 || !(n > 0.0)) return;
  double k[3] = {axis[0] / n, axis[1] / n, axis[2] / n}, a = deg * PI / 180.0;
  double c = cos(a), s = sin(a), t = 1.0 - c;
  /* Rodrigues: Q = c I + s [k]x + t k k^T */
  Q[0] = c + t * k[0] * k[0], Q[1] = t * k[0] * k[1] - s * k[2], Q[2] = t * k[0] * k[2] + s * k[1];
  Q[3] = t * k[1] * k[0] + s * k[2], Q[4] = c + t * k[1] * k[1], Q[5] = t * k[1] * k[2] - s * k[0];
  Q[6] = t * k[2] * k[0] - s * k[1], Q[7] = t * k[2] * k[1] + s * k[0], Q[8] = c + t * k[2] * k[2];
}

void bcs_patient_cavity_frame(const bcs_patient *p, double Q[9]) {
  bcs_rotation_matrix(p->cavity_rot_axis, p->cavity_rot_deg, Q);
}

void bcs_patient_reference(bcs_patient *p) {
  memset(p, 0, sizeof *p);
  const double R = 85.824, r = 30.21096;
  const double c[3] = {-17.5, 22.5, 35.5};
  p->side = BCS_SIDE_RIGHT;
  snprintf(p->location, sizeof p->location, "reference");
  double h = atan2(c[0], c[1]) * 6.0 / PI; /* th = 2 pi H / 12, x = d sin th, y = d cos th */
  if (h < 0) h += 12.0;
  p->clock_h = h;
  p->distance_mm = hypot(c[0], c[1]);
  p->height_mm = c[2];
  p->depth_mm = R - sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
  bcs_material_rule rule;
  bcs_err ignore;
  if (bcs_material_rule_default(&rule, &ignore)) rule.E_fat = rule.E_fibro = rule.nu = NAN;
  bcs_patient_set_material(p, 0.30, &rule);
  p->breast_radius_mm = R;
  p->breast_volume_mm3 = 2.0 / 3.0 * PI * R * R * R;
  p->cavity_shape = BCS_CAVITY_SPHERE;
  p->axes_ratio[0] = p->axes_ratio[1] = p->axes_ratio[2] = 1.0;
  p->cavity_volume_mm3 = 4.0 / 3.0 * PI * r * r * r;
  p->cbvp_pct = 100.0 * p->cavity_volume_mm3 / p->breast_volume_mm3;
  p->semi_axes_mm[0] = p->semi_axes_mm[1] = p->semi_axes_mm[2] = r;
  memcpy(p->centre_mm, c, sizeof c);
  snprintf(p->fidelity, sizeof p->fidelity, "standard");
  p->until_h = 2688.0;
  p->max_dt_h = 0.0;
  p->time_order = 1;
  p->intact = 0;
}

/* ---- canonical text ---- */

/* -0.0 -> +0.0 so that equal values print (and hash) equally. */
static double z(double v) { return v + 0.0; }

static void sb_vec3(bcs_sbuf *b, const char *key, const double v[3]) {
  bcs_sb_printf(b, "  \"%s\": [%.17g, %.17g, %.17g],\n", key, z(v[0]), z(v[1]), z(v[2]));
}

/* Every field in a fixed order; the strings are from fixed vocabularies (validated). */
static void patient_body(const bcs_patient *p, bcs_sbuf *b) {
  bcs_sb_printf(b, "  \"cbvp_pct\": %.17g,\n", z(p->cbvp_pct));
  bcs_sb_printf(b, "  \"side\": \"%s\",\n", p->side == BCS_SIDE_LEFT ? "left" : "right");
  bcs_sb_printf(b, "  \"location\": \"%s\",\n", p->location);
  bcs_sb_printf(b, "  \"clock_h\": %.17g,\n", z(p->clock_h));
  bcs_sb_printf(b, "  \"distance_mm\": %.17g,\n", z(p->distance_mm));
  bcs_sb_printf(b, "  \"height_mm\": %.17g,\n", z(p->height_mm));
  bcs_sb_printf(b, "  \"depth_mm\": %.17g,\n", z(p->depth_mm));
  bcs_sb_printf(b, "  \"birads\": \"%c\",\n", p->birads);
  bcs_sb_printf(b, "  \"fibro_frac\": %.17g,\n", z(p->fibro_frac));
  bcs_sb_printf(b, "  \"breast_volume_mm3\": %.17g,\n", z(p->breast_volume_mm3));
  bcs_sb_printf(b, "  \"cavity_shape\": \"%s\",\n",
            p->cavity_shape == BCS_CAVITY_ELLIPSOID ? "ellipsoid" : "sphere");
  sb_vec3(b, "axes_ratio", p->axes_ratio);
  bcs_sb_printf(b, "  \"fidelity\": \"%s\",\n", p->fidelity);
  bcs_sb_printf(b, "  \"breast_radius_mm\": %.17g,\n", z(p->breast_radius_mm));
  bcs_sb_printf(b, "  \"cavity_volume_mm3\": %.17g,\n", z(p->cavity_volume_mm3));
  sb_vec3(b, "semi_axes_mm", p->semi_axes_mm);
  sb_vec3(b, "centre_mm", p->centre_mm);
  bcs_sb_printf(b, "  \"E_MPa\": %.17g,\n", z(p->E_MPa));
  bcs_sb_printf(b, "  \"nu\": %.17g,\n", z(p->nu));
  bcs_sb_printf(b, "  \"k0_MPa\": %.17g,\n", z(p->k0_MPa));
  bcs_sb_printf(b, "  \"k1_MPa\": %.17g,\n", z(p->k1_MPa));
  bcs_sb_printf(b, "  \"until_h\": %.17g,\n", z(p->until_h));
  bcs_sb_printf(b, "  \"max_dt_h\": %.17g,\n", z(p->max_dt_h));
  if (p->time_order == 2) bcs_sb_printf(b, "  \"time_order\": 2,\n");
  bcs_sb_printf(b, "  \"intact\": %s,\n", p->intact ? "true" : "false");
  /* the parameter set (absent in run folders from before sets, whose hash stays valid) */
  if (p->params_name[0]) {
    bcs_sb_printf(b, "  \"params\": \"%s\",\n", p->params_name);
    bcs_sb_printf(b, "  \"params_hash\": \"%016llx\",\n", p->params_hash);
  }
  /* issue 13: written only when used, so axis-aligned parametric patients keep their text */
  if (p->cavity_rot_deg != 0.0)
    bcs_sb_printf(b, "  \"cavity_rotation\": {\"axis\": [%.17g, %.17g, %.17g], \"deg\": %.17g},\n",
                  z(p->cavity_rot_axis[0]), z(p->cavity_rot_axis[1]), z(p->cavity_rot_axis[2]),
                  z(p->cavity_rot_deg));
  if (p->mesh_file[0]) {
    bcs_sb_printf(b, "  \"mesh_file\": ");
    bcs_sb_json_str(b, p->mesh_file);
    bcs_sb_printf(b, ",\n  \"mesh_hash\": \"%016llx\",\n", p->mesh_hash);
  }
}

/* A set name as written to patient.json: non-empty printable, no quote or backslash. */
static int valid_params_name(const char *s, size_t cap) {
  if (memchr(s, '\0', cap) == NULL) return 0;
  for (; *s; s++)
    if ((unsigned char)*s < 0x20 || *s == '"' || *s == '\\' || (unsigned char)*s == 0x7f)
      return 0;
  return 1;
}

static int valid_location(const char *s) {
  static const char *v[] = {"UOQ", "UIQ", "LOQ", "LIQ", "central", "clock", "reference"};
  for (int i = 0; i < 7; i++)
    if (strcmp(s, v[i]) == 0) return 1;
  return 0;
}

/* Invariants of a resolved patient, checked before writing and after reading, so that a
 * patient.json that was written can always be read back.  code: BCS_EINPUT when writing
 * (the caller built an inconsistent patient), BCS_ESTATE when reading a run folder. */
static int validate_patient(const bcs_patient *p, const char *where, int code, bcs_err *e) {
  const double BIG = 1e300;
  struct {
    const char *key;
    double v, lo, hi;
    int lo_open, hi_open;
  } R[] = {
      {"cbvp_pct", p->cbvp_pct, 0, 100, 1, 1},           {"clock_h", p->clock_h, 0, 12, 0, 1},
      {"distance_mm", p->distance_mm, 0, BIG, 0, 0},
      /* height, depth and centre are descriptive here (the input stage checks the fit;
       * test geometries such as boxes may put a centre anywhere): finite only */
      {"height_mm", p->height_mm, -BIG, BIG, 0, 0},      {"depth_mm", p->depth_mm, -BIG, BIG, 0, 0},           {"fibro_frac", p->fibro_frac, 0, 1, 0, 0},
      {"breast_volume_mm3", p->breast_volume_mm3, 0, BIG, 1, 0},
      {"breast_radius_mm", p->breast_radius_mm, 0, BIG, 1, 0},
      {"cavity_volume_mm3", p->cavity_volume_mm3, 0, BIG, 1, 0},
      {"axes_ratio[0]", p->axes_ratio[0], 0, BIG, 1, 0}, {"axes_ratio[1]", p->axes_ratio[1], 0, BIG, 1, 0},
      {"axes_ratio[2]", p->axes_ratio[2], 0, BIG, 1, 0},
      {"semi_axes_mm[0]", p->semi_axes_mm[0], 0, BIG, 1, 0},
      {"semi_axes_mm[1]", p->semi_axes_mm[1], 0, BIG, 1, 0},
      {"semi_axes_mm[2]", p->semi_axes_mm[2], 0, BIG, 1, 0},
      {"centre_mm[0]", p->centre_mm[0], -BIG, BIG, 0, 0}, {"centre_mm[1]", p->centre_mm[1], -BIG, BIG, 0, 0},
      {"centre_mm[2]", p->centre_mm[2], -BIG, BIG, 0, 0},
      {"E_MPa", p->E_MPa, 0, BIG, 1, 0},                 {"nu", p->nu, -1, 0.5, 1, 1},
      {"k0_MPa", p->k0_MPa, 0, BIG, 1, 0},               {"k1_MPa", p->k1_MPa, 0, BIG, 1, 0},
      {"until_h", p->until_h, 0, 2 * 2688.0, 1, 0},      {"max_dt_h", p->max_dt_h, 0, BIG, 0, 0},
  };
  for (size_t i = 0; i < sizeof R / sizeof R[0]; i++) {
    double v = R[i].v;
    int bad = !isfinite(v) || (R[i].lo_open ? v <= R[i].lo : v < R[i].lo) ||
              (R[i].hi_open ? v >= R[i].hi : v > R[i].hi);
    if (bad)
      return bcs_fail(e, code, "%s: \"%s\" = %.17g is outside %s%g, %g%s", where, R[i].key, v,
                      R[i].lo_open ? "(" : "[", R[i].lo, R[i].hi, R[i].hi_open ? ")" : "]");
  }
  if (p->side != BCS_SIDE_LEFT && p->side != BCS_SIDE_RIGHT)
    return bcs_fail(e, code, "%s: \"side\" must be left or right", where);
  if (p->cavity_shape != BCS_CAVITY_SPHERE && p->cavity_shape != BCS_CAVITY_ELLIPSOID)
    return bcs_fail(e, code, "%s: \"cavity_shape\" must be sphere or ellipsoid", where);
  if (memchr(p->location, '\0', sizeof p->location) == NULL || !valid_location(p->location))
    return bcs_fail(e, code, "%s: \"location\" '%.16s' is not one of UOQ UIQ LOQ LIQ central "
                    "clock reference", where, p->location);
  if (memchr(p->fidelity, '\0', sizeof p->fidelity) == NULL || !bcs_fidelity_valid(p->fidelity))
    return bcs_fail(e, code, "%s: \"fidelity\" '%.24s' is not quick|coarse|standard|fine "
                    "(optionally -p2)", where, p->fidelity);
  if (p->birads != bcs_birads_band(p->fibro_frac))
    return bcs_fail(e, code, "%s: \"birads\" '%c' does not match fibro_frac %g (band %c; use "
                    "bcs_patient_set_material)", where, p->birads ? p->birads : '?', p->fibro_frac,
                    bcs_birads_band(p->fibro_frac));
  if (p->intact != 0 && p->intact != 1)
    return bcs_fail(e, code, "%s: \"intact\" must be 0 or 1", where);
  if (p->cavity_rot_deg != 0.0) {
    const double *a = p->cavity_rot_axis;
    double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (!(p->cavity_rot_deg >= -180.0 && p->cavity_rot_deg <= 180.0) || !(fabs(n - 1.0) < 1e-9))
      return bcs_fail(e, code, "%s: \"cavity_rotation\" needs deg in [-180, 180] and a unit "
                      "axis (deg %.17g, |axis| %.17g)", where, p->cavity_rot_deg, n);
  } else if (p->cavity_rot_axis[0] != 0.0 || p->cavity_rot_axis[1] != 0.0 ||
             p->cavity_rot_axis[2] != 0.0) {
    return bcs_fail(e, code, "%s: \"cavity_rotation\" with deg 0 must have axis (0, 0, 0)",
                    where);
  }
  if (memchr(p->mesh_file, '\0', sizeof p->mesh_file) == NULL)
    return bcs_fail(e, code, "%s: \"mesh_file\" is not terminated", where);
  if (!valid_params_name(p->params_name, sizeof p->params_name))
    return bcs_fail(e, code, "%s: \"params\" (parameter-set name) must be printable text "
                    "without quotes or backslashes", where);
  /* geometric consistency (relative 1e-9: the values are printed with 17 digits) */
  const double *s = p->semi_axes_mm;
  double vs = 4.0 / 3.0 * PI * s[0] * s[1] * s[2];
  if (fabs(vs - p->cavity_volume_mm3) > 1e-9 * p->cavity_volume_mm3)
    return bcs_fail(e, code, "%s: \"cavity_volume_mm3\" %.17g does not match the semi-axes "
                    "(%.17g)", where, p->cavity_volume_mm3, vs);
  double Rb = p->breast_radius_mm, vb = 2.0 / 3.0 * PI * Rb * Rb * Rb;
  if (fabs(vb - p->breast_volume_mm3) > 1e-9 * vb)
    return bcs_fail(e, code, "%s: \"breast_volume_mm3\" %.17g does not match "
                    "\"breast_radius_mm\" (%.17g)", where, p->breast_volume_mm3, vb);
  return BCS_OK;
}

unsigned long long bcs_patient_input_hash(const bcs_patient *p) {
  bcs_sbuf b = {0};
  patient_body(p, &b);
  /* On allocation failure hash what we have (still deterministic for the same inputs). */
  unsigned long long h = b.s ? bcs_hash64(b.s, b.n, BCS_HASH_SEED) : 0ULL;
  free(b.s);
  return h;
}

int bcs_patient_write_json(const bcs_patient *p, const char *path, bcs_err *e) {
  BCS_TRY(validate_patient(p, path, BCS_EINPUT, e));
  bcs_sbuf b = {0};
  patient_body(p, &b);
  if (b.oom) {
    free(b.s);
    return bcs_fail(e, BCS_ENOMEM, "out of memory formatting '%s'", path);
  }
  unsigned long long h = bcs_hash64(b.s, b.n, BCS_HASH_SEED);
  bcs_sbuf f = {0};
  bcs_sb_printf(&f, "{\n%s  \"bcsplan_version\": \"%s\",\n  \"input_hash\": \"%016llx\"\n}\n", b.s,
            BCS_VERSION, h);
  free(b.s);
  if (f.oom) {
    free(f.s);
    return bcs_fail(e, BCS_ENOMEM, "out of memory formatting '%s'", path);
  }
  int rc = bcs_write_text(path, f.s, e);
  free(f.s);
  return rc;
}

/* ---- reading ---- */

/* Line and column (1-based) of byte offset off in text. */
static void line_col(const char *text, size_t off, int *line, int *col) {
  *line = 1;
  *col = 1;
  for (size_t i = 0; i < off && text[i]; i++) {
    if (text[i] == '\n') {
      (*line)++;
      *col = 1;
    } else {
      (*col)++;
    }
  }
}

static const char *PATIENT_KEYS[] = {
    "cbvp_pct", "side", "location", "clock_h", "distance_mm", "height_mm", "depth_mm",
    "birads", "fibro_frac", "breast_volume_mm3", "cavity_shape", "axes_ratio", "fidelity",
    "breast_radius_mm", "cavity_volume_mm3", "semi_axes_mm", "centre_mm", "E_MPa", "nu",
    "k0_MPa", "k1_MPa", "until_h", "max_dt_h", "time_order", "intact", "params", "params_hash",
    "cavity_rotation", "mesh_file", "mesh_hash", "bcsplan_version", "input_hash"};
#define NKEYS (sizeof PATIENT_KEYS / sizeof PATIENT_KEYS[0])

static int get_num(json_object *o, const char *path, const char *key, double *out, bcs_err *e) {
  json_object *v;
  if (!json_object_object_get_ex(o, key, &v))
    return bcs_fail(e, BCS_ESTATE, "%s: key \"%s\" is missing (re-run `bcsplan mesh` or "
                    "`bcsplan plan` to regenerate the run folder)", path, key);
  if (!json_object_is_type(v, json_type_double) && !json_object_is_type(v, json_type_int))
    return bcs_fail(e, BCS_ESTATE, "%s: \"%s\" must be a number", path, key);
  *out = json_object_get_double(v);
  if (!isfinite(*out)) return bcs_fail(e, BCS_ESTATE, "%s: \"%s\" is not finite", path, key);
  return BCS_OK;
}

static int get_str(json_object *o, const char *path, const char *key, const char **out,
                   bcs_err *e) {
  json_object *v;
  if (!json_object_object_get_ex(o, key, &v))
    return bcs_fail(e, BCS_ESTATE, "%s: key \"%s\" is missing (re-run `bcsplan mesh` or "
                    "`bcsplan plan` to regenerate the run folder)", path, key);
  if (!json_object_is_type(v, json_type_string))
    return bcs_fail(e, BCS_ESTATE, "%s: \"%s\" must be a string", path, key);
  *out = json_object_get_string(v);
  return BCS_OK;
}

static int get_vec3(json_object *o, const char *path, const char *key, double out[3],
                    bcs_err *e) {
  json_object *v;
  if (!json_object_object_get_ex(o, key, &v))
    return bcs_fail(e, BCS_ESTATE, "%s: key \"%s\" is missing", path, key);
  if (!json_object_is_type(v, json_type_array) || json_object_array_length(v) != 3)
    return bcs_fail(e, BCS_ESTATE, "%s: \"%s\" must be an array of 3 numbers", path, key);
  for (int i = 0; i < 3; i++) {
    json_object *x = json_object_array_get_idx(v, (size_t)i);
    if (!json_object_is_type(x, json_type_double) && !json_object_is_type(x, json_type_int))
      return bcs_fail(e, BCS_ESTATE, "%s: \"%s\"[%d] must be a number", path, key, i);
    out[i] = json_object_get_double(x);
    if (!isfinite(out[i]))
      return bcs_fail(e, BCS_ESTATE, "%s: \"%s\"[%d] is not finite", path, key, i);
  }
  return BCS_OK;
}

static int parse_patient(json_object *o, const char *path, bcs_patient *p, bcs_err *e) {
  if (!json_object_is_type(o, json_type_object))
    return bcs_fail(e, BCS_ESTATE, "%s: the top level must be a JSON object", path);
  json_object_object_foreach(o, key, val) {
    (void)val;
    size_t i = 0;
    while (i < NKEYS && strcmp(key, PATIENT_KEYS[i]) != 0) i++;
    if (i == NKEYS)
      return bcs_fail(e, BCS_ESTATE, "%s: unknown key \"%s\" (patient.json holds only the "
                      "resolved bcs_patient fields)", path, key);
  }
  memset(p, 0, sizeof *p);
  const char *s;
  BCS_TRY(get_num(o, path, "cbvp_pct", &p->cbvp_pct, e));
  BCS_TRY(get_str(o, path, "side", &s, e));
  if (strcmp(s, "left") == 0) p->side = BCS_SIDE_LEFT;
  else if (strcmp(s, "right") == 0) p->side = BCS_SIDE_RIGHT;
  else return bcs_fail(e, BCS_ESTATE, "%s: \"side\" must be \"left\" or \"right\"", path);
  BCS_TRY(get_str(o, path, "location", &s, e));
  if (!valid_location(s) || strlen(s) >= sizeof p->location)
    return bcs_fail(e, BCS_ESTATE, "%s: \"location\" '%s' is not one of UOQ UIQ LOQ LIQ "
                    "central clock reference", path, s);
  snprintf(p->location, sizeof p->location, "%s", s);
  BCS_TRY(get_num(o, path, "clock_h", &p->clock_h, e));
  BCS_TRY(get_num(o, path, "distance_mm", &p->distance_mm, e));
  BCS_TRY(get_num(o, path, "height_mm", &p->height_mm, e));
  BCS_TRY(get_num(o, path, "depth_mm", &p->depth_mm, e));
  BCS_TRY(get_str(o, path, "birads", &s, e));
  if (strlen(s) != 1 || s[0] < 'A' || s[0] > 'D')
    return bcs_fail(e, BCS_ESTATE, "%s: \"birads\" must be one of \"A\" \"B\" \"C\" \"D\"", path);
  p->birads = s[0];
  BCS_TRY(get_num(o, path, "fibro_frac", &p->fibro_frac, e));
  BCS_TRY(get_num(o, path, "breast_volume_mm3", &p->breast_volume_mm3, e));
  BCS_TRY(get_str(o, path, "cavity_shape", &s, e));
  if (strcmp(s, "sphere") == 0) p->cavity_shape = BCS_CAVITY_SPHERE;
  else if (strcmp(s, "ellipsoid") == 0) p->cavity_shape = BCS_CAVITY_ELLIPSOID;
  else return bcs_fail(e, BCS_ESTATE, "%s: \"cavity_shape\" must be \"sphere\" or "
                       "\"ellipsoid\"", path);
  BCS_TRY(get_vec3(o, path, "axes_ratio", p->axes_ratio, e));
  BCS_TRY(get_str(o, path, "fidelity", &s, e));
  if (!bcs_fidelity_valid(s))
    return bcs_fail(e, BCS_ESTATE, "%s: \"fidelity\" '%s' is not quick|coarse|standard|fine "
                    "(optionally with -p2)", path, s);
  snprintf(p->fidelity, sizeof p->fidelity, "%s", s);
  BCS_TRY(get_num(o, path, "breast_radius_mm", &p->breast_radius_mm, e));
  BCS_TRY(get_num(o, path, "cavity_volume_mm3", &p->cavity_volume_mm3, e));
  BCS_TRY(get_vec3(o, path, "semi_axes_mm", p->semi_axes_mm, e));
  BCS_TRY(get_vec3(o, path, "centre_mm", p->centre_mm, e));
  BCS_TRY(get_num(o, path, "E_MPa", &p->E_MPa, e));
  BCS_TRY(get_num(o, path, "nu", &p->nu, e));
  BCS_TRY(get_num(o, path, "k0_MPa", &p->k0_MPa, e));
  BCS_TRY(get_num(o, path, "k1_MPa", &p->k1_MPa, e));
  BCS_TRY(get_num(o, path, "until_h", &p->until_h, e));
  BCS_TRY(get_num(o, path, "max_dt_h", &p->max_dt_h, e));
  json_object *v;
  p->time_order = 1; /* absent: backward Euler */
  if (json_object_object_get_ex(o, "time_order", &v)) {
    if (!json_object_is_type(v, json_type_int) ||
        (json_object_get_int(v) != 1 && json_object_get_int(v) != 2))
      return bcs_fail(e, BCS_ESTATE, "%s: \"time_order\" must be 1 or 2", path);
    p->time_order = json_object_get_int(v);
  }
  if (!json_object_object_get_ex(o, "intact", &v) || !json_object_is_type(v, json_type_boolean))
    return bcs_fail(e, BCS_ESTATE, "%s: \"intact\" must be true or false", path);
  p->intact = json_object_get_boolean(v) ? 1 : 0;
  /* parameter set: optional (run folders from before sets), both keys or neither */
  int hp = json_object_object_get_ex(o, "params", &v);
  json_object *hv;
  int hh = json_object_object_get_ex(o, "params_hash", &hv);
  if (hp != hh)
    return bcs_fail(e, BCS_ESTATE, "%s: \"params\" and \"params_hash\" go together", path);
  if (hp) {
    if (!json_object_is_type(v, json_type_string) || !json_object_is_type(hv, json_type_string))
      return bcs_fail(e, BCS_ESTATE, "%s: \"params\" and \"params_hash\" must be strings", path);
    const char *pn = json_object_get_string(v), *ph = json_object_get_string(hv);
    char *end = NULL;
    unsigned long long h = strtoull(ph, &end, 16);
    if (!*pn || strlen(pn) >= sizeof p->params_name || strlen(ph) != 16 || !end || *end)
      return bcs_fail(e, BCS_ESTATE, "%s: \"params\" must be a set name and \"params_hash\" 16 "
                      "hex digits", path);
    snprintf(p->params_name, sizeof p->params_name, "%s", pn);
    p->params_hash = h;
  }
  if (json_object_object_get_ex(o, "cavity_rotation", &v)) {
    json_object *dg;
    if (!json_object_is_type(v, json_type_object) || !json_object_object_get_ex(v, "deg", &dg) ||
        (!json_object_is_type(dg, json_type_double) && !json_object_is_type(dg, json_type_int)))
      return bcs_fail(e, BCS_ESTATE, "%s: \"cavity_rotation\" must be {\"axis\": [x, y, z], "
                      "\"deg\": number}", path);
    BCS_TRY(get_vec3(v, path, "axis", p->cavity_rot_axis, e));
    p->cavity_rot_deg = json_object_get_double(dg);
    if (!isfinite(p->cavity_rot_deg))
      return bcs_fail(e, BCS_ESTATE, "%s: \"cavity_rotation\".deg is not finite", path);
  }
  hp = json_object_object_get_ex(o, "mesh_file", &v);
  hh = json_object_object_get_ex(o, "mesh_hash", &hv);
  if (hp != hh)
    return bcs_fail(e, BCS_ESTATE, "%s: \"mesh_file\" and \"mesh_hash\" go together", path);
  if (hp) {
    const char *mf = json_object_get_string(v), *mh = json_object_get_string(hv);
    char *end = NULL;
    unsigned long long h = 0;
    if (json_object_is_type(v, json_type_string) && json_object_is_type(hv, json_type_string))
      h = strtoull(mh, &end, 16);
    if (!end || *end || strlen(mh) != 16 || !*mf || strlen(mf) >= sizeof p->mesh_file)
      return bcs_fail(e, BCS_ESTATE, "%s: \"mesh_file\" must be a path (< %zu bytes) and "
                      "\"mesh_hash\" 16 hex digits", path, sizeof p->mesh_file);
    snprintf(p->mesh_file, sizeof p->mesh_file, "%s", mf);
    p->mesh_hash = h;
  }
  BCS_TRY(validate_patient(p, path, BCS_ESTATE, e));
  if (json_object_object_get_ex(o, "input_hash", &v)) {
    if (!json_object_is_type(v, json_type_string))
      return bcs_fail(e, BCS_ESTATE, "%s: \"input_hash\" must be a string", path);
    char hex[32];
    snprintf(hex, sizeof hex, "%016llx", bcs_patient_input_hash(p));
    if (strcmp(hex, json_object_get_string(v)) != 0)
      return bcs_fail(e, BCS_ESTATE, "%s: input_hash %s does not match the contents (%s): the "
                      "file was edited or is corrupt; regenerate it with `bcsplan mesh`, or "
                      "delete the \"input_hash\" key to accept a deliberate edit",
                      path, json_object_get_string(v), hex);
  }
  return BCS_OK;
}

int bcs_json_read_file(const char *path, int code, void **obj, bcs_err *e) {
  char *text = NULL;
  size_t len = 0;
  *obj = NULL;
  BCS_TRY(bcs_read_text(path, &text, &len, e));
  json_tokener *tok = json_tokener_new();
  if (!tok) {
    free(text);
    return bcs_fail(e, BCS_ENOMEM, "out of memory parsing '%s'", path);
  }
  json_object *o = json_tokener_parse_ex(tok, text, (int)len);
  enum json_tokener_error jerr = json_tokener_get_error(tok);
  size_t off = json_tokener_get_parse_end(tok);
  const char *why = NULL;
  if (jerr == json_tokener_continue || (!o && jerr == json_tokener_success)) {
    why = "unexpected end of input";
    off = len;
  } else if (jerr != json_tokener_success) {
    why = json_tokener_error_desc(jerr);
  } else {
    for (size_t i = off; i < len; i++)
      if (text[i] != ' ' && text[i] != '\n' && text[i] != '\r' && text[i] != '\t') {
        why = "unexpected characters after the top-level value";
        off = i;
        break;
      }
  }
  int rc = BCS_OK;
  if (why) {
    int line, col;
    line_col(text, off, &line, &col);
    rc = bcs_fail(e, code, "%s:%d:%d: malformed JSON: %s", path, line, col, why);
    json_object_put(o);
    o = NULL;
  }
  json_tokener_free(tok);
  free(text);
  *obj = o;
  return rc;
}

int bcs_patient_read_json(bcs_patient *p, const char *path, bcs_err *e) {
  void *vo = NULL;
  if (bcs_json_read_file(path, BCS_ESTATE, &vo, e))
    return bcs_err_context(e, "reading the run folder's patient.json (regenerate it with "
                           "`bcsplan mesh`)");
  json_object *o = vo;
  int rc = parse_patient(o, path, p, e);
  json_object_put(o);
  return rc;
}

/* ---- geometry hash ---- */

unsigned long long bcs_patient_geometry_hash(const bcs_patient *p) {
  bcs_sbuf b = {0};
  bcs_sb_printf(&b, "bcs-geometry-v1 R=%.17g shape=%d s=%.17g,%.17g,%.17g c=%.17g,%.17g,%.17g "
            "fidelity=%s intact=%d", z(p->breast_radius_mm), p->cavity_shape,
            z(p->semi_axes_mm[0]), z(p->semi_axes_mm[1]), z(p->semi_axes_mm[2]),
            z(p->centre_mm[0]), z(p->centre_mm[1]), z(p->centre_mm[2]), p->fidelity,
            p->intact ? 1 : 0);
  /* issue 13: only when used, so unrotated parametric patients keep their cache keys */
  if (p->cavity_rot_deg != 0.0)
    bcs_sb_printf(&b, " rot=%.17g,%.17g,%.17g,%.17g", z(p->cavity_rot_axis[0]),
                  z(p->cavity_rot_axis[1]), z(p->cavity_rot_axis[2]), z(p->cavity_rot_deg));
  if (p->mesh_file[0]) bcs_sb_printf(&b, " mesh=%016llx", p->mesh_hash);
  /* On allocation failure hash what we have (still deterministic for the same inputs). */
  unsigned long long h = b.s ? bcs_hash64(b.s, b.n, BCS_HASH_SEED) : 0ULL;
  free(b.s);
  return h;
}
