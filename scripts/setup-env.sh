#!/usr/bin/env bash
# Creates .venv (if missing) and installs exactly requirements.lock, then the project itself
# (editable, no further dependencies). Idempotent: a second call only checks a stamp of
# pyproject.toml + constraints.txt + requirements.lock and returns at once.
# The lock is pip-compile's resolution of pyproject.toml (scripts/lock.sh regenerates it);
# tests/test_lock.py fails when what is installed differs from it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [[ ! -x .venv/bin/python ]]; then
  echo "setup-env: creating .venv with $python"
  "$python" -m venv .venv
fi
stamp=.venv/.tactilegcn-install-stamp
want=$(cat pyproject.toml constraints.txt requirements.lock | sha256sum | cut -d' ' -f1)
if [[ "$(cat "$stamp" 2>/dev/null)" != "$want" ]]; then
  echo "setup-env: installing requirements.lock and tactilegcn into .venv"
  .venv/bin/python -m pip install --quiet -r requirements.lock
  .venv/bin/python -m pip install --quiet --no-deps -e .
  .venv/bin/python -m pip check
  echo "$want" > "$stamp"
fi
