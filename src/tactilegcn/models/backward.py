"""``StackedBackprop``: the loss of a :class:`StackedDenseGCN` and its gradient written by hand."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

if TYPE_CHECKING:
    from tactilegcn.models.stacked_gcn import StackedDenseGCN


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
