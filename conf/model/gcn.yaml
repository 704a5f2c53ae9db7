# Parametric TactileGCN: a depth-d net uses the first d widths of the schedule (GCNConv + ReLU
# each), node features flattened into Linear(24 x last width, hidden_channels), then
# Linear(hidden_channels, 2). Depth 5 is the paper's 8-8-16-16-32.
# Every model family is a file like this one: `_target_` names the class of one member
# (docs/extending.md); this one trains by its hand-written stacked twin.
_target_: tactilegcn.models.dense.DenseGCN
depth: 5
width_schedule: [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]
hidden_channels: 128
# The authors put no activation between the two linear layers (null); relu/elu/tanh allowed.
head_activation: null
