#!/usr/bin/env bash
# One coarse, short plan under valgrind memcheck (issue 12): the whole pipeline (inputs, gmsh
# mesh with the cache off, stiffness map, healing solve, report) in one process.
#   bench/valgrind_plan.sh [build-dir] [until_h]      (defaults: build, 24 h)
# Prints memcheck's error count and its definitely / indirectly lost bytes, and the wall time;
# exits 1 on any error or definite leak.  Third-party one-time allocations (OpenBLAS, HDF5,
# gmsh, fontconfig) show as "still reachable" or "possibly lost" and are not counted; the
# definite leaks inside gmsh and fontconfig are suppressed (bench/valgrind.supp).
# Needs valgrind (Debian package valgrind).
set -euo pipefail
cd "$(dirname "$0")/.."
B="${1:-build}/pipeline/bcsplan"
until_h="${2:-24}"
[ -x "$B" ] || { echo "build first (scripts/build.sh); $B not found" >&2; exit 1; }
command -v valgrind >/dev/null || { echo "valgrind missing: apt-get install valgrind" >&2; exit 1; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
t0=$(date +%s.%N)
set +e
BCS_CACHE_DIR=off valgrind --tool=memcheck --leak-check=full --errors-for-leak-kinds=definite \
  --suppressions=bench/valgrind.supp \
  --error-exitcode=99 --log-file="$tmp/memcheck.log" \
  "$B" plan --fidelity coarse --until "$until_h" --out "$tmp/run" >"$tmp/out.txt" 2>&1
rc=$?
set -e
t1=$(date +%s.%N)
errors=$(sed -n 's/.*ERROR SUMMARY: \([0-9]*\) errors.*/\1/p' "$tmp/memcheck.log" | tail -1)
def=$(sed -n 's/.*definitely lost: \([0-9,]*\) bytes.*/\1/p' "$tmp/memcheck.log" | tail -1)
ind=$(sed -n 's/.*indirectly lost: \([0-9,]*\) bytes.*/\1/p' "$tmp/memcheck.log" | tail -1)
awk -v u="$until_h" -v e="${errors:-?}" -v d="${def:-0}" -v i="${ind:-0}" -v t0="$t0" -v t1="$t1" -v rc="$rc" \
  'BEGIN{printf "valgrind memcheck: coarse plan to %s h: exit %d, %s errors, definitely lost %s bytes, indirectly lost %s bytes, %.0f s wall\n", u, rc, e, d, i, t1-t0}'
if [ "$rc" -ne 0 ]; then
  grep -E "Invalid|uninitialised|definitely lost|bcsplan: error" -A12 "$tmp/memcheck.log" "$tmp/out.txt" | head -80
  exit 1
fi
