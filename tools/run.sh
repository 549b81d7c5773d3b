#!/usr/bin/env bash
# The README's main job: create .venv if needed, install the project, run it.
# For now: `armctl ik` on the paper's 7 test points (SPEC.md), human tables on stdout and all
# 7 answers as CSV in out/paper7_ik.csv. torch is not needed for this (set NEED_TORCH=1 for
# jobs that train).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
NEED_TORCH=${NEED_TORCH:-0}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
if [ "$NEED_TORCH" = 1 ]; then
    .venv/bin/python -m pip install -q torch==2.13.0
fi
.venv/bin/python -m pip install -q -e .

ARMCTL=.venv/bin/armctl
mkdir -p out
# The paper's 7 test points, in mm (SPEC.md gives them in cm).
POINTS=(
    "163.9 17.22 211"
    "210 50 150"
    "185.4 82.5 122.8"
    "240 165 73"
    "120 90 210"
    "80 40 250"
    "140 110 160"
)
{
    echo "x_mm,y_mm,z_mm"
    for p in "${POINTS[@]}"; do echo "${p// /,}"; done
} > out/paper7_targets.csv
n=0
for p in "${POINTS[@]}"; do
    n=$((n + 1))
    echo "=== paper test point $n: $p mm"
    # shellcheck disable=SC2086  # split the point into X Y Z on purpose
    "$ARMCTL" ik $p "$@"
    echo
done
"$ARMCTL" ik --batch out/paper7_targets.csv --out out/paper7_ik.csv "$@"
