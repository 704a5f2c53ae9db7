"""``StackedDenseGCN``: ``S`` independent TactileGCNs with their parameters stacked.

Every tactile graph of one connectivity shares the same tiny topology, so the sparse message
passing of ``GCNConv`` can be replaced by one dense product with the normalised adjacency ``Â``
(:func:`tactilegcn.models.gcn.normalized_adjacency`), and all members can be evaluated with a
handful of batched matrix multiplications. That is what makes training all cross-validation folds
(or seeds, or hyper-parameter points) of one configuration at once cheap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.config.choices import INITS
from tactilegcn.models.backward import StackedBackprop
from tactilegcn.models.gcn import (
    TactileGCN,
    arch_config,
    check_widths,
    head_activation_fn,
    widths_for_depth,
)


# The initialisations of graph-layer weights (train.init): uniform in ±sqrt(6 / fan), the fan
# from the weight's fan-in and fan-out.
@INITS.register("glorot")
def glorot_fan(fan_in: int, fan_out: int) -> int:
    """Glorot uniform, ``GCNConv``'s default (the authors'): bound sqrt(6 / (fan_in + fan_out))."""
    return fan_in + fan_out


@INITS.register("kaiming")
def kaiming_fan(fan_in: int, fan_out: int) -> int:
    """He uniform (variance 2 / fan_in): bound sqrt(6 / fan_in)."""
    return fan_in


def init_bound(init: str, fan_in: int, fan_out: int) -> float:
    """The uniform bound of ``train.init`` ``init`` for a weight of these fans."""
    return math.sqrt(6.0 / INITS.get(init)(fan_in, fan_out))


class StackedDenseGCN(torch.nn.Module):
    """``num_members`` independent TactileGCNs evaluated together with dense batched matmuls.

    Parameters are stacked along a leading member dimension ``S``:

    * ``conv_weights[l]``: [S, in_l, out_l] (transposed w.r.t. ``GCNConv.lin.weight``),
    * ``conv_biases[l]``: [S, out_l],
    * ``lin1_weight``: [S, num_nodes * widths[-1], hidden], ``lin1_bias``: [S, hidden],
    * ``lin2_weight``: [S, hidden, num_classes], ``lin2_bias``: [S, num_classes].

    Member ``i`` computes exactly what ``member(i)`` (a plain :class:`TactileGCN`) computes, up to
    floating point rounding. Since each member's output depends only on its own parameters, the
    gradient of a sum of per-member losses w.r.t. member ``i``'s parameters is the gradient of
    member ``i``'s loss alone.

    Constructor arguments are those of :class:`TactileGCN`, plus ``num_members``.
    """

    def __init__(
        self,
        num_members: int,
        in_channels: int = 3,
        widths: Sequence[int] = (8, 8, 16, 16, 32),
        num_nodes: int = 24,
        hidden_channels: int = 128,
        num_classes: int = 2,
        head_activation: str | None = None,
    ) -> None:
        super().__init__()
        if num_members < 1:
            raise ValueError(f"num_members must be >= 1, got {num_members}")
        self.num_members = int(num_members)
        self.in_channels = int(in_channels)
        self.widths = check_widths(widths)
        self.num_nodes = int(num_nodes)
        self.hidden_channels = int(hidden_channels)
        self.num_classes = int(num_classes)
        self.head_activation = head_activation
        self._act = head_activation_fn(head_activation)

        s = self.num_members
        dims = (self.in_channels, *self.widths)
        self.conv_weights = torch.nn.ParameterList(
            torch.nn.Parameter(torch.empty(s, dims[i], dims[i + 1]))
            for i in range(len(self.widths))
        )
        self.conv_biases = torch.nn.ParameterList(
            torch.nn.Parameter(torch.empty(s, w)) for w in self.widths
        )
        flat = self.num_nodes * self.widths[-1]
        self.lin1_weight = torch.nn.Parameter(torch.empty(s, flat, self.hidden_channels))
        self.lin1_bias = torch.nn.Parameter(torch.empty(s, self.hidden_channels))
        self.lin2_weight = torch.nn.Parameter(
            torch.empty(s, self.hidden_channels, self.num_classes)
        )
        self.lin2_bias = torch.nn.Parameter(torch.empty(s, self.num_classes))
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(
        self, generator: torch.Generator | None = None, init: str = "glorot"
    ) -> None:
        """Initialise every member independently, as a freshly built TactileGCN would be.

        Conv weights: Glorot uniform (``init="glorot"``, ``GCNConv``'s default: bound
        ``sqrt(6 / (fan_in + fan_out))``) or He uniform (``init="kaiming"``: bound
        ``sqrt(6 / fan_in)``); conv biases: zero; linears: ``torch.nn.Linear``'s default, i.e.
        weight and bias uniform in ``±1/sqrt(fan_in)``. Draws come from ``generator`` (the
        global RNG if ``None``), which must live on the parameters' device.
        """
        for w, b in zip(self.conv_weights, self.conv_biases, strict=True):
            bound = init_bound(init, w.shape[1], w.shape[2])
            w.uniform_(-bound, bound, generator=generator)
            b.zero_()
        for w, b in ((self.lin1_weight, self.lin1_bias), (self.lin2_weight, self.lin2_bias)):
            # kaiming_uniform_(a=sqrt(5)) on an nn.Linear weight reduces to U(±1/sqrt(fan_in)).
            bound = 1.0 / math.sqrt(w.shape[1])
            w.uniform_(-bound, bound, generator=generator)
            b.uniform_(-bound, bound, generator=generator)

    @classmethod
    def build(
        cls,
        count: int,
        *,
        seed: int,
        init: str,
        in_channels: int,
        num_nodes: int,
        depth: int,
        width_schedule: Sequence[int],
        hidden_channels: int,
        head_activation: str | None,
    ) -> StackedDenseGCN:
        """``count`` members from a model section's keys (those of
        :class:`~tactilegcn.models.dense.DenseGCN`, the member class that declares this stack),
        initialised by :meth:`reset_parameters` from ``seed``."""
        model = cls(
            count,
            in_channels=in_channels,
            widths=widths_for_depth(depth, width_schedule),
            num_nodes=num_nodes,
            hidden_channels=hidden_channels,
            head_activation=head_activation,
        )
        model.reset_parameters(torch.Generator().manual_seed(seed), init=init)
        return model

    @classmethod
    def concat(cls, stacks: Sequence[StackedDenseGCN]) -> StackedDenseGCN:
        """One stack holding the members of ``stacks`` (one architecture) in order, weights
        copied."""
        out = cls(sum(m.num_members for m in stacks), **arch_config(stacks[0]))
        with torch.no_grad():
            for name, param in out.named_parameters():
                param.copy_(torch.cat([dict(m.named_parameters())[name] for m in stacks]))
        return out

    def block(self, first: int, count: int) -> StackedDenseGCN:
        """Members ``first .. first + count - 1`` as a stack of their own, weights copied."""
        ref = self.lin1_weight
        out = type(self)(count, **arch_config(self)).to(device=ref.device, dtype=ref.dtype)
        part = slice(first, first + count)
        with torch.no_grad():
            for mine, stacked in zip(out.parameters(), self.parameters(), strict=True):
                mine.copy_(stacked[part])
        return out

    def backprop(self) -> StackedBackprop:
        """The fast path: the loss and its gradient written out by hand."""
        return StackedBackprop(self)

    @classmethod
    def from_modules(cls, modules: Sequence[TactileGCN]) -> StackedDenseGCN:
        """Stack the weights of TactileGCNs that share one architecture.

        The result lives on the device and dtype of the first module's parameters.
        """
        if not modules:
            raise ValueError("from_modules needs at least one module")
        ref = modules[0]
        config = arch_config(ref)
        for i, m in enumerate(modules):
            other = arch_config(m)
            if other != config:
                raise ValueError(f"module {i} has config {other}, expected {config}")
        param = ref.lin1.weight
        out = cls(len(modules), **config).to(device=param.device, dtype=param.dtype)
        with torch.no_grad():
            for layer, (w, b) in enumerate(zip(out.conv_weights, out.conv_biases, strict=True)):
                w.copy_(torch.stack([m.convs[layer].lin.weight.t() for m in modules]))
                b.copy_(torch.stack([m.convs[layer].bias for m in modules]))
            out.lin1_weight.copy_(torch.stack([m.lin1.weight.t() for m in modules]))
            out.lin1_bias.copy_(torch.stack([m.lin1.bias for m in modules]))
            out.lin2_weight.copy_(torch.stack([m.lin2.weight.t() for m in modules]))
            out.lin2_bias.copy_(torch.stack([m.lin2.bias for m in modules]))
        return out

    def member(self, i: int) -> TactileGCN:
        """A standalone :class:`TactileGCN` holding a copy of member ``i``'s weights."""
        if not -self.num_members <= i < self.num_members:
            raise IndexError(f"member index {i} out of range for {self.num_members} members")
        ref = self.lin1_weight
        model = TactileGCN(**arch_config(self)).to(device=ref.device, dtype=ref.dtype)
        with torch.no_grad():
            for conv, w, b in zip(model.convs, self.conv_weights, self.conv_biases, strict=True):
                conv.lin.weight.copy_(w[i].t())
                conv.bias.copy_(b[i])
            model.lin1.weight.copy_(self.lin1_weight[i].t())
            model.lin1.bias.copy_(self.lin1_bias[i])
            model.lin2.weight.copy_(self.lin2_weight[i].t())
            model.lin2.bias.copy_(self.lin2_bias[i])
        return model

    def forward(self, x: Tensor, adj: Tensor) -> Tensor:
        """Evaluate every member on its own mini-batch.

        Args:
            x: [S, B, num_nodes, in_channels] node features; ``x[i]`` is member ``i``'s batch.
            adj: [num_nodes, num_nodes] propagation matrix shared by all members, or
                [S, num_nodes, num_nodes] one per member (see :func:`normalized_adjacency`).

        Returns:
            [S, B, num_classes] log-probabilities.
        """
        s, n = self.num_members, self.num_nodes
        if x.dim() != 4 or x.size(0) != s or x.size(2) != n or x.size(3) != self.in_channels:
            raise ValueError(
                f"x must have shape [{s}, B, {n}, {self.in_channels}], got {tuple(x.shape)}"
            )
        if adj.shape not in ((n, n), (s, n, n)):
            raise ValueError(
                f"adj must have shape [{n}, {n}] or [{s}, {n}, {n}], got {tuple(adj.shape)}"
            )
        b = x.size(1)
        if adj.dim() == 2:
            adj = adj.expand(s, n, n)
        # Internal layout [S, N, B, F]: viewed as [S, N, B*F] the propagation is one bmm per
        # member, and viewed as [S, N*B, F] the feature transform is one bmm per member, so no
        # copies are needed between layers. Propagating before transforming is what PyG computes
        # up to rounding (Â(XW) = (ÂX)W) and is cheaper here because widths never shrink much.
        h = x.transpose(1, 2).contiguous()
        for w, bias in zip(self.conv_weights, self.conv_biases, strict=True):
            f_in, f_out = w.shape[1], w.shape[2]
            h = torch.bmm(adj, h.view(s, n, b * f_in))
            h = torch.baddbmm(bias.unsqueeze(1), h.view(s, n * b, f_in), w)
            h = h.relu_().view(s, n, b, f_out)
        # Back to one row per graph, node-major, to match TactileGCN's flattening.
        h = h.transpose(1, 2).reshape(s, b, n * self.widths[-1])
        h = self._act(torch.baddbmm(self.lin1_bias.unsqueeze(1), h, self.lin1_weight))
        h = torch.baddbmm(self.lin2_bias.unsqueeze(1), h, self.lin2_weight)
        return F.log_softmax(h, dim=-1)

    def extra_repr(self) -> str:
        return (
            f"num_members={self.num_members}, in_channels={self.in_channels}, "
            f"widths={self.widths}, num_nodes={self.num_nodes}, "
            f"hidden_channels={self.hidden_channels}, num_classes={self.num_classes}, "
            f"head_activation={self.head_activation}"
        )
