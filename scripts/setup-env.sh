#!/usr/bin/env bash
# Creates .venv (if missing) and installs exactly requirements.lock, then the project itself
# (editable, no further dependencies). Idempotent: a second call only checks a stamp of
# pyproject.toml + constraints.txt + requirements.lock and returns at once. Then
# scripts/setup-vega.sh: the Vega libraries of `dvc plots show`'s page (npm, where there is one).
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
# uv installs the lock faster than pip (a new venv: 123 s against 312 s, back to back beside a
# test run). It runs from a scratch folder, so the venv holds the lock and nothing else; torch's
# wheel is the one pip's own configuration finds (pip download: the CPU build a machine keeps on
# disk, where it keeps one). --compile-bytecode, as pip does: where PYTHONDONTWRITEBYTECODE is
# set (as on these machines) no process would ever cache one, and every test subprocess would
# compile torch, MLflow and the rest from source (the tests took 1565 s so, against 1072 s).
# Where uv cannot install (TACTILEGCN_NO_UV=1, or it fails), pip installs the lock as before.
uv_version=${TACTILEGCN_UV_VERSION:-0.13.15}
install_lock_with_uv() {
  local tmp torch_pin status=0
  torch_pin=$(grep -E '^torch==' requirements.lock) || return 1
  tmp=$(mktemp -d)
  .venv/bin/python -m pip download --quiet --no-deps -d "$tmp/wheels" "$torch_pin" &&
    .venv/bin/python -m pip install --quiet --target "$tmp/uv" "uv==$uv_version" &&
    "$tmp/uv/bin/uv" pip install --quiet --compile-bytecode --python .venv/bin/python \
      "$tmp"/wheels/torch-*.whl -r requirements.lock || status=1
  rm -rf "$tmp"
  return "$status"
}
if [[ "$(cat "$stamp" 2>/dev/null)" != "$want" ]]; then
  echo "setup-env: installing requirements.lock and tactilegcn into .venv"
  if [[ "${TACTILEGCN_NO_UV:-}" == 1 ]] || ! install_lock_with_uv; then
    [[ "${TACTILEGCN_NO_UV:-}" == 1 ]] || echo "setup-env: uv did not install the lock; pip will"
    .venv/bin/python -m pip install --quiet -r requirements.lock
  fi
  .venv/bin/python -m pip install --quiet --no-deps -e .
  .venv/bin/python -m pip check
  echo "$want" > "$stamp"
fi
# the Vega libraries of `dvc plots show`'s page (vega/plots.html), from npm; skipped without npm
bash scripts/setup-vega.sh
