# Root Hydra config. `params.yaml` (what `dvc repro` reads) is this config composed;
# tests/test_config.py keeps the two equal. Regenerate with `tactilegcn export-params`.
defaults:
  - data: biotacsp_v2
  - graph: tactile
  - model: gcn
  - train: laptop
  - tracking: sqlite
  - pipeline: paper
  # every model family the pipeline compares (the baselines stage, the GIN k sweep): its
  # conf/model/<name>.yaml as `models.<name>`; runs never log this section
  - model@models.gin: gin
  - model@models.sage: sage
  - model@models.cheb: cheb
  - model@models.resgcn: resgcn
  - model@models.tactile_cnn: tactile_cnn
  - _self_

# Set by the pipeline's sweep stages: the name tags the sweep's parent run, and with `summary`
# set the sweep writes its runs' metrics there when it ends (for dvc metrics/plots and the report):
# as one point per (depth, k) (`points`), or one row per run with its recipe (`trials`: the
# recipe search, several recipes per configuration).
sweep:
  name: null
  summary: null
  summary_format: points
  # true: a configuration whose run already FINISHED in the store with the same resolved config,
  # code and data (tag tactilegcn.config_key) is copied into this sweep instead of trained again;
  # the pipeline's sweeps set it from pipeline.reuse (a sweep killed at configuration 17 keeps
  # the first 16). false (the default by hand) always trains.
  reuse: false

hydra:
  job:
    chdir: false            # train.py never changes the working directory
  run:
    dir: outputs/train      # fixed names (git-ignored): no timestamped folders
  sweep:
    dir: multirun           # jobs in multirun/<job number> (Hydra's default subdir)
  callbacks:
    mlflow_sweep:           # one MLflow parent run per multirun
      _target_: tactilegcn.experiments.sweep.MlflowSweepCallback
