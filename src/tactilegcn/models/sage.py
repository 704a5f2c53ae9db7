"""``GraphSAGE``: the paper's network with mean-aggregating SAGE layers (Hamilton et al., 2017).

A SAGE layer averages its in-neighbours like a GCN, but weighs the node's own features with a
separate matrix instead of mixing them into the average. It is in the zoo to test whether the
paper's drop of accuracy with more k-NN edges is the GCN's over-smoothing: with its own weight,
a node stays distinct from the neighbourhood mean even on the complete graph.
"""

from __future__ import annotations

import torch
from torch import Tensor

from tactilegcn.models.dense import DenseGraphNet, NodeLinear
from tactilegcn.models.gin import edge_counts


class SAGELayer(torch.nn.Module):
    """``SAGEConv(aggr="mean")`` in dense form: ``lin_l(M h) + lin_r(h)``, ``M`` the mean over
    in-neighbours; ``lin_l`` with a bias, ``lin_r`` without (as PyG)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.lin_l = NodeLinear(in_channels, out_channels)
        self.lin_r = NodeLinear(in_channels, out_channels, bias=False)

    def reset_parameters(self, init: str = "glorot") -> None:
        self.lin_l.reset_parameters(init)
        self.lin_r.reset_parameters(init)

    def forward(self, h: Tensor, op: Tensor) -> Tensor:
        return self.lin_l(op @ h) + self.lin_r(h)


class GraphSAGE(DenseGraphNet):
    """GraphSAGE zoo member (mean aggregation, root weight, no normalisation of the output)."""

    def make_layer(self, index: int, in_channels: int, out_channels: int) -> torch.nn.Module:
        return SAGELayer(in_channels, out_channels)

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        """``M[t, s]`` = (edges ``s -> t``) / (in-degree of ``t``): each row sums to 1, or is 0
        for a node without in-edges. Self loops and duplicates count as the edges they are
        (``SAGEConv`` neither adds nor removes any)."""
        counts = edge_counts(edge_index, num_nodes)
        return counts / counts.sum(dim=1, keepdim=True).clamp(min=1)
