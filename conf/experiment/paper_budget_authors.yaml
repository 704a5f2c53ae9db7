# @package _global_
# The authors' protocol as their code runs it (train=authors with authors_setting=code: batch 1,
# raw readings, lr 1e-4, Glorot, constant lr, weight decay 5e-4, 512 epochs) at one point of the
# paper's figures, one round of 5-fold random CV (5 fold-models), beside our recipe's point at the
# paper's budget: whether a point's distance from the paper is the recipe or the data/code (issue
# item "what differs, measured"). The frozen `paper_budget` stage trains each point of
# pipeline.paper_budget.authors that has no results/paper_budget/authors/<point>/ yet:
#   python train.py -m +experiment=paper_budget_authors model.depth=5 graph.k=19 \
#     sweep.summary=results/paper_budget/authors/depth5-k19
# Its depth 5, k = 0 run is the paper_protocol stage's (setting `code`), never trained twice.
# About 1 h per point on one core of a 2-core CPU (~6 s an epoch at depth 5); minutes on a GPU.
defaults:
  - /authors_setting: code
  - override /train: authors
  - _self_

train:
  profile: paper_budget_authors
  rounds: 1
  epochs: 512
  threads: 1
sweep:
  name: paper_budget_authors
  summary_format: trials
tracking:
  experiment: tactilegcn-authors-protocol  # its study (conf/tracking/studies.yaml)
