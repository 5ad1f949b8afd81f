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
  char fidelity[24];          /* coarse | standard | fine, optional "-p2" suffix */
  /* resolved geometry */
  double breast_radius_mm;    /* hemisphere radius */
  double cavity_volume_mm3;
  double semi_axes_mm[3];     /* cavity semi-axes along its local x,y,z (sphere: all r) */
  double centre_mm[3];        /* cavity centre */
  /* resolved material (rule of mixtures, MODEL.md section 5) */
  double E_MPa, nu, k0_MPa, k1_MPa;
  /* simulation controls */
  double until_h;             /* end time, default 2688 h (16 weeks) */
  double max_dt_h;            /* user cap on the time step, default 0 = automatic */
  int intact;                 /* 1: no cavity (intact breast) */
} bcs_patient;

/* The reference patient of MODEL.md section 2 (fully resolved). */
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
/* Set fibro_frac, birads, E_MPa (rule of mixtures, MODEL.md section 5), nu = 0.49, k0, k1. */
void bcs_patient_set_material(bcs_patient *p, double fibro_frac);
/* Parse a JSON file with json-c; *obj receives a json_object * (release with
 * json_object_put).  Malformed JSON fails with status `code` and "path:line:col: ...". */
int bcs_json_read_file(const char *path, int code, void **obj, bcs_err *e);

#endif
