/* inputs_surface.c - the --surface options of plan/mesh (issue 13): --surface FILE,
 * --cavity-surface FILE, --chest-point X:Y:Z, --chest-normal NX:NY:NZ, --cavity-centre X:Y:Z,
 * --cavity-semi-axes A[:B:C] (with the patient's --cavity-rotation).  Numbers may be
 * separated by ':' or ','.  The meshing itself is mesher/bcs_surface.h.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_pipeline.h"

static const char *NAMES[] = {"--surface", "--cavity-surface", "--chest-point", "--chest-normal",
                              "--cavity-centre", "--cavity-semi-axes"};
#define NNAMES ((int)(sizeof NAMES / sizeof NAMES[0]))

int bcs_surface_option_known(const char *name) {
  for (int i = 0; i < NNAMES; i++)
    if (!strcmp(name, NAMES[i])) return 1;
  return 0;
}

/* Up to n finite numbers separated by ':' or ','; returns how many were read (-1: bad). */
static int numbers(const char *v, int n, double *a) {
  int k = 0;
  const char *s = v;
  while (*s) {
    if (k == n) return -1;
    char *end = NULL;
    a[k] = strtod(s, &end);
    if (end == s || !isfinite(a[k])) return -1;
    k++;
    s = end;
    if (*s == ':' || *s == ',') {
      s++;
      if (!*s) return -1;
    } else if (*s) {
      return -1;
    }
  }
  return k;
}

static int path_opt(char *dst, size_t n, const char *val, const char *name, bcs_err *e) {
  if (dst[0]) return bcs_fail(e, BCS_EINPUT, "%s given more than once", name);
  if (!val[0]) return bcs_fail(e, BCS_EINPUT, "%s: empty path", name);
  if (strlen(val) >= n) return bcs_fail(e, BCS_EINPUT, "%s: path longer than %zu bytes", name, n - 1);
  snprintf(dst, n, "%s", val);
  return BCS_OK;
}

int bcs_surface_option(bcs_import_input *imp, const char *name, const char *val,
                       const char *shown, bcs_err *e) {
  const char *sn = shown ? shown : name;
  if (!strcmp(name, "--surface")) {
    BCS_TRY(path_opt(imp->surface_file, sizeof imp->surface_file, val, sn, e));
    imp->set |= BCS_IMP_SURFACE;
    return BCS_OK;
  }
  if (!strcmp(name, "--cavity-surface")) {
    BCS_TRY(path_opt(imp->cavity_surface, sizeof imp->cavity_surface, val, sn, e));
    imp->set |= BCS_IMP_CAVITY_SURFACE;
    return BCS_OK;
  }
  double a[3];
  int k = numbers(val, 3, a);
  if (!strcmp(name, "--chest-point") || !strcmp(name, "--cavity-centre")) {
    int pt = !strcmp(name, "--chest-point");
    if (pt ? imp->have_chest_point : imp->have_cavity_centre)
      return bcs_fail(e, BCS_EINPUT, "%s given more than once", sn);
    if (k != 3)
      return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted X:Y:Z (three numbers in mm, in the "
                      "--surface file's coordinates, separated by ':' or ','; in a patient file "
                      "also [x, y, z])", sn, val);
    memcpy(pt ? imp->chest_point : imp->cavity_centre, a, sizeof a);
    if (pt) imp->have_chest_point = 1, imp->set |= BCS_IMP_CHEST_POINT;
    else imp->have_cavity_centre = 1, imp->set |= BCS_IMP_CAVITY_CENTRE;
    return BCS_OK;
  }
  if (!strcmp(name, "--chest-normal")) {
    if (imp->have_chest_normal) return bcs_fail(e, BCS_EINPUT, "%s given more than once", sn);
    if (k != 3 || !(sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) > 0))
      return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted NX:NY:NZ, a non-zero vector pointing "
                      "from the chest wall into the breast", sn, val);
    memcpy(imp->chest_normal, a, sizeof a);
    imp->have_chest_normal = 1;
    imp->set |= BCS_IMP_CHEST_NORMAL;
    return BCS_OK;
  }
  /* --cavity-semi-axes A or A:B:C */
  if (imp->have_cavity_axes) return bcs_fail(e, BCS_EINPUT, "%s given more than once", sn);
  if (k == 1) a[1] = a[2] = a[0];
  if ((k != 1 && k != 3) || !(a[0] >= 1 && a[1] >= 1 && a[2] >= 1 && a[0] <= 100 && a[1] <= 100 &&
                              a[2] <= 100))
    return bcs_fail(e, BCS_EINPUT, "%s '%s': accepted R (a sphere) or A:B:C, semi-axes of 1-100 "
                    "mm along the cavity's own x, y, z (turned by --cavity-rotation)", sn, val);
  memcpy(imp->cavity_axes, a, sizeof a);
  imp->have_cavity_axes = 1;
  imp->set |= BCS_IMP_CAVITY_SEMI_AXES;
  return BCS_OK;
}

/* ---- names of the import options (command line / patient file) ---- */

static const struct {
  unsigned bit;
  const char *opt, *key;
} INAMES[] = {{BCS_IMP_MESH, "--mesh", "mesh"},
              {BCS_IMP_REGION_BREAST, "--region breast=", "region\".\"breast"},
              {BCS_IMP_REGION_CAVITY, "--region cavity=", "region\".\"cavity"},
              {BCS_IMP_REGION_CHEST, "--region chest=", "region\".\"chest"},
              {BCS_IMP_REGION_CLAMP, "--region clamp=", "region\".\"clamp"},
              {BCS_IMP_UNITS, "--units", "units"},
              {BCS_IMP_CLAMP_PLANE, "--clamp-plane", "clamp_plane"},
              {BCS_IMP_FIXED_REGION, "--fixed-region", "fixed_region"},
              {BCS_IMP_REMESH, "--remesh", "remesh"},
              {BCS_IMP_SURFACE, "--surface", "surface"},
              {BCS_IMP_CAVITY_SURFACE, "--cavity-surface", "cavity_surface"},
              {BCS_IMP_CHEST_POINT, "--chest-point", "chest_point"},
              {BCS_IMP_CHEST_NORMAL, "--chest-normal", "chest_normal"},
              {BCS_IMP_CAVITY_CENTRE, "--cavity-centre", "cavity_centre"},
              {BCS_IMP_CAVITY_SEMI_AXES, "--cavity-semi-axes", "cavity_semi_axes"}};

const char *bcs_import_name(const bcs_import_input *imp, unsigned bit, char *buf, size_t n) {
  const char *opt = "?", *key = "?";
  for (size_t i = 0; i < sizeof INAMES / sizeof *INAMES; i++)
    if (INAMES[i].bit == bit) opt = INAMES[i].opt, key = INAMES[i].key;
  if (imp->from_file & bit) snprintf(buf, n, "\"%s\" (%s)", key, imp->where);
  else snprintf(buf, n, "%s", opt);
  return buf;
}

typedef struct iname {
  char s[700];
} iname;
static iname name_of_imp(const bcs_import_input *imp, unsigned bit) {
  iname r;
  bcs_import_name(imp, bit, r.s, sizeof r.s);
  return r;
}
/* The name of the first given option among bits (in INAMES order). */
static iname first_of(const bcs_import_input *imp, unsigned bits) {
  for (size_t i = 0; i < sizeof INAMES / sizeof *INAMES; i++)
    if (imp->set & bits & INAMES[i].bit) return name_of_imp(imp, INAMES[i].bit);
  iname r = {"?"};
  return r;
}
#define IN(bit) name_of_imp(imp, (bit)).s

int bcs_surface_inputs_check(bcs_patient_input *merged, double rot_axis[3], double *rot_deg,
                             bcs_err *e) {
  bcs_import_input *imp = &merged->imp;
  const unsigned CAV = BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES | BCS_IMP_CAVITY_SURFACE;
  const unsigned CHEST = BCS_IMP_CHEST_POINT | BCS_IMP_CHEST_NORMAL;
  int any_cav = (imp->set & CAV) != 0;
  int embed = imp->mesh_file[0] && any_cav; /* a cavity embedded in an imported mesh */
  if (!imp->surface_file[0] && !embed) {
    if (imp->set & (CAV | CHEST))
      return bcs_fail(e, BCS_EINPUT, "%s describes an imported breast (as do --chest-point, "
                      "--chest-normal, --cavity-centre, --cavity-semi-axes and "
                      "--cavity-surface): give it with --surface FILE (patient file \"surface\"; "
                      "or, for a cavity, --mesh FILE)", first_of(imp, CAV | CHEST).s);
    return BCS_OK;
  }
  if (imp->mesh_file[0] && imp->surface_file[0])
    return bcs_fail(e, BCS_EINPUT, "%s and %s both give the geometry: use one",
                    IN(BCS_IMP_SURFACE), IN(BCS_IMP_MESH));
  if (imp->surface_file[0] && (imp->set & BCS_IMP_REGIONS))
    return bcs_fail(e, BCS_EINPUT, "%s applies to --mesh: a --surface breast has no groups",
                    first_of(imp, BCS_IMP_REGIONS).s);
  if (imp->set & (BCS_IMP_REGION_CLAMP | BCS_IMP_CLAMP_PLANE))
    return bcs_fail(e, BCS_EINPUT, "%s does not apply %s (nor do --clamp-plane and --region "
                    "clamp=): the chest wall is a slab behind the chest-wall plane, clamped on "
                    "its bottom and sides", first_of(imp, BCS_IMP_REGION_CLAMP | BCS_IMP_CLAMP_PLANE).s,
                    embed ? "when a cavity is embedded in --mesh (the breast's skin is remeshed "
                    "as a surface)" : "with --surface");
  if (imp->have_chest_point != imp->have_chest_normal)
    return bcs_fail(e, BCS_EINPUT, "%s without %s: give both --chest-point and --chest-normal "
                    "(the chest-wall plane), or neither (the plane is then fitted to the "
                    "surface's open boundary)", first_of(imp, CHEST).s,
                    imp->have_chest_point ? "--chest-normal (\"chest_normal\")"
                                          : "--chest-point (\"chest_point\")");
  if (imp->have_cavity_centre != imp->have_cavity_axes)
    return bcs_fail(e, BCS_EINPUT, "%s: an ellipsoidal cavity in a --surface breast needs both "
                    "--cavity-centre X:Y:Z and --cavity-semi-axes A:B:C (mm; patient file "
                    "\"cavity_centre\", \"cavity_semi_axes\")",
                    first_of(imp, BCS_IMP_CAVITY_CENTRE | BCS_IMP_CAVITY_SEMI_AXES).s);
  if (imp->have_cavity_centre && imp->cavity_surface[0])
    return bcs_fail(e, BCS_EINPUT, "%s and %s: give the cavity either as an ellipsoid "
                    "(--cavity-centre, --cavity-semi-axes) or as --cavity-surface FILE, not both",
                    IN(BCS_IMP_CAVITY_CENTRE), IN(BCS_IMP_CAVITY_SURFACE));
  int intact = (merged->set & BCS_IN_INTACT) && merged->intact;
  if (intact && any_cav)
    return bcs_fail(e, BCS_EINPUT, "--intact with a cavity (%s): drop one",
                    first_of(imp, CAV).s);
  if (!intact && !any_cav && !embed)
    return bcs_fail(e, BCS_EINPUT, "%s %s: give the cavity (--cavity-centre X:Y:Z "
                    "--cavity-semi-axes A:B:C [--cavity-rotation X:Y:Z:DEG], or "
                    "--cavity-surface FILE; patient file \"cavity_centre\", "
                    "\"cavity_semi_axes\", \"cavity_rotation\", \"cavity_surface\"), or --intact",
                    IN(BCS_IMP_SURFACE), imp->surface_file);
  const unsigned geo = BCS_IN_CBVP | BCS_IN_LOCATION | BCS_IN_CLOCK | BCS_IN_DISTANCE |
                       BCS_IN_DEPTH | BCS_IN_BREAST_VOLUME | BCS_IN_CAVITY | BCS_IN_AXES;
  if (!embed && (merged->set & geo))
    return bcs_fail(e, BCS_EINPUT, "the parametric-breast options (--cbvp, --location, --clock, "
                    "--distance, --depth, --breast-volume, --cavity, --axes; the same patient-file "
                    "keys) do not apply with %s %s: the breast is the surface, the cavity is given "
                    "by --cavity-centre/--cavity-semi-axes or --cavity-surface, and CBVP is "
                    "computed; drop them", IN(BCS_IMP_SURFACE), imp->surface_file);
  if (merged->set & BCS_IN_ROTATION) {
    if (!imp->have_cavity_axes)
      return bcs_fail(e, BCS_EINPUT, "--cavity-rotation applies to an ellipsoidal cavity "
                      "(--cavity-centre, --cavity-semi-axes)");
    if (merged->rot_deg != 0.0) {
      memcpy(rot_axis, merged->rot_axis, sizeof merged->rot_axis);
      *rot_deg = merged->rot_deg;
    }
    merged->set &= ~(unsigned)BCS_IN_ROTATION; /* the parametric cavity stays axis-aligned */
  }
  return BCS_OK;
}
