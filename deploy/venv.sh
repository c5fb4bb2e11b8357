# Sourced by run_all.sh and run_tests.sh: create .venv and install the project when needed.
# A stamp file per extra records an install newer than pyproject.toml; the base install is
# also satisfied by an extra's install (run_tests.sh's dev install includes the base).
ensure_venv() {
  local extra="${1:-}"
  local spec="."
  [ -n "$extra" ] && spec=".[$extra]"
  local stamp=".venv/.installed-${extra:-base}"
  if [ ! -x .venv/bin/python ]; then
    echo "creating .venv ..." >&2
    python3 -m venv .venv
  fi
  if [ -z "$extra" ]; then
    local s
    for s in .venv/.installed-*; do
      if [ -f "$s" ] && [ ! pyproject.toml -nt "$s" ]; then return 0; fi
    done
  fi
  if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "installing tello-twin ${extra:+with [$extra] }into .venv ..." >&2
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e "$spec"
    touch "$stamp"
  fi
}
