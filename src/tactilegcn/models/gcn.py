"""``TactileGCN``, the PyG reference network, and the dense propagation matrix of its graphs.

``TactileGCN`` follows the IJCNN 2019 architecture: a chain of GCN layers over the 24 BioTac
electrodes, the node features of each graph flattened into one vector, and a two-layer MLP head.
Its stacked twin for many members is :mod:`tactilegcn.models.stacked_gcn`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.config.views import HEAD_ACTIVATIONS

#: Layer widths of the deepest network in the paper; shallower networks use a prefix of it.
PAPER_WIDTHS: tuple[int, ...] = (8, 8, 16, 16, 32, 32, 48, 48, 64, 64)


def widths_for_depth(depth: int, schedule: Sequence[int] = PAPER_WIDTHS) -> tuple[int, ...]:
    """Return the first ``depth`` GCN widths of ``schedule``.

    Raises:
        ValueError: if ``depth`` is not in ``1..len(schedule)``.
    """
    if not 1 <= depth <= len(schedule):
        raise ValueError(f"depth must be between 1 and {len(schedule)}, got {depth}")
    return tuple(int(w) for w in schedule[:depth])


def head_activation_fn(name: str | None) -> Callable[[Tensor], Tensor]:
    # None is the identity: the authors' head has no non-linearity between its two linears.
    if name is None:
        return _identity
    if name == "relu":
        return F.relu
    if name == "elu":
        return F.elu
    if name == "tanh":
        return torch.tanh
    raise ValueError(f"head_activation must be None or one of {HEAD_ACTIVATIONS}, got {name!r}")


def _identity(x: Tensor) -> Tensor:
    return x


def arch_config(model: torch.nn.Module) -> dict:
    """The constructor arguments of a TactileGCN or a StackedDenseGCN (shared by both)."""
    return {
        "in_channels": model.in_channels,
        "widths": model.widths,
        "num_nodes": model.num_nodes,
        "hidden_channels": model.hidden_channels,
        "num_classes": model.num_classes,
        "head_activation": model.head_activation,
    }


def check_widths(widths: Sequence[int]) -> tuple[int, ...]:
    widths = tuple(int(w) for w in widths)
    if not widths or any(w <= 0 for w in widths):
        raise ValueError(f"widths must be a non-empty sequence of positive ints, got {widths}")
    return widths


def normalized_adjacency(
    edge_index: Tensor, num_nodes: int, *, dtype: torch.dtype | None = None
) -> Tensor:
    """Dense GCN propagation matrix ``Â`` that reproduces ``GCNConv`` on one graph.

    For node features ``X`` [num_nodes, in] and a ``GCNConv`` with weight ``W`` [out, in] and bias
    ``b``, ``Â @ (X @ W.T) + b`` equals ``GCNConv(X, edge_index)`` (default ``normalize=True``,
    ``add_self_loops=True``, flow source->target). The construction mirrors PyG's ``gcn_norm``:

    * existing self loops are dropped and every node gets exactly one self loop of weight 1
      (``add_remaining_self_loops`` without edge weights);
    * duplicate edges accumulate;
    * the degree of a node is its (weighted) in-degree including the self loop;
    * ``Â[t, s] = d_t^-1/2 * A[t, s] * d_s^-1/2`` with ``A[t, s]`` the number of edges ``s -> t``.
      Messages flow from ``edge_index[0]`` into ``edge_index[1]``, so this is the *transposed*
      adjacency matrix of the directed graph.

    Args:
        edge_index: [2, E] long tensor, 0-based, ``edge_index[0]`` source, ``edge_index[1]`` target.
        num_nodes: number of nodes of the graph.
        dtype: floating dtype of the result (default: ``torch.get_default_dtype()``).

    Returns:
        [num_nodes, num_nodes] tensor on ``edge_index.device``.
    """
    if edge_index.dim() != 2 or edge_index.size(0) != 2:
        raise ValueError(f"edge_index must have shape [2, E], got {tuple(edge_index.shape)}")
    if edge_index.numel() and (edge_index.min() < 0 or edge_index.max() >= num_nodes):
        raise ValueError(f"edge_index holds node ids outside [0, {num_nodes})")
    dtype = torch.get_default_dtype() if dtype is None else dtype
    src, dst = edge_index[0].long(), edge_index[1].long()
    adj = torch.zeros(num_nodes, num_nodes, dtype=dtype, device=edge_index.device)
    # Existing self loops contribute 0 here and the diagonal is then set to exactly 1.
    adj.index_put_((dst, src), (src != dst).to(dtype), accumulate=True)
    adj.diagonal().fill_(1.0)
    # Self loops make every degree >= 1, so no zero-degree masking is needed.
    deg_inv_sqrt = adj.sum(dim=1).rsqrt()
    return deg_inv_sqrt[:, None] * adj * deg_inv_sqrt[None, :]


class TactileGCN(torch.nn.Module):
    """TactileGCN classifier built from PyG ``GCNConv`` layers.

    Args:
        in_channels: node feature size (3 for the BioTac SP electrode features).
        widths: output width of each GCN layer (each followed by ReLU).
        num_nodes: nodes per graph; every graph in a mini-batch must have exactly this many, stored
            contiguously as in a PyG ``Batch``.
        hidden_channels: width of the hidden linear layer of the head.
        num_classes: number of classes.
        head_activation: activation between the two head linears: ``None`` (identity, as in the
            paper), ``"relu"``, ``"elu"`` or ``"tanh"``.
    """

    def __init__(
        self,
        in_channels: int = 3,
        widths: Sequence[int] = (8, 8, 16, 16, 32),
        num_nodes: int = 24,
        hidden_channels: int = 128,
        num_classes: int = 2,
        head_activation: str | None = None,
    ) -> None:
        super().__init__()
        self.in_channels = int(in_channels)
        self.widths = check_widths(widths)
        self.num_nodes = int(num_nodes)
        self.hidden_channels = int(hidden_channels)
        self.num_classes = int(num_classes)
        self.head_activation = head_activation
        self._act = head_activation_fn(head_activation)

        # lazy: PyG (about 3 s to import) only for this reference network, never on the
        # stacked path that train.py runs
        from torch_geometric.nn import GCNConv

        dims = (self.in_channels, *self.widths)
        self.convs = torch.nn.ModuleList(
            GCNConv(dims[i], dims[i + 1]) for i in range(len(self.widths))
        )
        self.lin1 = torch.nn.Linear(self.num_nodes * self.widths[-1], self.hidden_channels)
        self.lin2 = torch.nn.Linear(self.hidden_channels, self.num_classes)

    def reset_parameters(self) -> None:
        for conv in self.convs:
            conv.reset_parameters()
        self.lin1.reset_parameters()
        self.lin2.reset_parameters()

    def forward(self, x: Tensor, edge_index: Tensor, batch: Tensor | None = None) -> Tensor:
        """Classify a mini-batch of graphs.

        Args:
            x: [B * num_nodes, in_channels] node features, the nodes of each graph contiguous.
            edge_index: [2, E] edges of the whole mini-batch (PyG ``Batch.edge_index``).
            batch: graph id of each node; accepted for PyG compatibility but not needed, since
                graphs are identified by position (every graph has ``num_nodes`` nodes).

        Returns:
            [B, num_classes] log-probabilities.
        """
        if x.size(0) % self.num_nodes != 0:
            raise ValueError(
                f"x has {x.size(0)} nodes, which is not a multiple of num_nodes={self.num_nodes}"
            )
        for conv in self.convs:
            x = F.relu(conv(x, edge_index))
        # Row-major reshape: node 0's features first, then node 1's, ... (same as StackedDenseGCN).
        x = x.reshape(-1, self.num_nodes * self.widths[-1])
        x = self._act(self.lin1(x))
        return F.log_softmax(self.lin2(x), dim=-1)

    def extra_repr(self) -> str:
        return f"num_nodes={self.num_nodes}, head_activation={self.head_activation}"
