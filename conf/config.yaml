# Root Hydra config. `params.yaml` (what `dvc repro` reads) is this config composed;
# tests/test_config.py keeps the two equal. Regenerate with `tactilegcn export-params`.
defaults:
  - data: biotacsp_v2
  - graph: tactile
  - model: gcn
  - train: laptop
  - tracking: sqlite
  - _self_

hydra:
  job:
    chdir: false            # train.py never changes the working directory
  run:
    dir: outputs/train      # fixed names (git-ignored): no timestamped folders
  sweep:
    dir: multirun
    subdir: ${hydra.job.num}
  callbacks:
    mlflow_sweep:           # one MLflow parent run per multirun
      _target_: tactilegcn.tracking.MlflowSweepCallback
