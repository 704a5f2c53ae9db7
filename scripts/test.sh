#!/usr/bin/env bash
# Tests: set up the environment, then run the test suite. Extra arguments go to pytest.
#   bash scripts/test.sh           the fast tier: every test not marked `slow` (a few minutes)
#   bash scripts/test.sh --all     everything: end-to-end, subprocess, server, browser and
#                                  fault-injection tests too (what .ci/run runs)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
tier=(-m "not slow")
args=()
for arg in "$@"; do
  if [[ "$arg" == "--all" ]]; then tier=(); else args+=("$arg"); fi
done
python -m pytest -q "${tier[@]}" "${args[@]}"
