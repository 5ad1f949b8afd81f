#!/usr/bin/env bash
# bench/healing_convergence.sh - V/V0 of the reference patient at 168, 384, 672 h under mesh
# refinement (coarse / standard / fine, tet4) and time-step refinement (on the TIME_MESH
# fidelity, default coarse to keep the bench affordable on two cores: step tolerances halved
# twice, BCS_TOL_SCALE = 0.5, 0.25, and a user cap --max-dt 12).
#   bench/healing_convergence.sh [WORKDIR] [UNTIL_H (default 672)] [TIME_MESH (default coarse)]
# tet4 F-bar patches follow the solver default; BCS_FBAR=0/1 in the environment overrides it
# for every case (column "fbar" shows what each run used, from solve.json).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
BCSPLAN="${BCSPLAN:-$root/build/pipeline/bcsplan}"
work="${1:-/tmp/bcs_convergence}"
until="${2:-672}"
tmesh="${3:-coarse}"
mkdir -p "$work"
row() { # label dir
  awk -F, -v lab="$1" -v js="$2/solve.json" '
    NR > 1 { V[$1 + 0] = $3 }
    END {
      while ((getline l < js) > 0) {
        if (l ~ /"nnodes"/) { gsub(/[^0-9]/, "", l); nn = l }
        if (l ~ /"steps"/) { gsub(/[^0-9]/, "", l); st = l }
        if (l ~ /"wall_s"/) { sub(/.*: /, "", l); sub(/,/, "", l); w = l }
        if (l ~ /"fbar"/) { fb = (l ~ /true/) ? "on" : "off" }
      }
      printf "%-28s %7s %5s %6s %8.1f %9s %9s %9s\n", lab, nn, fb, st, w,
             (168 in V) ? sprintf("%.4f", V[168]) : "-", (384 in V) ? sprintf("%.4f", V[384]) : "-",
             (672 in V) ? sprintf("%.4f", V[672]) : "-"
    }' "$2/curves.csv"
}
run() { # label dir env... -- args...
  local label="$1" dir="$2"; shift 2
  rm -rf "$dir"
  env "$@" --until "$until" --out "$dir" >"$dir.log" 2>&1 || { echo "$label: FAILED (see $dir.log)"; return; }
  row "$label" "$dir" >>"$work/table.txt"
}
: >"$work/table.txt"
for f in coarse standard; do
  run "mesh $f" "$work/mesh_$f" BCS_TOL_SCALE=1 "$BCSPLAN" plan --fidelity "$f"
done
for s in 0.5 0.25; do
  run "$tmesh, tolerances x$s" "$work/tol_$s" BCS_TOL_SCALE=$s "$BCSPLAN" plan --fidelity "$tmesh"
done
run "$tmesh, --max-dt 12" "$work/maxdt_12" BCS_TOL_SCALE=1 "$BCSPLAN" plan --fidelity "$tmesh" --max-dt 12
run "mesh fine" "$work/mesh_fine" BCS_TOL_SCALE=1 "$BCSPLAN" plan --fidelity fine
echo "V/V0 of the reference patient (targets: 168 h 0.6649, 384 h 0.2090, 672 h 0.3143)"
printf "%-28s %7s %5s %6s %8s %9s %9s %9s\n" "case" "nodes" "fbar" "steps" "wall_s" "168h" "384h" "672h"
cat "$work/table.txt"
