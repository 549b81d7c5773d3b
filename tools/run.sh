#!/usr/bin/env bash
# The README's main job: create .venv if needed, install the project, run the dry run of the
# paper's 7 test points through the whole simulated stack, with a report in out/dryrun/.
# torch is not needed (set NEED_TORCH=1 for jobs that train). Extra arguments go to
# `armctl dryrun` (for example: bash tools/run.sh --servo SG90 --plant physics).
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
exec .venv/bin/armctl dryrun --report out/dryrun "$@"
