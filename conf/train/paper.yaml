# The paper's protocol: 10 rounds of 5-fold cross-validation, 512 epochs, Adam (lr 0.01,
# weight decay 5e-4). 50 fold-models per configuration: meant for a GPU.
profile: paper
rounds: 10
folds: 5
epochs: 512
# The paper does not state its batch size (the authors' code could only run 1). 32 is our
# default, not tuned: it keeps the stacked trainer fast; try train.batch_size=1 for theirs.
batch_size: 32
lr: 0.01
weight_decay: 5.0e-4
# zscore (per finger, fitted on each fold's training part) | minmax (the authors' per-finger
# min-max) | none. With lr 0.01, min-max-scaled inputs left every fold at chance accuracy
# (0.50 after 8 epochs) while z-scored ones reached 0.80; see README.
scaling: zscore
seed: 0
device: auto        # auto: CUDA when present, else CPU
threads: 0          # torch threads; 0 keeps torch's default (set 1 per joblib worker)
