# Root Hydra config. `params.yaml` (what `dvc repro` reads) is this config composed;
# tests/test_config.py keeps the two equal. Regenerate with `tactilegcn export-params`.
defaults:
  - data: biotacsp_v2
  - graph: tactile
  - _self_
