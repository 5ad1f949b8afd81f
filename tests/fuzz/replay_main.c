/* replay_main.c - runs a fuzz target's LLVMFuzzerTestOneInput once on every file of the
 * folders given (the committed seed corpus, crash regressions included), without libFuzzer:
 * the normal build (and build-asan) replays tests/fuzz/corpus/<target>/ as a CTest entry, so a
 * fixed crash stays fixed with gcc too.  Exit 0 if every file ran (a crash ends the process). */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t n);

static int replay_file(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return -1;
  size_t cap = 1 << 16, n = 0;
  uint8_t *buf = malloc(cap);
  size_t k;
  while (buf && (k = fread(buf + n, 1, cap - n, f)) > 0) {
    n += k;
    if (n == cap) {
      uint8_t *b2 = realloc(buf, cap *= 2);
      if (!b2) free(buf);
      buf = b2;
    }
  }
  fclose(f);
  if (!buf) return -1;
  LLVMFuzzerTestOneInput(buf, n);
  free(buf);
  return 0;
}

int main(int argc, char **argv) {
  int files = 0;
  for (int i = 1; i < argc; i++) {
    DIR *d = opendir(argv[i]);
    if (!d) {
      fprintf(stderr, "replay: cannot open %s\n", argv[i]);
      return 1;
    }
    struct dirent *de;
    while ((de = readdir(d))) {
      char p[4096];
      struct stat sb;
      snprintf(p, sizeof p, "%s/%s", argv[i], de->d_name);
      if (stat(p, &sb) != 0 || !S_ISREG(sb.st_mode)) continue;
      if (replay_file(p) != 0) {
        fprintf(stderr, "replay: cannot read %s\n", p);
        closedir(d);
        return 1;
      }
      files++;
    }
    closedir(d);
  }
  printf("replay: %d input(s) ran without a crash\n", files);
  return files > 0 ? 0 : 1;
}
