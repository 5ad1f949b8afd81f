#!/usr/bin/env bash
# bench/healing_convergence.sh - convergence of the reference patient under harbin2023 (issue 8):
# V/V0 at 168/384/672/2688 h and centre rho/phi at 4 and 16 weeks under mesh refinement
# (coarse, standard, fine; standard-p2 = tet10) and time-step tolerance refinement
# (BCS_TOL_SCALE 0.5 and 0.25 at coarse and at standard), with wall time and steps; then a
# Richardson estimate of the converged value per quantity from the coarse/standard/fine
# sequence (h = cavity element size from mesh.json; order estimated from the three levels, or
# --order P; a non-monotone sequence is named and not extrapolated), the standard level's
# error against it, the tet10 and time-tolerance differences, and a "boundary layer" line: the
# mesh change of V/V0 at 168 h against that at the later times.
#
#   bench/healing_convergence.sh [--until H] [--out DIR] [--cases "..."] [--params SET]
#                                [--order P] [--force] [--md] [-- extra bcsplan plan options]
# Cases are FIDELITY[-tolS]; default "coarse standard fine standard-p2 coarse-tol0.5
# coarse-tol0.25 standard-tol0.5 standard-tol0.25".  Defaults: 16 weeks, /tmp/bcs_convergence.
# Complete runs in --out with the same command are reused unless --force.  BCS_FBAR=0/1
# passes through to every case.  Quick check:
#   bench/healing_convergence.sh --until 200 --cases "coarse coarse-tol0.5 coarse-tol0.25"
set -euo pipefail
command -v python3 >/dev/null || { echo "bench/healing_convergence.sh: error: python3 not found" >&2; exit 2; }
exec python3 "$(dirname "$0")/healing_bench.py" convergence "$@"
