"""TactileGCN models: the PyG reference network and a stacked dense twin for many members.

``TactileGCN`` follows the IJCNN 2019 architecture: a chain of GCN layers over the 24 BioTac
electrodes, the node features of each graph flattened into one vector, and a two-layer MLP head.

``StackedDenseGCN`` holds ``S`` independent copies of that network with their parameters stacked
along a leading member dimension. Every tactile graph of one connectivity shares the same tiny
topology, so the sparse message passing of ``GCNConv`` can be replaced by one dense product with
the normalised adjacency ``Â`` (see :func:`normalized_adjacency`), and all members can be evaluated
with a handful of batched matrix multiplications. That is what makes training all cross-validation
folds (or seeds, or hyper-parameter points) of one configuration at once cheap.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.nn import GCNConv

#: Layer widths of the deepest network in the paper; shallower networks use a prefix of it.
PAPER_WIDTHS: tuple[int, ...] = (8, 8, 16, 16, 32, 32, 48, 48, 64, 64)

HEAD_ACTIVATIONS: tuple[str, ...] = ("relu", "elu", "tanh")

#: Initialisations of the GCN weights: ``glorot`` (PyG's ``GCNConv`` default, the authors') or
#: ``kaiming`` (He uniform, variance 2 / fan_in, which keeps a ReLU stack's signal from
#: shrinking layer by layer; the heads always use ``torch.nn.Linear``'s default).
INITS: tuple[str, ...] = ("glorot", "kaiming")


def widths_for_depth(depth: int, schedule: Sequence[int] = PAPER_WIDTHS) -> tuple[int, ...]:
    """Return the first ``depth`` GCN widths of ``schedule``.

    Raises:
        ValueError: if ``depth`` is not in ``1..len(schedule)``.
    """
    if not 1 <= depth <= len(schedule):
        raise ValueError(f"depth must be between 1 and {len(schedule)}, got {depth}")
    return tuple(int(w) for w in schedule[:depth])


def _head_activation(name: str | None) -> Callable[[Tensor], Tensor]:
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


def _arch_config(model: TactileGCN | StackedDenseGCN) -> dict:
    return {
        "in_channels": model.in_channels,
        "widths": model.widths,
        "num_nodes": model.num_nodes,
        "hidden_channels": model.hidden_channels,
        "num_classes": model.num_classes,
        "head_activation": model.head_activation,
    }


def _check_widths(widths: Sequence[int]) -> tuple[int, ...]:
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
        self.widths = _check_widths(widths)
        self.num_nodes = int(num_nodes)
        self.hidden_channels = int(hidden_channels)
        self.num_classes = int(num_classes)
        self.head_activation = head_activation
        self._act = _head_activation(head_activation)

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
        self.widths = _check_widths(widths)
        self.num_nodes = int(num_nodes)
        self.hidden_channels = int(hidden_channels)
        self.num_classes = int(num_classes)
        self.head_activation = head_activation
        self._act = _head_activation(head_activation)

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
        if init not in INITS:
            raise ValueError(f"train.init: expected one of {INITS}, got {init!r}")
        for w, b in zip(self.conv_weights, self.conv_biases, strict=True):
            fan_in, fan_out = w.shape[1], w.shape[2]
            fan = fan_in + fan_out if init == "glorot" else fan_in
            bound = math.sqrt(6.0 / fan)
            w.uniform_(-bound, bound, generator=generator)
            b.zero_()
        for w, b in ((self.lin1_weight, self.lin1_bias), (self.lin2_weight, self.lin2_bias)):
            # kaiming_uniform_(a=sqrt(5)) on an nn.Linear weight reduces to U(±1/sqrt(fan_in)).
            bound = 1.0 / math.sqrt(w.shape[1])
            w.uniform_(-bound, bound, generator=generator)
            b.uniform_(-bound, bound, generator=generator)

    @classmethod
    def from_modules(cls, modules: Sequence[TactileGCN]) -> StackedDenseGCN:
        """Stack the weights of TactileGCNs that share one architecture.

        The result lives on the device and dtype of the first module's parameters.
        """
        if not modules:
            raise ValueError("from_modules needs at least one module")
        ref = modules[0]
        config = _arch_config(ref)
        for i, m in enumerate(modules):
            other = _arch_config(m)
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
        model = TactileGCN(**_arch_config(self)).to(device=ref.device, dtype=ref.dtype)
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


class StackedBackprop:
    """The training loss of a :class:`StackedDenseGCN` and its gradient, computed by hand.

    One call runs the forward pass of every member on its mini-batch, the weighted NLL loss, and
    the backward pass written out layer by layer, storing the gradient of the summed member
    losses in each parameter's ``.grad``. It computes what ``autograd`` computes for
    ``model(x, adj)`` followed by ``(nll * weights).sum().backward()``, up to floating point
    rounding, but

    * every activation, every gradient and every ``.grad`` lives in a buffer allocated once (for a
      given batch length), so a step allocates nothing: no allocator work and no page faults on
      fresh memory (at 650 members those were measured as a large part of an autograd step on a
      CPU, see benchmarks/README.md);
    * ReLU's gradient is applied in place to the incoming gradient, and the inputs arrive already
      in the internal ``[S, nodes, B, C]`` layout (see :meth:`StackedDenseGCN.forward`), saving the
      temporaries and layout copies autograd makes.

    ``.grad`` is overwritten (not accumulated) on every call, so no ``zero_grad`` is needed
    between steps; the tensors stay the same, which is what optimisers and gradient clipping
    expect. The model must not be changed structurally while this object is in use.
    """

    def __init__(self, model: StackedDenseGCN) -> None:
        self.model = model
        self._batch = -1
        for p in model.parameters():
            if p.grad is None or p.grad.shape != p.shape:
                p.grad = torch.zeros_like(p)

    def _buffers(self, b: int, ref: Tensor) -> None:
        if b == self._batch:
            return
        m, s, n = self.model, self.model.num_members, self.model.num_nodes
        dims = (m.in_channels, *m.widths)

        def new(*shape: int) -> Tensor:
            return torch.empty(*shape, device=ref.device, dtype=ref.dtype)

        depth = len(m.widths)
        # Per conv layer l: propagated input P_l = Â H_{l-1} [S, N, B*in] and output H_l
        # [S, N*B, out] (after ReLU), the gradient w.r.t. H_l and w.r.t. P_l.
        self.prop = [new(s, n, b * dims[i]) for i in range(depth)]
        self.hidden = [new(s, n * b, dims[i + 1]) for i in range(depth)]
        self.d_hidden = [new(s, n * b, dims[i + 1]) for i in range(depth)]
        self.d_prop = [new(s, n * b, dims[i]) for i in range(1, depth)]
        flat = n * m.widths[-1]
        self.flat, self.d_flat = new(s, b, flat), new(s, b, flat)
        self.pre, self.act = new(s, b, m.hidden_channels), new(s, b, m.hidden_channels)
        self.d_act = new(s, b, m.hidden_channels)
        self.logits = new(s, b, m.num_classes)
        self._batch = b

    @torch.no_grad()
    def __call__(self, x: Tensor, y: Tensor, weights: Tensor, adj: Tensor) -> Tensor:
        """One forward + backward pass; returns each member's loss ``(nll * weights).sum(1)``.

        Args:
            x: [S, num_nodes, B, in_channels] node features in the internal layout (member ``i``'s
                batch is ``x[i].transpose(0, 1)`` in :meth:`StackedDenseGCN.forward`'s terms).
            y: [S, B] long labels.
            weights: [S, B] per-sample loss weights (0 for padding slots).
            adj: [num_nodes, num_nodes] or [S, num_nodes, num_nodes] propagation matrices.
        """
        m = self.model
        s, n, depth = m.num_members, m.num_nodes, len(m.widths)
        if x.dim() != 4 or x.size(0) != s or x.size(1) != n or x.size(3) != m.in_channels:
            raise ValueError(
                f"x must have shape [{s}, {n}, B, {m.in_channels}], got {tuple(x.shape)}"
            )
        b = x.size(2)
        self._buffers(b, m.lin1_weight)
        adj = adj.expand(s, n, n)
        adj_t = adj.transpose(1, 2)

        h = x
        for layer, (w, bias) in enumerate(zip(m.conv_weights, m.conv_biases, strict=True)):
            f_in = w.shape[1]
            p = torch.bmm(adj, h.reshape(s, n, b * f_in), out=self.prop[layer])
            h = torch.baddbmm(bias.unsqueeze(1), p.view(s, n * b, f_in), w, out=self.hidden[layer])
            h.relu_()
        f_last = m.widths[-1]
        flat = self.flat
        flat.view(s, b, n, f_last).copy_(h.view(s, n, b, f_last).transpose(1, 2))
        pre = torch.baddbmm(m.lin1_bias.unsqueeze(1), flat, m.lin1_weight, out=self.pre)
        act = self._activate(pre)
        logits = torch.baddbmm(m.lin2_bias.unsqueeze(1), act, m.lin2_weight, out=self.logits)
        logp = torch.log_softmax(logits, dim=-1)
        target = y.unsqueeze(-1)
        member_loss = -(logp.gather(-1, target).squeeze(-1) * weights).sum(dim=1)

        # d loss / d logits = weights * (softmax - onehot(y)).
        d_logits = logp.exp_()
        d_logits.scatter_add_(-1, target, torch.full_like(target, -1, dtype=d_logits.dtype))
        d_logits.mul_(weights.unsqueeze(-1))
        torch.bmm(act.transpose(1, 2), d_logits, out=m.lin2_weight.grad)
        torch.sum(d_logits, dim=1, out=m.lin2_bias.grad)
        d_act = torch.bmm(d_logits, m.lin2_weight.transpose(1, 2), out=self.d_act)
        d_pre = self._activate_backward(d_act, act)
        torch.bmm(flat.transpose(1, 2), d_pre, out=m.lin1_weight.grad)
        torch.sum(d_pre, dim=1, out=m.lin1_bias.grad)
        d_flat = torch.bmm(d_pre, m.lin1_weight.transpose(1, 2), out=self.d_flat)
        d_h = self.d_hidden[-1]
        d_h.view(s, n, b, f_last).copy_(d_flat.view(s, b, n, f_last).transpose(1, 2))
        for layer in range(depth - 1, -1, -1):
            w = m.conv_weights[layer]
            f_in = w.shape[1]
            d_h = self.d_hidden[layer]
            # ReLU: zero the gradient where the output is 0, in place.
            torch.ops.aten.threshold_backward.grad_input(d_h, self.hidden[layer], 0, grad_input=d_h)
            torch.bmm(self.prop[layer].view(s, n * b, f_in).transpose(1, 2), d_h, out=w.grad)
            torch.sum(d_h, dim=1, out=m.conv_biases[layer].grad)
            if layer > 0:
                d_p = torch.bmm(d_h, w.transpose(1, 2), out=self.d_prop[layer - 1])
                below = self.d_hidden[layer - 1].view(s, n, b * f_in)
                torch.bmm(adj_t, d_p.view(s, n, b * f_in), out=below)
        return member_loss

    def _activate(self, pre: Tensor) -> Tensor:
        name = self.model.head_activation
        if name is None:
            return pre
        if name == "relu":
            return torch.clamp_min(pre, 0, out=self.act)
        if name == "elu":
            return torch.ops.aten.elu.out(pre, 1.0, 1.0, 1.0, out=self.act)
        return torch.tanh(pre, out=self.act)

    def _activate_backward(self, d_act: Tensor, act: Tensor) -> Tensor:
        # In place on d_act; every supported activation's derivative is a function of its output.
        name = self.model.head_activation
        if name is None:
            return d_act
        if name == "relu":
            return torch.ops.aten.threshold_backward.grad_input(d_act, act, 0, grad_input=d_act)
        if name == "elu":
            return torch.ops.aten.elu_backward.grad_input(
                d_act, 1.0, 1.0, 1.0, True, act, grad_input=d_act
            )
        return torch.ops.aten.tanh_backward.grad_input(d_act, act, grad_input=d_act)
