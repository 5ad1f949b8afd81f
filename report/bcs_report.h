/* bcs_report.h - the clinical report stage (issue 5).
 *
 * bcs_report_run reads only the run folder DIR (patient.json, params.json, mesh.h5, mesh.json,
 * fields.h5, curves.csv, solve.json) plus bcsplan's data folder (BCS_DATA_DIR at compile time, the
 * environment variable BCS_DATA_DIR overrides it: cavity_contraction_human.csv,
 * cbvp_limits.csv, porcine_histology.csv, clinical_reference.csv) and writes, atomically:
 *   DIR/report.json   every metric (units in the key names), risk summary, run facts
 *   DIR/metrics.csv   the scalar metrics, one per row: metric,value,unit
 *   DIR/report.html   self-contained page (inline CSS, images as data: URIs, no scripts)
 *   DIR/figures/NAME.png the same pictures as files
 * Output is deterministic: it depends only on the input files (no clock, no host names), and
 * names files, never folders: no absolute path of the run or data folder appears in it.
 *
 * Model: params.json (the resolved parameter set: name, base, hash, overrides, warnings) is
 * shown as "model: NAME" with each override; absent (run folders that predate parameter
 * sets): "parameter set: unknown".  The risk summary says whether its predictions come from a
 * calibrated set (harbin2023, harbin2025) or an uncalibrated one (cbm2023-code, unknown).
 * The predictions are compared with the calibration targets (V/V0 at 168, 384, 672 h), the
 * porcine histology (centre rho, phi at 1, 4, 16 weeks, within 1 SD or not) and the published
 * centre-rho peak (data/published_model_values.csv; without a usable row rho_centre_peak the
 * report warns and omits that comparison); every data file is cited by file name and source.
 *
 * Missing or incomplete inputs: patient.json is required (BCS_ESTATE otherwise), and so is at
 * least one of curves.csv or mesh.h5 + fields.h5 (BCS_ESTATE "nothing to report"). Anything
 * else missing, unreadable or truncated (solve.json, fields.h5, a truncated last row of
 * curves.csv, a status "partial" in solve.json, an end time before 4 weeks) gives a report
 * marked "partial": true with the reasons listed, and bcs_report_run returns BCS_OK.
 *
 * Surface metrics (MODEL.md section 7) are measured against the intact breast
 * x_intact = X + u_intact (fields.h5 /intact/u; if absent: the reference configuration, with a
 * warning).  The skin is the triangles tagged BCS_FACE_SKIN; tri6 are split into 4 linear
 * triangles through their edge nodes.  Inward displacement w = -(x - x_intact) . n_intact at
 * every skin node, n_intact the area-weighted average of the outward normals of the intact
 * skin triangles around the node; w is interpolated linearly within each intact triangle and
 * areas and dent volume are exact integrals of that interpolant over the intact skin.
 */
#ifndef BCS_REPORT_H
#define BCS_REPORT_H

#include <stdint.h>

#include "bcs_error.h"
#include "bcs_mesh.h"

/* ---- the stage ---- */

typedef struct bcs_report_summary {
  int partial;           /* 1 if the report is marked partial */
  char risk[16];         /* "low" | "moderate" | "high" | "unknown" */
  char reasons[1024];    /* why partial (semicolon separated), "" if complete */
  char model[128];       /* parameter set of the run (params.json "name"), "unknown" if absent */
  int calibrated;        /* 1 if it is a calibrated set with no overridden value */
} bcs_report_summary;

/* Write the report of run folder dir. */
int bcs_report_run(const char *dir, bcs_err *e);
/* Same, and fill s (may be NULL) with the outcome for the driver. */
int bcs_report_run_summary(const char *dir, bcs_report_summary *s, bcs_err *e);

/* ---- metric building blocks (pure functions on arrays; exposed for tests) ---- */

/* Linear triangulation of the faces tagged `tag` of m: skin nodes (global indices) and
 * triangles over local skin-node indices, outward orientation kept. */
typedef struct bcs_skin {
  int64_t nn;     /* number of skin nodes */
  int64_t *node;  /* [nn] global node index, increasing */
  int64_t nt;     /* number of linear triangles */
  int64_t *tri;   /* [3*nt] local indices into node[] */
} bcs_skin;
int bcs_skin_extract(const bcs_mesh *m, int tag, bcs_skin *s, bcs_err *e);
void bcs_skin_free(bcs_skin *s);

/* Area of the part of the linear triangle x[9] where the linear interpolant of w[3] exceeds
 * t (exact). */
double bcs_tri_area_above(const double x[9], const double w[3], double t);
/* Integral of max(w, 0) of the linear interpolant of w[3] over the triangle x[9] (exact). */
double bcs_tri_positive_integral(const double x[9], const double w[3]);
/* Clock position (decimal hours in [0,12)) of a point (x, y) seen by the surgeon facing the
 * patient (MODEL.md section 2: 12 = +y superior, 3 = +x towards the patient's left). */
double bcs_clock_hours(double x, double y);
/* Quadrant name of a point (x, y) for a side (bcs_side): "UOQ" "UIQ" "LOQ" "LIQ" (upper if
 * y >= 0; outer = x < 0 on a right breast, x > 0 on a left one, x = 0 counts as inner). */
const char *bcs_quadrant_of(double x, double y, int side);
/* Linear interpolation of v(t) at tq over increasing t[n]; BCS_EINPUT if tq is outside
 * [t[0], t[n-1]] (more than 1e-9 h). */
int bcs_interp_linear(const double *t, const double *v, int n, double tq, double *out,
                      bcs_err *e);
/* Volume (mm^3) of the elements of m whose region flag is set in region_mask (bit r for
 * region r) at positions X + u (u may be NULL): tet4 exactly; tet10 as the 8 straight
 * sub-tetrahedra through the edge nodes. */
double bcs_mesh_region_volume(const bcs_mesh *m, const double *u, unsigned region_mask);

/* Surface metrics at one time.  Distances in mm, areas cm^2, volumes cm^3. */
typedef struct bcs_surface_metrics {
  double time_h;
  double max_inward_mm;           /* largest inward displacement (dent depth), >= node values */
  int64_t max_inward_node;        /* global node index */
  double max_inward_x_mm[3];      /* its intact position */
  double max_inward_clock_h;      /* clock position of that point (NaN within 1 mm of axis) */
  char max_inward_quadrant[8];    /* quadrant of that point ("" near the axis) */
  double max_inward_dist_nipple_mm; /* straight-line distance to the intact nipple */
  double max_inward_dist_axis_mm;   /* distance from the nipple axis (x = y = 0) */
  double area_inward_gt_1mm_cm2, area_inward_gt_2mm_cm2;
  double dent_volume_cm3;         /* integral of max(w, 0) over the intact skin */
  double net_inward_volume_cm3;   /* integral of w (inward minus outward) */
  int64_t nipple_node;            /* skin node nearest (0,0,R) in the reference */
  double nipple_disp_mm[3];       /* x - x_intact at the nipple */
  double nipple_disp_mag_mm;      /* |nipple_disp| */
  double nipple_frontal_mag_mm;   /* |(dx, dy)| : frontal-plane part (as in the BRA) */
  double breast_volume_intact_cm3, breast_volume_cm3, breast_volume_change_pct; /* regions 1+2 */
  int have_distance;              /* RMS / Hausdorff computed (CGAL shim present) */
  double surface_rms_mm, surface_hausdorff_mm;
  /* frontal view: projection on the x-y plane, seen from the front (+z) */
  double frontal_nipple_dx_mm;    /* + towards the patient's left (+x) */
  double frontal_nipple_dy_mm;    /* + superior (+y) */
  double frontal_nipple_lateral_mm; /* + lateral (away from the midline for this side) */
  double lower_contour_intact_y_mm, lower_contour_y_mm, lower_contour_shift_mm; /* min y */
  double projected_area_intact_cm2, projected_area_cm2, projected_area_diff_cm2;
} bcs_surface_metrics;

/* Surface metrics of deformation u (X + u) against the intact state u_intact (NULL = zero)
 * on mesh m; R is the breast radius (nipple at (0,0,R) in the reference; R <= 0: the skin
 * node of largest z), side a bcs_side.  Projected areas are rasterised with cairo at
 * `raster_mm` per pixel (<= 0: 0.1 mm). */
int bcs_surface_metrics_compute(const bcs_mesh *m, const bcs_skin *skin, const double *u_intact,
                                const double *u, double R, int side, double raster_mm,
                                bcs_surface_metrics *out, bcs_err *e);

/* The chest-wall frame of an imported breast (issue 13): the skin's open rim (its edges used
 * by one skin triangle) lies on the chest-wall plane.  origin = the rim's length-weighted
 * centroid, normal = the rim loop's vector area (Newell), turned towards the skin; Q (row-
 * major, x_global = origin + Q x_local) is the smallest rotation taking +z to that normal, so
 * x_local = Q^T (x - origin) is the parametric breast's frame (chest wall z = 0, nipple axis
 * +z) for a breast given in a rigidly moved frame whose chest wall was tilted (the in-plane
 * directions, 12 o'clock = +y, follow the file's own axes through that rotation).  Returns 0
 * and leaves origin 0, Q = I when the skin has no rim. */
int bcs_chest_frame(const bcs_mesh *m, const bcs_skin *skin, double origin[3], double Q[9]);

/* Area (mm^2) of the union of the x-y projections of the triangles tri[3*nt] over points
 * p[3*n], rasterised at `px_mm` per pixel (pixel-centre sampling, no antialiasing). */
int bcs_projected_area(const double *p, int64_t n, const int64_t *tri, int64_t nt, double px_mm,
                       double *area, bcs_err *e);

/* Base64 (RFC 4648, with padding) of n bytes; returns a malloc'd NUL-terminated string. */
char *bcs_base64(const unsigned char *data, size_t n);

#endif
