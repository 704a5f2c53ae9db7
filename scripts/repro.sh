#!/usr/bin/env bash
# Main job: set up the environment, then run the DVC pipeline on the committed params.
# Extra arguments go to `dvc repro` (e.g. a stage name). The set-up comes first: the data check
# is the download stage, which needs .venv (a set-up .venv: a stamp check, about a second; a fresh
# clone installs requirements.lock first, one to two minutes, kept for the next try, and tries
# npm for the Vega libraries once, about 20 s where there is no registry). Then the
# data, so that a machine without network and without a local mirror stops there, seconds after
# the set-up, with one line saying what to set, before the minute of restoring runs. Then the
# MLflow runs that results/ cites are restored into the local store from results/**/runs.json.gz
# where it lacks them (a fresh clone: DVC retrains nothing, yet `mlflow ui` shows every run the
# report links to).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-env.sh
export PATH="$PWD/.venv/bin:$PATH"
dvc repro download
tactilegcn restore-runs
dvc repro "$@"
