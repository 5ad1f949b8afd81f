#include "bcs_h5.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>

static hid_t create(const char *path, hid_t fapl) {
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
  if (fcpl < 0) return -1;
  hid_t f = H5Pset_obj_track_times(fcpl, 0) < 0 ? -1 : H5Fcreate(path, H5F_ACC_TRUNC, fcpl, fapl);
  H5Pclose(fcpl);
  return f;
}

hid_t bcs_h5_create(const char *path) { return create(path, H5P_DEFAULT); }

hid_t bcs_h5_create_mem(void) {
  static unsigned serial; /* the core driver tells files apart by name */
  char name[64];
  snprintf(name, sizeof name, "bcs_mem_%u.h5", serial++);
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  if (fapl < 0) return -1;
  hid_t f = H5Pset_fapl_core(fapl, (size_t)1 << 20, 0) < 0 ? -1 : create(name, fapl);
  H5Pclose(fapl);
  return f;
}

int bcs_h5_save_mem(hid_t f, const char *path) {
  void *img = NULL;
  ssize_t n = H5Fflush(f, H5F_SCOPE_LOCAL) < 0 ? -1 : H5Fget_file_image(f, NULL, 0);
  if (n > 0 && (!(img = malloc((size_t)n)) || H5Fget_file_image(f, img, (size_t)n) != n)) n = -1;
  /* no disk I/O happens here, so the close cannot fail half-way */
  if (H5Fclose(f) < 0) n = -1;
  if (n <= 0) {
    free(img);
    errno = EIO;
    return -1;
  }
  FILE *out = fopen(path, "wb");
  int err = out ? 0 : errno;
  if (out) {
    if (fwrite(img, 1, (size_t)n, out) != (size_t)n && !err) err = errno ? errno : EIO;
    if (fflush(out) != 0 && !err) err = errno;
    if (fclose(out) != 0 && !err) err = errno;
  }
  free(img);
  if (err) {
    remove(path);
    errno = err;
    return -1;
  }
  return 0;
}

hid_t bcs_h5_group(hid_t loc, const char *name) {
  hid_t gcpl = H5Pcreate(H5P_GROUP_CREATE);
  if (gcpl < 0) return -1;
  hid_t g = H5Pset_obj_track_times(gcpl, 0) < 0 ? -1
                                                 : H5Gcreate2(loc, name, H5P_DEFAULT, gcpl, H5P_DEFAULT);
  H5Pclose(gcpl);
  return g;
}

int bcs_h5_write(hid_t loc, const char *name, hid_t type, int rank, hsize_t d0, hsize_t d1,
                 const void *data) {
  hsize_t dims[2] = {d0, d1};
  herr_t st = -1;
  hid_t sp = H5Screate_simple(rank, dims, NULL);
  hid_t dcpl = sp < 0 ? -1 : H5Pcreate(H5P_DATASET_CREATE);
  hid_t ds = -1;
  if (dcpl >= 0 && H5Pset_obj_track_times(dcpl, 0) >= 0)
    ds = H5Dcreate2(loc, name, type, sp, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (ds >= 0) {
    st = (d0 > 0 && data) ? H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) : 0;
    if (H5Dclose(ds) < 0) st = -1;
  }
  if (dcpl >= 0) H5Pclose(dcpl);
  if (sp >= 0) H5Sclose(sp);
  return st < 0 ? -1 : 0;
}

static int attr(hid_t obj, const char *name, hid_t type, const void *v) {
  hid_t sp = H5Screate(H5S_SCALAR);
  if (sp < 0) return -1;
  hid_t a = H5Acreate2(obj, name, type, sp, H5P_DEFAULT, H5P_DEFAULT);
  herr_t st = a >= 0 ? H5Awrite(a, type, v) : -1;
  if (a >= 0 && H5Aclose(a) < 0) st = -1;
  H5Sclose(sp);
  return st < 0 ? -1 : 0;
}

int bcs_h5_attr_int(hid_t obj, const char *name, int v) { return attr(obj, name, H5T_NATIVE_INT, &v); }

int bcs_h5_attr_double(hid_t obj, const char *name, double v) {
  return attr(obj, name, H5T_NATIVE_DOUBLE, &v);
}
