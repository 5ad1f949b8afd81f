#!/usr/bin/env bash
# bench/speed_error.sh - speed against error for the reference patient (issue 9): one row per
# way of running it (fidelity level, tet4 / F-bar / tet10, time tolerances), with wall and CPU
# time, peak memory, V/V0 at 168/384/672/2688 h, dent depth and nipple displacement, their
# errors against the converged reference (bench/converged_reference.json, or --ref CASE), and
# the rows on the Pareto front of (wall time, largest V/V0 error).
#
#   bench/speed_error.sh [--cases "quick coarse standard ..."] [--ref CASE] [--until H]
#                        [--out DIR] [--params SET] [--force] [--md] [-- extra plan options]
# Runs are reused from --out (default /tmp/bcs_speed) when their command is unchanged.
set -euo pipefail
command -v python3 >/dev/null || { echo "bench/speed_error.sh: error: python3 not found" >&2; exit 2; }
exec python3 "$(dirname "$0")/healing_bench.py" speed "$@"
