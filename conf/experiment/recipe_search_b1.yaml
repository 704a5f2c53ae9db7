# @package _global_
# Training-recipe search, stage B1: batch size 1 (the authors' setting) at their code's learning
# rate (1e-4) and at 1e-3, with the winner of stages A and A23 for everything else, at depth 5 and
# 10, k = 0 (4 runs, 7-12 min each on one core: 3746 optimiser steps per epoch; over the time
# budget of a default recipe, so ranked but never chosen). Same protocol as stage A.
#   python train.py -m +experiment=recipe_search_b1 \
#     $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23 \
#       --keys scaling init lr_schedule)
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
