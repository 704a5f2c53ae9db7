# @package _global_
# Training-recipe search, stage B1 on the complete graph: stage B1's batch-size-1 recipes at
# depth 5 and k = 23 (2 runs, ~7 min each on one core), so that they face the same three probes as
# every other recipe.
#   python train.py -m +experiment=recipe_search_b1_23 $(tactilegcn recipe-winner ...)
defaults:
  - recipe_search_b1
  - _self_

sweep:
  name: recipe_search_b1_23
  summary: results/recipe_search/b1_23

hydra:
  sweeper:
    params:
      model.depth: "5"
      graph.k: "23"
