#!/usr/bin/env bash
# bench/calibration.sh - the reference patient (MODEL.md section 2) with each parameter set,
# next to the published calibration (issue 8):
#   V/V0 at 168/384/672 h against data/cavity_contraction_human.csv (difference in points);
#   centre rho and phi at 1/4/16 weeks against data/porcine_histology.csv (mean +- SD, within
#   one SD or not); the centre-rho peak and its time, J^p at the cavity wall at 1 week
#   (curves.csv jp_wall_mean, "n/a" when absent) and the mean J^p in the cavity at 4 weeks
#   against the published model's values in data/published_model_values.csv (3.95e5 at ~4.5
#   weeks, 0.85, 0.3); solver cost from solve.json (wall time,
#   steps, rejected steps by reason, Newton/stagger iterations, factorisations, time per stage).
#
#   bench/calibration.sh [--fidelity F] [--until H] [--sets "harbin2023 harbin2025 cbm2023-code"]
#                        [--out DIR] [--force] [--md] [-- extra bcsplan plan options]
# Defaults: standard fidelity, 16 weeks, /tmp/bcs_calibration.  Runs already complete in --out
# with the same command are reused (re-printing the README table costs nothing) unless --force.
# --md prints Markdown tables.  BCSPLAN=path picks the binary (default build/pipeline/bcsplan);
# BCS_FBAR=0/1 and BCS_TOL_SCALE pass through (and are part of the reuse key).
# Quick check: bench/calibration.sh --fidelity coarse --until 200
set -euo pipefail
command -v python3 >/dev/null || { echo "bench/calibration.sh: error: python3 not found" >&2; exit 2; }
exec python3 "$(dirname "$0")/healing_bench.py" calibration "$@"
