# @package _global_
# Our recipe (base.yaml) with the paper's budget (train=paper: 10 x 5-fold random CV, 512 epochs,
# 50 fold-models) at the paper's headline point, depth 5, k = 0: ~20 min on a 2-core CPU.
#   python train.py -m +experiment=paper_protocol_ours
# (the frozen `paper_protocol` DVC stage; the report's "The paper's protocol, run in full").
defaults:
  - override /train: paper
  - _self_

train:
  profile: paper_protocol_ours
model:
  depth: 5
graph:
  k: 0
sweep:
  name: paper_protocol_ours
  summary: results/paper_protocol/ours
  summary_format: trials

hydra:
  sweeper:
    params:
      model.depth: "5"
tracking:
  experiment: tactilegcn-paper-budget  # its study (conf/tracking/studies.yaml)
