# The training recipe every profile shares (profiles state only their budget). Chosen by the
# recipe search on object-grouped validation folds that no reported sweep uses (never the test
# sets): `dvc repro recipe_search` after `dvc unfreeze recipe_search`; its trials are in
# results/recipe_search/ and in the report's "How the training recipe was chosen".
# tests/test_recipe.py checks that these values are the search's winner.
profile: base
rounds: 2
folds: 5
epochs: 64
# random: the paper's stratified k-fold over all grasps | grouped: stratified group k-fold by
# object (every object's grasps in one validation fold only), as the test sets are new objects
cv: random
batch_size: 64
lr: 0.003
# constant | cosine (half a cosine from lr to 0 over all steps), after a linear warm-up
lr_schedule: cosine
warmup_epochs: 2
grad_clip: null     # per-member gradient L2 norm cap, null for none
weight_decay: 5.0e-4
# glorot (GCNConv's default, the authors') | kaiming (He uniform: keeps the signal of a deep ReLU
# stack from shrinking layer by layer; with glorot depths 8-10 died at chance)
init: kaiming
# zscore (per finger, fitted on each fold's training part) | minmax (the authors' per-finger
# min-max) | none (raw readings) | per_grasp (each grasp's fingers standardised over their 24
# electrodes, which removes the sensor's baseline drift between recording sessions, then z-scored;
# it scored best at k = 0 but leaves the complete graph k = 23 no input: there every node averages
# all 24 electrodes, and per_grasp makes that average 0 for every grasp)
scaling: zscore
# none | noise: the authors' later augmentation. Every batch is trained twice, once as it is and
# once with uniform integer noise in [-a, a] added to each raw electrode reading (independently),
# a = noise_counts per finger (index, middle, thumb); the scaling is applied after the noise.
augment: none
noise_counts: [287, 197, 236]
seed: 0
# Every N epochs the stack's model, optimiser and RNG state go to
# <checkpoint_dir>/<config key>.pt (atomically); a rerun of the same configuration, code and data
# continues from there and ends with the same numbers as an uninterrupted run. 0: off.
checkpoint_every: 16
checkpoint_dir: checkpoints
device: auto        # auto: CUDA when present, else CPU
threads: 0          # torch threads; 0 keeps torch's default (set 1 per joblib worker)
