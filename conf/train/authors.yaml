# The authors' protocol as their code ran it (../shared/reference/README.md): batch size 1 (their
# flattening only works for 1), raw readings (their min-max flag is off unless given; use
# train.scaling=minmax for it), Adam with weight decay 5e-4 and a constant learning rate,
# 512 epochs, 10 x 5-fold CV, random folds. The paper states lr 0.01 (the default here); their
# code's default is 1e-4: `train.lr=1e-4`. The number to compare with the paper is
# val/acc_best_epoch (per fold the best epoch on the validation data, as they reported).
# 50 fold-models at batch 1 train together (one grasp each per step): ~28 s per epoch on a 2-core
# CPU, i.e. ~4 h per configuration. Meant for a GPU.
profile: authors
rounds: 10
folds: 5
epochs: 512
cv: random
batch_size: 1
lr: 0.01
lr_schedule: constant
warmup_epochs: 0
grad_clip: null
weight_decay: 5.0e-4
init: glorot
scaling: none
# Their noise augmentation came after the paper (train.augment=noise turns it on)
augment: none
noise_counts: [287, 197, 236]
seed: 0
# Every N epochs the stack's model, optimiser and RNG state go to
# <checkpoint_dir>/<config key>.pt (atomically); a rerun of the same configuration, code and data
# continues from there and ends with the same numbers as an uninterrupted run. 0: off.
checkpoint_every: 16
checkpoint_dir: checkpoints
device: auto
threads: 0
