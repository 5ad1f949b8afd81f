/* fuzz_mesh_import.c - libFuzzer target: an imported volume mesh (`--mesh FILE`, gmsh .msh
 * 4.1 or 2.2 text) through bcs_mesh_import, which reads it with gmsh's own reader and then
 * checks regions, node references, element types and the Dirichlet surface.  Every input
 * must give a mesh or an error with a message.  (gmsh itself is not instrumented: the
 * coverage that guides the fuzzer is bcsplan's own code after gmsh has read the file.) */
#include "bcs_mesher.h"
#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n) {
  char path[512];
  fz_write("mesh.msh", data, n, path, sizeof path);
  bcs_import_opts o;
  memset(&o, 0, sizeof o);
  bcs_mesh m;
  bcs_err e;
  bcs_err_clear(&e);
  int rc = bcs_mesh_import(path, &o, &m, NULL, &e);
  if (rc != BCS_OK) {
    if (!e.msg[0]) abort();
    return 0;
  }
  if (m.nnodes <= 0 || m.nelem <= 0) abort();
  bcs_mesh_free(&m);
  return 0;
}
