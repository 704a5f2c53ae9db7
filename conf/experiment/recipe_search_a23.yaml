# @package _global_
# Training-recipe search, stage A on the complete graph: every recipe of stage A's grid at depth 5
# and k = 23, the densest graph the connectivity sweep trains (48 runs, ~10 min on 2 cores). There
# every node averages all 24 electrodes, so a scaling that centres each grasp on its own mean
# (per_grasp) leaves the network no input at all; a recipe must train here too to be chosen.
#   python train.py -m +experiment=recipe_search_a23
defaults:
  - recipe_search_a
  - _self_

sweep:
  name: recipe_search_a23
  summary: results/recipe_search/a23

hydra:
  sweeper:
    params:
      model.depth: "5"
      graph.k: "23"
