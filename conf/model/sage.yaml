# GraphSAGE (Hamilton et al. 2017), mean aggregation: lin_l(mean of in-neighbours) + lin_r(self),
# the node's own features weighed apart from its neighbours'.
defaults:
  - gcn        # the paper's depth, widths and head: only the graph layer differs
  - _self_
_target_: tactilegcn.models.sage.GraphSAGE
