# A shared MLflow tracking server (`mlflow server ...`, see docs/scaling-out.md):
# `python train.py tracking=server tracking.uri=http://tracking-host:5000`. Artifacts go through
# the server (its --artifacts-destination); nothing is written to a local store.
defaults:
  - sqlite
  - _self_
uri: http://127.0.0.1:5000
artifact_root: null
