/* stiffness.c - the stiffness-map stage (inputs -> mesh -> STIFFNESS MAP -> solver -> report).
 *
 * Maps the patient's breast composition to tissue stiffness per element by the stiffness rule
 * of the run's parameter set (DIR/params.json; bcs_paramset.h): the rule of mixtures of
 * MODEL.md section 5, E = (1 - f) E_fat + f E_fibro (f = fibroglandular fraction),
 * k0 = E / (2 (1 + nu)), k1 = E / (3 (1 - 2 nu)) (harbin2023: 10 kPa, 40 kPa, nu = 0.49), or
 * fixed k0, k1 for every patient (cbm2023-code).
 * Regions: breast tissue and the cavity carry the tissue law with these moduli (the cavity's
 * initial softness comes from its collagen phi_wound, which scales the energy: its effective
 * modulus at t = 0 is phi_wound E, written as E_t0_MPa); the chest-wall slab carries the same
 * moduli (MODEL.md gives it no separate constants).
 *
 * Writes DIR/stiffness.h5 (per element E_MPa, k0_MPa, k1_MPa, E_t0_MPa), DIR/stiffness.xdmf
 * (geometry and topology from mesh.h5; opens in ParaView) and DIR/stiffness.json (the
 * per-region values the solver reads, with the rule and its source).  All atomically.
 */
#include <errno.h>
#include <hdf5.h>
#include <json-c/json.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "bcs_h5.h"
#include "bcs_mesh.h"
#include "bcs_paramset.h"
#include "bcs_patient.h"
#include "bcs_solver.h"

static int write_h5(const char *path, const bcs_mesh *m, double *const fields[4], bcs_err *e) {
  static const char *names[4] = {"E_MPa", "k0_MPa", "k1_MPa", "E_t0_MPa"};
  char tmp[4200];
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  /* Built in memory and written with stdio (bcs_h5.h): a failed write (disk full, file-size
   * limit) never reaches H5Fclose, which in HDF5 1.10 would leave an id that crashes at exit. */
  hid_t f = bcs_h5_create_mem();
  if (f < 0) return bcs_fail(e, BCS_EIO, "cannot create HDF5 file for '%s'", path);
  int bad = 0;
  for (int i = 0; i < 4; i++) bad |= bcs_h5_write(f, names[i], H5T_NATIVE_DOUBLE, 1, (hsize_t)m->nelem, 0, fields[i]);
  if (bad) {
    H5Fclose(f); /* in memory: nothing to flush, cannot fail half-way */
    return bcs_fail(e, BCS_EIO, "building the HDF5 image of '%s' failed", path);
  }
  if (bcs_h5_save_mem(f, tmp) < 0) /* closes f and removes tmp on failure */
    return bcs_fail(e, BCS_EIO, "writing '%s' failed: %s", tmp, strerror(errno));
  return bcs_commit_file(tmp, path, e);
}

static int write_xdmf(const char *path, const bcs_mesh *m, bcs_err *e) {
  static const char *names[4] = {"E_MPa", "k0_MPa", "k1_MPa", "E_t0_MPa"};
  bcs_atomic a;
  BCS_TRY(bcs_atomic_open(&a, path, e));
  long long ne = (long long)m->nelem, nn = (long long)m->nnodes;
  fprintf(a.f,
          "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n  <Domain>\n"
          "    <Grid Name=\"stiffness\" GridType=\"Uniform\">\n"
          "      <Topology TopologyType=\"%s\" NumberOfElements=\"%lld\">\n"
          "        <DataItem Dimensions=\"%lld %d\" NumberType=\"Int\" Precision=\"8\" "
          "Format=\"HDF\">mesh.h5:/cells</DataItem>\n      </Topology>\n"
          "      <Geometry GeometryType=\"XYZ\">\n"
          "        <DataItem Dimensions=\"%lld 3\" NumberType=\"Float\" Precision=\"8\" "
          "Format=\"HDF\">mesh.h5:/nodes</DataItem>\n      </Geometry>\n",
          m->order == 2 ? "Tetrahedron_10" : "Tetrahedron", ne, ne, m->npe, nn);
  for (int i = 0; i < 4; i++)
    fprintf(a.f,
            "      <Attribute Name=\"%s\" AttributeType=\"Scalar\" Center=\"Cell\">\n"
            "        <DataItem Dimensions=\"%lld\" NumberType=\"Float\" Precision=\"8\" "
            "Format=\"HDF\">stiffness.h5:/%s</DataItem>\n      </Attribute>\n",
            names[i], ne, names[i]);
  fprintf(a.f, "    </Grid>\n  </Domain>\n</Xdmf>\n");
  return bcs_atomic_commit(&a, e);
}

static json_object *region_json(const bcs_paramset *ps, double f, double phi0, long long nelem) {
  double E, k0, k1;
  bcs_paramset_stiffness(ps, f, &E, NULL, &k0, &k1);
  json_object *o = json_object_new_object();
  json_object_object_add(o, "elements", json_object_new_int64(nelem));
  json_object_object_add(o, "fibroglandular_fraction", json_object_new_double(f));
  json_object_object_add(o, "E_MPa", json_object_new_double(E));
  json_object_object_add(o, "k0_MPa", json_object_new_double(k0));
  json_object_object_add(o, "k1_MPa", json_object_new_double(k1));
  json_object_object_add(o, "phi_initial", json_object_new_double(phi0));
  json_object_object_add(o, "E_t0_MPa", json_object_new_double(phi0 * E));
  return o;
}

int bcs_stiffness_run(const char *dir, bcs_err *e) {
  char path[4096];
  bcs_patient p;
  bcs_mesh m;
  if (bcs_patient_read_json(&p, bcs_path(path, sizeof path, dir, "patient.json"), e))
    return bcs_err_context(e, "stiffness map");
  if (bcs_mesh_read_h5(&m, bcs_path(path, sizeof path, dir, "mesh.h5"), e))
    return bcs_err_context(e, "stiffness map");
  const double f = p.fibro_frac;
  bcs_paramset *ps = malloc(sizeof *ps);
  if (!ps) {
    bcs_mesh_free(&m);
    return bcs_fail(e, BCS_ENOMEM, "stiffness map: out of memory");
  }
  int prc = bcs_paramset_for_run(dir, p.params_hash, 0, ps, NULL, e);
  if (prc) {
    free(ps);
    bcs_mesh_free(&m);
    return bcs_err_context(e, "stiffness map");
  }
  double E, nu, k0, k1;
  bcs_paramset_stiffness(ps, f, &E, &nu, &k0, &k1);
  const double phi_cav = bcs_paramset_get(ps, "phi_wound");
  if (!(f >= 0.0 && f <= 1.0) || !(E > 0 && k0 > 0 && k1 > 0)) {
    free(ps);
    bcs_mesh_free(&m);
    return bcs_fail(e, BCS_EINPUT,
                    "stiffness map: fibro_frac %g must be in [0, 1] and the set's moduli "
                    "positive (E %g, k0 %g, k1 %g MPa)", f, E, k0, k1);
  }
  size_t ne = (size_t)m.nelem;
  double *buf = malloc(sizeof(double) * 4 * (ne + 1));
  if (!buf) {
    free(ps);
    bcs_mesh_free(&m);
    return bcs_fail(e, BCS_ENOMEM, "stiffness map: out of memory");
  }
  double *fields[4] = {buf, buf + ne, buf + 2 * ne, buf + 3 * ne};
  long long count[4] = {0, 0, 0, 0};
  for (size_t k = 0; k < ne; k++) {
    int r = m.region[k];
    double phi0 = (r == BCS_REGION_CAVITY) ? phi_cav : 1.0;
    fields[0][k] = E;
    fields[1][k] = k0;
    fields[2][k] = k1;
    fields[3][k] = phi0 * E;
    if (r >= 1 && r <= 3) count[r]++;
  }
  int rc = write_h5(bcs_path(path, sizeof path, dir, "stiffness.h5"), &m, fields, e);
  if (!rc) rc = write_xdmf(bcs_path(path, sizeof path, dir, "stiffness.xdmf"), &m, e);
  if (!rc) {
    json_object *o = json_object_new_object();
    json_object_object_add(o, "params", json_object_new_string(ps->name));
    json_object_object_add(o, "stiffness_rule",
                           json_object_new_string(ps->rule.fixed ? "fixed" : "mixture"));
    json_object_object_add(o, "rule", json_object_new_string(ps->rule_formula));
    json_object_object_add(o, "source", json_object_new_string(ps->rule_source));
    json_object_object_add(o, "nu", json_object_new_double(nu));
    char band[2] = {p.birads ? p.birads : '?', 0};
    json_object_object_add(o, "birads_band", json_object_new_string(band));
    json_object *reg = json_object_new_object();
    json_object_object_add(reg, "breast", region_json(ps, f, 1.0, count[1]));
    json_object_object_add(reg, "cavity", region_json(ps, f, phi_cav, count[2]));
    json_object_object_add(reg, "chest_wall", region_json(ps, f, 1.0, count[3]));
    json_object_object_add(o, "regions", reg);
    const char *txt = json_object_to_json_string_ext(o, JSON_C_TO_STRING_PRETTY |
                                                            JSON_C_TO_STRING_NOSLASHESCAPE);
    char *t2 = malloc(strlen(txt) + 2);
    if (t2) {
      sprintf(t2, "%s\n", txt);
      rc = bcs_write_text(bcs_path(path, sizeof path, dir, "stiffness.json"), t2, e);
      free(t2);
    } else {
      rc = bcs_fail(e, BCS_ENOMEM, "stiffness map: out of memory");
    }
    json_object_put(o);
  }
  free(buf);
  free(ps);
  bcs_mesh_free(&m);
  return rc;
}

int bcs_stiffness_read(const char *dir, double k0[3], double k1[3], int *found, bcs_err *e) {
  char path[4096];
  *found = 0;
  bcs_path(path, sizeof path, dir, "stiffness.json");
  if (!bcs_exists(path)) return BCS_OK;
  json_object *o = json_object_from_file(path);
  if (!o) return bcs_fail(e, BCS_ESTATE, "'%s' is not valid JSON (re-run 'bcsplan stiffness %s')", path, dir);
  static const char *names[3] = {"breast", "cavity", "chest_wall"};
  json_object *reg, *r, *v;
  int ok = json_object_object_get_ex(o, "regions", &reg);
  for (int i = 0; ok && i < 3; i++) {
    ok = json_object_object_get_ex(reg, names[i], &r);
    if (ok && (ok = json_object_object_get_ex(r, "k0_MPa", &v))) k0[i] = json_object_get_double(v);
    if (ok && (ok = json_object_object_get_ex(r, "k1_MPa", &v))) k1[i] = json_object_get_double(v);
    if (ok && !(k0[i] > 0 && k1[i] > 0)) ok = 0;
  }
  json_object_put(o);
  if (!ok)
    return bcs_fail(e, BCS_ESTATE, "'%s' lacks positive regions.*.k0_MPa/k1_MPa (re-run 'bcsplan stiffness %s')", path, dir);
  *found = 1;
  return BCS_OK;
}
