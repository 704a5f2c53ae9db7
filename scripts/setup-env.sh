#!/usr/bin/env bash
# Creates .venv (if missing) and installs the project with its pins. Idempotent: a second call
# only checks a stamp of pyproject.toml + constraints.txt and returns at once.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [[ ! -x .venv/bin/python ]]; then
  echo "setup-env: creating .venv with $python"
  "$python" -m venv .venv
fi
stamp=.venv/.tactilegcn-install-stamp
want=$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)
if [[ "$(cat "$stamp" 2>/dev/null)" != "$want" ]]; then
  echo "setup-env: installing tactilegcn and its dependencies into .venv"
  .venv/bin/python -m pip install --quiet -c constraints.txt -e '.[dev]'
  echo "$want" > "$stamp"
fi
