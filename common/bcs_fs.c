#include "bcs_fs.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

int bcs_mkdirs(const char *path, bcs_err *e) {
  char buf[4096];
  size_t n = strlen(path);
  if (n == 0 || n >= sizeof buf) return bcs_fail(e, BCS_EIO, "invalid directory path '%s'", path);
  memcpy(buf, path, n + 1);
  for (size_t i = 1; i <= n; i++) {
    if (buf[i] == '/' || buf[i] == '\0') {
      char c = buf[i];
      buf[i] = '\0';
      if (mkdir(buf, 0777) != 0 && errno != EEXIST)
        return bcs_fail(e, BCS_EIO, "cannot create directory '%s': %s", buf, strerror(errno));
      buf[i] = c;
    }
  }
  struct stat st;
  if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode))
    return bcs_fail(e, BCS_EIO, "'%s' exists and is not a directory", path);
  return BCS_OK;
}

int bcs_exists(const char *path) {
  struct stat st;
  return stat(path, &st) == 0;
}

char *bcs_path(char *out, size_t n, const char *dir, const char *name) {
  snprintf(out, n, "%s/%s", dir, name);
  return out;
}

int bcs_atomic_open(bcs_atomic *a, const char *path, bcs_err *e) {
  snprintf(a->path, sizeof a->path, "%s", path);
  snprintf(a->tmp, sizeof a->tmp, "%s.tmp", path);
  a->f = fopen(a->tmp, "w");
  if (!a->f) return bcs_fail(e, BCS_EIO, "cannot write '%s': %s", a->tmp, strerror(errno));
  return BCS_OK;
}

int bcs_atomic_commit(bcs_atomic *a, bcs_err *e) {
  int bad = ferror(a->f);
  if (fclose(a->f) != 0) bad = 1;
  a->f = NULL;
  if (bad) {
    remove(a->tmp);
    return bcs_fail(e, BCS_EIO, "write to '%s' failed", a->tmp);
  }
  return bcs_commit_file(a->tmp, a->path, e);
}

void bcs_atomic_abort(bcs_atomic *a) {
  if (a->f) fclose(a->f);
  a->f = NULL;
  remove(a->tmp);
}

int bcs_commit_file(const char *tmp, const char *path, bcs_err *e) {
  if (rename(tmp, path) != 0) {
    int er = errno;
    remove(tmp);
    return bcs_fail(e, BCS_EIO, "cannot rename '%s' to '%s': %s", tmp, path, strerror(er));
  }
  return BCS_OK;
}

int bcs_write_text(const char *path, const char *text, bcs_err *e) {
  bcs_atomic a;
  BCS_TRY(bcs_atomic_open(&a, path, e));
  fputs(text, a.f);
  return bcs_atomic_commit(&a, e);
}

int bcs_read_text(const char *path, char **text, size_t *len, bcs_err *e) {
  FILE *f = fopen(path, "rb");
  if (!f) return bcs_fail(e, BCS_EIO, "cannot open '%s': %s", path, strerror(errno));
  size_t cap = 4096, n = 0;
  char *buf = malloc(cap);
  if (!buf) {
    fclose(f);
    return bcs_fail(e, BCS_ENOMEM, "out of memory reading '%s'", path);
  }
  for (;;) {
    if (n + 4096 > cap) {
      cap *= 2;
      char *nb = realloc(buf, cap);
      if (!nb) {
        free(buf);
        fclose(f);
        return bcs_fail(e, BCS_ENOMEM, "out of memory reading '%s'", path);
      }
      buf = nb;
    }
    size_t r = fread(buf + n, 1, cap - n - 1, f);
    n += r;
    if (r == 0) break;
  }
  int bad = ferror(f);
  fclose(f);
  if (bad) {
    free(buf);
    return bcs_fail(e, BCS_EIO, "error reading '%s'", path);
  }
  buf[n] = '\0';
  *text = buf;
  if (len) *len = n;
  return BCS_OK;
}

uint64_t bcs_hash64(const void *data, size_t n, uint64_t seed) {
  const unsigned char *p = data;
  uint64_t h = seed;
  for (size_t i = 0; i < n; i++) {
    h ^= p[i];
    h *= 0x100000001b3ULL;
  }
  return h;
}

double bcs_wtime(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
