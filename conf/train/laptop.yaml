# The default profile (`dvc repro`): the recipe of base.yaml on a budget that runs the whole
# pipeline (both sweeps and the generalization model) in about 15 min on a 2-core laptop CPU.
defaults:
  - base
  - _self_
profile: laptop
rounds: 2
folds: 5
epochs: 64
