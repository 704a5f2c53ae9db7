# @package _global_
# One point of the paper's two figures at the paper's budget (train=paper: 10 x 5-fold random CV,
# 512 epochs, 50 fold-models), our recipe (base.yaml). The frozen DVC stage `paper_budget` trains
# every point of pipeline.paper_budget.points that has no results/paper_budget/<point>/ yet, one
# multirun each:
#   python train.py -m +experiment=paper_budget model.depth=3 graph.k=0 \
#     sweep.summary=results/paper_budget/depth3-k0
# and gathers them into results/paper_budget/ (points.csv, fold_models.csv: the report's depth and
# k figures at the paper's budget). The depth 5, k = 0 point is the `paper_protocol` stage's run
# (conf/experiment/paper_protocol_ours.yaml): the same recipe and budget, never trained twice.
# ~20-60 min per point on a 2-core CPU (one thread each, two points at a time); minutes on a GPU.
defaults:
  - override /train: paper
  - _self_

train:
  threads: 1
sweep:
  name: paper_budget
  summary_format: trials
tracking:
  experiment: tactilegcn-paper-budget  # its study (conf/tracking/studies.yaml)
