#!/usr/bin/env bash
# The test job: install what is missing (including headless Chromium), build, run every test.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --test
scripts/build.sh
ctest --test-dir build --output-on-failure -j2 --timeout 900
