# Residual GCN: every GCN layer plus its input (a bias-free projection where the width changes),
# so each node keeps its own signal through depth.
defaults:
  - gcn        # the paper's depth, widths and head: only the graph layer differs
  - _self_
_target_: tactilegcn.models.resgcn.ResGCN
