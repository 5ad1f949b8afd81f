#!/usr/bin/env bash
# Cohort throughput: a 20-patient Latin hypercube (CBVP 1-8.7 %, fibroglandular 0-100 %, seed 1,
# maximin) at fidelity LEVEL (default quick) to UNTIL hours (default 672 h = 4 weeks: 16 weeks of
# 20 patients twice take too long for a routine bench on the shared 2-core machine), run with
# --jobs 1 and --jobs 2 (fresh mesh cache each, so the 20 meshes are included), patients per
# hour and a 100-patient projection, with the 1-minute load average before/after each run (the
# machine is shared: a load above the core count slows every figure); then the
# runner's own overhead on an already-finished 10,000-row study (fabricated: one finished row's
# small files copied into 10,000 identical row folders): the skip path of `bcsplan cohort`
# (validate every row, read every row's state, collect) and `bcsplan cohort --collect`.
#   bench/cohort_throughput.sh [build-dir] [UNTIL] [LEVEL]   (defaults: build 672 quick)
set -euo pipefail
cd "$(dirname "$0")/.."
B="$(cd "${1:-build}" && pwd)/pipeline/bcsplan"
UNTIL="${2:-672}"
LEVEL="${3:-quick}"
P="${PATIENTS:-20}"   # for a quick check of the script: PATIENTS=2 ROWS=100
[ -x "$B" ] || { echo "build first (scripts/build.sh); $B not found" >&2; exit 1; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cp "$B" "$tmp/bcsplan" && B="$tmp/bcsplan" # a rebuild while the bench runs does not change it
cat > "$tmp/lhs.json" <<EOF
{"kind": "lhs", "name": "throughput", "ranges": {"cbvp": [1, 8.7], "fibroglandular": [0, 100]},
 "samples": $P, "seed": 1, "maximin": true, "fidelity": "$LEVEL", "until": $UNTIL}
EOF
load1() { cut -d' ' -f1 /proc/loadavg; }
echo "$P-patient cohort, $LEVEL fidelity, until $UNTIL h (--until; the 100-patient projection is"
echo "for rows of this length), $(nproc) cores; load: 1-minute load average before/after the run"
printf '%-6s %10s %10s %12s %14s %8s %11s\n' jobs wall_s s/patient patients/h 100-patients_h failed load
for j in 1 2; do
  export BCS_CACHE_DIR="$tmp/cache$j"
  la=$(load1)
  t0=$(date +%s.%N)
  "$B" cohort "$tmp/lhs.json" --out "$tmp/study$j" --jobs "$j" >"$tmp/log$j" 2>&1 || true
  t1=$(date +%s.%N)
  lb=$(load1)
  nf=$(awk -F, 'NR == 1 {for (i = 1; i <= NF; i++) if ($i == "status") c = i} NR > 1 && $c != "complete" {n++} END {print n + 0}' "$tmp/study$j/cohort.csv")
  awk -F, 'NR == 1 {for (i = 1; i <= NF; i++) {if ($i == "status") c = i; if ($i == "error") x = i}}
           NR > 1 && $c != "complete" {print "  row " $1 " " $c ": " $x}' "$tmp/study$j/cohort.csv" | head -n 3 >&2
  awk -v p="$P" -v j="$j" -v a="$t0" -v b="$t1" -v f="$nf" -v l="$la/$lb" 'BEGIN {w = b - a; printf "%-6d %10.1f %10.2f %12.1f %14.2f %8d %11s\n", j, w, w / p, 3600 * p / w, 100 * w / p / 3600, f, l}'
done
# determinism: the two studies give the same results (wall times aside)
strip() { awk -F, 'NR == 1 {for (i = 1; i <= NF; i++) if ($i == "wall_s") w = i} {$w = ""; print}' OFS=, "$1"; }
if cmp -s <(strip "$tmp/study1/cohort.csv") <(strip "$tmp/study2/cohort.csv"); then
  echo "cohort.csv of --jobs 1 and --jobs 2: identical apart from wall times"
else
  echo "cohort.csv of --jobs 1 and --jobs 2: DIFFERENT"
fi
# overhead of a finished 10,000-row study
N="${ROWS:-10000}"
cat > "$tmp/big.json" <<EOF
{"kind": "grid", "vary": {"cbvp": [$(yes 3 | head -n $N | paste -sd,)]}, "fidelity": "coarse", "until": 4}
EOF
one="$tmp/one"
export BCS_CACHE_DIR="$tmp/cache1"
"$B" cohort "$tmp/big.json" --out "$one" --row 0 >/dev/null 2>&1
src="$one/rows/0000"
[ -f "$src/report.json" ] || { echo "the finished row did not complete" >&2; exit 1; }
big="$tmp/big"
mkdir -p "$big/rows"
for ((i = 0; i < N; i++)); do
  d=$(printf '%s/rows/%04d' "$big" "$i")
  mkdir "$d"
  cp "$src/input.json" "$src/status.json" "$src/report.json" "$src/metrics.csv" "$src/curves.csv" "$d/"
done
t0=$(date +%s.%N)
"$B" cohort "$tmp/big.json" --out "$big" >"$tmp/big.log" 2>&1
t1=$(date +%s.%N)
"$B" cohort --collect "$big" >"$tmp/collect.log" 2>&1
t2=$(date +%s.%N)
rows=$(($(wc -l < "$big/cohort.csv") - 1))
done_rows=$(grep -c ',complete,' "$big/cohort.csv")
printf '%-44s %8s\n' "finished $N-row study ($done_rows/$rows complete)" seconds
awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%-44s %8.2f\n", "bcsplan cohort (validate, skip, collect)", b - a}'
awk -v a="$t1" -v b="$t2" 'BEGIN {printf "%-44s %8.2f\n", "bcsplan cohort --collect", b - a}'
