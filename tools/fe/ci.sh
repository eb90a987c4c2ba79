#!/usr/bin/env bash
# Quick check of the finite-element reference (well under 2 minutes on 2 cores):
# installs the pinned environment (install.sh; $FE_VENV or tools/fe/.venv), then runs
# `python -m palpate_fe ci`: Hertz and Sneddon at small depth on a coarse half-space
# mesh (3 %), one Dimitriadis point (5 %), and two points of tables/axisym.csv
# recomputed on a coarse mesh (3 %). Exits non-zero on any failure.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
start=$(date +%s)
venv="$("$here/install.sh" | tail -n 1)"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
cd "$here"
"$venv/bin/python" -m palpate_fe ci
echo "tools/fe/ci.sh: $(( $(date +%s) - start )) s"
