/* inputs.c - patient inputs: command line and patient file (json-c) -> validated raw values
 * -> resolved bcs_patient (defaults, cavity centre and size, fit, material).
 * The rules are stated in bcs_pipeline.h.  Nothing here writes files.
 */
#define _POSIX_C_SOURCE 200809L /* getcwd */
#include <ctype.h>
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "bcs_pipeline.h"

static const double PI = 3.14159265358979323846;
static const double REF_D_MM = 28.504385627478449; /* hypot(17.5, 22.5), checked in tests */

/* ---- field table ---- */

typedef struct fdef {
  unsigned bit;
  const char *opt; /* command-line option */
  const char *key; /* patient-file key */
  int kind;        /* 0 number, 1 string, 2 clock (string or number), 3 axes, 4 bool,
                      5 rotation (string X:Y:Z:DEG or {"axis": [x, y, z], "deg": D}) */
} fdef;

static const fdef FIELDS[] = {
    {BCS_IN_CBVP, "--cbvp", "cbvp", 0},
    {BCS_IN_LOCATION, "--location", "location", 1},
    {BCS_IN_CLOCK, "--clock", "clock", 2},
    {BCS_IN_SIDE, "--side", "side", 1},
    {BCS_IN_DISTANCE, "--distance", "distance", 0},
    {BCS_IN_DEPTH, "--depth", "depth", 0},
    {BCS_IN_DENSITY, "--density", "density", 1},
    {BCS_IN_FIBRO, "--fibroglandular", "fibroglandular", 0},
    {BCS_IN_BREAST_VOLUME, "--breast-volume", "breast_volume", 0},
    {BCS_IN_CAVITY, "--cavity", "cavity", 1},
    {BCS_IN_AXES, "--axes", "axes", 3},
    {BCS_IN_FIDELITY, "--fidelity", "fidelity", 1},
    {BCS_IN_UNTIL, "--until", "until", 0},
    {BCS_IN_MAX_DT, "--max-dt", "max_dt", 0},
    {BCS_IN_TIME_ORDER, "--time-order", "time_order", 0},
    {BCS_IN_INTACT, "--intact", "intact", 4},
    {BCS_IN_ROTATION, "--cavity-rotation", "cavity_rotation", 5},
};
#define NFIELDS ((int)(sizeof FIELDS / sizeof FIELDS[0]))

static const fdef *field_by_bit(unsigned bit) {
  for (int i = 0; i < NFIELDS; i++)
    if (FIELDS[i].bit == bit) return &FIELDS[i];
  return NULL;
}

/* Name of a field as the user wrote it: "--cbvp" or "\"cbvp\" (file.json)". */
typedef struct fname {
  char s[4200];
} fname;
static fname name_of(unsigned bit, const char *file) {
  fname n;
  const fdef *f = field_by_bit(bit);
  if (file)
    snprintf(n.s, sizeof n.s, "\"%s\" (%s)", f ? f->key : "?", file);
  else
    snprintf(n.s, sizeof n.s, "%s", f ? f->opt : "?");
  return n;
}

void bcs_patient_input_init(bcs_patient_input *in) {
  memset(in, 0, sizeof *in);
  in->side = BCS_SIDE_RIGHT;
  in->cavity_shape = BCS_CAVITY_SPHERE;
  in->axes[0] = in->axes[1] = in->axes[2] = 1.0;
}

/* A JSON array of exactly 3 numbers into a[]: 1, else 0. */
static int json_num3(json_object *arr, double a[3]) {
  if (!json_object_is_type(arr, json_type_array) || json_object_array_length(arr) != 3) return 0;
  for (size_t i = 0; i < 3; i++) {
    json_object *x = json_object_array_get_idx(arr, i);
    if (!json_object_is_type(x, json_type_double) && !json_object_is_type(x, json_type_int)) return 0;
    a[i] = json_object_get_double(x);
  }
  return 1;
}

/* ---- scalar parsing ---- */

static int parse_number(const char *s, double *x) {
  if (!s || !*s) return 0;
  char *end = NULL;
  double v = strtod(s, &end);
  while (end && isspace((unsigned char)*end)) end++;
  if (!end || *end != '\0' || end == s || !isfinite(v)) return 0;
  *x = v;
  return 1;
}

/* n numbers separated by ':' (nothing else) into a[]. */
static int parse_colon_list(const char *v, int n, double *a) {
  const char *c = v;
  for (int i = 0; i < n; i++) {
    char tmp[64];
    size_t k = strcspn(c, ":");
    if (k == 0 || k >= sizeof tmp) return 0;
    memcpy(tmp, c, k);
    tmp[k] = '\0';
    if (!parse_number(tmp, &a[i])) return 0;
    c += k;
    if (i < n - 1) {
      if (*c != ':') return 0;
      c++;
    } else if (*c != '\0') {
      return 0;
    }
  }
  return 1;
}

int bcs_parse_clock(const char *s, double *hours) {
  if (!s || !*s) return BCS_EINPUT;
  const char *colon = strchr(s, ':');
  if (colon) {
    int hh = 0, mm = 0, nh = 0, nm = 0;
    const char *c = s;
    while (isdigit((unsigned char)*c) && nh < 2) hh = hh * 10 + (*c++ - '0'), nh++;
    if (nh == 0 || c != colon) return BCS_EINPUT;
    c++;
    while (isdigit((unsigned char)*c) && nm < 2) mm = mm * 10 + (*c++ - '0'), nm++;
    if (nm != 2 || *c != '\0' || hh > 12 || mm > 59) return BCS_EINPUT;
    double h = hh + mm / 60.0;
    if (h >= 12.0) h -= 12.0;
    if (h >= 12.0) return BCS_EINPUT; /* 12:xx with xx > 0 is 0:xx */
    *hours = h;
    return BCS_OK;
  }
  double h;
  if (!parse_number(s, &h) || h < 0 || h > 12) return BCS_EINPUT;
  if (h >= 12.0) h -= 12.0;
  *hours = h;
  return BCS_OK;
}

double bcs_quadrant_clock(const char *q, int side) {
  static const struct {
    const char *name;
    double right;
  } Q[] = {{"UOQ", 10.5}, {"UIQ", 1.5}, {"LOQ", 7.5}, {"LIQ", 4.5}};
  for (int i = 0; i < 4; i++)
    if (strcmp(q, Q[i].name) == 0)
      return side == BCS_SIDE_LEFT ? 12.0 - Q[i].right : Q[i].right; /* mirror x */
  return -1.0;
}

void bcs_clock_direction(double hours, double dir[2]) {
  double th = 2.0 * PI * hours / 12.0;
  dir[0] = sin(th);
  dir[1] = cos(th);
}

/* ---- fit geometry ---- */

double bcs_ellipsoid_max_distance(const double c[3], const double s[3]) {
  if (s[0] == s[1] && s[1] == s[2]) return sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) + s[0];
  /* Maximise |c + D u|^2 over |u| = 1, D = diag(s): the trust-region problem with
   * A = D^2, b = D c.  The maximiser is u = (lambda I - A)^-1 b with lambda >= max s_i^2
   * and |u| = 1 (secular equation, monotone in lambda, solved by bisection).  In the
   * "hard case" (b has no component along the largest axis) |u| < 1 at lambda = max s_i^2
   * and the remainder goes along that axis. */
  double a2[3], b[3], amax2 = 0, nb = 0;
  int imax = 0;
  for (int i = 0; i < 3; i++) {
    a2[i] = s[i] * s[i];
    b[i] = s[i] * c[i];
    nb += b[i] * b[i];
    if (a2[i] > amax2) amax2 = a2[i], imax = i;
  }
  nb = sqrt(nb);
  double lo = amax2, hi = amax2 + nb;
  for (int it = 0; it < 200 && hi > lo; it++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    double g = 0;
    for (int i = 0; i < 3; i++) {
      double d = mid - a2[i];
      g += d > 0 ? b[i] * b[i] / (d * d) : (b[i] != 0 ? INFINITY : 0);
    }
    if (g > 1) lo = mid;
    else hi = mid;
  }
  double u[3], uu = 0;
  for (int i = 0; i < 3; i++) {
    double d = hi - a2[i];
    u[i] = d > 0 ? b[i] / d : 0;
    uu += u[i] * u[i];
  }
  if (uu < 1) { /* hard case (or bisection round-off): complete along the largest axis */
    double rest = 1 - uu + u[imax] * u[imax];
    u[imax] = (c[imax] < 0 ? -1 : 1) * sqrt(rest);
  } else {
    double k = 1 / sqrt(uu);
    for (int i = 0; i < 3; i++) u[i] *= k;
  }
  double r2 = 0;
  for (int i = 0; i < 3; i++) {
    double y = c[i] + s[i] * u[i];
    r2 += y * y;
  }
  return sqrt(r2);
}

double bcs_cavity_clearance(double R, const double c[3], const double s[3]) {
  double skin = R - bcs_ellipsoid_max_distance(c, s);
  double chest = c[2] - s[2];
  return skin < chest ? skin : chest;
}

double bcs_cavity_clearance_rotated(double R, const double c[3], const double s[3],
                                    const double Q[9]) {
  /* |c + Q D u| = |Q^T c + D u|; min over u of e_z.(c + Q D u) = c_z - |D Q^T e_z| */
  double cl[3], h2 = 0;
  for (int i = 0; i < 3; i++) {
    cl[i] = Q[i] * c[0] + Q[3 + i] * c[1] + Q[6 + i] * c[2];
    h2 += s[i] * s[i] * Q[6 + i] * Q[6 + i];
  }
  double skin = R - bcs_ellipsoid_max_distance(cl, s);
  double chest = c[2] - sqrt(h2);
  return skin < chest ? skin : chest;
}

/* Geometry context of one resolution: breast, cavity shape and where the centre may go. */
typedef struct geo {
  double R, Vb;
  double ratio[3];  /* semi-axes per unit scale (sphere: 1,1,1) */
  int fixed;        /* 1: centre fixed at P0; 0: segment P0 -> P1 */
  double P0[3], P1[3];
  double Q[9];      /* cavity frame (identity: axis-aligned) */
} geo;

static void semi_for_cbvp(const geo *g, double cbvp, double s[3]) {
  double V = cbvp / 100.0 * g->Vb;
  double k = cbrt(3.0 * V / (4.0 * PI * g->ratio[0] * g->ratio[1] * g->ratio[2]));
  for (int i = 0; i < 3; i++) s[i] = k * g->ratio[i];
}

static void seg_point(const geo *g, double t, double P[3]) {
  for (int i = 0; i < 3; i++) P[i] = g->P0[i] + t * (g->P1[i] - g->P0[i]);
}

static double slack(const geo *g, double t, const double s[3]) {
  double P[3];
  seg_point(g, t, P);
  return bcs_cavity_clearance_rotated(g->R, P, s, g->Q) - BCS_TISSUE_MARGIN_MM;
}

/* Smallest t in [0, 1] (0 if fixed) at which a cavity of semi-axes s fits; -1 if none.
 * The slack is concave in t (R minus a convex support-type function, min with a linear
 * one), so golden-section finds its maximum and bisection the first feasible t. */
static double first_fit(const geo *g, const double s[3]) {
  if (slack(g, 0, s) >= 0) return 0;
  if (g->fixed) return -1;
  const double gr = 0.61803398874989485;
  double a = 0, b = 1, x1 = b - gr * (b - a), x2 = a + gr * (b - a);
  double f1 = slack(g, x1, s), f2 = slack(g, x2, s);
  for (int it = 0; it < 120; it++) {
    if (f1 < f2) {
      a = x1, x1 = x2, f1 = f2, x2 = a + gr * (b - a), f2 = slack(g, x2, s);
    } else {
      b = x2, x2 = x1, f2 = f1, x1 = b - gr * (b - a), f1 = slack(g, x1, s);
    }
  }
  double tm = f1 > f2 ? x1 : x2;
  if (slack(g, 1, s) > slack(g, tm, s)) tm = 1;
  if (slack(g, tm, s) < 0) return -1;
  double lo = 0, hi = tm; /* slack(lo) < 0 <= slack(hi), nondecreasing on [0, tm] */
  for (int it = 0; it < 200; it++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    if (slack(g, mid, s) >= 0) hi = mid;
    else lo = mid;
  }
  return hi;
}

/* Largest CBVP (%) that fits somewhere allowed by g (0 if none); fitting is monotone in
 * the CBVP because a smaller cavity with the same centre lies inside the larger one. */
static double largest_cbvp(const geo *g) {
  double s[3];
  semi_for_cbvp(g, 1e-9, s);
  if (first_fit(g, s) < 0) return 0;
  double lo = 1e-9, hi = 100;
  for (int it = 0; it < 200; it++) {
    double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    semi_for_cbvp(g, mid, s);
    if (first_fit(g, s) >= 0) lo = mid;
    else hi = mid;
  }
  return lo;
}

/* ---- resolution ---- */

static int apply(bcs_patient_input *in, unsigned bit, const char *v, const char *fn, bcs_err *e);
static int check_pairs(const bcs_patient_input *in, const char *file, bcs_err *e);
static int import_key(bcs_patient_input *in, const char *key, json_object *val, const char *where,
                      const char *path, bcs_err *e);
static const char *import_key_opt(const char *key);
static void merge_import(bcs_import_input *f, const bcs_import_input *c);

/* Re-check every set value with the same rules as the parsers (for callers that fill a
 * bcs_patient_input directly, e.g. cohorts): each value is formatted and re-applied. */
static int validate_input(const bcs_patient_input *in, bcs_err *e) {
  bcs_patient_input scratch;
  bcs_patient_input_init(&scratch);
  for (int i = 0; i < NFIELDS; i++) {
    unsigned bit = FIELDS[i].bit;
    if (!(in->set & bit)) continue;
    char t[128];
    switch (bit) {
      case BCS_IN_CBVP: snprintf(t, sizeof t, "%.17g", in->cbvp_pct); break;
      case BCS_IN_LOCATION: snprintf(t, sizeof t, "%.15s", in->location); break;
      case BCS_IN_CLOCK: snprintf(t, sizeof t, "%.17g", in->clock_h); break;
      case BCS_IN_SIDE:
        snprintf(t, sizeof t, "%s", in->side == BCS_SIDE_LEFT ? "left"
                                    : in->side == BCS_SIDE_RIGHT ? "right" : "?");
        break;
      case BCS_IN_DISTANCE: snprintf(t, sizeof t, "%.17g", in->distance_mm); break;
      case BCS_IN_DEPTH: snprintf(t, sizeof t, "%.17g", in->depth_mm); break;
      case BCS_IN_DENSITY: snprintf(t, sizeof t, "%c", in->density ? in->density : '?'); break;
      case BCS_IN_FIBRO: snprintf(t, sizeof t, "%.17g", in->fibro_pct); break;
      case BCS_IN_BREAST_VOLUME: snprintf(t, sizeof t, "%.17g", in->breast_volume_cm3); break;
      case BCS_IN_CAVITY:
        snprintf(t, sizeof t, "%s", in->cavity_shape == BCS_CAVITY_SPHERE ? "sphere"
                                    : in->cavity_shape == BCS_CAVITY_ELLIPSOID ? "ellipsoid" : "?");
        break;
      case BCS_IN_AXES:
        snprintf(t, sizeof t, "%.17g:%.17g:%.17g", in->axes[0], in->axes[1], in->axes[2]);
        break;
      case BCS_IN_FIDELITY: snprintf(t, sizeof t, "%.23s", in->fidelity); break;
      case BCS_IN_UNTIL: snprintf(t, sizeof t, "%.17g", in->until_h); break;
      case BCS_IN_MAX_DT: snprintf(t, sizeof t, "%.17g", in->max_dt_h); break;
      case BCS_IN_TIME_ORDER: snprintf(t, sizeof t, "%d", in->time_order); break;
      case BCS_IN_ROTATION:
        snprintf(t, sizeof t, "%.17g:%.17g:%.17g:%.17g", in->rot_axis[0], in->rot_axis[1],
                 in->rot_axis[2], in->rot_deg);
        break;
      default: snprintf(t, sizeof t, "%s", in->intact ? "true" : "false"); break;
    }
    BCS_TRY(apply(&scratch, bit, t, name_of(bit, (in->from_file & bit) ? "patient file" : NULL).s,
                  e));
  }
  return check_pairs(in, NULL, e);
}

/* Name of a raw input field for messages, according to where it came from. */
#define FN(bit) name_of(bit, (in->from_file & (bit)) ? "patient file" : NULL).s

/* Human name of the location of p (after the direction is set). */
static void location_name(const bcs_patient *p, char *buf, size_t n) {
  int hh = (int)floor(p->clock_h), mm = (int)floor((p->clock_h - hh) * 60.0 + 0.5);
  if (mm == 60) hh++, mm = 0;
  if (hh == 0) hh = 12;
  if (!strcmp(p->location, "reference"))
    snprintf(buf, n, "the reference location (UOQ, %d:%02d)", hh, mm);
  else if (!strcmp(p->location, "clock"))
    snprintf(buf, n, "%d:%02d o'clock", hh, mm);
  else
    snprintf(buf, n, "%s", p->location);
}

static const char *side_name(int side) { return side == BCS_SIDE_LEFT ? "left" : "right"; }

static double midpoint_of_band(char d) {
  switch (d) {
    case 'A': return 0.125;
    case 'B': return 0.375;
    case 'C': return 0.63;
    default: return 0.875;
  }
}

/* Set up the geometry context (breast, shape ratios, allowed centres) and the pieces of p
 * that do not depend on the cavity size.  Fails for contradictory or impossible inputs. */
static int setup_geometry(const bcs_patient_input *in, bcs_patient *p, geo *g, char *where,
                          size_t nwhere, bcs_err *e) {
  bcs_patient_reference(p);
  memset(g, 0, sizeof *g);
  if (in->set & BCS_IN_SIDE) p->side = in->side;
  if (in->set & BCS_IN_BREAST_VOLUME) {
    p->breast_volume_mm3 = in->breast_volume_cm3 * 1000.0;
    p->breast_radius_mm = cbrt(3.0 * p->breast_volume_mm3 / (2.0 * PI));
  }
  g->R = p->breast_radius_mm;
  g->Vb = p->breast_volume_mm3;
  /* shape */
  int ell = (in->set & BCS_IN_CAVITY) && in->cavity_shape == BCS_CAVITY_ELLIPSOID;
  if (ell && !(in->set & BCS_IN_AXES))
    return bcs_fail(e, BCS_EINPUT, "%s ellipsoid needs the semi-axis ratios: give --axes A:B:C "
                    "(e.g. 15:15:6; axes along x, y, z)", FN(BCS_IN_CAVITY));
  if (!ell && (in->set & BCS_IN_AXES))
    return bcs_fail(e, BCS_EINPUT, "%s applies only to an ellipsoidal cavity: add --cavity "
                    "ellipsoid (a sphere has no axis ratios)", FN(BCS_IN_AXES));
  if (!ell && (in->set & BCS_IN_ROTATION))
    return bcs_fail(e, BCS_EINPUT, "%s applies only to an ellipsoidal cavity: add --cavity "
                    "ellipsoid --axes A:B:C (a sphere looks the same in every rotation)",
                    FN(BCS_IN_ROTATION));
  p->cavity_shape = ell ? BCS_CAVITY_ELLIPSOID : BCS_CAVITY_SPHERE;
  for (int i = 0; i < 3; i++) {
    p->axes_ratio[i] = ell ? in->axes[i] : 1.0;
    g->ratio[i] = p->axes_ratio[i];
  }
  if ((in->set & BCS_IN_ROTATION) && in->rot_deg != 0.0) { /* deg 0: axis-aligned, as unset */
    const double *a = in->rot_axis;
    double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int i = 0; i < 3; i++) p->cavity_rot_axis[i] = a[i] / n;
    p->cavity_rot_deg = in->rot_deg;
  }
  bcs_patient_cavity_frame(p, g->Q);
  /* direction */
  double clock = p->clock_h;  /* reference, right side */
  int central = 0;
  if (in->set & BCS_IN_LOCATION) {
    snprintf(p->location, sizeof p->location, "%s", in->location);
    if (strcmp(in->location, "central") == 0) {
      central = 1;
      clock = 0;
    } else {
      clock = bcs_quadrant_clock(in->location, p->side);
    }
  } else if (in->set & BCS_IN_CLOCK) {
    snprintf(p->location, sizeof p->location, "clock");
    clock = in->clock_h;
  } else if (p->side == BCS_SIDE_LEFT) {
    clock = 12.0 - clock;
  }
  p->clock_h = clock;
  double dir[2] = {0, 0};
  if (!central) bcs_clock_direction(clock, dir);
  char loc[96];
  location_name(p, loc, sizeof loc);
  double P0[3];
  if (strcmp(p->location, "reference") == 0) {
    P0[0] = (p->side == BCS_SIDE_LEFT ? -1 : 1) * BCS_REF_CENTRE_X_MM;
    P0[1] = BCS_REF_CENTRE_Y_MM;
  } else {
    P0[0] = REF_D_MM * dir[0];
    P0[1] = REF_D_MM * dir[1];
  }
  P0[2] = BCS_REF_CENTRE_Z_MM;
  if (central) P0[0] = P0[1] = 0;
  int hasd = (in->set & BCS_IN_DISTANCE) != 0, hasp = (in->set & BCS_IN_DEPTH) != 0;
  if (central && hasd && in->distance_mm > 0)
    return bcs_fail(e, BCS_EINPUT, "%s %g contradicts %s central (a central cavity lies on the "
                    "nipple axis, distance 0): drop one of them", FN(BCS_IN_DISTANCE),
                    in->distance_mm, FN(BCS_IN_LOCATION));
  double R = g->R;
  if (hasp && in->depth_mm >= R)
    return bcs_fail(e, BCS_EINPUT, "%s %g mm: accepted 0 <= depth < %.4g mm (the breast radius "
                    "for %.4g cm^3): the centre must lie inside the breast", FN(BCS_IN_DEPTH),
                    in->depth_mm, R, g->Vb / 1000.0);
  if (hasd && hasp) {
    double rho = R - in->depth_mm;
    if (in->distance_mm > rho)
      return bcs_fail(e, BCS_EINPUT, "%s %g mm with %s %g mm: no point of the breast is %g mm "
                      "from the nipple axis and %g mm below the skin (needs distance <= radius "
                      "- depth = %.4g mm)", FN(BCS_IN_DISTANCE), in->distance_mm,
                      FN(BCS_IN_DEPTH), in->depth_mm, in->distance_mm, in->depth_mm, rho);
    g->P0[0] = in->distance_mm * dir[0];
    g->P0[1] = in->distance_mm * dir[1];
    g->P0[2] = sqrt(rho * rho - in->distance_mm * in->distance_mm);
    g->fixed = 1;
    snprintf(where, nwhere, "%s %g mm from the nipple axis and %g mm deep", loc,
             in->distance_mm, in->depth_mm);
  } else if (hasd) {
    g->P0[0] = in->distance_mm * dir[0];
    g->P0[1] = in->distance_mm * dir[1];
    g->P0[2] = BCS_REF_CENTRE_Z_MM;
    g->fixed = 1;
    snprintf(where, nwhere, "%s %g mm from the nipple axis (height %g mm)", loc,
             in->distance_mm, BCS_REF_CENTRE_Z_MM);
  } else if (hasp) {
    double n = sqrt(P0[0] * P0[0] + P0[1] * P0[1] + P0[2] * P0[2]);
    for (int i = 0; i < 3; i++) g->P0[i] = (R - in->depth_mm) * P0[i] / n;
    g->fixed = 1;
    snprintf(where, nwhere, "%s %g mm deep", loc, in->depth_mm);
  } else {
    memcpy(g->P0, P0, sizeof P0);
    g->P1[0] = g->P1[1] = 0;
    g->P1[2] = R / 2;
    g->fixed = 0;
    snprintf(where, nwhere, "%s", loc);
  }
  return BCS_OK;
}

int bcs_inputs_largest_cbvp(const bcs_patient_input *in, double *cbvp_pct, bcs_err *e) {
  bcs_patient p;
  geo g;
  char where[256];
  BCS_TRY(validate_input(in, e));
  BCS_TRY(setup_geometry(in, &p, &g, where, sizeof where, e));
  *cbvp_pct = largest_cbvp(&g);
  return BCS_OK;
}

/* The parameter set of in (name or file, then the overrides in order). */
static int resolve_params(const bcs_patient_input *in, bcs_paramset *ps, bcs_err *e) {
  int nov = in->noverrides < 0 ? 0 : in->noverrides > BCS_PS_MAX ? BCS_PS_MAX : in->noverrides;
  int rc = bcs_paramset_resolve(in->params[0] ? in->params : NULL, in->overrides, nov, ps, e);
  if (rc) {
    if (in->params[0])
      return bcs_err_context(e, "%s '%s'", in->params_from_file ? "\"params\" (patient file)"
                             : "--params", in->params);
    return bcs_err_context(e, "parameter set %s", BCS_PARAMS_DEFAULT);
  }
  return BCS_OK;
}

int bcs_inputs_resolve(const bcs_patient_input *in, bcs_patient *out, bcs_err *e) {
  return bcs_inputs_resolve_full(in, out, NULL, e);
}

static int resolve(const bcs_patient_input *in, const bcs_paramset *given, bcs_patient *out,
                   bcs_paramset *psout, bcs_err *e);

int bcs_inputs_resolve_full(const bcs_patient_input *in, bcs_patient *out, bcs_paramset *psout,
                            bcs_err *e) {
  return resolve(in, NULL, out, psout, e);
}

int bcs_inputs_resolve_with_set(const bcs_patient_input *in, const bcs_paramset *ps,
                                bcs_patient *out, bcs_err *e) {
  return resolve(in, ps, out, NULL, e);
}

/* given: the set of in, already resolved (NULL: resolve it here, into psout if not NULL). */
static int resolve(const bcs_patient_input *in, const bcs_paramset *given, bcs_patient *out,
                   bcs_paramset *psout, bcs_err *e) {
  bcs_patient p;
  geo g;
  char where[256];
  BCS_TRY(validate_input(in, e));
  BCS_TRY(setup_geometry(in, &p, &g, where, sizeof where, e));
  /* material, under the parameter set's stiffness rule */
  double f = BCS_REF_FIBRO_FRAC;
  if (in->set & BCS_IN_FIBRO) f = in->fibro_pct / 100.0;
  else if (in->set & BCS_IN_DENSITY) f = midpoint_of_band(in->density);
  bcs_paramset *ps = given ? NULL : psout ? psout : malloc(sizeof *ps);
  if (!given && !ps) return bcs_fail(e, BCS_ENOMEM, "out of memory resolving the parameter set");
  int prc = given ? BCS_OK : resolve_params(in, ps, e);
  if (!prc) {
    const bcs_paramset *set = given ? given : ps;
    bcs_patient_set_material(&p, f, &set->rule);
    snprintf(p.params_name, sizeof p.params_name, "%s", set->name);
    p.params_hash = set->hash;
  }
  if (!given && !psout) free(ps);
  if (prc) return prc;
  /* cavity size: the reference sizes are kept bit-exact when nothing changes them */
  int same_size = !(in->set & (BCS_IN_CBVP | BCS_IN_BREAST_VOLUME)) &&
                  p.cavity_shape == BCS_CAVITY_SPHERE;
  if (!same_size) {
    if (in->set & BCS_IN_CBVP) p.cbvp_pct = in->cbvp_pct;
    p.cavity_volume_mm3 = p.cbvp_pct / 100.0 * p.breast_volume_mm3;
    semi_for_cbvp(&g, p.cbvp_pct, p.semi_axes_mm);
  }
  if (!(in->set & BCS_IN_INTACT && in->intact)) {
    const double *sa = p.semi_axes_mm;
    double smin = fmin(sa[0], fmin(sa[1], sa[2]));
    if (!(smin >= BCS_CAVITY_SEMI_MIN_MM)) {
      /* semi-axes scale with CBVP^(1/3) at fixed shape and breast */
      double need = p.cbvp_pct * pow(BCS_CAVITY_SEMI_MIN_MM / smin, 3.0);
      char given[4300];
      if (in->set & BCS_IN_CBVP) snprintf(given, sizeof given, "%s %g", FN(BCS_IN_CBVP), p.cbvp_pct);
      else snprintf(given, sizeof given, "CBVP %.4g %% (default --cbvp)", p.cbvp_pct);
      return bcs_fail(e, BCS_EINPUT, "%s: the cavity's smallest semi-axis would be %.3g mm in a "
                      "%.0f cm^3 breast%s; accepted >= %g mm (the mesh's smallest cavity element "
                      "is 0.8 mm, and a thinner cavity is not resolved): give CBVP >= %.3g %% "
                      "for this breast%s", given, smin, p.breast_volume_mm3 / 1000.0,
                      p.cavity_shape == BCS_CAVITY_ELLIPSOID ? " with these --axes" : "",
                      BCS_CAVITY_SEMI_MIN_MM, need,
                      p.cavity_shape == BCS_CAVITY_ELLIPSOID ? " and shape (or rounder --axes)"
                                                              : "");
    }
  }
  double t = first_fit(&g, p.semi_axes_mm);
  if (t < 0) {
    double L = largest_cbvp(&g);
    double Lshow = floor(L * 100.0) / 100.0; /* rounded down: the stated value fits */
    char given[4300];
    if (in->set & BCS_IN_CBVP)
      snprintf(given, sizeof given, "%s %g", FN(BCS_IN_CBVP), p.cbvp_pct);
    else
      snprintf(given, sizeof given, "CBVP %.4g %% (default --cbvp)", p.cbvp_pct);
    char shape[128];
    if (p.cavity_shape == BCS_CAVITY_SPHERE)
      snprintf(shape, sizeof shape, "sphere of radius %.2f mm", p.semi_axes_mm[0]);
    else
      snprintf(shape, sizeof shape, "ellipsoid %.2f x %.2f x %.2f mm", p.semi_axes_mm[0],
               p.semi_axes_mm[1], p.semi_axes_mm[2]);
    if (L <= 0)
      return bcs_fail(e, BCS_EINPUT, "%s: the cavity (%s, %.1f cm^3) does not fit at %s in a "
                      "%.0f cm^3 %s breast: no cavity of any size keeps a %g mm tissue margin to "
                      "the skin and chest wall there (largest CBVP that fits: 0 %%); choose "
                      "another --distance/--depth", given, shape, p.cavity_volume_mm3 / 1000.0,
                      where, p.breast_volume_mm3 / 1000.0, side_name(p.side),
                      BCS_TISSUE_MARGIN_MM);
    return bcs_fail(e, BCS_EINPUT, "%s: the cavity (%s, %.1f cm^3) does not fit at %s in a "
                    "%.0f cm^3 %s breast; the largest CBVP that fits at %s with a %g mm tissue "
                    "margin to the skin and chest wall is %.2f %%", given, shape,
                    p.cavity_volume_mm3 / 1000.0, where, p.breast_volume_mm3 / 1000.0,
                    side_name(p.side), where, BCS_TISSUE_MARGIN_MM, Lshow);
  }
  seg_point(&g, t, p.centre_mm); /* t = 0: exactly P0 (the reference literals, mirrored) */
  const double *c = p.centre_mm;
  p.distance_mm = hypot(c[0], c[1]);
  p.height_mm = c[2];
  p.depth_mm = p.breast_radius_mm - sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
  /* simulation controls */
  if (in->set & BCS_IN_FIDELITY) snprintf(p.fidelity, sizeof p.fidelity, "%s", in->fidelity);
  if (in->set & BCS_IN_UNTIL) p.until_h = in->until_h;
  if (in->set & BCS_IN_MAX_DT) p.max_dt_h = in->max_dt_h;
  if (in->set & BCS_IN_TIME_ORDER) p.time_order = in->time_order;
  if (in->set & BCS_IN_INTACT) p.intact = in->intact;
  *out = p;
  return BCS_OK;
#undef FN
}

/* ---- setting one raw value (shared by the command line and the patient file) ---- */

static int lower_eq(const char *a, const char *b) { return strcasecmp(a, b) == 0; }

/* Set field `bit` of in from text; fname names the field as the user wrote it. */
static int apply(bcs_patient_input *in, unsigned bit, const char *v, const char *fn,
                 bcs_err *e) {
  double x = 0;
  switch (bit) {
    case BCS_IN_CBVP:
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the cavity-to-breast "
                        "volume percentage, e.g. 8.7", fn, v);
      if (!(x >= BCS_CBVP_MIN_PCT && x < 100))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted %g <= CBVP < 100 %% (cavity volume as a "
                        "percentage of the breast volume; it must also fit in the breast; below "
                        "%g %% the cavity is far smaller than any breast-conserving excision "
                        "(about 1 %% and up) and too small for the mesh to resolve)", fn, x,
                        BCS_CBVP_MIN_PCT, BCS_CBVP_MIN_PCT);
      in->cbvp_pct = x;
      break;
    case BCS_IN_LOCATION: {
      static const char *L[] = {"UOQ", "UIQ", "LOQ", "LIQ", "central"};
      int k = -1;
      for (int i = 0; i < 5; i++)
        if (lower_eq(v, L[i])) k = i;
      if (k < 0)
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted UOQ, UIQ, LOQ, LIQ (quadrants: "
                        "upper/lower, outer/inner) or central (retroareolar); or give --clock "
                        "H:MM instead", fn, v);
      snprintf(in->location, sizeof in->location, "%s", L[k]);
      break;
    }
    case BCS_IN_CLOCK:
      if (bcs_parse_clock(v, &in->clock_h))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted a clock position H:MM with H 1-12 and "
                        "MM 00-59 (or decimal hours 0-12), as the surgeon facing the patient "
                        "reads it (12 superior, 3 towards the patient's left)", fn, v);
      break;
    case BCS_IN_SIDE:
      if (lower_eq(v, "left")) in->side = BCS_SIDE_LEFT;
      else if (lower_eq(v, "right")) in->side = BCS_SIDE_RIGHT;
      else return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted left or right (which breast)", fn, v);
      break;
    case BCS_IN_DISTANCE:
    case BCS_IN_DEPTH: {
      const char *what = bit == BCS_IN_DISTANCE ? "distance of the cavity centre from the nipple "
                                                  "axis" : "depth of the cavity centre below the "
                                                  "skin";
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the %s in mm", fn, v, what);
      if (!(x >= 0))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted >= 0 mm (%s)", fn, x, what);
      if (bit == BCS_IN_DISTANCE) in->distance_mm = x;
      else in->depth_mm = x;
      break;
    }
    case BCS_IN_DENSITY:
      if (strlen(v) != 1 || toupper((unsigned char)v[0]) < 'A' || toupper((unsigned char)v[0]) > 'D')
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted a BI-RADS density letter A, B, C or D "
                        "(A < 25 %%, B 25-50 %%, C 51-75 %%, D > 75 %% fibroglandular), or give "
                        "--fibroglandular PCT", fn, v);
      in->density = (char)toupper((unsigned char)v[0]);
      break;
    case BCS_IN_FIBRO:
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the fibroglandular "
                        "percentage 0-100", fn, v);
      if (!(x >= 0 && x <= 100))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted 0-100 %% (fibroglandular share of the "
                        "breast tissue)", fn, x);
      in->fibro_pct = x;
      break;
    case BCS_IN_BREAST_VOLUME:
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the breast volume in "
                        "cm^3, e.g. 1324", fn, v);
      if (!(x >= BCS_BREAST_VOLUME_MIN_CM3 && x <= BCS_BREAST_VOLUME_MAX_CM3))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted %g-%g cm^3 (the plausible clinical range "
                        "of breast volumes; outside it the hemisphere model does not apply)", fn,
                        x, BCS_BREAST_VOLUME_MIN_CM3, BCS_BREAST_VOLUME_MAX_CM3);
      in->breast_volume_cm3 = x;
      break;
    case BCS_IN_CAVITY:
      if (lower_eq(v, "sphere")) in->cavity_shape = BCS_CAVITY_SPHERE;
      else if (lower_eq(v, "ellipsoid")) in->cavity_shape = BCS_CAVITY_ELLIPSOID;
      else return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted sphere or ellipsoid (cavity "
                           "shape; an ellipsoid also needs --axes A:B:C)", fn, v);
      break;
    case BCS_IN_AXES: {
      double a[3];
      if (!parse_colon_list(v, 3, a))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted three positive numbers A:B:C (ratios "
                        "of the ellipsoid semi-axes along x, y, z), e.g. 15:15:6", fn, v);
      for (int i = 0; i < 3; i++)
        if (!(a[i] > 0) || !isfinite(a[i]))
          return bcs_fail(e, BCS_EINPUT, "%s '%s': every axis ratio must be positive (semi-axes "
                          "of the ellipsoid along x, y, z)", fn, v);
      {
        double amax = fmax(a[0], fmax(a[1], a[2])), amin = fmin(a[0], fmin(a[1], a[2]));
        if (!(amax <= BCS_AXES_RATIO_MAX * amin))
          return bcs_fail(e, BCS_EINPUT, "%s '%s': the largest axis is %.3g times the smallest; "
                          "accepted at most %g:1 (a surgical cavity is not a needle or a sheet, "
                          "and the mesh cannot resolve the rim of a thinner ellipsoid)", fn, v,
                          amax / amin, BCS_AXES_RATIO_MAX);
      }
      memcpy(in->axes, a, sizeof a);
      break;
    }
    case BCS_IN_ROTATION: {
      double a[4];
      size_t k = strcspn(v, ":");
      char seq[64] = ""; /* the first field: a number (axis-angle) or an axis sequence */
      if (k < sizeof seq) memcpy(seq, v, k), seq[k] = '\0';
      if (k > 0 && !parse_number(seq, &a[0])) { /* three angles: SEQ:A:B:C */
        if (!bcs_euler_sequence_valid(seq))
          return bcs_fail(e, BCS_EINPUT, "%s '%s': the angle sequence '%.*s' is not one of the "
                          "accepted: three of the axes x, y, z, no axis twice in a row, all lower "
                          "case (extrinsic: about the fixed axes, e.g. xyz) or all upper case "
                          "(intrinsic: about the turning axes, e.g. ZYX), as in scipy's "
                          "Rotation.from_euler; e.g. xyz:0:63:0", fn, v, (int)k, v);
        if (v[k] != ':' || !parse_colon_list(v + k + 1, 3, a))
          return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted SEQ:A:B:C, an axis sequence and three "
                          "angles in degrees (right-handed, the first about the sequence's first "
                          "axis), e.g. xyz:0:63:0", fn, v);
        for (int i = 0; i < 3; i++)
          if (!(fabs(a[i]) <= 360.0))
            return bcs_fail(e, BCS_EINPUT, "%s '%s': the angle %g degrees about %c is outside the "
                            "accepted -360..360 (a whole turn or less about each axis)", fn, v,
                            a[i], seq[i]);
        double ax[3], deg;
        bcs_euler_to_axis_angle(seq, a, ax, &deg);
        memcpy(in->rot_axis, ax, sizeof in->rot_axis);
        in->rot_deg = deg;
        break;
      }
      if (!parse_colon_list(v, 4, a))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted X:Y:Z:DEG, the rotation axis (x, y, "
                        "z; any length but zero) and the angle in degrees (right-handed about "
                        "the axis through the cavity centre), e.g. 0:1:0:63, or three angles "
                        "SEQ:A:B:C, e.g. xyz:0:63:0", fn, v);
      double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      if (!(n > 1e-12) || !isfinite(n))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': the rotation axis (%g, %g, %g) is zero: give "
                        "the direction to rotate about, e.g. 0:1:0:63", fn, v, a[0], a[1], a[2]);
      if (!(fabs(a[3]) <= BCS_ROTATION_MAX_DEG))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': the angle %g degrees is outside the accepted "
                        "-%g..%g (every rotation is one of at most half a turn about some "
                        "axis: use %g about the same axis)", fn, v, a[3], BCS_ROTATION_MAX_DEG,
                        BCS_ROTATION_MAX_DEG, remainder(a[3], 360.0));
      memcpy(in->rot_axis, a, sizeof in->rot_axis);
      in->rot_deg = a[3];
      break;
    }
    case BCS_IN_FIDELITY:
      if (!bcs_fidelity_valid(v) || strlen(v) >= sizeof in->fidelity)
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted quick, coarse, standard or fine, optionally "
                        "with -p2 for quadratic (tet10) elements, e.g. standard-p2", fn, v);
      snprintf(in->fidelity, sizeof in->fidelity, "%s", v);
      break;
    case BCS_IN_UNTIL:
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the end time in hours "
                        "(2688 = 16 weeks)", fn, v);
      if (!(x >= BCS_UNTIL_MIN_H && x <= BCS_UNTIL_MAX_H))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted %g <= until <= %g h (the model is "
                        "calibrated over 16 weeks = 2688 h; at most twice that; at least %g h, "
                        "the solver's first step being 0.25 h)", fn, x, BCS_UNTIL_MIN_H,
                        BCS_UNTIL_MAX_H, BCS_UNTIL_MIN_H);
      in->until_h = x;
      break;
    case BCS_IN_MAX_DT:
      if (!parse_number(v, &x))
        return bcs_fail(e, BCS_EINPUT, "%s '%s' is not a number: give the largest time step in "
                        "hours", fn, v);
      if (!(x >= BCS_MAX_DT_MIN_H))
        return bcs_fail(e, BCS_EINPUT, "%s %g: accepted >= %g h (cap on the time step; omit it "
                        "for automatic steps; a smaller cap would force steps near the solver's "
                        "smallest step of 1e-3 h, where it stops)", fn, x, BCS_MAX_DT_MIN_H);
      in->max_dt_h = x;
      break;
    case BCS_IN_TIME_ORDER:
      if (!parse_number(v, &x) || (x != 1.0 && x != 2.0))
        return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted 1 (backward Euler, the default) or 2 "
                        "(BDF2: second order in the transport and the point ODEs, see --help)",
                        fn, v);
      in->time_order = (int)x;
      break;
    case BCS_IN_INTACT:
      if (lower_eq(v, "true")) in->intact = 1;
      else if (lower_eq(v, "false")) in->intact = 0;
      else return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted true or false", fn, v);
      break;
    default:
      return bcs_fail(e, BCS_EINPUT, "internal error: unknown input field %u", bit);
  }
  in->set |= bit;
  return BCS_OK;
}

/* Both members of an exclusive pair given in one source. */
static int check_pairs(const bcs_patient_input *in, const char *file, bcs_err *e) {
  if ((in->set & BCS_IN_LOCATION) && (in->set & BCS_IN_CLOCK))
    return bcs_fail(e, BCS_EINPUT, "%s and %s are contradictory: give either a quadrant or a "
                    "clock position", name_of(BCS_IN_LOCATION, file).s,
                    name_of(BCS_IN_CLOCK, file).s);
  if ((in->set & BCS_IN_DENSITY) && (in->set & BCS_IN_FIBRO))
    return bcs_fail(e, BCS_EINPUT, "%s and %s are contradictory: give either the BI-RADS letter "
                    "or the fibroglandular percentage", name_of(BCS_IN_DENSITY, file).s,
                    name_of(BCS_IN_FIBRO, file).s);
  return BCS_OK;
}

/* ---- patient file ---- */

int bcs_patient_input_read_file(const char *path, bcs_patient_input *in, bcs_err *e) {
  bcs_patient_input_init(in);
  void *vo = NULL;
  int rc = bcs_json_read_file(path, BCS_EINPUT, &vo, e);
  if (rc) {
    if (rc == BCS_EIO) rc = bcs_fail(e, BCS_EINPUT, "patient file: %s", e->msg);
    return rc;
  }
  rc = bcs_patient_input_from_json(vo, path, path, in, e);
  json_object_put((json_object *)vo);
  return rc;
}

int bcs_patient_key_known(const char *key) {
  if (!strcmp(key, "params") || !strcmp(key, "set")) return 1;
  if (import_key_opt(key)) return 1;
  for (int i = 0; i < NFIELDS; i++)
    if (!strcmp(key, FIELDS[i].key)) return 1;
  return 0;
}

int bcs_patient_input_from_json(const void *obj, const char *where, const char *path,
                                bcs_patient_input *in, bcs_err *e) {
  bcs_patient_input_init(in);
  json_object *o = (json_object *)obj;
  if (!json_object_is_type(o, json_type_object))
    return bcs_fail(e, BCS_EINPUT, "patient file %s: the top level must be a JSON object "
                    "{\"cbvp\": 8.7, ...}", where);
  int rc = BCS_OK;
  json_object_object_foreach(o, key, val) {
    if (strcmp(key, "params") == 0) {
      if (!json_object_is_type(val, json_type_string) || !*json_object_get_string(val) ||
          strlen(json_object_get_string(val)) >= sizeof in->params) {
        rc = bcs_fail(e, BCS_EINPUT, "\"params\" (%s) must be a parameter-set name (e.g. "
                      "\"harbin2023\") or the path of a parameter file", where);
        break;
      }
      /* a relative file path is relative to the patient file's folder, as a user who keeps
       * a patient and its parameter file side by side expects (not to the working folder) */
      const char *ps = json_object_get_string(val), *sl = path ? strrchr(path, '/') : NULL;
      int n = 0;
      if (bcs_paramset_is_file_spec(ps) && ps[0] != '/' && sl)
        n = snprintf(in->params, sizeof in->params, "%.*s/%s", (int)(sl - path), path, ps);
      else
        n = snprintf(in->params, sizeof in->params, "%s", ps);
      if (n < 0 || (size_t)n >= sizeof in->params) {
        rc = bcs_fail(e, BCS_EINPUT, "\"params\" (%s): the path of the parameter file is longer "
                      "than %zu characters", where, sizeof in->params - 1);
        break;
      }
      in->params_from_file = 1;
      continue;
    }
    if (strcmp(key, "set") == 0) {
      if (!json_object_is_type(val, json_type_object)) {
        rc = bcs_fail(e, BCS_EINPUT, "\"set\" (%s) must be an object of parameter overrides, "
                      "e.g. {\"t_rho\": 3e-7}", where);
        break;
      }
      char origin[64];
      snprintf(origin, sizeof origin, "patient file");
      json_object_object_foreach(val, pk, pv) {
        enum json_type pt = json_object_get_type(pv);
        if (pt != json_type_double && pt != json_type_int) {
          rc = bcs_fail(e, BCS_EINPUT, "\"set\".%s (%s) = %s is not a number (accepted: a "
                        "finite number, e.g. {\"%s\": 3e-7})", pk, where,
                        json_object_to_json_string(pv), pk);
          break;
        }
        if (in->noverrides >= BCS_PS_MAX) {
          rc = bcs_fail(e, BCS_EINPUT, "\"set\" (%s): more than %d overrides", where, BCS_PS_MAX);
          break;
        }
        rc = bcs_param_override_make(pk, json_object_get_double(pv), origin,
                                     &in->overrides[in->noverrides], e);
        if (rc) {
          bcs_err_context(e, "\"set\" (%s)", where);
          break;
        }
        in->noverrides++;
      }
      if (rc) break;
      continue;
    }
    if (import_key_opt(key)) {
      rc = import_key(in, key, val, where, path, e);
      if (rc) break;
      continue;
    }
    const fdef *f = NULL;
    for (int i = 0; i < NFIELDS; i++)
      if (strcmp(key, FIELDS[i].key) == 0) f = &FIELDS[i];
    fname fn = name_of(f ? f->bit : 0, where);
    if (!f) {
      json_object *tmp;
      int resolved = json_object_object_get_ex(o, "input_hash", &tmp) ||
                     json_object_object_get_ex(o, "cbvp_pct", &tmp);
      rc = bcs_fail(e, BCS_EINPUT, "patient file %s: unknown key \"%s\"; accepted keys: cbvp, "
                    "location, clock, side, distance, depth, density, fibroglandular, "
                    "breast_volume, cavity, axes, cavity_rotation, fidelity, until, max_dt, time_order, "
                    "intact, params, set, and for imported geometry mesh, region, units, clamp_plane, "
                    "fixed_region, remesh, surface, cavity_surface, chest_point, chest_normal, "
                    "cavity_centre, cavity_semi_axes%s", where, key,
                    resolved ? " (this looks like a run folder's resolved patient.json: re-run "
                    "its stages with `bcsplan solve DIR` / `bcsplan report DIR`, or write a "
                    "patient file with the keys above)" : "");
      break;
    }
    char text[128];
    enum json_type t = json_object_get_type(val);
    int isnum = t == json_type_double || t == json_type_int;
    const char *v = text;
    if (f->kind == 0 || (f->kind == 2 && isnum)) {
      if (!isnum) {
        rc = bcs_fail(e, BCS_EINPUT, "%s must be a number", fn.s);
        break;
      }
      snprintf(text, sizeof text, "%.17g", json_object_get_double(val));
    } else if (f->kind == 1 || f->kind == 2) {
      if (t != json_type_string) {
        rc = bcs_fail(e, BCS_EINPUT, "%s must be a string%s", fn.s,
                      f->kind == 2 ? " \"H:MM\" or a number of hours" : "");
        break;
      }
      v = json_object_get_string(val);
    } else if (f->kind == 3) {
      if (t == json_type_string) {
        v = json_object_get_string(val);
      } else if (t == json_type_array && json_object_array_length(val) == 3) {
        double a[3];
        int ok = json_num3(val, a);
        if (!ok) {
          rc = bcs_fail(e, BCS_EINPUT, "%s must be \"A:B:C\" or an array of 3 numbers", fn.s);
          break;
        }
        snprintf(text, sizeof text, "%.17g:%.17g:%.17g", a[0], a[1], a[2]);
      } else {
        rc = bcs_fail(e, BCS_EINPUT, "%s must be \"A:B:C\" or an array of 3 numbers", fn.s);
        break;
      }
    } else if (f->kind == 5) {
      json_object *ax = NULL, *dg = NULL, *sq = NULL;
      int ok = t == json_type_string;
      if (ok) {
        v = json_object_get_string(val);
      } else if (t == json_type_object && json_object_object_length(val) == 2 &&
                 json_object_object_get_ex(val, "sequence", &sq) &&
                 json_object_object_get_ex(val, "angles_deg", &ax) &&
                 json_object_is_type(sq, json_type_string) &&
                 strlen(json_object_get_string(sq)) < 8 &&
                 json_object_is_type(ax, json_type_array) && json_object_array_length(ax) == 3) {
        double a[3];
        ok = json_num3(ax, a);
        /* apply() refuses a bad sequence, naming the accepted ones */
        const char *sqs = json_object_get_string(sq);
        snprintf(text, sizeof text, "%s:%.17g:%.17g:%.17g", *sqs ? sqs : "(empty)", a[0], a[1],
                 a[2]);
      } else if (t == json_type_object && json_object_object_length(val) == 2 &&
                 json_object_object_get_ex(val, "axis", &ax) &&
                 json_object_object_get_ex(val, "deg", &dg) &&
                 json_object_is_type(ax, json_type_array) && json_object_array_length(ax) == 3 &&
                 (json_object_is_type(dg, json_type_double) || json_object_is_type(dg, json_type_int))) {
        double a[3];
        ok = json_num3(ax, a);
        snprintf(text, sizeof text, "%.17g:%.17g:%.17g:%.17g", a[0], a[1], a[2],
                 json_object_get_double(dg));
      }
      if (!ok) {
        rc = bcs_fail(e, BCS_EINPUT, "%s must be {\"axis\": [x, y, z], \"deg\": number} (e.g. "
                      "{\"axis\": [0, 1, 0], \"deg\": 63}), {\"sequence\": \"xyz\", "
                      "\"angles_deg\": [a, b, c]} (e.g. {\"sequence\": \"xyz\", \"angles_deg\": "
                      "[0, 63, 0]}), \"X:Y:Z:DEG\" or \"SEQ:A:B:C\"", fn.s);
        break;
      }
    } else {
      if (t != json_type_boolean) {
        rc = bcs_fail(e, BCS_EINPUT, "%s must be true or false", fn.s);
        break;
      }
      v = json_object_get_boolean(val) ? "true" : "false";
    }
    rc = apply(in, f->bit, v, fn.s, e);
    if (rc) break;
  }
  if (rc) return rc;
  in->from_file = in->set;
  in->imp.from_file = in->imp.set;
  snprintf(in->imp.where, sizeof in->imp.where, "%s", where);
  return check_pairs(in, where, e);
}

/* File values overridden by command-line ones; exclusive pairs override as a pair. */
static void merge(bcs_patient_input *file, const bcs_patient_input *cli) {
  unsigned c = cli->set;
  if (c & (BCS_IN_LOCATION | BCS_IN_CLOCK)) file->set &= ~(BCS_IN_LOCATION | BCS_IN_CLOCK);
  if (c & (BCS_IN_DENSITY | BCS_IN_FIBRO)) file->set &= ~(BCS_IN_DENSITY | BCS_IN_FIBRO);
  if ((c & BCS_IN_CAVITY) && cli->cavity_shape == BCS_CAVITY_SPHERE)
    file->set &= ~(BCS_IN_AXES | BCS_IN_ROTATION);
  if (c & BCS_IN_CBVP) file->cbvp_pct = cli->cbvp_pct;
  if (c & BCS_IN_LOCATION) memcpy(file->location, cli->location, sizeof file->location);
  if (c & BCS_IN_CLOCK) file->clock_h = cli->clock_h;
  if (c & BCS_IN_SIDE) file->side = cli->side;
  if (c & BCS_IN_DISTANCE) file->distance_mm = cli->distance_mm;
  if (c & BCS_IN_DEPTH) file->depth_mm = cli->depth_mm;
  if (c & BCS_IN_DENSITY) file->density = cli->density;
  if (c & BCS_IN_FIBRO) file->fibro_pct = cli->fibro_pct;
  if (c & BCS_IN_BREAST_VOLUME) file->breast_volume_cm3 = cli->breast_volume_cm3;
  if (c & BCS_IN_CAVITY) file->cavity_shape = cli->cavity_shape;
  if (c & BCS_IN_AXES) memcpy(file->axes, cli->axes, sizeof file->axes);
  if (c & BCS_IN_FIDELITY) memcpy(file->fidelity, cli->fidelity, sizeof file->fidelity);
  if (c & BCS_IN_UNTIL) file->until_h = cli->until_h;
  if (c & BCS_IN_MAX_DT) file->max_dt_h = cli->max_dt_h;
  if (c & BCS_IN_TIME_ORDER) file->time_order = cli->time_order;
  if (c & BCS_IN_INTACT) file->intact = cli->intact;
  if (c & BCS_IN_ROTATION) {
    memcpy(file->rot_axis, cli->rot_axis, sizeof file->rot_axis);
    file->rot_deg = cli->rot_deg;
  }
  file->set |= c;
  file->from_file = file->set & ~c;
  if (cli->params[0]) {
    memcpy(file->params, cli->params, sizeof file->params);
    file->params_from_file = 0;
  }
  /* the file's overrides first, then the command line's (later wins) */
  for (int k = 0; k < cli->noverrides && file->noverrides < BCS_PS_MAX; k++)
    file->overrides[file->noverrides++] = cli->overrides[k];
  merge_import(&file->imp, &cli->imp);
}

/* ---- command line ---- */

const char *bcs_usage(void) {
  return "usage:\n"
         "  bcsplan plan [patient-file] [options] --out DIR   inputs -> mesh -> stiffness -> solve -> report\n"
         "  bcsplan mesh [patient-file] [options] --out DIR   inputs, mesh and stiffness stages only\n"
         "  bcsplan solve DIR [--until H] [--max-dt H] [--resume] [--fidelity L]\n"
         "  bcsplan stiffness DIR                          stiffness-map stage alone\n"
         "  bcsplan report DIR\n"
         "  bcsplan cohort DESIGN --out DIR [--jobs N] [--until H] [--fidelity L] [--retry-failed]\n"
         "                                                 a study: every design row a run folder\n"
         "                                                 DIR/rows/NNNN, results in DIR/cohort.csv\n"
         "                                                 (--jobs default: half the cores)\n"
         "  bcsplan cohort DESIGN --out DIR --row I         one row (resumable; for Slurm, parallel, xargs)\n"
         "  bcsplan cohort DESIGN --out DIR --slurm [--partition P] [--time T] [--cpus N] [--chunk K]\n"
         "                                                 write DIR/cohort.sbatch (a job array)\n"
         "  bcsplan cohort --collect DIR                   gather DIR/cohort.csv, cohort.json\n"
         "  bcsplan surrogate train COHORT_DIR [...] --out MODEL.json [--kernel matern52|se]\n"
         "                                                 GP surrogate of a finished cohort (curve + metrics),\n"
         "                                                 prints leave-one-out error and 95 % coverage\n"
         "  bcsplan surrogate validate MODEL.json COHORT_DIR  against FE runs it was not trained on\n"
         "  bcsplan surrogate propose MODEL.json --n K --out DESIGN.json [--target curve|METRIC] [--tol H]\n"
         "                                                 active learning: the next K runs (a cohort design)\n"
         "  bcsplan surrogate sobol MODEL.json --metric NAME [--png F] [--json F]   Sobol indices\n"
         "  bcsplan surrogate maps MODEL.json --metric NAME --out F.png [--base SET] pair maps (Fig. 7)\n"
         "  bcsplan whatif MODEL.json --INPUT VALUE ... [--set P=V] [--json F] [--extrapolate]\n"
         "                                                 instant prediction with 95 % bands\n"
         "  bcsplan calibrate --stage 1|2 --out DIR [--base SET|FILE] [--fidelity L] [--samples N]\n"
         "                    [--rounds R] [--per-round K] [--name NAME] [--converged L]\n"
         "                                                 two-stage calibration on GP surrogates\n"
         "                                                 (stage 1 on --fidelity radial: ~1 s a run;\n"
         "                                                 --converged L: checked and corrected at L)\n"
         "  bcsplan band DIR [--posterior FILE.csv] [--jobs J]  uncertainty band of a run\n"
         "                                                 (default: the samples shipped with its set)\n"
         "  bcsplan --help | --version\n"
         "\n"
         "patient options (patient-file: JSON with the same keys without dashes, e.g.\n"
         "{\"cbvp\": 12, \"location\": \"UOQ\", \"breast_volume\": 900}; options override it):\n"
         "  --cbvp PCT              cavity volume / breast volume, percent (default 8.7;\n"
         "                          at least 0.1, and every cavity semi-axis >= 2 mm)\n"
         "  --location Q            UOQ | UIQ | LOQ | LIQ | central   (or --clock H:MM)\n"
         "  --clock H:MM            clock position, surgeon facing the patient (12 up, 3 to\n"
         "                          the patient's left)\n"
         "  --side left|right       breast side (default right)\n"
         "  --distance MM           centre distance from the nipple axis\n"
         "  --depth MM              centre depth below the skin (radially)\n"
         "  --density A|B|C|D       BI-RADS density (or --fibroglandular PCT, default 30)\n"
         "  --breast-volume CM3     100-3000 (default 1324)\n"
         "  --cavity sphere|ellipsoid [--axes A:B:C]   cavity shape (axes along x, y, z;\n"
         "                          largest / smallest at most 10)\n"
         "  --cavity-rotation X:Y:Z:DEG   rotate the ellipsoid by DEG degrees (-180..180, right\n"
         "                          hand) about the axis (X, Y, Z) through its centre; file key\n"
         "                          \"cavity_rotation\": {\"axis\": [0, 1, 0], \"deg\": 63}\n"
         "  --cavity-rotation SEQ:A:B:C   or three angles in degrees (-360..360) about the axes of\n"
         "                          SEQ, as scipy's Rotation.from_euler: xyz lower case about the\n"
         "                          fixed axes (R = Rz(C) Ry(B) Rx(A)), XYZ upper case about the\n"
         "                          turning ones (R = Rx(A) Ry(B) Rz(C)), zxz-type too; file:\n"
         "                          {\"sequence\": \"xyz\", \"angles_deg\": [0, 63, 0]}\n"
         "  --fidelity LEVEL        quick | coarse | standard (default) | fine, optional -p2\n"
         "                          (tet10).  Measured on the reference patient, 16 weeks, 2 cores\n"
         "                          (bench/speed_error.sh; CPU s / largest V/V0 error against the\n"
         "                          converged answer, tet10 standard-p2 with BDF2): quick 30 s /\n"
         "                          5.4 points, coarse 43 s / 6.3, standard 260 s / 2.7, quick-p2\n"
         "                          88 s / 2.1 (the best trade-off measured: tet10 on the coarse\n"
         "                          mesh), fine 2.3 (hours), standard-p2 --time-order 2 898 s (the\n"
         "                          reference); every report states its level's error\n"
         "                          (data/fidelity_levels.csv).  radial: the reduced model (a\n"
         "                          sphere of the cavity's volume, transport + collagen, NO\n"
         "                          mechanics): centre rho / phi only, ~1 s CPU, within 3.3 %\n"
         "                          of the converged 3-D answer at 4 / 16 weeks; V/V0, dent,\n"
         "                          nipple and risk are not computed\n"
         "  --until H               end time in hours, 1-5376 (default 2688 = 16 weeks)\n"
         "  --max-dt H              cap on the time step, >= 0.01 (default automatic)\n"
         "  --time-order 1|2        1: backward Euler (default); 2: variable-step BDF2 in the\n"
         "                          transport and the point ODEs (fibre frame and the u-q\n"
         "                          splitting stay first order): V/V0 at 1 week 30x closer to\n"
         "                          the dt -> 0 limit at the same steps, 2-3x at 16 days / 4\n"
         "                          weeks (bench/time_convergence.sh)\n"
         "  --intact                no cavity (intact breast)\n"
         "  --params NAME|FILE      model parameter set: harbin2023 (default, the calibrated\n"
         "                          model), harbin2025, cbm2023-code (the 2023 code snapshot),\n"
         "                          bcsplan2026-s1-radial, bcsplan2026-s2-on-s1, bcsplan2026-s2-bdf2\n"
         "                          (bcsplan's own calibration; -bdf2: contraction within 3\n"
         "                          points at standard-p2 --time-order 2, time-converged),\n"
         "                          or a JSON file {\"extends\": \"harbin2023\", \"parameters\":\n"
         "                          {\"t_rho\": 3e-7}}; sets are in the data folder's params/\n"
         "  --set NAME=VALUE        override one parameter (repeatable, later wins), e.g.\n"
         "                          --set t_rho=3e-7; derived values (K_phi_rho, tau_omega,\n"
         "                          tau_kappa, ...) follow unless set themselves\n"
         "  --mesh FILE             import a tet4/tet10 volume mesh instead of the parametric\n"
         "                          breast: gmsh .msh 4.1 or 2.2 (physical volume groups\n"
         "                          named breast, cavity, chest (chest_wall, slab), any case)\n"
         "                          or COMSOL text .mphtxt (tet/tet2; domains 1 breast,\n"
         "                          2 cavity, 3 chest wall unless --region maps them);\n"
         "                          CBVP, cavity centre and volumes are computed from the file\n"
         "                          (the geometry options above do not apply); the element\n"
         "                          order comes from the file (tet10 adds -p2 to the fidelity,\n"
         "                          which otherwise sets the solver tolerances)\n"
         "  --region NAME=TAG[,TAG] map physical groups (.msh) or domain / boundary numbers\n"
         "                          (.mphtxt) by tag: breast|cavity|chest=TAG (volumes),\n"
         "                          clamp=TAG (surfaces of the Dirichlet faces, e.g. clamp=3,4)\n"
         "  --clamp-plane PX:PY:PZ:NX:NY:NZ:TOL   Dirichlet faces: chest-wall outer faces on\n"
         "                          this plane (repeatable).  Without a clamp group (named\n"
         "                          clamp, dirichlet or fixed) or plane: the chest-wall outer\n"
         "                          faces that do not face the breast (normal > 60 degrees from\n"
         "                          the chest-wall -> breast direction: a slab's bottom and sides)\n"
         "  --units m|cm|mm         the file's length unit (default: mm, and a breast that is\n"
         "                          not 30-500 units across is refused naming the unit it\n"
         "                          looks like); also for --surface, its cavity and points\n"
         "  --fixed-region NAME|TAG hold a volume group (.msh: name or tag; .mphtxt: domain\n"
         "                          number) fixed, e.g. the contralateral breast: every node\n"
         "                          clamped (groups named contralateral / contralateral_breast\n"
         "                          are held fixed without it)\n"
         "  --remesh                re-mesh the imported volume with gmsh inside its boundary\n"
         "                          triangles (for a mesh below the quality floor, gamma =\n"
         "                          3 r_in / r_circ < 0.05, which is refused otherwise); with\n"
         "                          --surface: the volume gmsh meshed from the surface\n"
         "  --export-mphtxt FILE    also write the run's mesh as a COMSOL text mesh (domains\n"
         "                          breast 1, cavity 2, chest wall 3; boundaries skin 1,\n"
         "                          cavity surface 2, clamp 3, slab top 4)\n"
         "  --surface FILE          a breast surface (STL binary or ASCII, or gmsh .msh of\n"
         "                          triangles), open at the chest wall or closed with a flat\n"
         "                          base, meshed by gmsh with the fidelity's size grading\n"
         "                          (tet4; -p2: tet10) into breast, cavity and a 20 mm slab\n"
         "                          clamped on its bottom and sides; CBVP is computed\n"
         "  --chest-point X:Y:Z --chest-normal NX:NY:NZ   the chest-wall plane (normal into\n"
         "                          the breast): the surface is cut there and closed by it;\n"
         "                          rim points up to 5 mm in front are moved onto it.  Not\n"
         "                          given: the least-squares plane of the open boundary\n"
         "  --cavity-centre X:Y:Z --cavity-semi-axes A[:B:C]   an ellipsoidal cavity (mm;\n"
         "                          turned by --cavity-rotation about its centre)\n"
         "  --cavity-surface FILE   a closed cavity surface (STL or .msh) instead; either\n"
         "                          cavity must keep 3 mm of tissue to skin and chest wall.\n"
         "                          Both also embed a cavity in an intact --mesh breast: its\n"
         "                          skin is closed by the chest-wall plane and remeshed as a\n"
         "                          --surface (the imported chest wall becomes the slab)\n"
         "  Every import option is also a patient-file key (cohort designs too): \"mesh\",\n"
         "                          \"surface\", \"cavity_surface\" (paths relative to the file's\n"
         "                          folder; patient.json records the mesh or surface as an\n"
         "                          absolute \"mesh_file\"), \"region\":\n"
         "                          {\"breast\": 5, \"clamp\": [3, 4]}, \"units\": \"m\",\n"
         "                          \"clamp_plane\": \"P:N:TOL\" or a list, \"fixed_region\": 4 or\n"
         "                          \"name\", \"remesh\": true, \"chest_point\" / \"chest_normal\" /\n"
         "                          \"cavity_centre\": [x, y, z], \"cavity_semi_axes\": [a, b, c]\n"
         "                          or r; the command line overrides them (--export-mphtxt is\n"
         "                          command line only)\n"
         "  -v, --verbose           let the stages print details\n"
         "With no patient values the reference patient of MODEL.md is used (CBVP 8.7 %, right\n"
         "breast, 1324 cm^3, UOQ cavity centred at (-17.5, 22.5, 35.5) mm, 30 %\n"
         "fibroglandular).  Resolved inputs are written to DIR/patient.json and the resolved\n"
         "parameter set to DIR/params.json; the set is fixed at plan/mesh time (`bcsplan solve`\n"
         "uses DIR/params.json).  Patient-file keys \"params\" (string) and \"set\" (object\n"
         "name -> number) do the same; the command line overrides them.  A value outside the\n"
         "published calibration range is allowed, printed as a warning and recorded.\n"
         "\n"
         "One bcsplan at a time per run folder (a second is refused, naming the first).\n"
         "Ctrl-C or SIGTERM during the solve saves a checkpoint and exits with status 9;\n"
         "`bcsplan solve --resume DIR` continues it to the same result.  Exit status: 0 done,\n"
         "2 input error, 3 I/O error (e.g. disk full), 6 numerical failure (the last good state\n"
         "and a report marked partial are kept), 7 mesh rejected, 8 run folder in use or\n"
         "inconsistent, 9 stopped by a signal (resumable).\n";
}

static int copy_path(char *dst, size_t n, const char *src, const char *what, bcs_err *e) {
  if (!src[0]) return bcs_fail(e, BCS_EINPUT, "%s: empty path", what);
  if (strlen(src) >= n) return bcs_fail(e, BCS_EINPUT, "%s: path longer than %zu bytes", what, n - 1);
  snprintf(dst, n, "%s", src);
  return BCS_OK;
}

/* Region index of a --region NAME (BCS_REGION_* of common/bcs_mesh.h; 4 clamp; 0 unknown). */
static int region_index(const char *nm) {
  if (lower_eq(nm, "breast")) return 1;
  if (lower_eq(nm, "cavity")) return 2;
  if (lower_eq(nm, "chest") || lower_eq(nm, "chest_wall") || lower_eq(nm, "slab")) return 3;
  if (lower_eq(nm, "clamp")) return 4;
  return 0;
}

static void region_store(bcs_import_input *imp, int r, const int *tags, int ntag) {
  if (r == 4) imp->clamp_tag = tags[0];
  else imp->region_tag[r] = tags[0];
  imp->region_nextra[r] = ntag - 1;
  for (int i = 1; i < ntag; i++) imp->region_extra[r][i - 1] = tags[i];
  imp->set |= BCS_IMP_REGION_BREAST << (r - 1);
}

/* --mesh FILE, --region NAME=TAG, --units U, --clamp-plane P:N:TOL, --fixed-region, --remesh
 * into imp; shown (NULL: the option name) names it in messages. */
static int import_option(bcs_import_input *imp, const char *name, const char *val,
                         const char *shown, bcs_err *e) {
  const char *sn = shown ? shown : name;
  if (!strcmp(name, "--mesh")) {
    if (imp->mesh_file[0]) return bcs_fail(e, BCS_EINPUT, "%s given more than once", sn);
    BCS_TRY(copy_path(imp->mesh_file, sizeof imp->mesh_file, val, sn, e));
    imp->set |= BCS_IMP_MESH;
    return BCS_OK;
  }
  if (!strcmp(name, "--units")) {
    static const struct {
      const char *u;
      double s;
    } U[] = {{"mm", 1}, {"cm", 10}, {"m", 1000}};
    for (int i = 0; i < 3; i++)
      if (!strcmp(val, U[i].u)) {
        imp->units_scale = U[i].s;
        snprintf(imp->units, sizeof imp->units, "%s", U[i].u);
        imp->set |= BCS_IMP_UNITS;
        return BCS_OK;
      }
    return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted m, cm or mm (the length unit of the "
                    "--mesh file's coordinates; bcsplan converts them to mm)", sn, val);
  }
  if (!strcmp(name, "--clamp-plane")) {
    double a[7];
    if (imp->nplanes >= 6)
      return bcs_fail(e, BCS_EINPUT, "%s: more than 6 planes", sn);
    if (!parse_colon_list(val, 7, a))
      return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted PX:PY:PZ:NX:NY:NZ:TOL (a point "
                      "of the plane and its normal in mm, and the distance tolerance in mm), "
                      "e.g. 0:0:-20:0:0:1:0.01", sn, val);
    if (!(sqrt(a[3] * a[3] + a[4] * a[4] + a[5] * a[5]) > 0) || !(a[6] >= 0))
      return bcs_fail(e, BCS_EINPUT, "%s '%s': the normal must be non-zero and the "
                      "tolerance >= 0 mm", sn, val);
    memcpy(imp->plane[imp->nplanes++], a, sizeof a);
    imp->set |= BCS_IMP_CLAMP_PLANE;
    return BCS_OK;
  }
  if (!strcmp(name, "--remesh")) {
    if (lower_eq(val, "true")) imp->remesh = 1;
    else if (lower_eq(val, "false")) imp->remesh = 0;
    else return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted true or false", sn, val);
    imp->set |= BCS_IMP_REMESH;
    return BCS_OK;
  }
  if (!strcmp(name, "--fixed-region")) {
    double t;
    if (imp->fixed_tag || imp->fixed_name[0])
      return bcs_fail(e, BCS_EINPUT, "%s given more than once", sn);
    if (parse_number(val, &t)) {
      if (!(t >= 1 && t <= 2147483647.0) || t != floor(t))
        return bcs_fail(e, BCS_EINPUT, "%s %s: a tag (gmsh physical volume group, "
                        "COMSOL domain number) is a positive integer", sn, val);
      imp->fixed_tag = (int)t;
      imp->set |= BCS_IMP_FIXED_REGION;
      return BCS_OK;
    }
    if (!*val || strlen(val) >= sizeof imp->fixed_name)
      return bcs_fail(e, BCS_EINPUT, "%s '%s': give the physical volume group's name "
                      "(at most %zu characters) or tag", sn, val, sizeof imp->fixed_name - 1);
    snprintf(imp->fixed_name, sizeof imp->fixed_name, "%s", val);
    imp->set |= BCS_IMP_FIXED_REGION;
    return BCS_OK;
  }
  /* --region NAME=TAG[,TAG...] */
  const char *eq = strchr(val, '=');
  double t = 0;
  char nm[32] = "";
  if (eq && (size_t)(eq - val) < sizeof nm) {
    memcpy(nm, val, (size_t)(eq - val));
    nm[eq - val] = '\0';
  }
  int r = region_index(nm);
  int ok = r != 0 && eq != NULL, ntag = 0, tags[16];
  for (const char *q = ok ? eq + 1 : ""; ok && *q;) {
    char num[32];
    const char *c = strchr(q, ',');
    size_t l = c ? (size_t)(c - q) : strlen(q);
    ok = l > 0 && l < sizeof num && ntag < 16;
    if (!ok) break;
    memcpy(num, q, l);
    num[l] = '\0';
    ok = parse_number(num, &t) && t >= 1 && t <= 2147483647.0 && t == floor(t);
    if (ok) tags[ntag++] = (int)t;
    q = c ? c + 1 : q + l;
    if (c && !*q) ok = 0;
  }
  if (!ok || !ntag)
    return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted NAME=TAG[,TAG...] (at most 16 tags) "
                    "with NAME breast, cavity, chest (or chest_wall, slab: physical volume groups "
                    "of a .msh, domain numbers of a .mphtxt) or clamp (the physical surface "
                    "groups / COMSOL boundary numbers of the Dirichlet faces) and TAG a positive "
                    "tag in the --mesh file", sn, val);
  region_store(imp, r, tags, ntag);
  return BCS_OK;
}

/* The import keys of a patient file (bcs_import_input in bcs_pipeline.h). */
static const struct {
  const char *key, *opt;
} IMPORT_KEYS[] = {{"mesh", "--mesh"},
                   {"region", "--region"},
                   {"units", "--units"},
                   {"clamp_plane", "--clamp-plane"},
                   {"fixed_region", "--fixed-region"},
                   {"remesh", "--remesh"},
                   {"surface", "--surface"},
                   {"cavity_surface", "--cavity-surface"},
                   {"chest_point", "--chest-point"},
                   {"chest_normal", "--chest-normal"},
                   {"cavity_centre", "--cavity-centre"},
                   {"cavity_semi_axes", "--cavity-semi-axes"}};
#define NIMPORT_KEYS ((int)(sizeof IMPORT_KEYS / sizeof IMPORT_KEYS[0]))

static const char *import_key_opt(const char *key) {
  for (int i = 0; i < NIMPORT_KEYS; i++)
    if (!strcmp(key, IMPORT_KEYS[i].key)) return IMPORT_KEYS[i].opt;
  return NULL;
}

/* A JSON array of n numbers as "a:b:c" text; 0 if it is not one. */
static int json_numbers_text(json_object *v, size_t n, char *buf, size_t bn) {
  if (!json_object_is_type(v, json_type_array) || json_object_array_length(v) != n) return 0;
  size_t k = 0;
  for (size_t i = 0; i < n; i++) {
    json_object *x = json_object_array_get_idx(v, i);
    if (!json_object_is_type(x, json_type_double) && !json_object_is_type(x, json_type_int)) return 0;
    k += (size_t)snprintf(buf + k, bn - k, "%s%.17g", i ? ":" : "", json_object_get_double(x));
    if (k >= bn) return 0;
  }
  return 1;
}

/* A file path of a patient file: relative to the file's folder (path: the patient file). */
static int file_path_value(const char *v, const char *path, const char *shown, char *out,
                           size_t n, bcs_err *e) {
  if (!*v) return bcs_fail(e, BCS_EINPUT, "%s: empty path", shown);
  const char *sl = path ? strrchr(path, '/') : NULL;
  int k = v[0] != '/' && sl ? snprintf(out, n, "%.*s/%s", (int)(sl - path), path, v)
                            : snprintf(out, n, "%s", v);
  if (k < 0 || (size_t)k >= n)
    return bcs_fail(e, BCS_EINPUT, "%s: the path is longer than %zu characters", shown, n - 1);
  return BCS_OK;
}

/* One import key of a patient file into in->imp: the value checked for its JSON type, then
 * given as text to the command-line option's own parser (same rules, messages naming the key
 * and where). */
static int import_key(bcs_patient_input *in, const char *key, json_object *val, const char *where,
                      const char *path, bcs_err *e) {
  bcs_import_input *imp = &in->imp;
  char shown[700], text[4200];
  snprintf(shown, sizeof shown, "\"%s\" (%s)", key, where);
  const char *opt = import_key_opt(key);
  enum json_type t = json_object_get_type(val);
  int isnum = t == json_type_double || t == json_type_int;
  if (!strcmp(key, "mesh") || !strcmp(key, "surface") || !strcmp(key, "cavity_surface")) {
    if (t != json_type_string)
      return bcs_fail(e, BCS_EINPUT, "%s must be a string: the file's path (relative to the "
                      "folder of %s)", shown, where);
    char p[4096];
    BCS_TRY(file_path_value(json_object_get_string(val), path, shown, p, sizeof p, e));
    if (!strcmp(key, "mesh")) return import_option(imp, opt, p, shown, e);
    return bcs_surface_option(imp, opt, p, shown, e);
  }
  if (!strcmp(key, "region")) {
    if (t != json_type_object || json_object_object_length(val) == 0)
      return bcs_fail(e, BCS_EINPUT, "%s must be an object {NAME: TAG or [TAG, ...]} with NAME "
                      "breast, cavity, chest (chest_wall, slab) or clamp, e.g. {\"breast\": 5, "
                      "\"clamp\": [3, 4]}", shown);
    json_object_object_foreach(val, rn, rv) {
      int r = region_index(rn);
      if (!r)
        return bcs_fail(e, BCS_EINPUT, "%s: unknown region \"%s\": accepted breast, cavity, chest "
                        "(or chest_wall, slab: volume groups of a .msh, domain numbers of a "
                        ".mphtxt) or clamp (the surface groups / COMSOL boundary numbers of the "
                        "Dirichlet faces)", shown, rn);
      if (imp->set & (BCS_IMP_REGION_BREAST << (r - 1)))
        return bcs_fail(e, BCS_EINPUT, "%s: region %s given twice (chest, chest_wall and slab "
                        "are one region)", shown, rn);
      size_t k = (size_t)snprintf(text, sizeof text, "%s=", rn);
      int ok = 1;
      if (json_object_is_type(rv, json_type_int)) {
        ok = json_object_get_int64(rv) >= 1 && json_object_get_int64(rv) <= 2147483647LL;
        snprintf(text + k, sizeof text - k, "%lld", (long long)json_object_get_int64(rv));
      } else if (json_object_is_type(rv, json_type_array) && json_object_array_length(rv) > 0 &&
                 json_object_array_length(rv) <= 16) {
        for (size_t i = 0; ok && i < json_object_array_length(rv) && k < sizeof text - 40; i++) {
          json_object *x = json_object_array_get_idx(rv, i);
          ok = json_object_is_type(x, json_type_int) && json_object_get_int64(x) >= 1 &&
               json_object_get_int64(x) <= 2147483647LL;
          if (ok) k += (size_t)snprintf(text + k, sizeof text - k, "%s%lld", i ? "," : "",
                                        (long long)json_object_get_int64(x));
        }
      } else {
        ok = 0;
      }
      char sub[800];
      snprintf(sub, sizeof sub, "\"region\".\"%s\" (%s)", rn, where);
      if (!ok)
        return bcs_fail(e, BCS_EINPUT, "%s = %s: accepted a positive integer tag or a list of "
                        "at most 16 (e.g. [3, 4]) of the --mesh file", sub,
                        json_object_to_json_string_ext(rv, JSON_C_TO_STRING_PLAIN));
      BCS_TRY(import_option(imp, "--region", text, sub, e));
    }
    return BCS_OK;
  }
  if (!strcmp(key, "units") || !strcmp(key, "fixed_region")) {
    const char *v = text;
    if (t == json_type_string) v = json_object_get_string(val);
    else if (!strcmp(key, "fixed_region") && isnum)
      snprintf(text, sizeof text, "%.17g", json_object_get_double(val));
    else
      return bcs_fail(e, BCS_EINPUT, "%s must be %s", shown, !strcmp(key, "units")
                      ? "a string \"m\", \"cm\" or \"mm\"" : "a volume group's name (string) or "
                      "tag (integer)");
    return import_option(imp, opt, v, shown, e);
  }
  if (!strcmp(key, "remesh")) {
    if (t != json_type_boolean) return bcs_fail(e, BCS_EINPUT, "%s must be true or false", shown);
    return import_option(imp, opt, json_object_get_boolean(val) ? "true" : "false", shown, e);
  }
  if (!strcmp(key, "clamp_plane")) {
    /* one plane ("P:N:TOL" or 7 numbers) or a list of planes */
    int single = t == json_type_string || json_numbers_text(val, 7, text, sizeof text);
    size_t np = single ? 1 : t == json_type_array ? json_object_array_length(val) : 0;
    if (np == 0)
      return bcs_fail(e, BCS_EINPUT, "%s must be a plane \"PX:PY:PZ:NX:NY:NZ:TOL\" or [px, py, "
                      "pz, nx, ny, nz, tol] (a point, the normal and the tolerance, mm), or a "
                      "list of at most 6 planes", shown);
    for (size_t i = 0; i < np; i++) {
      json_object *x = single ? val : json_object_array_get_idx(val, i);
      const char *v = text;
      if (json_object_is_type(x, json_type_string)) v = json_object_get_string(x);
      else if (!json_numbers_text(x, 7, text, sizeof text))
        return bcs_fail(e, BCS_EINPUT, "%s: plane %zu must be \"PX:PY:PZ:NX:NY:NZ:TOL\" or 7 "
                        "numbers", shown, i + 1);
      BCS_TRY(import_option(imp, opt, v, shown, e));
    }
    return BCS_OK;
  }
  /* chest_point, chest_normal, cavity_centre (3 numbers), cavity_semi_axes (1 or 3) */
  const char *v = text;
  int axes = !strcmp(key, "cavity_semi_axes");
  if (t == json_type_string) v = json_object_get_string(val);
  else if (axes && isnum) snprintf(text, sizeof text, "%.17g", json_object_get_double(val));
  else if (!json_numbers_text(val, 3, text, sizeof text))
    return bcs_fail(e, BCS_EINPUT, "%s must be %s", shown, axes
                    ? "a number (a sphere's radius), [a, b, c] or \"A:B:C\" (mm)"
                    : "[x, y, z] or \"X:Y:Z\" (mm)");
  return bcs_surface_option(imp, opt, v, shown, e);
}

/* File import options overridden by command-line ones (bcs_pipeline.h states the rules). */
static void merge_import(bcs_import_input *f, const bcs_import_input *c) {
  unsigned cs = c->set;
  const unsigned SRC = BCS_IMP_MESH | BCS_IMP_SURFACE;
  unsigned drop = cs;
  if (cs & SRC) drop |= SRC;
  /* the cavity's kind switches as a pair; within the ellipsoid, centre and semi-axes each
   * override their own file key */
  if (cs & (BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES)) drop |= BCS_IMP_CAVITY_SURFACE;
  if (cs & BCS_IMP_CAVITY_SURFACE) drop |= BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES;
  /* clear what the command line replaces */
  if (drop & BCS_IMP_MESH) f->mesh_file[0] = '\0';
  if (drop & BCS_IMP_SURFACE) f->surface_file[0] = '\0';
  if (drop & BCS_IMP_CAVITY_SURFACE) f->cavity_surface[0] = '\0';
  if (drop & BCS_IMP_CAVITY_CENTRE) f->have_cavity_centre = 0;
  if (drop & BCS_IMP_CAVITY_SEMI_AXES) f->have_cavity_axes = 0;
  f->set &= ~drop;
  if (cs & BCS_IMP_MESH) memcpy(f->mesh_file, c->mesh_file, sizeof f->mesh_file);
  if (cs & BCS_IMP_SURFACE) memcpy(f->surface_file, c->surface_file, sizeof f->surface_file);
  if (cs & BCS_IMP_CAVITY_SURFACE) memcpy(f->cavity_surface, c->cavity_surface, sizeof f->cavity_surface);
  for (int r = 1; r <= 4; r++) {
    if (!(cs & (BCS_IMP_REGION_BREAST << (r - 1)))) continue;
    if (r == 4) f->clamp_tag = c->clamp_tag;
    else f->region_tag[r] = c->region_tag[r];
    f->region_nextra[r] = c->region_nextra[r];
    memcpy(f->region_extra[r], c->region_extra[r], sizeof f->region_extra[r]);
  }
  if (cs & BCS_IMP_UNITS) {
    f->units_scale = c->units_scale;
    memcpy(f->units, c->units, sizeof f->units);
  }
  if (cs & BCS_IMP_CLAMP_PLANE) {
    f->nplanes = c->nplanes;
    memcpy(f->plane, c->plane, sizeof f->plane);
  }
  if (cs & BCS_IMP_FIXED_REGION) {
    f->fixed_tag = c->fixed_tag;
    memcpy(f->fixed_name, c->fixed_name, sizeof f->fixed_name);
  }
  if (cs & BCS_IMP_REMESH) f->remesh = c->remesh;
  if (cs & BCS_IMP_CHEST_POINT) memcpy(f->chest_point, c->chest_point, sizeof f->chest_point);
  if (cs & BCS_IMP_CHEST_NORMAL) memcpy(f->chest_normal, c->chest_normal, sizeof f->chest_normal);
  if (cs & BCS_IMP_CAVITY_CENTRE) memcpy(f->cavity_centre, c->cavity_centre, sizeof f->cavity_centre);
  if (cs & BCS_IMP_CAVITY_SEMI_AXES) memcpy(f->cavity_axes, c->cavity_axes, sizeof f->cavity_axes);
  f->set |= cs;
  f->from_file = f->set & ~cs;
  f->have_chest_point = (f->set & BCS_IMP_CHEST_POINT) != 0;
  f->have_chest_normal = (f->set & BCS_IMP_CHEST_NORMAL) != 0;
  f->have_cavity_centre = (f->set & BCS_IMP_CAVITY_CENTRE) != 0;
  f->have_cavity_axes = (f->set & BCS_IMP_CAVITY_SEMI_AXES) != 0;
}

int bcs_path_absolute(const char *path, char *out, size_t n, bcs_err *e) {
  char raw[8300], cwd[4096];
  if (path[0] == '/') {
    snprintf(raw, sizeof raw, "%s", path);
  } else {
    if (!getcwd(cwd, sizeof cwd))
      return bcs_fail(e, BCS_EIO, "cannot read the working folder to make '%s' absolute", path);
    snprintf(raw, sizeof raw, "%s/%s", cwd, path);
  }
  /* drop "." components and repeated slashes */
  size_t k = 0;
  for (const char *c = raw; *c;) {
    while (*c == '/') c++;
    size_t l = strcspn(c, "/");
    if (l == 0) break;
    if (!(l == 1 && c[0] == '.')) {
      if (k + l + 2 > n)
        return bcs_fail(e, BCS_EINPUT, "the absolute path of '%s' is longer than %zu characters",
                        path, n - 1);
      out[k++] = '/';
      memcpy(out + k, c, l);
      k += l;
    }
    c += l;
  }
  if (k == 0) {
    if (n < 2) return bcs_fail(e, BCS_EINPUT, "path buffer too small");
    out[k++] = '/';
  }
  out[k] = '\0';
  return BCS_OK;
}

int bcs_import_inputs_check(bcs_patient_input *merged, double rot_axis[3], double *rot_deg,
                            bcs_err *e) {
  bcs_import_input *imp = &merged->imp;
  BCS_TRY(bcs_surface_inputs_check(merged, rot_axis, rot_deg, e));
  char nb[700];
  if (!imp->mesh_file[0] && !imp->surface_file[0] && imp->units[0])
    return bcs_fail(e, BCS_EINPUT, "%s describes an imported mesh or surface: give it "
                    "with --mesh FILE or --surface FILE (patient file \"mesh\" / \"surface\")",
                    bcs_import_name(imp, BCS_IMP_UNITS, nb, sizeof nb));
  const unsigned MESH_ONLY = BCS_IMP_REGIONS | BCS_IMP_CLAMP_PLANE | BCS_IMP_FIXED_REGION |
                             BCS_IMP_REMESH;
  unsigned given = imp->set & MESH_ONLY;
  /* "remesh": false is no option; --remesh also re-meshes the volume of a --surface breast */
  if (!imp->remesh || imp->surface_file[0]) given &= ~(unsigned)BCS_IMP_REMESH;
  if (!imp->mesh_file[0] && given) {
    unsigned first = given & (~given + 1);
    return bcs_fail(e, BCS_EINPUT, "%s: --region, --units, --clamp-plane, --fixed-region and "
                    "--remesh (patient-file keys region, units, clamp_plane, fixed_region, "
                    "remesh) describe an imported mesh: give it with --mesh FILE (or \"mesh\")",
                    bcs_import_name(imp, first, nb, sizeof nb));
  }
  if (imp->mesh_file[0]) {
    /* the geometry comes from the file: the parametric-geometry inputs do not apply */
    const unsigned geo = BCS_IN_CBVP | BCS_IN_LOCATION | BCS_IN_CLOCK | BCS_IN_DISTANCE |
                         BCS_IN_DEPTH | BCS_IN_BREAST_VOLUME | BCS_IN_CAVITY | BCS_IN_AXES |
                         BCS_IN_ROTATION;
    for (int i = 0; i < NFIELDS; i++)
      if (merged->set & geo & FIELDS[i].bit)
        return bcs_fail(e, BCS_EINPUT, "%s does not apply with %s %s: the breast, cavity "
                        "and chest wall come from the file (CBVP and the cavity centre are "
                        "computed from it); drop it",
                        name_of(FIELDS[i].bit, (merged->from_file & FIELDS[i].bit) ?
                                (imp->where[0] ? imp->where : "patient file") : NULL).s,
                        bcs_import_name(imp, BCS_IMP_MESH, nb, sizeof nb), imp->mesh_file);
  }
  return BCS_OK;
}

int bcs_inputs_parse(int argc, char **argv, bcs_cli *cli, bcs_patient *p, bcs_err *e) {
  memset(cli, 0, sizeof *cli);
  if (argc < 2)
    return bcs_fail(e, BCS_EINPUT, "no command given: use plan, mesh, solve or report (see "
                    "bcsplan --help)");
  const char *cmd = argv[1];
  if (!strcmp(cmd, "--help") || !strcmp(cmd, "-h") || !strcmp(cmd, "help")) {
    cli->command = BCS_CMD_HELP;
    return BCS_OK;
  }
  if (!strcmp(cmd, "--version") || !strcmp(cmd, "-V")) {
    cli->command = BCS_CMD_VERSION;
    return BCS_OK;
  }
  if (!strcmp(cmd, "plan")) cli->command = BCS_CMD_PLAN;
  else if (!strcmp(cmd, "mesh")) cli->command = BCS_CMD_MESH;
  else if (!strcmp(cmd, "solve")) cli->command = BCS_CMD_SOLVE;
  else if (!strcmp(cmd, "report")) cli->command = BCS_CMD_REPORT;
  else if (!strcmp(cmd, "stiffness")) cli->command = BCS_CMD_STIFFNESS;
  else
    return bcs_fail(e, BCS_EINPUT, "unknown command '%s': use plan, mesh, stiffness, solve, report or cohort (see "
                    "bcsplan --help)", cmd);
  int patient_cmd = cli->command == BCS_CMD_PLAN || cli->command == BCS_CMD_MESH;
  bcs_patient_input in;
  bcs_patient_input_init(&in);
  int have_out = 0, have_pos = 0;
  for (int i = 2; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      cli->command = BCS_CMD_HELP;
      return BCS_OK;
    }
    if (!strcmp(a, "-v") || !strcmp(a, "--verbose")) {
      cli->verbose = 1;
      continue;
    }
    if (strncmp(a, "--", 2) != 0 || a[2] == '\0') {
      /* positional: the patient file (plan/mesh) or the run folder (solve/report) */
      if (have_pos)
        return bcs_fail(e, BCS_EINPUT, "unexpected extra argument '%s' (`bcsplan %s` takes %s)",
                        a, cmd, patient_cmd ? "at most one patient file" : "one run folder DIR");
      have_pos = 1;
      if (patient_cmd) BCS_TRY(copy_path(cli->patient_file, sizeof cli->patient_file, a,
                                         "patient file", e));
      else BCS_TRY(copy_path(cli->dir, sizeof cli->dir, a, "run folder", e));
      continue;
    }
    /* --name or --name=value */
    char name[64];
    const char *eq = strchr(a, '=');
    size_t nl = eq ? (size_t)(eq - a) : strlen(a);
    if (nl >= sizeof name) nl = sizeof name - 1;
    memcpy(name, a, nl);
    name[nl] = '\0';
    const fdef *f = NULL;
    for (int k = 0; k < NFIELDS; k++)
      if (!strcmp(name, FIELDS[k].opt)) f = &FIELDS[k];
    int is_out = !strcmp(name, "--out"), is_resume = !strcmp(name, "--resume");
    int is_params = !strcmp(name, "--params"), is_set = !strcmp(name, "--set");
    int is_import = !strcmp(name, "--mesh") || !strcmp(name, "--region") ||
                    !strcmp(name, "--units") || !strcmp(name, "--clamp-plane") ||
                    !strcmp(name, "--fixed-region") || !strcmp(name, "--remesh") ||
                    !strcmp(name, "--export-mphtxt");
    int is_surface = bcs_surface_option_known(name); /* inputs_surface.c */
    if ((is_params || is_set) && cli->command == BCS_CMD_SOLVE)
      return bcs_fail(e, BCS_EINPUT, "%s is not an option of `bcsplan solve`: the parameter set "
                      "is fixed when the run folder is made (`bcsplan plan` / `bcsplan mesh` "
                      "write DIR/params.json); re-run `bcsplan mesh ... %s ... --out DIR` to "
                      "change it", name, name);
    /* which options each command takes */
    int allowed;
    if (patient_cmd) allowed = f != NULL || is_out || is_params || is_set || is_import || is_surface;
    else if (cli->command == BCS_CMD_SOLVE)
      allowed = is_resume || (f && (f->bit == BCS_IN_UNTIL || f->bit == BCS_IN_MAX_DT ||
                                    f->bit == BCS_IN_FIDELITY || f->bit == BCS_IN_TIME_ORDER));
    else allowed = 0;
    if (!allowed)
      return bcs_fail(e, BCS_EINPUT, "unknown option '%s' for `bcsplan %s` (see bcsplan --help)",
                      name, cmd);
    int flag = is_resume || (f && f->kind == 4) || !strcmp(name, "--remesh");
    const char *val = NULL;
    if (flag) {
      if (eq) return bcs_fail(e, BCS_EINPUT, "%s takes no value", name);
      val = "true";
    } else if (eq) {
      val = eq + 1;
    } else if (i + 1 < argc && strncmp(argv[i + 1], "--", 2) != 0) {
      val = argv[++i];
    }
    if (!val)
      return bcs_fail(e, BCS_EINPUT, "missing value for %s (see bcsplan --help)", name);
    if (is_out) {
      if (have_out) return bcs_fail(e, BCS_EINPUT, "--out given more than once");
      have_out = 1;
      BCS_TRY(copy_path(cli->dir, sizeof cli->dir, val, "--out", e));
      continue;
    }
    if (is_resume) {
      cli->resume = 1;
      continue;
    }
    if (is_import && !strcmp(name, "--export-mphtxt")) {
      if (cli->export_mphtxt[0]) return bcs_fail(e, BCS_EINPUT, "--export-mphtxt given more than once");
      BCS_TRY(copy_path(cli->export_mphtxt, sizeof cli->export_mphtxt, val, "--export-mphtxt", e));
      continue;
    }
    if (is_import) {
      if (!strcmp(name, "--clamp-plane") && in.imp.nplanes >= 6)
        return bcs_fail(e, BCS_EINPUT, "--clamp-plane given more than 6 times");
      BCS_TRY(import_option(&in.imp, name, val, NULL, e));
      continue;
    }
    if (is_surface) {
      BCS_TRY(bcs_surface_option(&in.imp, name, val, NULL, e));
      continue;
    }
    if (is_params) {
      if (in.params[0]) return bcs_fail(e, BCS_EINPUT, "--params given more than once");
      if (!*val || strlen(val) >= sizeof in.params)
        return bcs_fail(e, BCS_EINPUT, "--params '%s': give a parameter-set name (harbin2023, "
                        "harbin2025, cbm2023-code) or the path of a parameter file", val);
      snprintf(in.params, sizeof in.params, "%s", val);
      continue;
    }
    if (is_set) {
      if (in.noverrides >= BCS_PS_MAX)
        return bcs_fail(e, BCS_EINPUT, "--set given more than %d times", BCS_PS_MAX);
      BCS_TRY(bcs_param_override_parse(val, "--set", &in.overrides[in.noverrides], e));
      in.noverrides++;
      continue;
    }
    if (in.set & f->bit)
      return bcs_fail(e, BCS_EINPUT, "%s given more than once", f->opt);
    BCS_TRY(apply(&in, f->bit, val, f->opt, e));
  }
  if (cli->command == BCS_CMD_SOLVE || cli->command == BCS_CMD_REPORT ||
      cli->command == BCS_CMD_STIFFNESS) {
    if (!have_pos)
      return bcs_fail(e, BCS_EINPUT, "missing run folder: `bcsplan %s DIR` (a folder made by "
                      "`bcsplan plan` or `bcsplan mesh`)", cmd);
    cli->has_until = (in.set & BCS_IN_UNTIL) != 0;
    cli->has_max_dt = (in.set & BCS_IN_MAX_DT) != 0;
    cli->has_fidelity = (in.set & BCS_IN_FIDELITY) != 0;
    cli->has_time_order = (in.set & BCS_IN_TIME_ORDER) != 0;
    cli->until_h = in.until_h;
    cli->max_dt_h = in.max_dt_h;
    cli->time_order = in.time_order;
    snprintf(cli->fidelity, sizeof cli->fidelity, "%s", in.fidelity);
    return BCS_OK;
  }
  if (!have_out)
    return bcs_fail(e, BCS_EINPUT, "missing --out DIR: the run folder to create for `bcsplan %s`",
                    cmd);
  BCS_TRY(check_pairs(&in, NULL, e));
  bcs_patient_input merged;
  if (cli->patient_file[0]) {
    BCS_TRY(bcs_patient_input_read_file(cli->patient_file, &merged, e));
    merge(&merged, &in);
  } else {
    merged = in;
  }
  BCS_TRY(bcs_import_inputs_check(&merged, cli->cavity_rot_axis, &cli->cavity_rot_deg, e));
  cli->imp = merged.imp;
  return bcs_inputs_resolve_full(&merged, p, &cli->params, e);
}
