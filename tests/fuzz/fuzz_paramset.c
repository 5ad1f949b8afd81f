/* fuzz_paramset.c - libFuzzer target: a user's parameter-set file (`--params FILE`, which may
 * "extends" a named set of data/params), through bcs_paramset_resolve as bcsplan calls it,
 * with one --set override so the override path runs too.  A set that resolves must carry a
 * finite value for every parameter it lists. */
#include <math.h>

#include "bcs_paramset.h"
#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n) {
  static bcs_paramset ps;
  char path[512];
  fz_write("user-set.json", data, n, path, sizeof path);
  bcs_param_override ov;
  bcs_err e;
  bcs_err_clear(&e);
  int nov = bcs_param_override_parse("tau_lp=0.2", "--set", &ov, &e) == BCS_OK ? 1 : 0;
  bcs_err_clear(&e);
  int rc = bcs_paramset_resolve(path, &ov, nov, &ps, &e);
  if (rc != BCS_OK) {
    if (!e.msg[0]) abort();
    return 0;
  }
  for (int i = 0; i < ps.n; i++)
    if (!isfinite(ps.v[i].value)) abort();
  return 0;
}
