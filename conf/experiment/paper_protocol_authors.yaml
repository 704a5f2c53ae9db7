# @package _global_
# The authors' protocol at its full 512 epochs (train=authors: batch size 1, Glorot init, constant
# learning rate, weight decay 5e-4, random folds) at the paper's headline point, depth 5, k = 0:
# one round of 5-fold CV (what fits in about an hour of a 2-core CPU: ~6 s per epoch per worker),
# in two settings side by side (two joblib workers, one thread each):
#   authors_setting=code   their code's lr 1e-4 on raw readings;
#   authors_setting=paper  the paper's lr 0.01 with their min-max scaling flag.
#   python train.py -m +experiment=paper_protocol_authors
# (the frozen `paper_protocol` DVC stage; the report's "The paper's protocol, run in full").
defaults:
  - override /train: authors
  - override /hydra/launcher: joblib
  - _self_

train:
  profile: paper_protocol_authors
  rounds: 1
  epochs: 512
  threads: 1
model:
  depth: 5
graph:
  k: 0
sweep:
  name: paper_protocol_authors
  summary: results/paper_protocol/authors
  summary_format: trials

hydra:
  launcher:
    n_jobs: 2
  sweeper:
    params:
      +authors_setting: code,paper
tracking:
  experiment: tactilegcn-authors-protocol  # its study (conf/tracking/studies.yaml)
