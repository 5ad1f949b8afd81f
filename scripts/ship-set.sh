#!/usr/bin/env bash
# Ship a calibrated parameter set into the project's data folder, with the posterior samples
# `bcsplan band` uses by default for it:
#   scripts/ship-set.sh STAGE2_DIR NAME [STAGE1_DIR]
# copies STAGE2_DIR/NAME.json to data/params/NAME.json and writes
# data/params/NAME.posterior.csv (and NAME.posterior_check.csv, the independent samples for a
# coverage check). With STAGE1_DIR, each row pairs stage 1's sample i with stage 2's sample i
# (16 each): stage 2 was calibrated at the stage-1 set, so the pairing treats the two stages'
# uncertainties as independent, which ignores how the contraction data would re-weight the
# histology samples: the band is then wider than the joint posterior's (conservative).
set -euo pipefail
cd "$(dirname "$0")/.."
S2="$1"; NAME="$2"; S1="${3:-}"
[ -f "$S2/$NAME.json" ] || { echo "$S2/$NAME.json: no such set (run bcsplan calibrate --name $NAME)" >&2; exit 1; }
for f in posterior.csv posterior_check.csv; do
  [ -f "$S2/$f" ] || { echo "$S2/$f missing" >&2; exit 1; }
  [ -z "$S1" ] || [ -f "$S1/$f" ] || { echo "$S1/$f missing" >&2; exit 1; }
done
cp "$S2/$NAME.json" "data/params/$NAME.json.tmp" && mv "data/params/$NAME.json.tmp" "data/params/$NAME.json"
for f in posterior posterior_check; do
  python3 - "$S2/$f.csv" "${S1:+$S1/$f.csv}" > "data/params/$NAME.$f.csv.tmp" <<'PY'
import sys
def read(p):
    com, rows = [], []
    for line in open(p):
        line = line.rstrip('\n')
        if line.startswith('#'): com.append(line[1:].strip())
        elif line: rows.append(line.split(','))
    return com, rows[0], rows[1:]
c2, h2, r2 = read(sys.argv[1])
if len(sys.argv) > 2 and sys.argv[2]:
    c1, h1, r1 = read(sys.argv[2])
    n = min(len(r1), len(r2))
    print(f"# {n} samples: row i pairs sample i of stage 1 ({sys.argv[2]}) with sample i of stage 2 "
          f"({sys.argv[1]}); the stages' uncertainties treated as independent (conservative).")
    print(f"# stage 1: {' '.join(c1)}")
    print(f"# stage 2: {' '.join(c2)}")
    print(','.join(h1 + h2))
    for a, b in zip(r1[:n], r2[:n]): print(','.join(a + b))
else:
    for c in c2: print('# ' + c)
    print(','.join(h2))
    for r in r2: print(','.join(r))
PY
  mv "data/params/$NAME.$f.csv.tmp" "data/params/$NAME.$f.csv"
done
echo "shipped data/params/$NAME.json, $NAME.posterior.csv, $NAME.posterior_check.csv"
