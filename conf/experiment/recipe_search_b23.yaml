# @package _global_
# Training-recipe search, stage B on the complete graph: stage B's recipes at depth 5 and k = 23
# (8 runs), so that they face the same three probes as stage A's.
#   python train.py -m +experiment=recipe_search_b23 $(tactilegcn recipe-winner ...)
defaults:
  - recipe_search_b
  - _self_

sweep:
  name: recipe_search_b23
  summary: results/recipe_search/b23

hydra:
  sweeper:
    params:
      model.depth: "5"
      graph.k: "23"
