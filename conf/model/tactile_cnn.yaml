# TactileCNN: each grasp's readings as a 3-channel 12 x 11 tactile image (one channel per finger,
# our electrode layout from the paper's taxel table, src/tactilegcn/data/tactile_image.py), conv
# layers (BatchNorm + ReLU), flattened into Linear(., hidden_channels), then Linear(., 2).
# After Zapata-Impata et al. (one conv layer + batch norm, flips and 10-degree rotations as
# augmentation, each image standardised on its own; ../shared/reference/README.md). The
# per-image standardisation is train.scaling=per_grasp, so run it as:
#   python train.py model=tactile_cnn train.scaling=per_grasp
# Their Adam lr 1e-4 and batch 32 are train settings, not the model's.
_target_: tactilegcn.models.tactile_cnn.TactileCNN
depth: 1
# 16 filters: 2.4x the training throughput of 32 on a CPU (the head reads 16 x 132 features);
# deeper variants double the width as the GCN schedule does
width_schedule: [16, 32, 64, 64]
hidden_channels: 128
head_activation: relu
kernel_size: 3
batch_norm: true
# nearest: every cell takes its nearest electrode's value (no empty cells); none: zeros around
fill: nearest
height: 12
width: 11
flip: true
rotate_deg: 10.0
