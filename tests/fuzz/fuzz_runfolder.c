/* fuzz_runfolder.c - libFuzzer target: a run folder's own files as `bcsplan solve` and
 * `bcsplan report` re-read them (a damaged or hand-edited run folder).  The first byte of the
 * input picks the file, the rest is its content:
 *   0 patient.json : bcs_patient_read_json (solve, report's validation) and rp_patient_read
 *   1 params.json  : bcs_paramset_read_json (solve) and rp_model_read (report)
 *   2 curves.csv   : rp_curves_read (report)
 * Each must accept the file or fail with a message; never crash. */
#include <math.h>

#include "bcs_paramset.h"
#include "bcs_patient.h"
#include "fuzz_util.h"
#include "report_internal.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n) {
  static bcs_paramset ps;
  static rp_patient rp;
  static rp_model model;
  static rp_msgs warn;
  if (n < 1) return 0;
  char path[512];
  bcs_err e;
  bcs_err_clear(&e);
  memset(&warn, 0, sizeof warn);
  switch (data[0] % 3) {
    case 0: {
      fz_write("patient.json", data + 1, n - 1, path, sizeof path);
      bcs_patient p;
      if (bcs_patient_read_json(&p, path, &e) != BCS_OK && !e.msg[0]) abort();
      bcs_err_clear(&e);
      memset(&rp, 0, sizeof rp);
      if (rp_patient_read(path, &rp, &warn, &e) != BCS_OK && !e.msg[0]) abort();
      break;
    }
    case 1:
      fz_write("params.json", data + 1, n - 1, path, sizeof path);
      if (bcs_paramset_read_json(path, &ps, &e) != BCS_OK && !e.msg[0]) abort();
      memset(&model, 0, sizeof model);
      rp_model_read(path, &model, &warn);
      break;
    default: {
      fz_write("curves.csv", data + 1, n - 1, path, sizeof path);
      rp_curves cv;
      memset(&cv, 0, sizeof cv);
      if (rp_curves_read(path, &cv, &warn, &e) != BCS_OK && !e.msg[0]) abort();
      rp_curves_free(&cv);
      break;
    }
  }
  return 0;
}
