/* bcs_pipeline.h - public interface of the pipeline library: patient inputs (command line
 * and patient file), their resolution into a bcs_patient, and the `bcsplan` command line.
 *
 * Patient file: JSON, parsed with json-c (Debian libjson-c-dev).  Keys are the long options
 * without dashes (breast_volume, max_dt with underscores):
 *   cbvp (number, %), location ("UOQ"|"UIQ"|"LOQ"|"LIQ"|"central"), clock ("H:MM" or decimal
 *   hours), side ("left"|"right"), distance (mm), depth (mm), density ("A".."D"),
 *   fibroglandular (number, %), breast_volume (cm^3), cavity ("sphere"|"ellipsoid"),
 *   axes ("A:B:C" or [A, B, C]), fidelity (string), until (h), max_dt (h), intact (bool),
 *   params (string: a parameter-set name or file, like --params), set (object: parameter
 *   name -> number, like --set NAME=VALUE), and the geometry-import keys (mesh, region,
 *   units, clamp_plane, fixed_region, remesh, surface, cavity_surface, chest_point,
 *   chest_normal, cavity_centre, cavity_semi_axes: bcs_import_input below).
 * Unknown keys are an error.  Command-line values override the file; the exclusive pairs
 * (location/clock, density/fibroglandular) override as a pair: a command-line --clock
 * replaces a file "location" and vice versa, and a command-line --cavity sphere drops a file
 * "axes".  Giving both members of a pair in the same source is an error.
 *
 * Resolution rules (MODEL.md sections 2 and 5):
 * - Defaults are the reference patient of MODEL.md section 2: breast radius 85.824 mm
 *   (breast volume 2/3 pi R^3 = 1323.99 cm^3), cavity sphere r = 30.21096 mm (115.5 cm^3,
 *   so the default CBVP is 2 r^3/R^3 = 8.7236 %, quoted as 8.7 %), right side, centre
 *   (-17.5, 22.5, 35.5) mm, f = 0.30.  So no patient values reproduce the reference patient
 *   exactly, and e.g. `--side left` alone gives its mirror image (x -> -x).
 * - Clock H (surgeon facing the patient): 12 superior (+y), 3 towards the patient's left
 *   (+x); a point at distance d from the nipple axis lies at (d sin th, d cos th), th =
 *   2 pi H / 12.  Clocks are absolute (not mirrored by side).  Quadrant bisectors: right
 *   breast UOQ 10:30, UIQ 1:30, LOQ 7:30, LIQ 4:30; left breast UOQ 1:30, UIQ 10:30,
 *   LOQ 4:30, LIQ 7:30; central = on the axis.  Without --location/--clock the direction is
 *   the reference one (10:44.25 on a right breast, 1:15.75 on a left one).
 * - Centre from --distance D (from the nipple axis) and --depth P (below the skin, along the
 *   ray from the hemisphere centre (origin) through the cavity centre):
 *     neither: reference distance d_ref = sqrt(17.5^2 + 22.5^2) = 28.504 mm and height
 *              h_ref = 35.5 mm in the clock direction; if the cavity does not fit there, the
 *              nearest fitting point on the segment from that point to (0, 0, R/2);
 *     D only : (D sin th, D cos th, h_ref), no search;
 *     P only : (R - P) times the unit vector of the reference point in that direction;
 *     both   : at distance R - P from the origin and D from the axis (height
 *              sqrt((R-P)^2 - D^2); needs D <= R - P).
 *   central with --distance > 0 is contradictory.
 * - Cavity volume = CBVP x breast volume; sphere radius, or ellipsoid semi-axes
 *   proportional to A:B:C (along x, y, z) with the same volume.
 * - Cavity rotation (--cavity-rotation X:Y:Z:DEG, file "cavity_rotation": {"axis": [x, y, z],
 *   "deg": 63} or "X:Y:Z:DEG"; ellipsoids only): the ellipsoid is rotated by DEG degrees
 *   (right hand, |DEG| <= 180) about the axis (x, y, z) through its centre; DEG 0 is the
 *   axis-aligned cavity (same patient.json and geometry hash as no rotation).  The fit test
 *   below uses the rotated shape (exact).
 * - Fit: the cavity keeps BCS_TISSUE_MARGIN_MM to the skin and to the chest-wall plane z = 0.
 *   The test is exact for both shapes: skin clearance = R - (largest distance of a cavity
 *   point from the origin), computed for an ellipsoid from the trust-region (secular)
 *   equation; chest-wall clearance = centre z - semi-axis along z.  A cavity that fits
 *   nowhere is an input error naming the largest CBVP that fits at that location.
 * - Density: BI-RADS letter -> band midpoint (A 12.5 %, B 37.5 %, C 63 %, D 87.5 %) unless a
 *   fibroglandular percentage is given; the letter is always recomputed from f.
 *   E, nu, k0, k1 from the parameter set's stiffness rule (harbin2023: the rule of mixtures
 *   E = (1 - f) 10 kPa + f 40 kPa, nu = 0.49; cbm2023-code: fixed k0, k1).
 *
 * - Size limits that the later stages need (checked here, so that no run folder is left by
 *   an input the mesher or solver cannot take): CBVP >= BCS_CBVP_MIN_PCT, every cavity
 *   semi-axis >= BCS_CAVITY_SEMI_MIN_MM, axis ratios at most BCS_AXES_RATIO_MAX : 1,
 *   until >= BCS_UNTIL_MIN_H, max_dt >= BCS_MAX_DT_MIN_H.
 * - Model parameters (solver/bcs_paramset.h): --params NAME|FILE (file value "params";
 *   default harbin2023; the command line wins) and --set NAME=VALUE (repeatable, later wins;
 *   file "set" values apply first, then the command line's).  The set is resolved with the
 *   patient (bcs_inputs_resolve_full): its stiffness rule gives E, nu, k0, k1, and
 *   patient.json records its name and hash (which enter the input hash, not the geometry
 *   hash: a cached mesh is shared between sets).  The set is fixed at plan/mesh time:
 *   `bcsplan solve DIR` uses DIR/params.json (re-run `bcsplan mesh` to change it).
 *
 * Every validation happens in bcs_inputs_parse / bcs_inputs_resolve, before anything is
 * written; errors are BCS_EINPUT with a message naming the field, the accepted range and
 * why.
 */
#ifndef BCS_PIPELINE_H
#define BCS_PIPELINE_H

#include "bcs_error.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"

/* ---- reference geometry (MODEL.md section 2) ---- */
#define BCS_REF_BREAST_RADIUS_MM 85.824
#define BCS_REF_CAVITY_RADIUS_MM 30.21096
#define BCS_REF_CENTRE_X_MM (-17.5) /* right breast */
#define BCS_REF_CENTRE_Y_MM 22.5
#define BCS_REF_CENTRE_Z_MM 35.5
#define BCS_REF_FIBRO_FRAC 0.30

/* Accepted ranges (why: see bcs_inputs.c messages). */
#define BCS_BREAST_VOLUME_MIN_CM3 100.0  /* plausible clinical range of breast volumes */
#define BCS_BREAST_VOLUME_MAX_CM3 3000.0
#define BCS_UNTIL_MAX_H (2.0 * 2688.0)   /* twice the calibrated 16 weeks */
#define BCS_UNTIL_MIN_H 1.0              /* the solver's first step is 0.25 h */
#define BCS_MAX_DT_MIN_H 0.01            /* 10 x the solver's smallest step (1e-3 h) */
#define BCS_CBVP_MIN_PCT 0.1             /* clinical floor (excisions are >= ~1 %) */
#define BCS_CAVITY_SEMI_MIN_MM 2.0       /* >= 2.5 of the mesher's smallest cavity elements (0.8 mm) */
#define BCS_AXES_RATIO_MAX 10.0          /* largest / smallest cavity semi-axis */
#define BCS_ROTATION_MAX_DEG 180.0       /* |cavity rotation angle| (half a turn) */

/* ---- raw patient values (as given, before resolution) ---- */
enum bcs_input_field {
  BCS_IN_CBVP = 1u << 0,
  BCS_IN_LOCATION = 1u << 1,
  BCS_IN_CLOCK = 1u << 2,
  BCS_IN_SIDE = 1u << 3,
  BCS_IN_DISTANCE = 1u << 4,
  BCS_IN_DEPTH = 1u << 5,
  BCS_IN_DENSITY = 1u << 6,
  BCS_IN_FIBRO = 1u << 7,
  BCS_IN_BREAST_VOLUME = 1u << 8,
  BCS_IN_CAVITY = 1u << 9,
  BCS_IN_AXES = 1u << 10,
  BCS_IN_FIDELITY = 1u << 11,
  BCS_IN_UNTIL = 1u << 12,
  BCS_IN_MAX_DT = 1u << 13,
  BCS_IN_INTACT = 1u << 14,
  BCS_IN_ROTATION = 1u << 15,
  BCS_IN_TIME_ORDER = 1u << 16
};

/* ---- geometry-import inputs (issue 13): options and patient-file keys ----
 *   --mesh FILE            "mesh": "FILE"
 *   --region NAME=T[,T]    "region": {"breast": 5, "chest": [7, 8], "clamp": [3, 4]}
 *   --units m|cm|mm        "units": "m"
 *   --clamp-plane P:N:TOL  "clamp_plane": "PX:PY:PZ:NX:NY:NZ:TOL", [7 numbers] or a list of them
 *   --fixed-region N|TAG   "fixed_region": "name" or tag
 *   --remesh               "remesh": true
 *   --surface FILE         "surface": "FILE"
 *   --cavity-surface FILE  "cavity_surface": "FILE"
 *   --chest-point X:Y:Z    "chest_point": [x, y, z] or "X:Y:Z" (also chest_normal,
 *                          cavity_centre)
 *   --cavity-semi-axes A[:B:C]  "cavity_semi_axes": [a, b, c], a number or "A:B:C"
 * A relative FILE in a patient file is relative to that file's folder (in a cohort design,
 * to the design's folder); patient.json records the file's absolute path ("mesh_file").
 * The command line overrides the file per option; --mesh / --surface replace both file keys
 * "mesh" and "surface", --cavity-centre or --cavity-semi-axes the file's "cavity_surface"
 * (and its own key), --cavity-surface both ellipsoid keys, --region NAME the file's region NAME, and
 * --clamp-plane (any number) the file's planes.  --export-mphtxt is an output, command line
 * only. */
enum bcs_import_field {
  BCS_IMP_MESH = 1u << 0,
  BCS_IMP_REGION_BREAST = 1u << 1, /* BCS_IMP_REGION_BREAST << (r - 1), r = 1 breast .. 4 clamp */
  BCS_IMP_REGION_CAVITY = 1u << 2,
  BCS_IMP_REGION_CHEST = 1u << 3,
  BCS_IMP_REGION_CLAMP = 1u << 4,
  BCS_IMP_UNITS = 1u << 5,
  BCS_IMP_CLAMP_PLANE = 1u << 6,
  BCS_IMP_FIXED_REGION = 1u << 7,
  BCS_IMP_REMESH = 1u << 8,
  BCS_IMP_SURFACE = 1u << 9,
  BCS_IMP_CAVITY_SURFACE = 1u << 10,
  BCS_IMP_CHEST_POINT = 1u << 11,
  BCS_IMP_CHEST_NORMAL = 1u << 12,
  BCS_IMP_CAVITY_CENTRE = 1u << 13,
  BCS_IMP_CAVITY_SEMI_AXES = 1u << 14
};
#define BCS_IMP_REGIONS (BCS_IMP_REGION_BREAST | BCS_IMP_REGION_CAVITY | BCS_IMP_REGION_CHEST | \
                         BCS_IMP_REGION_CLAMP)

typedef struct bcs_import_input {
  unsigned set;            /* bcs_import_field bits given */
  unsigned from_file;      /* bits that came from the patient file (named in messages) */
  char where[512];         /* the patient file (or "design row 3") the file bits came from */
  char mesh_file[1024];
  int region_tag[4];       /* --region breast|cavity|chest=TAG ([BCS_REGION_*]) */
  int clamp_tag;           /* --region clamp=TAG (physical surface group) */
  int region_nextra[5];    /* --region NAME=T1,T2,...: the tags after the first ([4] clamp) */
  int region_extra[5][15];
  double units_scale;      /* --units m|cm|mm: 1000 | 10 | 1; 0 = not given (mm, checked) */
  char units[8];
  int nplanes;             /* --clamp-plane PX:PY:PZ:NX:NY:NZ:TOL (repeatable, at most 6) */
  double plane[6][7];
  int fixed_tag;           /* --fixed-region TAG (gmsh volume group / COMSOL domain) */
  char fixed_name[64];     /* --fixed-region NAME (gmsh physical volume name) */
  int remesh;              /* --remesh: re-mesh the imported volume with gmsh */
  /* --surface FILE (parsed in inputs_surface.c, meshed by mesher/bcs_surface.h) */
  char surface_file[1024];
  char cavity_surface[1024];
  int have_chest_point, have_chest_normal, have_cavity_centre, have_cavity_axes;
  double chest_point[3], chest_normal[3];  /* --chest-point X:Y:Z, --chest-normal NX:NY:NZ */
  double cavity_centre[3], cavity_axes[3]; /* --cavity-centre X:Y:Z, --cavity-semi-axes A:B:C */
} bcs_import_input;

/* How an import option is named in messages: "--mesh", or "\"mesh\" (where)" when it came
 * from the patient file. */
const char *bcs_import_name(const bcs_import_input *imp, unsigned bit, char *buf, size_t n);
/* path made absolute (the working folder prepended to a relative one; "." components and
 * repeated slashes dropped, nothing resolved through the file system). */
int bcs_path_absolute(const char *path, char *out, size_t n, bcs_err *e);

typedef struct bcs_patient_input {
  unsigned set;       /* bcs_input_field bits of the values given */
  unsigned from_file; /* bits of values that came from the patient file (for messages) */
  double cbvp_pct;
  char location[16];  /* UOQ UIQ LOQ LIQ central */
  double clock_h;     /* [0, 12) */
  int side;           /* bcs_side */
  double distance_mm, depth_mm;
  char density;       /* 'A'..'D' */
  double fibro_pct;
  double breast_volume_cm3;
  int cavity_shape;   /* bcs_cavity_shape */
  double axes[3];
  char fidelity[24];
  double until_h, max_dt_h;
  int time_order; /* --time-order 1|2 */
  int intact;
  double rot_axis[3], rot_deg; /* --cavity-rotation X:Y:Z:DEG (axis as given, degrees) */
  /* model parameter set (not bcs_input_field bits) */
  char params[4096];             /* --params / "params": set name or file; "" = default */
  int params_from_file;          /* 1 if params came from the patient file */
  int noverrides;                /* --set / "set" overrides, applied in order (later wins) */
  bcs_param_override overrides[BCS_PS_MAX];
  bcs_import_input imp; /* geometry-import options (not bcs_input_field bits) */
} bcs_patient_input;

/* Empty input (nothing set). */
void bcs_patient_input_init(bcs_patient_input *in);

/* Read a patient file (JSON) into in (values are validated for type and range; keys not in
 * the list above, malformed JSON (with line and column) and contradictory pairs fail). */
int bcs_patient_input_read_file(const char *path, bcs_patient_input *in, bcs_err *e);

/* The same from an already parsed JSON object (a json_object *, not consumed): where names
 * the source in messages (a file name, or e.g. "design row 3"), path (may be NULL) is the
 * file that relative "params" file paths are relative to (its folder). */
int bcs_patient_input_from_json(const void *obj, const char *where, const char *path,
                                bcs_patient_input *in, bcs_err *e);
/* 1 if key is a patient-file key (the list above, "params" and "set" included). */
int bcs_patient_key_known(const char *key);

/* Resolve raw values into a complete patient (defaults, centre, size, fit, parameter set,
 * material under the set's stiffness rule).  ps (may be NULL) receives the resolved set. */
int bcs_inputs_resolve_full(const bcs_patient_input *in, bcs_patient *p, bcs_paramset *ps,
                            bcs_err *e);
/* The same with the parameter set already resolved: ps must be the result of
 * bcs_paramset_resolve(in->params, in->overrides) (callers resolving many patients of one
 * set, e.g. a cohort's validation, resolve it once). */
int bcs_inputs_resolve_with_set(const bcs_patient_input *in, const bcs_paramset *ps,
                                bcs_patient *out, bcs_err *e);
/* bcs_inputs_resolve_full without the set. */
int bcs_inputs_resolve(const bcs_patient_input *in, bcs_patient *p, bcs_err *e);

/* Largest CBVP (%) whose cavity fits at the location of in (same shape, breast volume,
 * direction and distance/depth rules as bcs_inputs_resolve; in->cbvp_pct is ignored).
 * Returns 0 in *cbvp_pct when nothing fits there. */
int bcs_inputs_largest_cbvp(const bcs_patient_input *in, double *cbvp_pct, bcs_err *e);

/* ---- geometry helpers (exposed for tests and cohorts) ---- */

/* Parse "H:MM" (H 1..12 or 0, MM 00..59) or "H" into decimal hours in [0, 12). */
int bcs_parse_clock(const char *s, double *hours);
/* A rotation given by three angles (degrees) about the axes of a sequence, in the convention
 * of scipy's Rotation.from_euler: "xyz" lower case is extrinsic (R = Rz(c) Ry(b) Rx(a)),
 * "XYZ" upper case intrinsic (R = Rx(a) Ry(b) Rz(c)); proper Euler sequences ("zxz") too.
 * Writes the same rotation as a unit axis and an angle in 0..180 degrees (the identity:
 * axis z, angle 0).  Returns 0 (writing nothing) for an invalid sequence. */
int bcs_euler_sequence_valid(const char *seq);
int bcs_euler_to_axis_angle(const char *seq, const double deg[3], double axis[3],
                            double *angle_deg);
/* Clock of a quadrant bisector for a side; -1 for "central" or an unknown name. */
double bcs_quadrant_clock(const char *quadrant, int side);
/* Unit direction in the chest-wall plane of a clock position: (sin th, cos th). */
void bcs_clock_direction(double hours, double dir[2]);
/* Largest distance from the origin of a point of the axis-aligned ellipsoid with centre c
 * and semi-axes s (exact up to rounding; a sphere when s[0] = s[1] = s[2]). */
double bcs_ellipsoid_max_distance(const double c[3], const double s[3]);
/* Smallest clearance (mm) of the cavity to the skin (hemisphere radius R) and the
 * chest-wall plane z = 0; the cavity fits iff this is >= BCS_TISSUE_MARGIN_MM. */
double bcs_cavity_clearance(double R, const double c[3], const double s[3]);
/* The same for the rotated ellipsoid {c + Q diag(s) u : |u| <= 1} (Q row-major, see
 * bcs_rotation_matrix), exact: the skin clearance is R minus the largest distance of the
 * axis-aligned ellipsoid centred at Q^T c, the chest-wall clearance c_z - |diag(s) Q^T e_z|. */
double bcs_cavity_clearance_rotated(double R, const double c[3], const double s[3],
                                    const double Q[9]);

/* ---- command line ---- */
enum bcs_command {
  BCS_CMD_NONE = 0,
  BCS_CMD_PLAN,
  BCS_CMD_MESH,
  BCS_CMD_SOLVE,
  BCS_CMD_REPORT,
  BCS_CMD_STIFFNESS,
  BCS_CMD_HELP,
  BCS_CMD_VERSION
};

typedef struct bcs_cli {
  int command;             /* bcs_command */
  char dir[4096];          /* run folder (--out DIR, or the DIR of solve/report) */
  char patient_file[4096]; /* "" if none */
  int verbose;             /* -v / --verbose: let the stages print details */
  /* solve only (plan/mesh put these into the patient) */
  int resume;
  int has_until, has_max_dt, has_fidelity, has_time_order;
  double until_h, max_dt_h;
  int time_order;
  char fidelity[24];
  /* plan/mesh: the resolved parameter set (written to DIR/params.json by the driver) */
  bcs_paramset params;
  /* plan/mesh: the geometry-import options (issue 13), command line merged over the patient
   * file's keys (bcs_import_input above); the driver reads and validates the files
   * (mesher/bcs_mesher.h bcs_mesh_import, mesher/bcs_surface.h) before writing */
  bcs_import_input imp;
  char export_mphtxt[1024]; /* plan/mesh --export-mphtxt FILE: the run's mesh as COMSOL text */
  double cavity_rot_axis[3], cavity_rot_deg; /* --cavity-rotation with --surface */
} bcs_cli;

/* --surface options (inputs_surface.c): 1 if name is one of them; parse one (val as text;
 * shown: how the option is named in messages, e.g. "--chest-point" or "\"chest_point\"
 * (p.json)") into imp; check their combination once all options are read (merged: the
 * patient values, merged->imp the import options; the cavity rotation of a --surface cavity
 * moves into rot_axis / rot_deg). */
int bcs_surface_option_known(const char *name);
int bcs_surface_option(bcs_import_input *imp, const char *name, const char *val,
                       const char *shown, bcs_err *e);
int bcs_surface_inputs_check(bcs_patient_input *merged, double rot_axis[3], double *rot_deg,
                             bcs_err *e);
/* Every combination rule of the import options with each other and with the patient values
 * (bcs_surface_inputs_check and the --mesh rules), as `bcsplan plan` applies them before
 * reading any file; used by the command line and by cohort validation. */
int bcs_import_inputs_check(bcs_patient_input *merged, double rot_axis[3], double *rot_deg,
                            bcs_err *e);

/* Parse argv (argv[0] is the program).  For plan and mesh, p receives the resolved patient
 * (file values overridden by options) and cli->params the resolved parameter set; for
 * solve/report only cli is filled (p untouched).
 * Nothing is written.  Returns BCS_OK or BCS_EINPUT (message names the option). */
int bcs_inputs_parse(int argc, char **argv, bcs_cli *cli, bcs_patient *p, bcs_err *e);

/* The --help text. */
const char *bcs_usage(void);

#endif
