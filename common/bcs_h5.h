/* bcs_h5.h - the few HDF5 operations every writer in bcsplan shares.
 *
 * Determinism: files, groups and datasets are created with object time tracking off, so two
 * identical runs write byte-identical files.  Functions return 0 on success, -1 on failure
 * (callers turn that into a bcs_err naming the file).
 */
#ifndef BCS_H5_H
#define BCS_H5_H

#include <hdf5.h>
#include <stdint.h>

/* Create (truncate) a file, with HDF5's automatic error printing switched off. */
hid_t bcs_h5_create(const char *path);
/* Create a group. */
hid_t bcs_h5_group(hid_t loc, const char *name);
/* Write a rank-1 (d1 ignored) or rank-2 dataset [d0, d1] of the given native type; data may
 * be NULL for d0 == 0. */
int bcs_h5_write(hid_t loc, const char *name, hid_t type, int rank, hsize_t d0, hsize_t d1,
                 const void *data);
/* Scalar attributes. */
int bcs_h5_attr_int(hid_t obj, const char *name, int v);
int bcs_h5_attr_double(hid_t obj, const char *name, double v);

#endif
