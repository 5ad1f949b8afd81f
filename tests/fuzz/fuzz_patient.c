/* fuzz_patient.c - libFuzzer target: the patient file (`bcsplan plan FILE`), read with
 * bcs_patient_input_read_file and, when that accepts it, resolved with the parameter set
 * (bcs_inputs_resolve_full), as bcs_inputs_parse does.  Any input must give BCS_OK or an
 * error with a message; a crash, a sanitizer report or an OK without a complete patient is a
 * finding. */
#include <math.h>

#include "bcs_pipeline.h"
#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n) {
  static bcs_patient_input in;
  static bcs_paramset ps;
  char path[512];
  fz_write("patient.json", data, n, path, sizeof path);
  bcs_patient_input_init(&in);
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_patient_input_read_file(path, &in, &e);
  if (rc != BCS_OK) {
    if (!e.msg[0]) abort(); /* an error must say what is wrong */
    return 0;
  }
  bcs_patient p;
  bcs_err_clear(&e);
  rc = bcs_inputs_resolve_full(&in, &p, &ps, &e);
  if (rc != BCS_OK && !e.msg[0]) abort();
  if (rc == BCS_OK && !(p.breast_radius_mm > 0 && p.cavity_volume_mm3 >= 0)) abort();
  return 0;
}
