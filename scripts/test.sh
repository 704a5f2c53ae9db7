#!/usr/bin/env bash
# Tests: set up the environment, then run the test suite. Extra arguments go to pytest.
#   bash scripts/test.sh           the fast tier: every test not marked `slow` (a few minutes)
#   bash scripts/test.sh --all     everything: end-to-end, subprocess, server, browser and
#                                  fault-injection tests too (what .ci/run runs)
# Tests run in parallel, one pytest-xdist worker per core (TACTILEGCN_TEST_WORKERS overrides:
# a number, or 0 for one process), each with one torch thread (tests/conftest.py).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
tier=(-m "not slow")
args=()
for arg in "$@"; do
  if [[ "$arg" == "--all" ]]; then tier=(); else args+=("$arg"); fi
done
workers=(-n "${TACTILEGCN_TEST_WORKERS:-auto}" --dist worksteal)
# Temporary files (pytest's tmp_path, so the tests' MLflow SQLite stores) on a RAM disk where
# there is one (scripts/ramdisk.sh: SQLite syncs the disk at every commit)
tmp=$(bash scripts/ramdisk.sh tests)
if [[ -n "$tmp" ]]; then
  export TMPDIR="$tmp"
  args=(-o tmp_path_retention_policy=failed "${args[@]}")  # in RAM: keep failed tests' only
fi
python -m pytest -q "${workers[@]}" "${tier[@]}" "${args[@]}"
