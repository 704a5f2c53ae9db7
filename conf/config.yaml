# Root Hydra config. `params.yaml` (what `dvc repro` reads) is this config composed;
# tests/test_config.py keeps the two equal. Regenerate with `tactilegcn export-params`.
defaults:
  - data: biotacsp_v2
  - graph: tactile
  - model: gcn
  - train: laptop
  - tracking: sqlite
  - pipeline: paper
  - _self_

# Set by the pipeline's sweep stages: the name tags the sweep's parent run, and with `summary`
# set the sweep writes its runs' metrics there when it ends (for dvc metrics/plots and the report):
# as one point per (depth, k) (`points`), or one row per run with its recipe (`trials`: the
# recipe search, several recipes per configuration).
sweep:
  name: null
  summary: null
  summary_format: points

hydra:
  job:
    chdir: false            # train.py never changes the working directory
  run:
    dir: outputs/train      # fixed names (git-ignored): no timestamped folders
  sweep:
    dir: multirun           # jobs in multirun/<job number> (Hydra's default subdir)
  callbacks:
    mlflow_sweep:           # one MLflow parent run per multirun
      _target_: tactilegcn.tracking.MlflowSweepCallback
