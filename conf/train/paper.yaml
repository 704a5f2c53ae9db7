# The paper's budget with our recipe (base.yaml): 10 rounds of 5-fold cross-validation, 512
# epochs, 50 fold-models per configuration. Meant for a GPU. The authors' own protocol (batch
# size 1, raw readings, constant learning rate) is the `authors` profile.
defaults:
  - base
  - _self_
profile: paper
rounds: 10
folds: 5
epochs: 512
