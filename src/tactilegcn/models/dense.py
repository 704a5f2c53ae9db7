"""What every model of the zoo is: one member, dense over the 24 electrodes, built from config.

A model family is a ``torch.nn.Module`` class named by ``_target_`` in ``conf/model/<name>.yaml``;
its other keys are the constructor's arguments. The trainer adds ``in_channels``, ``num_nodes``
and ``num_classes``. A member maps a mini-batch of grasps to log-probabilities::

    forward(x: [B, num_nodes, in_channels], op: [num_nodes, num_nodes]) -> [B, num_classes]

A member that also splits ``forward`` into ``embed(x, op) -> [B, hidden]`` and
``classify(hidden) -> [B, num_classes]`` (every family here does) can be trained with the
unsupervised domain-adaptation methods of :mod:`tactilegcn.training.adaptation`.

``op`` is the family's dense graph operator, built once per graph by the class's
``graph_operator(edge_index, num_nodes)`` (every grasp of a connectivity shares the topology), so
a member never sees ``edge_index`` and many members train at once under ``torch.func.vmap``
(:class:`tactilegcn.models.ensemble.MemberEnsemble`). A class may define
``reset_parameters(init)`` to honour ``train.init`` (``glorot`` or ``kaiming``); otherwise its
own initialisation is used. Randomness in ``forward`` (augmentation in training mode) comes from
torch's global generator, which the trainer seeds.

:class:`DenseGraphNet` is the shape the paper's GCN has, with the layer left open: ``depth``
graph layers of widths ``width_schedule[:depth]`` (ReLU after each), node features flattened
into ``Linear(num_nodes * last width, hidden_channels)``, the head activation, then
``Linear(hidden_channels, num_classes)``. A family that changes only the layer (GIN, GraphSAGE,
ChebConv, a residual GCN) writes ``make_layer`` and ``graph_operator`` and nothing else, so its
comparison with the GCN changes the message passing alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.models.gcn import head_activation_fn, normalized_adjacency, widths_for_depth
from tactilegcn.models.stacked_gcn import StackedDenseGCN, init_bound


def init_weight_(weight: Tensor, init: str, fan_in: int, fan_out: int) -> None:
    """Glorot uniform (bound ``sqrt(6 / (fan_in + fan_out))``) or He uniform (``sqrt(6 / fan_in)``)
    in place, as :meth:`~tactilegcn.models.stacked_gcn.StackedDenseGCN.reset_parameters` does."""
    bound = init_bound(init, fan_in, fan_out)
    with torch.no_grad():
        weight.uniform_(-bound, bound)


class DenseGraphNet(torch.nn.Module):
    """The paper's architecture with the graph layer a family chooses (``make_layer``).

    Args:
        depth: number of graph layers; their widths are ``width_schedule[:depth]``.
        width_schedule: widths of the deepest network (the paper's 8-8-16-16-32-32-48-48-64-64).
        hidden_channels: width of the head's hidden linear layer.
        head_activation: between the head's two linears: ``None`` (the paper's), ``"relu"``,
            ``"elu"`` or ``"tanh"``.
        in_channels, num_nodes, num_classes: set by the trainer (3 fingers, 24 electrodes, 2).
    """

    def __init__(
        self,
        depth: int,
        width_schedule: Sequence[int],
        hidden_channels: int,
        head_activation: str | None = None,
        in_channels: int = 3,
        num_nodes: int = 24,
        num_classes: int = 2,
    ) -> None:
        super().__init__()
        self.depth = int(depth)
        self.widths = widths_for_depth(self.depth, tuple(width_schedule))
        self.in_channels, self.num_nodes = int(in_channels), int(num_nodes)
        self.hidden_channels, self.num_classes = int(hidden_channels), int(num_classes)
        self.head_activation = head_activation
        self._act = head_activation_fn(head_activation)
        dims = (self.in_channels, *self.widths)
        self.layers = torch.nn.ModuleList(
            self.make_layer(i, dims[i], dims[i + 1]) for i in range(self.depth)
        )
        self.lin1 = torch.nn.Linear(self.num_nodes * self.widths[-1], self.hidden_channels)
        self.lin2 = torch.nn.Linear(self.hidden_channels, self.num_classes)

    def make_layer(self, index: int, in_channels: int, out_channels: int) -> torch.nn.Module:
        """Graph layer ``index``: ``layer(h [B, nodes, in], op) -> [B, nodes, out]`` (pre-ReLU)."""
        raise NotImplementedError(f"{type(self).__name__} must define make_layer")

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        """The dense [num_nodes, num_nodes] operator the layers read, from a graph's edges."""
        raise NotImplementedError("a DenseGraphNet family must define graph_operator")

    def reset_parameters(self, init: str = "glorot") -> None:
        """Every layer's ``reset_parameters(init)``, then the head's ``torch.nn.Linear`` default
        (the GCN's heads keep it too, whatever ``train.init``)."""
        for layer in self.layers:
            layer.reset_parameters(init)
        self.lin1.reset_parameters()
        self.lin2.reset_parameters()

    def embed(self, x: Tensor, op: Tensor) -> Tensor:
        """The head's hidden features [B, hidden_channels]: what :meth:`classify` reads, and
        where domain adaptation (:mod:`tactilegcn.training.adaptation`) aligns sessions."""
        for layer in self.layers:
            x = F.relu(layer(x, op))
        x = x.reshape(x.shape[0], self.num_nodes * self.widths[-1])  # node-major, as the GCN
        return self._act(self.lin1(x))

    def classify(self, h: Tensor) -> Tensor:
        """Log-probabilities [B, num_classes] of hidden features ``h`` (:meth:`embed`)."""
        return F.log_softmax(self.lin2(h), dim=-1)

    def forward(self, x: Tensor, op: Tensor) -> Tensor:
        return self.classify(self.embed(x, op))


class NodeLinear(torch.nn.Module):
    """``h @ W.T + b`` on node features [B, nodes, in], with :func:`init_weight_` and zero bias:
    the building block of the families' layers (``GCNConv``'s own linear is initialised so)."""

    def __init__(self, in_channels: int, out_channels: int, bias: bool = True) -> None:
        super().__init__()
        self.weight = torch.nn.Parameter(torch.empty(out_channels, in_channels))
        self.bias = torch.nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.reset_parameters()

    def reset_parameters(self, init: str = "glorot") -> None:
        out_channels, in_channels = self.weight.shape
        init_weight_(self.weight, init, in_channels, out_channels)
        if self.bias is not None:
            with torch.no_grad():
                self.bias.zero_()

    def forward(self, h: Tensor) -> Tensor:
        return F.linear(h, self.weight, self.bias)


class GCNLayer(torch.nn.Module):
    """``GCNConv`` in dense form: ``Â (h W^T) + b`` with ``Â`` from
    :func:`~tactilegcn.models.gcn.normalized_adjacency` (the family's ``graph_operator``)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.lin = NodeLinear(in_channels, out_channels, bias=False)
        self.bias = torch.nn.Parameter(torch.zeros(out_channels))

    def reset_parameters(self, init: str = "glorot") -> None:
        self.lin.reset_parameters(init)
        with torch.no_grad():
            self.bias.zero_()

    def forward(self, h: Tensor, op: Tensor) -> Tensor:
        return op @ self.lin(h) + self.bias


class DenseGCN(DenseGraphNet):
    """The paper's TactileGCN as a zoo member (``conf/model/gcn.yaml``).

    It declares its fast path: the trainer stacks its members as
    :class:`~tactilegcn.models.stacked_gcn.StackedDenseGCN` (same network, a hand-written
    backward), which every committed GCN result comes from. Runs of the paper's model carry no
    family prefix in their names (``run_prefix``). The class itself is the GCN under the generic
    ``vmap`` path, for the throughput benchmark and as the families' reference.
    """

    stacked: ClassVar[type[StackedDenseGCN]] = StackedDenseGCN
    run_prefix: ClassVar[str] = ""

    def make_layer(self, index: int, in_channels: int, out_channels: int) -> torch.nn.Module:
        return GCNLayer(in_channels, out_channels)

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        return normalized_adjacency(edge_index, num_nodes)
