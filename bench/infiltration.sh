#!/bin/sh
# 1-D radial fibroblast-infiltration study (lumped vs one-point mass/reaction quadrature).
# Usage: bench/infiltration.sh [BUILD_DIR] [DISC H DT [--profile T1,T2,...]]
# Without DISC: runs the standard set and prints the table and the Fisher-KPP estimate.
set -e
B=${1:-$(dirname "$0")/../build}
[ $# -gt 0 ] && shift
EXE="$B/tests/infiltration_1d"
if [ ! -x "$EXE" ] || [ "$(dirname "$0")/infiltration_1d.c" -nt "$EXE" ]; then
  cmake -S "$(dirname "$0")/.." -B "$B" >/dev/null
  cmake --build "$B" --target infiltration_1d >/dev/null
fi
# tiny banded solves: OpenBLAS threads only add overhead
OPENBLAS_NUM_THREADS=1 exec "$EXE" "$@"
