#!/usr/bin/env bash
# Sobol indices over the patient inputs (issue 11): CBVP, fibroglandular fraction (the density)
# and tumour location (a categorical input: the four quadrants and central), computed on a GP
# surrogate of the FE model trained on a Latin-hypercube cohort, with the surrogate checked on
# FE runs it was not trained on.
#   bench/sobol_patient.sh [build-dir]             runs both cohorts (30 + 10 rows, quick, 4 weeks)
#   TRAIN=DIR TEST=DIR bench/sobol_patient.sh      uses finished cohort folders instead
# Prints: the surrogate (leave-one-out and held-out errors and 95 % band coverage), then S and ST
# with 95 % bootstrap intervals for V/V0 at 4 weeks, dent depth and nipple displacement.
set -euo pipefail
cd "$(dirname "$0")/.."
B="$(cd "${1:-build}" && pwd)/pipeline/bcsplan"
[ -x "$B" ] || { echo "build first (scripts/build.sh); $B not found" >&2; exit 1; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
TRAIN="${TRAIN:-}"; TEST="${TEST:-}"
if [ -z "$TRAIN" ]; then
  sed 's/30 samples (surrogate training for Sobol indices)/10 held-out samples/; s/"samples": 30, "seed": 1/"samples": 10, "seed": 2/' \
    cohorts/designs/sensitivity_patient.json > "$tmp/test.json"
  TRAIN="$tmp/train"; TEST="$tmp/test"
  "$B" cohort cohorts/designs/sensitivity_patient.json --fidelity quick --until 672 --out "$TRAIN" --jobs 1 > "$tmp/train.log"
  "$B" cohort "$tmp/test.json" --fidelity quick --until 672 --out "$TEST" --jobs 1 > "$tmp/test.log"
fi
"$B" surrogate train "$TRAIN" --out "$tmp/model.json"
"$B" surrogate validate "$tmp/model.json" "$TEST"
for m in vv0_672h dent_depth_mm nipple_displacement_mm; do
  "$B" surrogate sobol "$tmp/model.json" --metric "$m" --png "$tmp/sobol_$m.png" | grep -v '^wrote'
done
