# ChebConv (Defferrard et al. 2016): a K-term Chebyshev filter of the symmetric normalised
# Laplacian (PyG's lambda_max = 2), the spectral layer the GCN approximates to first order.
defaults:
  - gcn        # the paper's depth, widths and head: only the graph layer differs
  - _self_
_target_: tactilegcn.models.cheb.ChebNet
K: 3
