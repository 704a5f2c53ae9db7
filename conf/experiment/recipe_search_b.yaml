# @package _global_
# Training-recipe search, stage B: batch size x weight decay around the winner of stages A and
# A23 (its scaling, learning rate, initialisation and schedule come on the command line), each at
# depth 5 and depth 10, k = 0 (16 runs; B23 adds their k = 23 probe). Same protocol as stage A
# (_recipe_protocol.yaml: 1 x 5-fold object-grouped CV, seed 1000, 64 epochs). The
# `recipe_search` DVC stage runs it as
#   python train.py -m +experiment=recipe_search_b \
#     $(tactilegcn recipe-winner results/recipe_search/a results/recipe_search/a23 \
#       --keys scaling lr init lr_schedule)
defaults:
  - _recipe_protocol
  - _self_

sweep:
  name: recipe_search_b
  summary: results/recipe_search/b

hydra:
  sweeper:
    params:
      train.batch_size: 16,32,64,128
      train.weight_decay: 0.0,5.0e-4
      model.depth: 5,10
