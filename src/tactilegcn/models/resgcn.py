"""``ResGCN``: the paper's GCN with a residual connection around every graph layer.

Each layer adds its input (or a linear projection of it, where the width changes) to the GCN
layer's output, so a node keeps its own signal however deep the network or dense the graph.
It is in the zoo to separate the GCN's propagation rule from the loss of node identity through
depth: the same ``Â`` as the GCN, with a path around it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from tactilegcn.models.dense import DenseGCN, DenseGraphNet, GCNLayer, NodeLinear


class ResGCNLayer(torch.nn.Module):
    """``GCNLayer(h) + skip(h)``: ``skip`` the identity when the width is kept, else a bias-free
    :class:`~tactilegcn.models.dense.NodeLinear` projection."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = GCNLayer(in_channels, out_channels)
        same = in_channels == out_channels
        self.skip = None if same else NodeLinear(in_channels, out_channels, bias=False)

    def reset_parameters(self, init: str = "glorot") -> None:
        self.conv.reset_parameters(init)
        if self.skip is not None:
            self.skip.reset_parameters(init)

    def forward(self, h: Tensor, op: Tensor) -> Tensor:
        return self.conv(h, op) + (h if self.skip is None else self.skip(h))


class ResGCN(DenseGraphNet):
    """Residual GCN zoo member; its operator is the GCN's ``Â``."""

    def make_layer(self, index: int, in_channels: int, out_channels: int) -> torch.nn.Module:
        return ResGCNLayer(in_channels, out_channels)

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        return DenseGCN.graph_operator(edge_index, num_nodes)
