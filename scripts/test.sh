#!/usr/bin/env bash
# The test job: install what is missing (including headless Chromium and clang), build, run
# every test; then the reliability passes of issue 12:
#   build-asan : the whole project with ASan + UBSan (-DBCS_SANITIZE=ON), the tests labelled
#                "fast" (unit tests, the command line, the fuzz regression replays)
#   build-fuzz : the libFuzzer targets (clang, -DBCS_FUZZ=ON), each fuzzed for
#                BCS_FUZZ_SECONDS (default 45 s) from tests/fuzz/corpus; any crash fails
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --test
scripts/build.sh
ctest --test-dir build --output-on-failure -j2 --timeout 900

jobs="$(nproc)"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBCS_SANITIZE=ON >/dev/null
cmake --build build-asan -j"$jobs"
ctest --test-dir build-asan -L fast --output-on-failure -j2 --timeout 900

secs="${BCS_FUZZ_SECONDS:-45}"
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBCS_FUZZ=ON -DBCS_FUZZ_SECONDS="$secs" \
      -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ >/dev/null
cmake --build build-fuzz -j"$jobs"
ctest --test-dir build-fuzz -L fuzz --output-on-failure -j2 --timeout $((secs * 3 + 120))
