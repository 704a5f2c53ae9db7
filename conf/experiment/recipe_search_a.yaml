# @package _global_
# Training-recipe search, stage A: 4 input scalings x 3 learning rates x 2 initialisations x
# 2 learning-rate schedules, each recipe at depth 5 and depth 10 (96 runs, ~40 min on a 2-core
# CPU), on the search protocol (_recipe_protocol.yaml: 1 x 5-fold object-grouped CV, seed 1000,
# 64 epochs, batch 64, weight decay 5e-4, 2-epoch warm-up). Run it with
#   python train.py -m +experiment=recipe_search_a
# (the `recipe_search` DVC stage runs stages A, A23, B, B23 and B1; see docs/reproduce.md).
defaults:
  - _recipe_protocol
  - _self_

sweep:
  name: recipe_search_a
  summary: results/recipe_search/a

hydra:
  sweeper:
    params:
      train.scaling: zscore,minmax,none,per_grasp
      train.lr: 0.001,0.003,0.01
      train.init: glorot,kaiming
      train.lr_schedule: constant,cosine
      model.depth: 5,10
