# @package _global_
# The protocol every stage of the training-recipe search shares (recipe_search_a / _b / _b1
# include it and add their sweep): 1 x 5-fold *object-grouped* CV with a seed (1000) that no
# reported sweep uses, 64 epochs (the laptop budget), k = 0, two joblib workers. Every train.*
# value is stated here, none taken from a profile, so a changed profile never changes what the
# search ran. The test sets are never read.
defaults:
  - override /hydra/launcher: joblib

train:
  profile: recipe_search
  rounds: 1
  folds: 5
  epochs: 64
  cv: grouped
  seed: 1000
  batch_size: 64
  lr: 0.003
  lr_schedule: cosine
  warmup_epochs: 2
  grad_clip: null
  weight_decay: 5.0e-4
  init: kaiming
  scaling: per_grasp
  threads: 1
graph:
  k: 0
tracking:
  log_fold_curves: false
  experiment: tactilegcn-recipe-search  # its study (conf/tracking/studies.yaml)
sweep:
  summary_format: trials

hydra:
  launcher:
    n_jobs: 2
