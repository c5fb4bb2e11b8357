#!/usr/bin/env bash
# Start the whole tello-twin stack (router, sim, driver, twin, rrn, teleop); Ctrl-C stops it all.
# Creates .venv and installs the project on first use. `--help` lists every flag.
set -euo pipefail
cd "$(dirname "$0")/.."
for arg in "$@"; do
  case "$arg" in
    -h|--help) exec python3 -m deploy.run_all --help ;;
  esac
done
. deploy/venv.sh
ensure_venv
# exec: the supervisor gets Ctrl-C/SIGTERM itself and stops every process it started, by pid.
exec .venv/bin/python -m deploy.run_all "$@"
