# @package _global_
# Training-recipe search, stage B1: batch size 1 (the authors' setting) at their code's learning
# rate (1e-4) and at 1e-3, with stage A's winner for everything else, at depth 5 and 10 (4 runs,
# each ~10-25 min on a 2-core CPU: 3746 optimiser steps per epoch). Same protocol as stage A.
#   python train.py -m +experiment=recipe_search_b1 \
#     $(tactilegcn recipe-winner results/recipe_search/a --keys scaling init lr_schedule)
defaults:
  - _recipe_protocol
  - _self_

train:
  batch_size: 1
  warmup_epochs: 0

sweep:
  name: recipe_search_b1
  summary: results/recipe_search/b1

hydra:
  sweeper:
    params:
      train.lr: 0.0001,0.001
      model.depth: 5,10
