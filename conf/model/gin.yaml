# GIN (Xu et al. 2019): each layer is MLP((1 + eps) h + sum of in-neighbours), no averaging.
# With a fixed eps = 0 on the complete graph (k = 23) every node would get the same sum, as under
# the GCN; a learnt eps (GIN-eps, train_eps) weighs the node's own features apart and can keep
# them, which is the contrast the over-smoothing comparison needs.
defaults:
  - gcn        # the paper's depth, widths and head: only the graph layer differs
  - _self_
_target_: tactilegcn.models.gin.GIN
train_eps: true
eps: 0.0
# batch norm in each layer's MLP (Xu et al.'s; PyG's GIN model): without it the sums grow ~3x per
# layer and the last of 5 layers starts 200x wider than its input, which the shared recipe does
# not train (0.77 against the GCN's 0.85 at the ci profile)
batch_norm: true
