"""Mini-batches of stacked members: which samples each member sees at each step, gathered.

Every member draws its own shuffle each epoch (:func:`batch_schedule`; several configurations in
one stack each from their own generator, :func:`block_schedule`), and a step's batches are
gathered once per epoch from the members' scaled copies of the data (:func:`gather_batches`).
A member retrained alone (e.g. through plain PyG) on the same generator sees the same batches.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from tactilegcn.training.scaling import Scaler


@dataclass(frozen=True)
class BatchSchedule:
    """The mini-batches of one epoch for ``S`` members, padded to a common length ``L``.

    Attributes:
        index: [num_steps, S, L] long sample ids; ``index[t, i, :counts[t, i]]`` is member ``i``'s
            batch at step ``t`` and the remaining slots repeat a valid id of the same member.
        mask: [num_steps, S, L] bool, true for the valid (leading) slots.
        counts: [num_steps, S] long batch sizes; they differ by at most one within a member.
    """

    index: Tensor
    mask: Tensor
    counts: Tensor

    @property
    def num_steps(self) -> int:
        return self.index.size(0)

    def member_batches(self, member: int) -> list[Tensor]:
        """Member ``member``'s batches of this epoch, in order, without padding."""
        counts = self.counts[:, member].tolist()
        return [self.index[t, member, :c] for t, c in enumerate(counts)]


def steps_per_epoch(train_sizes: Sequence[int], batch_size: int) -> int:
    """Optimiser steps per epoch: ``ceil(max(train_sizes) / batch_size)``."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if not train_sizes:
        raise ValueError("need at least one member")
    return -(-max(train_sizes) // batch_size)


def batch_schedule(
    train_idx: Sequence[Tensor], batch_size: int, generator: torch.Generator
) -> BatchSchedule:
    """Draw one epoch of mini-batches for every member.

    Member ``i`` shuffles its own indices with ``torch.randperm(len(train_idx[i]),
    generator=generator)`` (members in order, one draw each, nothing else is drawn) and splits the
    permutation into ``steps_per_epoch(sizes, batch_size)`` consecutive chunks exactly as
    ``torch.tensor_split`` does: sizes ``ceil`` first, then ``floor``, differing by at most one. All
    members therefore take the same number of steps and none ever gets an empty batch, even when
    the fold sizes differ.

    A member with fewer samples than there are steps (at batch size 1, any member smaller than
    the largest) continues its permutation from the start, so that every step still advances
    it by at least one sample: at batch size 1 with folds of 3745 and 3746 grasps, the smaller
    member sees its first-drawn grasp twice in that epoch.

    Args:
        train_idx: per member, a 1-D tensor of sample ids.
        batch_size: the nominal batch size of the largest member.
        generator: source of the permutations; the result lives on its device.
    """
    sizes = [int(t.numel()) for t in train_idx]
    num_steps = steps_per_epoch(sizes, batch_size)
    if min(sizes) < 1:
        raise ValueError("every member needs at least one training sample")
    device = generator.device
    s, max_n = len(sizes), max(sizes)
    perm_ids = torch.zeros(s, max_n, dtype=torch.long, device=device)
    for i, (idx, n) in enumerate(zip(train_idx, sizes, strict=True)):
        perm = torch.randperm(n, generator=generator, device=device)
        order = idx.to(device=device, dtype=torch.long)[perm]
        if n < num_steps:  # wrap around: one sample per step
            order = order[torch.arange(num_steps, device=device) % n]
        perm_ids[i, : order.numel()] = order
    sizes = [max(n, num_steps) for n in sizes]

    n_t = torch.tensor(sizes, device=device)
    steps = torch.arange(num_steps, device=device)
    q, r = (n_t // num_steps)[:, None], (n_t % num_steps)[:, None]
    counts = q + (steps < r)  # [S, num_steps], tensor_split's layout
    starts = steps * q + torch.minimum(steps, r)
    slots = torch.arange(-(-max_n // num_steps), device=device)
    mask = slots < counts[..., None]  # [S, num_steps, L]
    # Padding slots point at position 0 of the member's permutation: a valid id of that member.
    pos = torch.where(mask, starts[..., None] + slots, 0)
    index = perm_ids.gather(1, pos.view(s, -1)).view(pos.shape)
    return BatchSchedule(
        index=index.transpose(0, 1).contiguous(),
        mask=mask.transpose(0, 1).contiguous(),
        counts=counts.t().contiguous(),
    )


def block_schedule(
    train_idx: Sequence[Tensor],
    batch_size: int,
    generators: Sequence[torch.Generator],
    blocks: Sequence[int],
) -> BatchSchedule:
    """:func:`batch_schedule` drawn separately for consecutive blocks of members, joined.

    Block ``j`` holds the next ``blocks[j]`` members and shuffles with ``generators[j]`` alone,
    so its batches are those it would get trained on its own (several configurations stacked in
    one model each keep the batches of their own run). The blocks must take the same number of
    steps with the same padded length, which they do when their training sets have equal sizes.
    """
    if len(generators) != len(blocks) or sum(blocks) != len(train_idx) or min(blocks) < 1:
        raise ValueError(
            f"blocks {list(blocks)} must be positive, one per generator ({len(generators)}), "
            f"and sum to the number of members ({len(train_idx)})"
        )
    parts, start = [], 0
    for gen, size in zip(generators, blocks, strict=True):
        parts.append(batch_schedule(train_idx[start : start + size], batch_size, gen))
        start += size
    shapes = {(p.index.size(0), p.index.size(2)) for p in parts}
    if len(shapes) != 1:
        raise ValueError(
            "member blocks take different (steps, padded batch) per epoch "
            f"{sorted(shapes)}: stacked blocks need training sets of equal sizes"
        )
    return BatchSchedule(
        index=torch.cat([p.index for p in parts], dim=1),
        mask=torch.cat([p.mask for p in parts], dim=1),
        counts=torch.cat([p.counts for p in parts], dim=1),
    )


def pad_indices(indices: Sequence[Tensor], device: torch.device) -> tuple[Tensor, Tensor]:
    """[S, L] ids padded with 0 (any valid id: padded slots are masked out) and the [S, L] mask."""
    sizes = [int(t.numel()) for t in indices]
    length = max(sizes)
    index = torch.zeros(len(indices), length, dtype=torch.long, device=device)
    mask = torch.zeros(len(indices), length, dtype=torch.bool, device=device)
    for i, (idx, n) in enumerate(zip(indices, sizes, strict=True)):
        index[i, :n] = idx.to(device=device, dtype=torch.long)
        mask[i, :n] = True
    return index, mask


def scaled_source(
    x: Tensor, scale: tuple[Tensor, Tensor] | None, members: int
) -> tuple[Tensor, Tensor | None]:
    """The table the members' samples are gathered from, and each member's row offset into it.

    With ``scale = (shift, factor)`` (both [S, 1, 1, C]) the members index one flat
    [S * N, nodes, C] table of their own scaled copies ``(x - shift[i]) * factor[i]``, member
    ``i`` at rows ``i * N + id`` (offsets [S]); without scaling they share ``x`` (offsets None).
    """
    if scale is None:
        return x, None
    scaler = Scaler(*scale)
    scaled = scaler.transform(x.unsqueeze(0))
    if scaled.shape != (members, *x.shape):
        raise ValueError(
            f"scale tensors must broadcast to [{members}, 1, 1, {x.size(-1)}], "
            f"got {tuple(scaler.shift.shape)} and {tuple(scaler.factor.shape)}"
        )
    offsets = torch.arange(members, device=x.device) * x.size(0)
    return scaled.reshape(members * x.size(0), *x.shape[1:]), offsets


def member_rows(index: Tensor, offsets: Tensor | None) -> Tensor:
    """Rows of :func:`scaled_source`'s table for sample ids ``index`` [..., S, L]."""
    return index if offsets is None else index + offsets[:, None]


@dataclass(frozen=True)
class EpochBatches:
    """One epoch's mini-batches gathered for :func:`train_steps` (see :func:`gather_batches`).

    Attributes:
        x: [steps, S, L, nodes, C] inputs, or [steps, S, nodes, L, C] (``node_major``, the
            layout of :class:`~tactilegcn.models.backward.StackedBackprop`).
        y: [steps, S, L] long labels.
        weights: [steps, S, L] per-slot weights: 1 / batch size on valid slots, 0 on padding, so
            a weighted sum is each member's mean over its batch.
        counts: [steps, S] batch sizes, in the inputs' dtype.
    """

    x: Tensor
    y: Tensor
    weights: Tensor
    counts: Tensor

    @property
    def num_steps(self) -> int:
        return self.x.size(0)


def gather_batches(
    sched: BatchSchedule,
    source: Tensor,
    y: Tensor,
    offsets: Tensor | None,
    *,
    node_major: bool,
) -> EpochBatches:
    """Gather an epoch's batches from :func:`scaled_source`'s table, once, on its device."""
    device, dtype = source.device, source.dtype
    index = sched.index.to(device)
    counts = sched.counts.to(device=device, dtype=dtype)
    weights = sched.mask.to(device=device, dtype=dtype) / counts[..., None]
    xb_all, yb_all = source[member_rows(index, offsets)], y[index]
    if node_major:  # one copy per epoch
        xb_all = xb_all.transpose(2, 3).contiguous()
    return EpochBatches(x=xb_all, y=yb_all, weights=weights, counts=counts)


def interleave_noisy(clean: EpochBatches, noisy_x: Tensor, *, node_major: bool) -> EpochBatches:
    """Every step of ``clean`` followed by the same batch with inputs ``noisy_x``.

    ``noisy_x``: [steps, S, L, nodes, C] (sample-major, as gathered); the result has twice the
    steps, the labels and weights of each batch repeated for its noisy copy.
    """
    if node_major:
        noisy_x = noisy_x.transpose(2, 3)
    if noisy_x.shape != clean.x.shape:
        raise ValueError(f"noisy inputs {tuple(noisy_x.shape)} != clean {tuple(clean.x.shape)}")

    def twice(t: Tensor) -> Tensor:
        return t.repeat_interleave(2, dim=0)

    x = torch.stack([clean.x, noisy_x.to(clean.x.dtype)], dim=1).flatten(0, 1).contiguous()
    return EpochBatches(
        x=x, y=twice(clean.y), weights=twice(clean.weights), counts=twice(clean.counts)
    )
