#!/usr/bin/env bash
# Coverage of the uncertainty band on FE runs: the reference patient planned with SET, its band
# from CAL/posterior.csv (bcsplan band), then the patient run at the independent samples of
# CAL/posterior_check.csv; prints, per saved time and overall, the fraction of check runs whose
# V/V0 lies inside the band, and the same for the dent depth and nipple displacement intervals.
# The band's nominal level for K equally weighted samples is (K - 1) / (K + 1).
#   bench/band_coverage.sh CAL_DIR SET [FIDELITY] [UNTIL] [build-dir]
#   bench/band_coverage.sh shipped NAME [FIDELITY] [UNTIL] [build-dir]
# (shipped: the samples shipped with the set, data/params/NAME.posterior.csv and
# NAME.posterior_check.csv, written by scripts/ship-set.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
SET="$2"; FID="${3:-quick-p2}"; UNTIL="${4:-672}"
if [ "$1" = shipped ]; then
  POST="$PWD/data/params/$SET.posterior.csv"; CHECK="$PWD/data/params/$SET.posterior_check.csv"
else
  CAL="$(cd "$1" && pwd)"; POST="$CAL/posterior.csv"; CHECK="$CAL/posterior_check.csv"
fi
B="$(cd "${5:-build}" && pwd)/pipeline/bcsplan"
[ -f "$POST" ] && [ -f "$CHECK" ] || { echo "$1: no $POST / $CHECK (run bcsplan calibrate, or scripts/ship-set.sh)" >&2; exit 1; }
case "$SET" in */*|*.json) SET="$(cd "$(dirname "$SET")" && pwd)/$(basename "$SET")";; esac
tmp="${KEEP:-$(mktemp -d)}"; [ -n "${KEEP:-}" ] || trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp"
[ -f "$tmp/run/report.json" ] || "$B" plan --params "$SET" --fidelity "$FID" --until "$UNTIL" --out "$tmp/run" > "$tmp/plan.log"
[ -f "$tmp/run/band.csv" ] || "$B" band "$tmp/run" --posterior "$POST" > "$tmp/band.log"
fix=$(python3 - "$tmp/run/band.design.json" <<'PY'
import json, sys
print(json.dumps(json.load(open(sys.argv[1]))["fixed"]))
PY
)
python3 - "$CHECK" "$fix" > "$tmp/check.json" <<'PY'
import csv, json, sys
rows = [r for r in csv.reader(l for l in open(sys.argv[1]) if not l.startswith('#'))]
print(json.dumps({"kind": "table", "name": "band coverage check", "fixed": json.loads(sys.argv[2]),
                  "rows": [{k: float(v) for k, v in zip(rows[0], r)} for r in rows[1:]]}))
PY
# exit 8: some check runs failed (the model broke down at that sample); they are counted below
"$B" cohort "$tmp/check.json" --out "$tmp/check" --jobs 1 > "$tmp/check.log" || [ $? -eq 8 ]
python3 - "$tmp" <<'PY'
import csv, json, sys, os
d = sys.argv[1]
band = [list(map(float, r)) for r in csv.reader(l for l in open(f"{d}/run/band.csv") if not l.startswith('#')) if r[0] != 'time_h']
bj = json.load(open(f"{d}/run/band.json"))
allrows = list(csv.DictReader(open(f"{d}/check/cohort.csv")))
rows = [r for r in allrows if r['status'] == 'complete']
nfail = sum(r['status'] == 'failed' for r in allrows)
def curve(folder):
    c = list(csv.DictReader(open(f"{d}/check/{folder}/curves.csv")))
    return {float(x['time_h']): float(x['cavity_volume_fraction']) for x in c}
curves = [curve(r['folder']) for r in rows]
K = bj['samples']
print(f"band: {K} samples (nominal level (K-1)/(K+1) = {100*(K-1)/(K+1):.0f} %; {bj.get('failed_samples', 0)} band samples failed), "
      f"{len(rows)} check runs completed, {nfail} failed (the model broke down there: not counted below)")
print(f"{'time_h':>8} {'band lo':>8} {'band hi':>8} {'inside':>7}")
tot = ins = 0
for t, lo, md, hi in band:
    vals = [c[t] for c in curves if t in c]
    if not vals or t == 0: continue
    n_in = sum(lo - 1e-12 <= v <= hi + 1e-12 for v in vals)
    tot += len(vals); ins += n_in
    if t in (24, 72, 168, 240, 336, 384, 504, 672, 1344, 2688):
        print(f"{t:8g} {lo:8.4f} {hi:8.4f} {n_in:3d}/{len(vals)}")
print(f"V/V0 over all saved times: {ins}/{tot} = {100*ins/max(tot,1):.0f} % inside")
for key, col in (("dent_depth_mm", "dent_depth_mm"), ("nipple_displacement_mm", "nipple_displacement_mm")):
    lo, hi = bj[key]['lo'], bj[key]['hi']
    v = [float(r[col]) for r in rows if r[col]]
    print(f"{key}: band [{lo:.3f}, {hi:.3f}], {sum(lo <= x <= hi for x in v)}/{len(v)} check runs inside")
PY
