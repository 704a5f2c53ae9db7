#!/usr/bin/env bash
# Main job: set up the environment, then run the DVC pipeline on the committed params.
# Extra arguments go to `dvc repro` (e.g. a stage name).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
dvc repro "$@"
