#!/usr/bin/env bash
# The main job: install what is missing, build, and plan the built-in reference patient
# (MODEL.md section 2) into runs/reference (or the folder given as $1).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh
out="${1:-runs/reference}"
./build/pipeline/bcsplan plan --out "$out"
echo "bcsplan: results in $out (open $out/report.html; $out/fields.xdmf in ParaView)"
