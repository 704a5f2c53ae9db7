# GIN (Xu et al. 2019): each layer is MLP((1 + eps) h + sum of in-neighbours), no averaging.
# With eps = 0 on the complete graph (k = 23) every node gets the same sum, as under the GCN.
defaults:
  - gcn        # the paper's depth, widths and head: only the graph layer differs
  - _self_
_target_: tactilegcn.models.gin.GIN
train_eps: false
eps: 0.0
