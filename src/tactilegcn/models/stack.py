"""The stacked-member contract: what the trainer reads of ``S`` members trained as one module.

Two classes keep it: :class:`~tactilegcn.models.stacked_gcn.StackedDenseGCN` (the paper's GCN
with its parameters stacked and its gradient written by hand, the fast path) and
:class:`~tactilegcn.models.ensemble.MemberEnsemble` (any member class under ``torch.func.vmap``).
A member class chooses its stack by declaring it (``stacked = ...``, as
:class:`~tactilegcn.models.dense.DenseGCN` does); a class that declares none is trained in a
:class:`MemberEnsemble`. The trainer (:mod:`tactilegcn.training.loop`) sees only this protocol.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

import torch
from torch import Tensor

#: A hand-written loss-and-gradient for a stack: ``backprop(x, y, weights, op)`` returns the [S]
#: member losses with the gradient of their sum already in each parameter's ``.grad`` (its
#: inputs in the node-major layout, :func:`tactilegcn.training.batches.gather_batches`).
Backprop = Callable[[Tensor, Tensor, Tensor, Tensor], Tensor]


class MemberStack(Protocol):
    """``num_members`` members, each on its own mini-batch, parameters stacked along dim 0."""

    num_members: int
    training: bool

    def __call__(self, x: Tensor, op: Tensor) -> Tensor:
        """``x`` [S, B, nodes, C] (member ``i``'s batch is ``x[i]``), the graph operator
        [nodes, nodes] or [S, nodes, nodes]: [S, B, classes] log-probabilities."""
        ...

    def parameters(self, recurse: bool = True) -> Iterator[torch.nn.Parameter]: ...

    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]: ...

    def load_state_dict(
        self, state_dict: Any, strict: bool = True, assign: bool = False
    ) -> Any: ...

    def train(self, mode: bool = True) -> Any: ...

    def eval(self) -> Any: ...

    def to(self, *args: Any, **kwargs: Any) -> Any: ...

    def member(self, i: int) -> torch.nn.Module:
        """A standalone module with a copy of member ``i``'s weights."""
        ...

    def block(self, first: int, count: int) -> MemberStack:
        """Members ``first .. first + count - 1`` as a stack of their own (weights copied)."""
        ...

    def backprop(self) -> Backprop | None:
        """The stack's hand-written gradient, or None: autograd through ``forward``."""
        ...

    @classmethod
    def concat(cls, stacks: Sequence[MemberStack]) -> MemberStack:
        """One stack holding the members of ``stacks`` (one architecture) in order."""
        ...
