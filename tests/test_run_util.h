/* test_run_util.h - run the real `bcsplan` binary ($BCSPLAN) from a test: its exit status,
 * stdout and stderr (captured through files in TMP).  Include once per test program, after
 * cmocka.h; the test sets BIN and TMP. */
#ifndef TEST_RUN_UTIL_H
#define TEST_RUN_UTIL_H

#include <fcntl.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/wait.h>

extern char **environ;

static const char *BIN;
static char TMP[4096];
static char OUT[8192], ERR[8192]; /* captured stdout / stderr of the last run */

/* Run $BCSPLAN with args (NULL-terminated); returns the exit status (-1 if not exited). */
static int run(const char *const *args) {
  char *argv[64];
  int n = 0;
  argv[n++] = (char *)BIN;
  for (; args[n - 1] && n < 63; n++) argv[n] = (char *)args[n - 1];
  argv[n] = NULL;
  char fo[4200], fe[4200];
  snprintf(fo, sizeof fo, "%s/stdout.txt", TMP);
  snprintf(fe, sizeof fe, "%s/stderr.txt", TMP);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, fo, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, fe, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid;
  int rc = posix_spawn(&pid, BIN, &fa, NULL, argv, environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) fail_msg("cannot start %s", BIN);
  int st;
  waitpid(pid, &st, 0);
  OUT[0] = ERR[0] = '\0';
  FILE *f = fopen(fo, "r");
  if (f) {
    OUT[fread(OUT, 1, sizeof OUT - 1, f)] = '\0';
    fclose(f);
  }
  f = fopen(fe, "r");
  if (f) {
    ERR[fread(ERR, 1, sizeof ERR - 1, f)] = '\0';
    fclose(f);
  }
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* Test-group fixtures for tests that run the binary: BIN from $BCSPLAN, TMP a fresh
 * /tmp/PREFIX_XXXXXX folder, and a mesh cache inside it (rows of one geometry share one mesh,
 * and nothing leaks into the user's cache); the teardown removes TMP. */
static inline int tmp_setup(const char *prefix) {
  BIN = getenv("BCSPLAN");
  if (!BIN) return -1;
  snprintf(TMP, sizeof TMP, "/tmp/%s_XXXXXX", prefix);
  if (!mkdtemp(TMP)) return -1;
  char cache[4200];
  snprintf(cache, sizeof cache, "%s/cache", TMP);
  setenv("BCS_CACHE_DIR", cache, 1);
  return 0;
}

static inline int tmp_teardown(void) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", TMP);
  return system(cmd) == 0 ? 0 : -1;
}

/* The whole of a file as a NUL-terminated string (malloc'ed), or NULL if it cannot be opened. */
static inline char *slurp(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *s = malloc((size_t)n + 1);
  if (!s) {
    fclose(f);
    return NULL;
  }
  s[fread(s, 1, (size_t)n, f)] = '\0';
  fclose(f);
  return s;
}

/* Write text to path (the test fails if it cannot). */
static inline void put(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
}

#endif
