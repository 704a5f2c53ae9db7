"""``ChebNet``: the paper's network with Chebyshev spectral layers (Defferrard et al., 2016).

A ChebConv layer filters the node signals with a polynomial of order ``K - 1`` in the scaled
graph Laplacian, one weight matrix per order. It is the spectral alternative to the GCN that the
paper discusses (the GCN is its first-order approximation), here with PyG's defaults:
symmetric normalisation and ``lambda_max = 2``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from tactilegcn.models.dense import DenseGraphNet, NodeLinear
from tactilegcn.models.gin import edge_counts


class ChebLayer(torch.nn.Module):
    """``ChebConv(K, normalization="sym")`` in dense form: ``sum_k lins[k](T_k) + bias`` with
    ``T_0 = h``, ``T_1 = L h``, ``T_k = 2 L T_{k-1} - T_{k-2}`` and ``L`` the scaled Laplacian."""

    def __init__(self, in_channels: int, out_channels: int, K: int = 3) -> None:
        super().__init__()
        if K < 1:
            raise ValueError(f"ChebConv needs K >= 1, got {K}")
        self.lins = torch.nn.ModuleList(
            NodeLinear(in_channels, out_channels, bias=False) for _ in range(K)
        )
        self.bias = torch.nn.Parameter(torch.zeros(out_channels))

    def reset_parameters(self, init: str = "glorot") -> None:
        for lin in self.lins:
            lin.reset_parameters(init)
        with torch.no_grad():
            self.bias.zero_()

    def forward(self, h: Tensor, op: Tensor) -> Tensor:
        t_prev, t_cur = h, h
        out = self.lins[0](h)
        for k, lin in enumerate(self.lins[1:], start=1):
            t_prev, t_cur = t_cur, (op @ t_cur if k == 1 else 2 * (op @ t_cur) - t_prev)
            out = out + lin(t_cur)
        return out + self.bias


class ChebNet(DenseGraphNet):
    """ChebConv zoo member; ``K`` (>= 1) terms of the Chebyshev expansion per layer."""

    def __init__(
        self,
        depth: int,
        width_schedule: Sequence[int],
        hidden_channels: int,
        head_activation: str | None = None,
        K: int = 3,
        in_channels: int = 3,
        num_nodes: int = 24,
        num_classes: int = 2,
    ) -> None:
        self.K = int(K)  # read by make_layer, which the base constructor calls
        super().__init__(
            depth,
            width_schedule,
            hidden_channels,
            head_activation,
            in_channels,
            num_nodes,
            num_classes,
        )

    def make_layer(self, index: int, in_channels: int, out_channels: int) -> torch.nn.Module:
        return ChebLayer(in_channels, out_channels, self.K)

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        """``L = 2 (I - D^-1/2 A D^-1/2) / 2 - I = -D^-1/2 A D^-1/2`` as PyG's ``get_laplacian``
        builds it: self loops removed, duplicates summed, and ``D`` the OUT-degree (it scatters
        over ``edge_index[0]``), so on a directed graph ``L[t, s] = -A[t, s] / sqrt(d_t d_s)``
        with ``d`` counted at the source; a node without out-edges gets ``d^-1/2 = 0``."""
        adj = edge_counts(edge_index, num_nodes, self_loops=False)
        deg_out = adj.sum(dim=0)
        inv_sqrt = torch.where(deg_out > 0, deg_out.clamp(min=1).rsqrt(), 0.0)
        return -(inv_sqrt[:, None] * adj * inv_sqrt[None, :])
