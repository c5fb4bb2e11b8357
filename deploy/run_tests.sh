#!/usr/bin/env bash
# Create .venv with the dev extras if needed, check style (ruff), then run the whole test suite
# (args go to pytest). A lint or format fault fails the run before any test starts.
set -euo pipefail
cd "$(dirname "$0")/.."
. deploy/venv.sh
ensure_venv dev
.venv/bin/ruff check --quiet .
.venv/bin/ruff format --check --quiet .
exec .venv/bin/python -m pytest "$@"
