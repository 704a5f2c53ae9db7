#!/usr/bin/env bash
# Main job: set up the environment, then run the DVC pipeline on the committed params.
# Extra arguments go to `dvc repro` (e.g. a stage name). First the data (the download stage, so
# that a machine without network and without a local mirror stops here in seconds with one line
# saying what to set, before the minute of restoring runs). Then the MLflow runs that results/
# cites are restored into the local store from results/**/runs.json.gz where it lacks them (a
# fresh clone: DVC retrains nothing, yet `mlflow ui` shows every run the report links to).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
dvc repro download
tactilegcn restore-runs
dvc repro "$@"
