#!/bin/sh
# Mechanics benchmark: t = 0+ equilibrium of the reference patient at each fidelity.
# Usage: bench/mech_bench.sh [BUILD_DIR] [extra mech_bench options, e.g. --full-newton, --box]
# Prints one table row per fidelity (one process each, so peak memory is per fidelity).
set -e
B=${1:-$(dirname "$0")/../build}
[ $# -gt 0 ] && shift
EXE="$B/tests/mech_bench"
if [ ! -x "$EXE" ]; then
  cmake --build "$B" --target mech_bench >/dev/null
fi
"$EXE" --header
for f in coarse standard fine standard-p2; do
  "$EXE" "$@" "$f" || true
done
