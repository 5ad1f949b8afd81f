#!/usr/bin/env bash
# bench/reference_run.sh - plan the reference patient (MODEL.md section 2) at standard fidelity
# and compare the healing curve with the calibration targets.
#   bench/reference_run.sh [DIR] [extra bcsplan plan options, e.g. --fidelity coarse]
# BCS_FBAR=0/1 in the environment switches tet4 F-bar patches off/on (default: solver's).
# Prints V/V0 at 168, 384, 672 h next to ../shared/data/cavity_contraction_human.csv, the
# cavity-centre rho peak next to 3.95e5 cells/mm^3 at ~4.5 weeks, and wall time, steps,
# Newton iterations (from DIR/solve.json).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
BCSPLAN="${BCSPLAN:-$root/build/pipeline/bcsplan}"
dir="${1:-/tmp/bcs_reference}"
shift || true
targets="$root/data/cavity_contraction_human.csv"
[ -f "$targets" ] || targets="$root/../shared/data/cavity_contraction_human.csv"
rm -rf "$dir"
t0=$(date +%s.%N)
"$BCSPLAN" plan --out "$dir" "$@"
t1=$(date +%s.%N)
echo
echo "reference patient: $dir ($(grep -o '"fidelity": "[^"]*"' "$dir/solve.json"))"
awk -F, -v tf="$targets" '
  BEGIN { while ((getline l < tf) > 0) { if (l ~ /^[0-9]/) { split(l, a, ","); T[a[1] + 0] = a[2] } } }
  NR > 1 {
    V[$1 + 0] = $3
    if ($5 > peak) { peak = $5; tpeak = $1 }
  }
  END {
    printf "%8s %12s %12s %10s\n", "time_h", "V/V0", "target", "diff"
    n = split("168 384 672", ts, " ")
    for (i = 1; i <= n; i++) {
      t = ts[i]
      if (t in V) printf "%8d %12.4f %12.4f %+10.4f\n", t, V[t], T[t], V[t] - T[t]
      else printf "%8d %12s %12.4f\n", t, "(not reached)", T[t]
    }
    printf "rho_centre peak: %.4g cells/mm^3 at %.0f h (%.2f weeks); target 3.95e5 at ~4.5 weeks (%.0f %% of target)\n",
           peak, tpeak, tpeak / 168, 100 * peak / 3.95e5
  }' "$dir/curves.csv"
python3 - "$dir/solve.json" "$t0" "$t1" <<'PY' 2>/dev/null || grep -E '"(wall_s|steps|rejected_steps|newton_iterations|stagger_iterations|factorizations|nnodes|nelem|fbar)"' "$dir/solve.json"
import json, sys
s = json.load(open(sys.argv[1]))
print("solve: status %s, %d nodes, %d elements, F-bar %s, wall %.1f s (plan total %.1f s), %d steps (%d rejected: %s), "
      "%d stagger iterations, %d Newton iterations, %d factorizations"
      % (s["status"], s["nnodes"], s["nelem"], "on" if s.get("fbar") else "off", s["wall_s"], float(sys.argv[3]) - float(sys.argv[2]),
         s["steps"], s["rejected_steps"], ", ".join("%s %d" % kv for kv in s["cuts_by_reason"].items() if kv[1]),
         s["stagger_iterations"], s["newton_iterations"], s["factorizations"]))
PY
