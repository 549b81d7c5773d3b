#!/usr/bin/env bash
# The README's test command: create .venv if needed, install the project with its dev extra, run pytest.
# Exits non-zero when any test fails or when no test ran (pytest exit code 5).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e '.[dev]'
.venv/bin/ruff check .
exec .venv/bin/python -m pytest -n 2 "$@"
