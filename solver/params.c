/* params.c - helpers on bcs_params.  No model constant lives here: every value comes from a
 * parameter-set file (data/params/NAME.json) through bcs_paramset.h (bcs_params_named,
 * bcs_paramset_to_params). */
#include "bcs_kernels.h"

void bcs_params_set_stiffness(bcs_params *p, double E, double nu) {
  p->k0 = E / (2.0 * (1.0 + nu));       /* shear modulus */
  p->k1 = E / (3.0 * (1.0 - 2.0 * nu)); /* bulk modulus */
}
