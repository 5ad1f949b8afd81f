#!/bin/bash
# Centre rho and phi at 1, 4 and 16 weeks: the radial reduced model (`bcsplan plan --fidelity
# radial`, the product path) against 3-D runs of the same inputs.
#
# Usage: BCSPLAN=build/pipeline/bcsplan bench/radial_vs_3d.sh [--md] [3-D RUN FOLDER ...]
# Default folders: every complete row of /work/runs/cal_s1*/round0/rows/* (stage-1 design points,
# quick fidelity) and /work/runs/radial_3d/* (fresh 3-D runs).  A folder with input.json (a cohort
# row) is re-run from it with --fidelity radial; otherwise with its patient.json "params" (a set
# name) on the reference patient; a row whose resolved set's hash differs is skipped.  Also prints the harbin2023 row against the converged 3-D estimate
# (tests/data/radial_3d_reference.csv, README "Convergence": 4 and 16 weeks only).
# Differences are radial / 3-D - 1 in percent.  Runs at nice 19, one at a time.
set -u
BCSPLAN=${BCSPLAN:-build/pipeline/bcsplan}
SRC=$(cd "$(dirname "$0")/.." && pwd)
MD=0
if [ "${1:-}" = "--md" ]; then MD=1; shift; fi
if [ $# -eq 0 ]; then
  set --
  for s in /work/runs/cal_s1*/round0/rows/* /work/runs/radial_3d/*; do
    # complete 3-D runs only (a failed row's report is partial)
    # (and 3-D ones only: a radial row, e.g. of cal_s1_radial, is skipped)
    [ -f "$s/metrics.csv" ] && grep -q '"status": *"complete"' "$s/solve.json" 2>/dev/null &&
      ! grep -q '"fidelity": *"radial"' "$s/patient.json" 2>/dev/null && set -- "$@" "$s"
  done
fi
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
m() { awk -F, -v k="$2" '$1==k{print $2}' "$1/metrics.csv"; }
pct() { awk -v a="$1" -v b="$2" 'BEGIN{ if (a==""||b=="") print "n/a"; else printf "%+.1f", 100*(a/b-1) }'; }
hdr="| 3-D run | fidelity | rho 1 wk radial / 3-D (diff %) | rho 4 wk | rho 16 wk | phi 1 wk | phi 4 wk | phi 16 wk | radial CPU s |"
if [ $MD = 1 ]; then echo "$hdr"; echo "|---|---|---|---|---|---|---|---|---|"; else echo "$hdr"; fi
i=0
for d in "$@"; do
  i=$((i + 1))
  out="$TMP/r$i"
  if [ -f "$d/input.json" ]; then
    nice -n 19 "$BCSPLAN" plan "$d/input.json" --fidelity radial --out "$out" > "$TMP/log" 2>&1
  else
    # the folder's set by name (a file's base name without .json must be a shipped set; the
    # hash check below catches a mismatch)
    set_name=$(sed -n 's/.*"params": *"\([^"]*\)".*/\1/p' "$d/patient.json" | head -1)
    nice -n 19 "$BCSPLAN" plan --params "${set_name%.json}" --fidelity radial --until 2688 --out "$out" > "$TMP/log" 2>&1
  fi
  if [ $? -ne 0 ]; then echo "| $d | radial FAILED: $(tail -1 "$TMP/log") |"; continue; fi
  fid=$(sed -n 's/.*"fidelity": *"\([^"]*\)".*/\1/p' "$d/patient.json" | head -1)
  h3=$(sed -n 's/.*"params_hash": *"\([^"]*\)".*/\1/p' "$d/patient.json" | head -1)
  hr=$(sed -n 's/.*"params_hash": *"\([^"]*\)".*/\1/p' "$out/patient.json" | head -1)
  if [ "$h3" != "$hr" ]; then echo "| $d | parameter sets differ (hash $h3 vs $hr): skipped |"; continue; fi
  row="| ${d#/work/runs/} | $fid |"
  for q in rho phi; do
    for w in 1 4 16; do
      a=$(m "$out" ${q}_centre_week$w); b=$(m "$d" ${q}_centre_week$w)
      if [ $q = rho ]; then f="%.3g"; else f="%.3f"; fi
      row="$row $(printf "$f / $f" "${a:-nan}" "${b:-nan}") ($(pct "$a" "$b")) |"
    done
  done
  cpu=$(sed -n 's/.*"cpu_s": *\([0-9.]*\).*/\1/p' "$out/solve.json")
  echo "$row $cpu |"
done
# harbin2023 against the converged 3-D estimate
out="$TMP/h23"
nice -n 19 "$BCSPLAN" plan --params harbin2023 --fidelity radial --until 2688 --out "$out" > "$TMP/log" 2>&1
ref=$(grep '^harbin2023 3-D converged' "$SRC/tests/data/radial_3d_reference.csv")
IFS=, read -r _ _ _ _ _ r4 p4 r16 p16 _ _ <<< "$ref"
row="| harbin2023, 3-D converged (README Convergence) | Richardson | $(printf '%.3g' "$(m "$out" rho_centre_week1)") / - |"
row="$row $(printf '%.3g / %.3g' "$(m "$out" rho_centre_week4)" "$r4") ($(pct "$(m "$out" rho_centre_week4)" "$r4")) |"
row="$row $(printf '%.3g / %.3g' "$(m "$out" rho_centre_week16)" "$r16") ($(pct "$(m "$out" rho_centre_week16)" "$r16")) |"
row="$row $(printf '%.3f' "$(m "$out" phi_centre_week1)") / - |"
row="$row $(printf '%.3f / %.3f' "$(m "$out" phi_centre_week4)" "$p4") ($(pct "$(m "$out" phi_centre_week4)" "$p4")) |"
row="$row $(printf '%.3f / %.3f' "$(m "$out" phi_centre_week16)" "$p16") ($(pct "$(m "$out" phi_centre_week16)" "$p16")) |"
echo "$row $(sed -n 's/.*"cpu_s": *\([0-9.]*\).*/\1/p' "$out/solve.json") |"
