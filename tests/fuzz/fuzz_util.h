/* fuzz_util.h - shared by the libFuzzer targets (tests/fuzz/fuzz_*.c): the parsers under test
 * read files, so each input is written to a file in a private temporary folder (made once per
 * process) and the parser is given that path, exactly as bcsplan calls it.  Include once. */
#ifndef FUZZ_UTIL_H
#define FUZZ_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char fz_dir[256];

/* The private folder (created on first use; the process aborts if it cannot be made, which
 * is a broken fuzzing setup, not a finding). */
static const char *fz_folder(void) {
  if (!fz_dir[0]) {
    const char *t = getenv("TMPDIR");
    snprintf(fz_dir, sizeof fz_dir, "%s/bcs-fuzz-XXXXXX", t && *t ? t : "/tmp");
    if (!mkdtemp(fz_dir)) abort();
  }
  return fz_dir;
}

/* Write data[0..n) to fz_folder()/name; returns the path (static buffer per call site). */
static void fz_write(const char *name, const uint8_t *data, size_t n, char *path, size_t cap) {
  snprintf(path, cap, "%s/%s", fz_folder(), name);
  FILE *f = fopen(path, "wb");
  if (!f) abort();
  if (n && fwrite(data, 1, n, f) != n) abort();
  if (fclose(f) != 0) abort();
}

#endif
