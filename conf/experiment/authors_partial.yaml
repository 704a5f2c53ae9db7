# @package _global_
# The authors' protocol (train=authors: batch size 1, raw readings, constant learning rate,
# weight decay 5e-4, glorot init, random folds), cut to what a 2-core CPU trains in about 15 min:
# depth 5, k = 0, one round of 5-fold CV, 128 epochs (the length of one training in the authors'
# logs) instead of 10 x 5 folds and 512 epochs; at the paper's learning rate (0.01) and the
# authors' code's (1e-4), side by side (two joblib workers, ~6.6 s per epoch each).
#   python train.py -m +experiment=authors_partial
# (the frozen `authors_protocol` DVC stage; the report's "The authors' protocol (partial)").
defaults:
  - override /train: authors
  - override /hydra/launcher: joblib
  - _self_

train:
  profile: authors_partial
  rounds: 1
  epochs: 128
  threads: 1
model:
  depth: 5
graph:
  k: 0
sweep:
  name: authors_partial
  summary: results/authors_protocol
  summary_format: trials

hydra:
  launcher:
    n_jobs: 2
  sweeper:
    params:
      train.lr: 0.01,0.0001
tracking:
  experiment: tactilegcn-authors-protocol  # its study (conf/tracking/studies.yaml)
