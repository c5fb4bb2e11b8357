#!/usr/bin/env bash
# Create .venv with the dev extras if needed, check style (ruff) and types (mypy), then run the
# whole test suite (args go to pytest). A lint, format or type fault fails the run before any test starts.
set -euo pipefail
cd "$(dirname "$0")/.."
. deploy/venv.sh
ensure_venv dev
.venv/bin/ruff check --quiet .
.venv/bin/ruff format --check --quiet .
# Types ([tool.mypy] in pyproject.toml) over every package, the benchmarks included.
.venv/bin/mypy common tello_twin deploy services bench
exec .venv/bin/python -m pytest "$@"
