/* bcs_paramset.h - named parameter sets as data (MODEL.md section 5; issue 8).
 *
 * Every model constant lives in a parameter-set file, BCS_DATA_DIR/params/NAME.json (the
 * environment variable BCS_DATA_DIR overrides the compiled-in data folder):
 *   harbin2023 (the default), harbin2025, cbm2023-code.
 * File layout:
 *   {"name": "harbin2023", "title": "...", "description": "...",
 *    "extends": "harbin2023",                       (optional: a named set; only differences)
 *    "stiffness": {"rule": "mixture"|"fixed", "formula": "...", "source": "..."},
 *    "parameters": {
 *      "t_rho": {"value": 2.33548e-7, "unit": "MPa mm^3/cell", "source": "...", "description": "..."},
 *      "K_phi_rho": {"derived": "rho_phys * p_phi / d_phi - 1", "unit": "1", "source": "..."},
 *      "t_rho": 3e-7                                (shorthand: value only, unit inherited)
 *    }}
 * A parameter is either a value or a formula ("derived") over other parameters: numbers,
 * parameter names, + - * / ^ (right-associative, above unary minus), parentheses.  Formulas
 * are evaluated in dependency order after every layer and override is applied, so changing
 * p_phi re-derives K_phi_rho unless something set K_phi_rho explicitly.  A unit given in a
 * layer that extends a set must equal the inherited unit (no conversion is done).
 *
 * Stiffness rule: "mixture" (E = (1 - f) E_fat + f E_fibro, k0 = E/(2(1+nu)),
 * k1 = E/(3(1-2nu)); k0 and k1 are then not parameters of the set) or "fixed" (parameters k0
 * and k1, the same for every patient; E_fat, E_fibro and nu have no effect).
 *
 * Resolution order (later wins): the named set chain (root first), a user's file that
 * "extends" a named set, the patient file's "set", the command line's --set.  Every value
 * is then validated (BCS_EINPUT naming the parameter, the accepted range and why):
 * non-finite values, negative rates/diffusivities/production/decay constants, non-positive
 * saturation constants (K_*), time constants (tau_*) and reference values, the dead zone
 * (lp_lo in (0, 1), lp_hi > 1), nu in (0, 0.5), and Delta / D_rho_chemo other than 0 (not
 * implemented).  Values outside the published calibration ranges
 * (BCS_DATA_DIR/params/calibration_ranges.json) are allowed and produce warnings.
 *
 * Resolved set on disk, DIR/params.json (written by the inputs stage; %.17g, exact):
 *   {"name": "harbin2023" | "<user file base name>", "base": "<named set it is built on>",
 *    "hash": "<16 hex>", "stiffness": {"rule": "mixture", "formula": "...", "source": "..."},
 *    "overrides": [{"name": "t_rho", "value": 3e-7, "origin": "--set"|"patient file"|"<file>"}],
 *    "warnings": ["..."],
 *    "parameters": {"t_rho": {"value": ..., "unit": "...", "origin": "harbin2023"|"derived"|
 *                   "--set"|"patient file"|"<file>", "source": "...", "formula": "..."}, ...}}
 * "origin" is "derived" for a value computed from its formula (then "formula" is present),
 * else the layer that set it.  "overrides" lists each parameter changed after the named set
 * (by a user file, the patient file or --set) once, with its final value.  "hash" is the
 * 64-bit FNV-1a hash of the canonical text of the stiffness rule and every resolved value
 * (names and values, not origins): equal hashes = the same model.
 */
#ifndef BCS_PARAMSET_H
#define BCS_PARAMSET_H

#include "bcs_error.h"
#include "bcs_kernels.h"
#include "bcs_patient.h"

#define BCS_PARAMS_DEFAULT "harbin2023"
#define BCS_PARAMS_REF_FIBRO 0.30 /* reference patient's fibroglandular fraction (MODEL.md 2, 5) */

#define BCS_PS_MAX 64       /* parameters of a set */
#define BCS_PS_NAMELEN 32   /* parameter name */
#define BCS_PS_SETNAME 128  /* set / origin name */
#define BCS_PS_TEXT 320     /* unit, source, formula */
#define BCS_PS_WARN_MAX 16
#define BCS_PS_WARNLEN 400

typedef struct bcs_ps_value {
  char name[BCS_PS_NAMELEN];
  double value;
  char unit[BCS_PS_NAMELEN];
  char origin[BCS_PS_SETNAME]; /* set name, "derived", "--set", "patient file", user file */
  char source[BCS_PS_TEXT];
  char formula[BCS_PS_TEXT];   /* non-empty iff derived */
  int derived;                 /* 1: value computed from formula */
} bcs_ps_value;

/* One single-value override (--set NAME=VALUE, patient file "set"). */
typedef struct bcs_param_override {
  char name[BCS_PS_NAMELEN];
  double value;
  char origin[BCS_PS_SETNAME]; /* "--set", "patient file", or a user file's name */
} bcs_param_override;

typedef struct bcs_paramset {
  char name[BCS_PS_SETNAME];  /* named set, or the base name of the user's file */
  char base[BCS_PS_SETNAME];  /* the named set it is built on (itself for a named set) */
  unsigned long long hash;
  bcs_material_rule rule;     /* stiffness rule (bcs_patient.h) */
  char rule_formula[BCS_PS_TEXT], rule_source[BCS_PS_TEXT];
  int n;                      /* parameters present, in the fixed canonical order */
  bcs_ps_value v[BCS_PS_MAX];
  int noverrides;
  bcs_param_override ov[BCS_PS_MAX];
  int nwarnings;
  char warnings[BCS_PS_WARN_MAX][BCS_PS_WARNLEN];
} bcs_paramset;


/* 1 if a --params / "params" value names a file (it has a '/' or ends in .json), 0 if it
 * names a set of the data folder. */
int bcs_paramset_is_file_spec(const char *spec);

/* Parse "NAME=VALUE" (text of --set) into o, origin copied.  Fails (BCS_EINPUT) for a missing
 * '=', an unknown name (with the nearest known name) or a value that is not a finite number. */
int bcs_param_override_parse(const char *text, const char *origin, bcs_param_override *o,
                             bcs_err *e);
/* Same check for a name and number given separately (patient file "set"). */
int bcs_param_override_make(const char *name, double value, const char *origin,
                            bcs_param_override *o, bcs_err *e);

/* Load a set by name (letters, digits, '-', '_', '.'; BCS_DATA_DIR/params/NAME.json) or by
 * file path (contains '/' or ends in ".json"), apply the overrides in order (later wins),
 * derive, validate, compute the calibration-range warnings and the hash.  NULL or "" spec =
 * BCS_PARAMS_DEFAULT.  Errors: BCS_EINPUT (bad file or values; message names the parameter,
 * the accepted range and why), BCS_EIO (a named set's file cannot be read). */
int bcs_paramset_resolve(const char *spec, const bcs_param_override *ov, int nov,
                         bcs_paramset *ps, bcs_err *e);

/* Value of a parameter (NaN if the set does not have it, e.g. k0 under the mixture rule). */
double bcs_paramset_get(const bcs_paramset *ps, const char *name);
/* Entry of a parameter, NULL if absent. */
const bcs_ps_value *bcs_paramset_find(const bcs_paramset *ps, const char *name);

/* E, nu, k0, k1 for fibroglandular fraction f under the set's stiffness rule (any output may
 * be NULL).  Mixture: the rule of mixtures; fixed: k0, k1 of the set, E and nu from them. */
void bcs_paramset_stiffness(const bcs_paramset *ps, double f, double *E, double *nu,
                            double *k0, double *k1);

/* Fill every field of p from the set; k0, k1 from the stiffness rule at fraction f. */
int bcs_paramset_to_params(const bcs_paramset *ps, double f, bcs_params *p, bcs_err *e);

/* DIR/params.json (atomic: temporary file + rename). */
int bcs_paramset_write_json(const bcs_paramset *ps, const char *path, bcs_err *e);
/* Read a resolved set back (exact values); the hash is recomputed and must match, the
 * values are validated again.  Errors are BCS_ESTATE (a damaged run folder). */
int bcs_paramset_read_json(const char *path, bcs_paramset *ps, bcs_err *e);

/* The set of a run folder: DIR/params.json, or (old run folders without it) the default set
 * BCS_PARAMS_DEFAULT, said on stderr when verbose.  If expect_hash != 0 (patient.json's
 * params_hash) it must equal the set's hash (BCS_ESTATE otherwise). *from_file (may be NULL)
 * = 1 if DIR/params.json was read. */
int bcs_paramset_for_run(const char *dir, unsigned long long expect_hash, int verbose,
                         bcs_paramset *ps, int *from_file, bcs_err *e);

/* A named set without overrides as bcs_params, k0/k1 from its rule at the reference
 * fraction f = 0.30 (tests and benchmarks: "cbm2023-code" gives the constants of the
 * 2023 public code snapshot). */
int bcs_params_named(const char *name, bcs_params *p, bcs_err *e);

/* Evaluate a formula with the parameters of ps as variables (for tests and tools). */
int bcs_paramset_eval(const bcs_paramset *ps, const char *formula, double *value, bcs_err *e);

#endif
