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

/* Create (truncate) a file, with HDF5's automatic error printing switched off.
 * Caution (HDF5 1.10): if H5Fclose fails (e.g. a write hit ENOSPC or a file-size limit), the
 * library keeps a half-destroyed id that crashes at process exit.  Writers that build a whole
 * file at once use bcs_h5_create_mem / bcs_h5_save_mem instead, which never let H5Fclose do I/O. */
hid_t bcs_h5_create(const char *path);
/* Create a file in memory (core driver, no backing store); fill it with the functions below and
 * finish it with bcs_h5_save_mem. */
hid_t bcs_h5_create_mem(void);
/* Close the in-memory file f (always, even on failure) and write its image to path with plain
 * stdio.  Returns 0, or -1 with errno set (EIO if HDF5 failed) and path removed. */
int bcs_h5_save_mem(hid_t f, const char *path);
/* Create a group. */
hid_t bcs_h5_group(hid_t loc, const char *name);
/* Write a rank-1 (d1 ignored) or rank-2 dataset [d0, d1] of the given native type; data may
 * be NULL for d0 == 0.  Everything it opens is closed on every path; a failed H5Dclose (data
 * held back in the sieve buffer) counts as a failure. */
int bcs_h5_write(hid_t loc, const char *name, hid_t type, int rank, hsize_t d0, hsize_t d1,
                 const void *data);
/* Scalar attributes. */
int bcs_h5_attr_int(hid_t obj, const char *name, int v);
int bcs_h5_attr_double(hid_t obj, const char *name, double v);

#endif
