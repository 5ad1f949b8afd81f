/* test_cohort_slurm.c - `bcsplan cohort --slurm` against a real Slurm: tests/slurm_local.sh
 * starts munged, slurmctld and slurmd (one node, this host, 2 CPUs) in a temporary folder; a
 * 3-row study in chunks of 2 (a 2-task job array) is submitted with `sbatch --wait`, then
 * `bcsplan cohort --collect` must find every row complete.  If Slurm cannot be started here the
 * test is skipped with the reason, never passed. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "test_run_util.h"

static char SLURMD[4200], SCRIPT[4200];

static char *slurp(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *s = malloc((size_t)n + 1);
  s[fread(s, 1, (size_t)n, f)] = '\0';
  fclose(f);
  return s;
}

static int setup(void **st) {
  (void)st;
  BIN = getenv("BCSPLAN");
  const char *src = getenv("BCS_SOURCE_DIR");
  if (!BIN || !src) return -1;
  snprintf(TMP, sizeof TMP, "/tmp/bcs_cohort_slurm_XXXXXX");
  if (!mkdtemp(TMP)) return -1;
  snprintf(SLURMD, sizeof SLURMD, "%s/slurm", TMP);
  snprintf(SCRIPT, sizeof SCRIPT, "%s/tests/slurm_local.sh", src);
  char cache[4200];
  snprintf(cache, sizeof cache, "%s/cache", TMP);
  setenv("BCS_CACHE_DIR", cache, 1);
  return 0;
}

static int teardown(void **st) {
  (void)st;
  char cmd[12800];
  snprintf(cmd, sizeof cmd, "'%s' stop '%s'; rm -rf '%s'", SCRIPT, SLURMD, TMP);
  return system(cmd) == 0 ? 0 : -1;
}

static void test_slurm_array(void **st) {
  (void)st;
  char cmd[12800], line[4096] = "";
  snprintf(cmd, sizeof cmd, "'%s' start '%s' 2>&1", SCRIPT, SLURMD);
  FILE *p = popen(cmd, "r");
  assert_non_null(p);
  char last[4096] = "";
  while (fgets(line, sizeof line, p)) snprintf(last, sizeof last, "%s", line);
  int rc = pclose(p);
  last[strcspn(last, "\n")] = '\0';
  if (rc != 0 || strncmp(last, "SLURM_CONF=", 11) != 0) {
    print_message("test_slurm_array skipped: a local Slurm could not be started: %s\n", last);
    skip();
  }
  setenv("SLURM_CONF", last + 11, 1);
  char des[4200], out[4200], path[4400];
  snprintf(des, sizeof des, "%s/study.json", TMP);
  snprintf(out, sizeof out, "%s/study", TMP);
  FILE *f = fopen(des, "w");
  fputs("{\"kind\": \"grid\", \"fixed\": {\"cbvp\": 3}, \"vary\": {\"density\": [\"A\", \"C\", "
        "\"D\"]}}", f);
  fclose(f);
  assert_int_equal(run((const char *[]){"cohort", des, "--out", out, "--fidelity", "coarse",
                                        "--until", "4", "--slurm", "--chunk", "2", "--cpus", "1",
                                        "--time", "10", NULL}), 0);
  snprintf(path, sizeof path, "%s/cohort.sbatch", out);
  char *sb = slurp(path);
  assert_non_null(sb);
  assert_non_null(strstr(sb, "#SBATCH --array=0-1\n"));
  assert_non_null(strstr(sb, "#SBATCH --cpus-per-task=1\n"));
  assert_non_null(strstr(sb, "--row \"$i\""));
  free(sb);
  assert_int_equal(access(path, F_OK), 0);
  /* submit and wait for the array */
  snprintf(cmd, sizeof cmd, "sbatch --wait '%s' > '%s/sbatch.out' 2>&1", path, TMP);
  rc = system(cmd);
  if (rc != 0) {
    snprintf(path, sizeof path, "%s/sbatch.out", TMP);
    char *o = slurp(path);
    fail_msg("sbatch --wait failed (%d): %s", rc, o ? o : "");
  }
  assert_int_equal(run((const char *[]){"cohort", "--collect", out, NULL}), 0);
  assert_non_null(strstr(OUT, "collected 3 rows"));
  assert_non_null(strstr(OUT, "3 complete, 0 failed"));
  snprintf(path, sizeof path, "%s/cohort.csv", out);
  char *csv = slurp(path);
  assert_non_null(strstr(csv, "\n0,rows/0000,A,complete,"));
  assert_non_null(strstr(csv, "\n2,rows/0002,D,complete,"));
  free(csv);
  /* each task logged its rows */
  snprintf(cmd, sizeof cmd, "cat '%s'/slurm/task-*_1.out", out);
  p = popen(cmd, "r");
  char all[8192] = "";
  size_t k = fread(all, 1, sizeof all - 1, p);
  all[k] = '\0';
  pclose(p);
  assert_non_null(strstr(all, "row 2 complete"));
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_slurm_array)};
  return cmocka_run_group_tests(tests, setup, teardown);
}
