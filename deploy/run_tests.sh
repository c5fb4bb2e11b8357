#!/usr/bin/env bash
# Create .venv with the dev extras if needed, then run the whole test suite (args go to pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
. deploy/venv.sh
ensure_venv dev
exec .venv/bin/python -m pytest "$@"
