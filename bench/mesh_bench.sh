#!/usr/bin/env bash
# Mesh stage benchmark: reference patient at every fidelity level (cache off).
# Prints nodes, elements, meshing time, quality and the CGAL volume errors.
#   bench/mesh_bench.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
B="${1:-build}/pipeline/bcsplan"
[ -x "$B" ] || { echo "build first (scripts/build.sh); $B not found" >&2; exit 1; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
get() { sed -n "s/^ *\"$2\":\([^,]*\),*$/\1/p" "$1" | head -1; }
printf '%-12s %8s %9s %9s %8s %8s %10s %10s\n' fidelity nodes elements mesh_s q_min q_mean cav_err_% brs_err_%
for f in coarse standard fine coarse-p2 standard-p2; do
  BCS_CACHE_DIR=off "$B" mesh --fidelity "$f" --out "$tmp/$f" >/dev/null 2>&1 || { echo "$f: failed"; continue; }
  j="$tmp/$f/mesh.json"
  awk -v f="$f" -v n="$(get "$j" nnodes)" -v e="$(get "$j" nelem)" -v t="$(get "$j" t_mesh_s)" \
      -v qm="$(get "$j" quality_min)" -v qa="$(get "$j" quality_mean)" \
      -v cv="$(get "$j" cavity_volume_mesh_mm3)" -v ct="$(get "$j" cavity_volume_target_mm3)" \
      -v bv="$(get "$j" breast_volume_mesh_mm3)" -v bt="$(get "$j" breast_volume_target_mm3)" \
      'BEGIN{printf "%-12s %8d %9d %9.2f %8.3f %8.3f %10.3f %10.3f\n", f, n, e, t, qm, qa, 100*(cv-ct)/ct, 100*(bv-bt)/bt}'
done
