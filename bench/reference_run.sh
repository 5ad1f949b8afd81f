#!/usr/bin/env bash
# bench/reference_run.sh - plan the reference patient (MODEL.md section 2), 16 weeks at standard
# fidelity under the default set harbin2023, always afresh, and print it next to the published
# calibration and the solver cost (wall time, steps, rejected steps by reason, Newton
# iterations, time per stage): bench/calibration.sh for one set.
#   bench/reference_run.sh [DIR] [--fidelity F] [--until H] [--params SET] [other bcsplan plan options]
# DIR (default /tmp/bcs_reference) holds the run folder DIR/SET_FIDELITY_UNTILh.  BCS_FBAR=0/1
# in the environment switches tet4 F-bar patches off/on (default: the solver's).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dir=/tmp/bcs_reference
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then dir="$1"; shift; fi
fid=standard until=2688 set=harbin2023 extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --fidelity) fid="${2:?--fidelity needs a value}"; shift 2 ;;
    --until) until="${2:?--until needs a value}"; shift 2 ;;
    --params) set="${2:?--params needs a value}"; shift 2 ;;
    *) extra+=("$1"); shift ;;
  esac
done
exec "$here/calibration.sh" --sets "$set" --fidelity "$fid" --until "$until" --out "$dir" --force -- "${extra[@]}"
