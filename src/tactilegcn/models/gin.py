"""``GIN``: the paper's network with Graph Isomorphism Network layers (Xu et al., 2019).

A GIN layer sums its in-neighbours' features, adds ``(1 + eps)`` times the node's own, and passes
the result through a two-layer MLP: no degree normalisation and no average. It is in the zoo
because the paper's accuracy falls as k-NN graphs get more edges, and the GCN's normalised
average is the usual suspect (over-smoothing); a GIN, which does not average, tests that.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.models.dense import DenseGraphNet, NodeLinear


class GINLayer(torch.nn.Module):
    """``GINConv`` in dense form: ``MLP((1 + eps) h + A h)``, MLP = Linear -> ReLU -> Linear, or
    Linear -> BatchNorm -> ReLU -> Linear with ``batch_norm`` (Xu et al.'s MLPs; PyG's ``GIN``
    model), the statistics over every node of the batch.

    ``eps`` is a parameter when ``train_eps``, else a buffer (as in PyG), so a
    :class:`~tactilegcn.models.ensemble.MemberEnsemble` stacks it either way.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        eps: float = 0.0,
        train_eps: bool = False,
        batch_norm: bool = False,
    ) -> None:
        super().__init__()
        self.initial_eps = float(eps)
        self.lin1 = NodeLinear(in_channels, out_channels)
        self.norm = torch.nn.BatchNorm1d(out_channels) if batch_norm else None
        self.lin2 = NodeLinear(out_channels, out_channels)
        if train_eps:
            self.eps = torch.nn.Parameter(torch.full((1,), self.initial_eps))
        else:
            self.register_buffer("eps", torch.full((1,), self.initial_eps))

    def reset_parameters(self, init: str = "glorot") -> None:
        self.lin1.reset_parameters(init)
        self.lin2.reset_parameters(init)
        if self.norm is not None:
            self.norm.reset_parameters()
        with torch.no_grad():
            self.eps.fill_(self.initial_eps)

    def forward(self, h: Tensor, op: Tensor) -> Tensor:
        h = self.lin1((1 + self.eps) * h + op @ h)
        if self.norm is not None:  # over the batch's nodes: [B, nodes, C] as [B * nodes, C]
            h = self.norm(h.reshape(-1, h.shape[-1])).reshape(h.shape)
        return self.lin2(F.relu(h))


class GIN(DenseGraphNet):
    """GIN zoo member; ``eps`` and ``train_eps`` as in PyG's ``GINConv``, ``batch_norm`` in the
    layers' MLPs (without it the unnormalised sums grow about 3x per layer: at depth 5 the last
    layer's activations start 200x wider than its input's).

    With ``eps = 0`` on the complete graph (k = 23) a layer computes ``MLP(sum of all nodes)``,
    the same vector at every node, as the GCN's average does: only ``eps != 0`` (or a learnt
    one) keeps the node's own signal apart there.
    """

    def __init__(
        self,
        depth: int,
        width_schedule: Sequence[int],
        hidden_channels: int,
        head_activation: str | None = None,
        eps: float = 0.0,
        train_eps: bool = False,
        batch_norm: bool = False,
        in_channels: int = 3,
        num_nodes: int = 24,
        num_classes: int = 2,
    ) -> None:
        # read by make_layer, which the base constructor calls
        self.eps, self.train_eps, self.batch_norm = float(eps), bool(train_eps), bool(batch_norm)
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
        return GINLayer(in_channels, out_channels, self.eps, self.train_eps, self.batch_norm)

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        """``A[t, s]`` = number of edges ``s -> t``, self loops included: ``GINConv`` sums over
        every edge it is given (its own term ``(1 + eps) h_t`` comes on top)."""
        return edge_counts(edge_index, num_nodes)


def edge_counts(edge_index: Tensor, num_nodes: int, self_loops: bool = True) -> Tensor:
    """Dense ``A[t, s]`` = number of edges ``s -> t``, duplicates counted (``self_loops=False``:
    the diagonal left at 0, as after PyG's ``remove_self_loops``)."""
    if edge_index.dim() != 2 or edge_index.size(0) != 2:
        raise ValueError(f"edge_index must have shape [2, E], got {tuple(edge_index.shape)}")
    if edge_index.numel() and (edge_index.min() < 0 or edge_index.max() >= num_nodes):
        raise ValueError(f"edge_index holds node ids outside [0, {num_nodes})")
    src, dst = edge_index[0].long(), edge_index[1].long()
    if not self_loops:
        src, dst = src[src != dst], dst[src != dst]
    dtype = torch.get_default_dtype()
    adj = torch.zeros(num_nodes, num_nodes, dtype=dtype, device=edge_index.device)
    adj.index_put_((dst, src), torch.ones(src.numel(), dtype=dtype, device=adj.device), True)
    return adj
