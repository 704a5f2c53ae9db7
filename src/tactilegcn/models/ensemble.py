"""``MemberEnsemble``: ``S`` copies of any member module trained in one pass with ``vmap``.

PyTorch's own way to train an ensemble (``torch.func.stack_module_state`` + ``functional_call``
under ``torch.func.vmap``): the members' parameters and buffers are stacked along a leading
member dimension and one batched call evaluates all of them. It has the interface of
:class:`~tactilegcn.models.stacked_gcn.StackedDenseGCN` (``num_members``, ``forward(x, op)`` on
``[S, B, nodes, C]``, parameters with a leading ``S``), so the stacked trainer, per-member
gradient clipping, checkpoints and evaluation serve any family of :mod:`tactilegcn.models.dense`
unchanged. Batch-norm running statistics are per member (stacked buffers, updated in place), and
random draws in ``forward`` differ between members (``randomness="different"``).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch
from torch import Tensor
from torch.func import functional_call, stack_module_state, vmap


def _key(name: str) -> str:
    return name.replace(".", "__")  # a module's parameter names may not contain dots


class MemberEnsemble(torch.nn.Module):
    """The members of ``members`` (one class, one architecture) stacked for batched training.

    Member ``i`` computes what ``members[i]`` computes on its own, up to floating point rounding;
    :meth:`member` gives it back as a plain module.
    """

    def __init__(self, members: Sequence[torch.nn.Module]) -> None:
        super().__init__()
        if not members:
            raise ValueError("MemberEnsemble needs at least one member")
        kind = type(members[0])
        if any(type(m) is not kind for m in members):
            raise ValueError("MemberEnsemble: every member must be of one class")
        self.num_members = len(members)
        params, buffers = stack_module_state(list(members))
        self._param_names, self._buffer_names = list(params), list(buffers)
        for name, value in params.items():
            self.register_parameter(_key(name), torch.nn.Parameter(value.detach().clone()))
        for name, value in buffers.items():
            self.register_buffer(_key(name), value.clone())
        # unregistered: the template keeps its own (unused) weights out of parameters()
        self.__dict__["_template"] = copy.deepcopy(members[0])
        self.__dict__["_base"] = copy.deepcopy(members[0]).to("meta")

    @property
    def member_class(self) -> type:
        return type(self._template)

    def _state(self) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        params = {n: getattr(self, _key(n)) for n in self._param_names}
        buffers = {n: getattr(self, _key(n)) for n in self._buffer_names}
        return params, buffers

    def forward(self, x: Tensor, op: Tensor) -> Tensor:
        """Every member on its own mini-batch.

        Args:
            x: [S, B, num_nodes, in_channels]; ``x[i]`` is member ``i``'s batch.
            op: the family's graph operator, [nodes, nodes] shared or [S, nodes, nodes].

        Returns:
            [S, B, num_classes] log-probabilities.
        """
        if x.dim() != 4 or x.size(0) != self.num_members:
            raise ValueError(
                f"x must have shape [{self.num_members}, B, nodes, channels], got {tuple(x.shape)}"
            )
        base = self._base
        base.train(self.training)
        params, buffers = self._state()

        def one(p: dict, b: dict, xi: Tensor, opi: Tensor) -> Tensor:
            return functional_call(base, (p, b), (xi, opi))

        op_dim = 0 if op.dim() == 3 else None
        batched = vmap(one, in_dims=(0, 0, 0, op_dim), randomness="different")
        return batched(params, buffers, x, op)

    @classmethod
    def concat(cls, stacks: Sequence[MemberEnsemble]) -> MemberEnsemble:
        """One ensemble holding the members of ``stacks`` in order, weights copied."""
        return cls([e.member(i) for e in stacks for i in range(e.num_members)])

    def block(self, first: int, count: int) -> MemberEnsemble:
        """Members ``first .. first + count - 1`` as an ensemble of their own, weights copied."""
        return type(self)([self.member(i) for i in range(first, first + count)])

    def backprop(self) -> None:
        """None: autograd through :meth:`forward` computes the gradient."""
        return None

    def member(self, i: int) -> torch.nn.Module:
        """A standalone module holding a copy of member ``i``'s parameters and buffers."""
        if not -self.num_members <= i < self.num_members:
            raise IndexError(f"member index {i} out of range for {self.num_members} members")
        params, buffers = self._state()
        out = copy.deepcopy(self._template)
        ref = next(iter(params.values()))
        out.to(device=ref.device)
        mine = dict(out.named_parameters()) | dict(out.named_buffers())
        with torch.no_grad():
            for name, value in (params | buffers).items():
                mine[name].copy_(value[i])
        return out

    def extra_repr(self) -> str:
        return f"num_members={self.num_members}, member={self.member_class.__name__}"
