/* test_kernel_util.h - helpers shared by the kernel tests (static, header only): a fixed-seed
 * splitmix64 RNG (define TKU_SEED before including to pick the stream) and a 3x3 product. */
#ifndef TEST_KERNEL_UTIL_H
#define TEST_KERNEL_UTIL_H

#include <stdint.h>

#ifndef TKU_SEED
#define TKU_SEED 0x9E3779B97F4A7C15ull
#endif

static uint64_t rng_s = TKU_SEED;
static double urand(void) {
  uint64_t z = (rng_s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}
static double uni(double a, double b) { return a + (b - a) * urand(); }

static void matmul(const double A[9], const double B[9], double C[9]) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double s = 0;
      for (int k = 0; k < 3; k++) s += A[i * 3 + k] * B[k * 3 + j];
      C[i * 3 + j] = s;
    }
}

#endif
