# Small and fast, for tests and the CI pipeline: the recipe of base.yaml, one round of 5-fold
# CV, 12 epochs. Still learns (val/acc_final ~0.85 at depth 5, k = 0), so the tests check real
# training; the CI pipeline (scripts/ci-pipeline.sh) runs it at 3 epochs, a check of mechanics.
defaults:
  - base
  - _self_
profile: ci
rounds: 1
folds: 5
epochs: 12
