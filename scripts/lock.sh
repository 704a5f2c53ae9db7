#!/usr/bin/env bash
# Regenerates requirements.lock: every package the project and its dev extra need, pinned, resolved
# by pip-tools' pip-compile from pyproject.toml with constraints.txt (the CPU build of torch).
# Run it after changing a dependency in pyproject.toml, then run the tests and commit the lock.
# pip-tools runs from a throw-away venv, so .venv keeps exactly what the lock says.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python=${PYTHON:-$(command -v python3.11 || command -v python3)}
tools=$(mktemp -d)
trap 'rm -rf "$tools"' EXIT
"$python" -m venv "$tools"
"$tools/bin/python" -m pip install --quiet "pip-tools>=7.4,<8"
# --no-emit-find-links / --no-emit-index-url: no machine's package folders or mirrors in the file
"$tools/bin/pip-compile" --quiet --extra dev --constraint constraints.txt --strip-extras \
  --no-emit-index-url --no-emit-find-links --output-file requirements.lock pyproject.toml
echo "lock: wrote requirements.lock ($(grep -c '==' requirements.lock) pins)"
