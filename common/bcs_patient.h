/* bcs_patient.h - the resolved patient description passed from the input stage to the
 * mesher and solver (and written to DIR/patient.json).  All lengths mm, volumes mm^3,
 * moduli MPa.  Filled by bcs_inputs_* in pipeline/; read back by bcs_patient_read_json.
 */
#ifndef BCS_PATIENT_H
#define BCS_PATIENT_H

#include "bcs_error.h"

enum bcs_side { BCS_SIDE_RIGHT = 0, BCS_SIDE_LEFT = 1 };
enum bcs_cavity_shape { BCS_CAVITY_SPHERE = 0, BCS_CAVITY_ELLIPSOID = 1 };

#define BCS_TISSUE_MARGIN_MM 3.0 /* minimum tissue between cavity and skin / chest wall */

typedef struct bcs_patient {
  /* as given / defaulted */
  double cbvp_pct;            /* cavity / breast volume, percent */
  int side;                   /* bcs_side */
  char location[16];          /* "UOQ","UIQ","LOQ","LIQ","central","clock","reference" */
  double clock_h;             /* clock position, decimal hours in [0,12) (resolved) */
  double distance_mm;         /* cavity centre distance from the nipple axis (resolved) */
  double height_mm;           /* cavity centre height above the chest-wall plane (resolved) */
  double depth_mm;            /* centre depth below the skin along the radius (resolved) */
  char birads;                /* 'A'..'D', band of fibro_frac */
  double fibro_frac;          /* fibroglandular fraction f in [0,1] */
  double breast_volume_mm3;   /* including the cavity */
  int cavity_shape;           /* bcs_cavity_shape */
  double axes_ratio[3];       /* A:B:C as given (ellipsoid), scaled to the volume */
  char fidelity[24];          /* quick | coarse | standard | fine, optional "-p2" suffix;
                               * or radial (the reduced model, no mesh, no mechanics) */
  /* resolved geometry */
  double breast_radius_mm;    /* hemisphere radius */
  double cavity_volume_mm3;
  double semi_axes_mm[3];     /* cavity semi-axes along its local x,y,z (sphere: all r) */
  double centre_mm[3];        /* cavity centre */
  /* resolved material (the parameter set's stiffness rule, MODEL.md section 5) */
  double E_MPa, nu, k0_MPa, k1_MPa;
  /* simulation controls */
  double until_h;             /* end time, default 2688 h (16 weeks) */
  double max_dt_h;            /* user cap on the time step, default 0 = automatic */
  int time_order;             /* 1 backward Euler (default), 2 BDF2 (--time-order); written to
                               * patient.json only when 2, so default folders keep their hash */
  int intact;                 /* 1: no cavity (intact breast) */
  /* model parameter set (solver/bcs_paramset.h); "" / 0 in run folders from before sets */
  char params_name[128];      /* named set or the user's file name */
  unsigned long long params_hash; /* hash of the resolved set (enters input_hash) */
  /* cavity rotation about its centre, axis-angle (--cavity-rotation): the cavity is the
   * ellipsoid {c + Q D u : |u| <= 1}, D = diag(semi_axes_mm), Q = rotation by
   * cavity_rot_deg about the unit axis cavity_rot_axis.  Axis-aligned: deg 0 and axis
   * (0, 0, 0) (then patient.json and the geometry hash are those of an unrotated cavity). */
  double cavity_rot_axis[3];
  double cavity_rot_deg;      /* [-180, 180] */
  /* imported volume mesh (--mesh FILE); "" for the parametric breast.  Then the geometry
   * fields above describe the imported mesh (bcsplan's import fills them): breast_radius_mm
   * is the radius of the hemisphere of the same volume, semi_axes_mm the radius of the
   * sphere of the cavity's volume, centre_mm the cavity's centroid. */
  char mesh_file[1024];
  unsigned long long mesh_hash; /* hash of the imported mesh's arrays (geometry hash) */
} bcs_patient;

/* Rotation matrix Q (row-major, x_global = Q x_local) of deg degrees about axis (need not be
 * unit; identity if deg == 0 or the axis is zero). */
void bcs_rotation_matrix(const double axis[3], double deg, double Q[9]);
/* The cavity's frame Q of p (identity when axis-aligned). */
void bcs_patient_cavity_frame(const bcs_patient *p, double Q[9]);

/* Stiffness rule of a parameter set (MODEL.md section 5), filled from the set by
 * solver/bcs_paramset.h:
 *   fixed = 0: rule of mixtures E = (1 - f) E_fat + f E_fibro, k0 = E/(2(1 + nu)),
 *              k1 = E/(3(1 - 2 nu));
 *   fixed = 1: k0, k1 the same for every patient; E, nu follow from them by the isotropic
 *              relations E = 9 k1 k0/(3 k1 + k0), nu = (3 k1 - 2 k0)/(2 (3 k1 + k0)). */
typedef struct bcs_material_rule {
  int fixed;
  double E_fat, E_fibro, nu; /* MPa, MPa, 1 (mixture) */
  double k0, k1;             /* MPa (fixed) */
} bcs_material_rule;
/* E, nu, k0, k1 (MPa) of fibroglandular fraction f under rule r (outputs may be NULL). */
void bcs_material_rule_eval(const bcs_material_rule *r, double f, double *E, double *nu,
                            double *k0, double *k1);
/* The default set's rule (harbin2023), read from BCS_DATA_DIR/params/harbin2023.json (env
 * BCS_DATA_DIR overrides the compiled-in folder): used by bcs_patient_reference. */
int bcs_material_rule_default(bcs_material_rule *r, bcs_err *e);

/* The reference patient of MODEL.md section 2 (fully resolved; material: f = 0.30 under the
 * default set's stiffness rule (bcs_material_rule_default); NaN moduli if that file cannot
 * be read, which bcs_patient_write_json then refuses). */
void bcs_patient_reference(bcs_patient *p);

/* JSON round trip of the resolved patient (DIR/patient.json). */
int bcs_patient_write_json(const bcs_patient *p, const char *path, bcs_err *e);
int bcs_patient_read_json(bcs_patient *p, const char *path, bcs_err *e);

/* 64-bit hash of the geometry-relevant fields (mesh cache key). */
unsigned long long bcs_patient_geometry_hash(const bcs_patient *p);

/* Added by the inputs stage (implemented in bcs_patient.c):
 * 64-bit hash of every field (the "input_hash" of patient.json; equal iff the canonical
 * %.17g text of all fields is equal). */
unsigned long long bcs_patient_input_hash(const bcs_patient *p);
/* 1 if s is a fidelity level: coarse | standard | fine, optionally with suffix "-p2". */
int bcs_fidelity_valid(const char *s);
/* BI-RADS band letter of a fibroglandular fraction f (A < 0.25 <= B <= 0.50 < C <= 0.75 < D). */
char bcs_birads_band(double f);
/* Set fibro_frac, birads and E_MPa, nu, k0_MPa, k1_MPa under the stiffness rule r. */
void bcs_patient_set_material(bcs_patient *p, double fibro_frac, const bcs_material_rule *r);
/* Parse a JSON file with json-c; *obj receives a json_object * (release with
 * json_object_put).  Malformed JSON fails with status `code` and "path:line:col: ...". */
int bcs_json_read_file(const char *path, int code, void **obj, bcs_err *e);

#endif
