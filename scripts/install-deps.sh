#!/usr/bin/env bash
# Install (from Debian 12 packages) whatever bcsplan needs and is missing.
#   scripts/install-deps.sh          build + run dependencies
#   scripts/install-deps.sh --test   also what the tests need (headless Chromium; clang and its
#                                    runtime libraries for the libFuzzer targets)
set -euo pipefail
pkgs=(cmake make gcc g++ pkg-config libgmsh-dev libcgal-dev libboost-dev libsuitesparse-dev
      libhdf5-dev hdf5-tools libgsl-dev liblapacke-dev libopenblas-dev libjson-c-dev
      libcairo2-dev libcmocka-dev)
# --test: headless Chromium (report tests), clang + its runtime (fuzzing, sanitizers), a local
# Slurm with munge (test_cohort_slurm)
if [ "${1:-}" = "--test" ]; then pkgs+=(chromium clang libclang-rt-14-dev slurmctld slurmd slurm-client munge); fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "bcsplan: installing missing Debian packages: ${missing[*]}" >&2
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq || true
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
