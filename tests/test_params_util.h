/* test_params_util.h - the parameter set a test was written for.
 *
 * The kernel, transport, mechanics and healing tests were written against the constants of
 * the 2023 public code snapshot; they pin that set ("cbm2023-code", data/params) so that each
 * keeps checking what it was written to check.  k0, k1 are the set's fixed values
 * (0.006375, 0.31666667 MPa).
 */
#ifndef TEST_PARAMS_UTIL_H
#define TEST_PARAMS_UTIL_H

#include <stdio.h>
#include <stdlib.h>

#include "bcs_paramset.h"

/* Fill p with the cbm2023-code set; exits the test binary if the data file cannot be read. */
static inline void test_params_cbm2023(bcs_params *p) {
  bcs_err e;
  bcs_err_clear(&e);
  if (bcs_params_named("cbm2023-code", p, &e)) {
    fprintf(stderr, "test_params_cbm2023: %s\n", e.msg);
    exit(1);
  }
}

#endif
