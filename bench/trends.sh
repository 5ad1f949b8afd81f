#!/usr/bin/env bash
# bench/trends.sh - trends of the reference patient (issue 8; MODEL.md, paper sections 3.5-3.6):
# CBVP 1.0 / 4.5 / 8.7 % at the same location (8.7 % = the reference patient itself) and
# fibroglandular 15 / 50 / 85 % at CBVP 8.7: V/V0 at 168/384/672/2688 h, minimum V/V0 and its
# time, dent depth and nipple displacement (report.json, at 4 weeks and at the end); then
# HOLDS / DOES NOT HOLD, with the numbers, for
#   larger CBVP contracts more slowly at first (V/V0 at 168 h increases with CBVP) and further
#   by 4 weeks (V/V0 at 672 h decreases with CBVP);
#   softer breasts (lower fibroglandular %) contract more (lower V/V0) and dent more (larger
#   dent depth).
#
#   bench/trends.sh [--fidelity F] [--until H] [--out DIR] [--params SET] [--force] [--md]
#                   [-- extra bcsplan plan options]
# Defaults: standard fidelity, 16 weeks, harbin2023, /tmp/bcs_trends.  Complete runs in --out
# with the same command are reused unless --force.  Quick check:
#   bench/trends.sh --fidelity coarse --until 200
set -euo pipefail
command -v python3 >/dev/null || { echo "bench/trends.sh: error: python3 not found" >&2; exit 2; }
exec python3 "$(dirname "$0")/healing_bench.py" trends "$@"
