/* bcs_fs.h - run-folder file helpers: atomic writes, directories, hashing.
 *
 * Invariant: a result file in a run folder is either absent or complete.
 * Writers produce "<path>.tmp" and rename it over <path> only after success.
 */
#ifndef BCS_FS_H
#define BCS_FS_H

#include <stdint.h>
#include <stdio.h>

#include "bcs_error.h"

/* mkdir -p. */
int bcs_mkdirs(const char *path, bcs_err *e);
/* 1 if path exists (file or directory). */
int bcs_exists(const char *path);
/* Join dir and name into out (size n); returns out. */
char *bcs_path(char *out, size_t n, const char *dir, const char *name);

/* Open "<path>.tmp" for writing; commit renames it to path, abort removes it. */
typedef struct bcs_atomic {
  FILE *f;
  char path[4096];
  char tmp[4100];
} bcs_atomic;
int bcs_atomic_open(bcs_atomic *a, const char *path, bcs_err *e);
int bcs_atomic_commit(bcs_atomic *a, bcs_err *e);
void bcs_atomic_abort(bcs_atomic *a);
/* Rename an already written temporary file into place. */
int bcs_commit_file(const char *tmp, const char *path, bcs_err *e);

/* Write a whole string atomically. */
int bcs_write_text(const char *path, const char *text, bcs_err *e);
/* Read a whole file into a malloc'd NUL-terminated buffer. */
int bcs_read_text(const char *path, char **text, size_t *len, bcs_err *e);

/* 64-bit FNV-1a hash of bytes (deterministic across runs and machines). */
uint64_t bcs_hash64(const void *data, size_t n, uint64_t seed);
#define BCS_HASH_SEED 0xcbf29ce484222325ULL

/* Wall-clock seconds (monotonic). */
double bcs_wtime(void);

#endif
