"""Train many members (e.g. all folds of a cross-validation) in one loop.

All members of a stack (:class:`~tactilegcn.models.stack.MemberStack`: the GCN's
:class:`~tactilegcn.models.stacked_gcn.StackedDenseGCN` or a family's
:class:`~tactilegcn.models.ensemble.MemberEnsemble`) take one optimiser step together on one
mini-batch each. One ``torch.optim.Adam`` over all stacked parameters is exactly
equivalent to one Adam per member: Adam is element-wise, and member ``i``'s parameters receive
gradient only from member ``i``'s loss when the members' losses are summed. Weight decay (L2 added
to the gradient) is element-wise as well.

The batching rule is shared with lone training through
:func:`tactilegcn.training.batches.batch_schedule`, so a member can be retrained alone (e.g.
through plain PyG) on exactly the same batches.

The parts: :func:`train_steps` (one optimiser step per batch), :func:`run_epoch` (an epoch's
batches, then validation), :class:`TrainState` (what a run carries from epoch to epoch, which
saves and restores itself through a :class:`~tactilegcn.training.checkpoints.Checkpoint`), and
:func:`train_stacked` (a run: set up, resume, epochs, callbacks).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from tactilegcn.config.choices import LR_SCHEDULES
from tactilegcn.models.stack import Backprop, MemberStack
from tactilegcn.training.augment import NoiseAugment
from tactilegcn.training.batches import (
    BatchSchedule,
    EpochBatches,
    batch_schedule,
    block_schedule,
    gather_batches,
    interleave_noisy,
    member_rows,
    pad_indices,
    scaled_source,
    steps_per_epoch,
)
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.state import EpochCallback, StackedHistory, TrainState

log = logging.getLogger(__name__)


BACKWARDS = ("manual", "autograd")


# The learning-rate schedules (train.lr_schedule): the factor after the warm-up at ``step``.
@LR_SCHEDULES.register("constant")
def constant_lr(step: int, total_steps: int, warmup_steps: int) -> float:
    return 1.0


@LR_SCHEDULES.register("cosine")
def cosine_lr(step: int, total_steps: int, warmup_steps: int) -> float:
    """Half a cosine from 1 down to 0 at the last step."""
    span = max(total_steps - warmup_steps, 1)
    return 0.5 * (1.0 + math.cos(math.pi * (step - warmup_steps) / span))


def lr_factor(step: int, total_steps: int, schedule: str, warmup_steps: int = 0) -> float:
    """Multiplier of the base learning rate before optimiser step ``step`` (0-based).

    A linear warm-up over the first ``warmup_steps`` steps (from ``1 / warmup_steps`` to 1),
    then the ``schedule`` registered in :data:`~tactilegcn.config.choices.LR_SCHEDULES`.
    """
    after_warmup = LR_SCHEDULES.get(schedule)
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    return after_warmup(step, total_steps, warmup_steps)


@torch.no_grad()
def clip_member_grad_norms_(params: Sequence[Tensor], max_norm: float) -> Tensor:
    """Clip each member's gradient to L2 norm ``max_norm``, in place; the norms before.

    Every parameter is stacked along dim 0 (one slice per member), so the norm of member ``i``
    is taken over slice ``i`` of every gradient: members stay independent, exactly as if each
    were clipped on its own with ``torch.nn.utils.clip_grad_norm_``.
    """
    grads = [p.grad for p in params if p.grad is not None]
    sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)
    norms = sq.sqrt()
    factor = (max_norm / (norms + 1e-6)).clamp_(max=1.0)
    for g in grads:
        g.mul_(factor.view(-1, *([1] * (g.dim() - 1))))
    return norms


#: Member-samples per validation forward pass on a CPU. At 50 members, chunks of 128 samples
#: (6,400 member-samples) validate in 0.11 s against 0.27 s for chunks of 2048, whose activations
#: (up to [50, 24, 2048, 32] floats) spill the caches.
CPU_EVAL_MEMBER_SAMPLES = 6400


def eval_batch_size_for(members: int, device: torch.device) -> int:
    """Validation samples per member per forward pass that :func:`train_stacked` uses by default.

    On a CPU about :data:`CPU_EVAL_MEMBER_SAMPLES` member-samples per pass (at least 16 samples);
    elsewhere (a GPU, which wants large launches) 2048.
    """
    if device.type != "cpu":
        return 2048
    return max(16, CPU_EVAL_MEMBER_SAMPLES // max(int(members), 1))


@torch.no_grad()
def member_accuracy(
    model: MemberStack,
    x: Tensor,
    y: Tensor,
    mask: Tensor,
    adj: Tensor,
    chunk: int,
) -> tuple[Tensor, Tensor]:
    """Each member's accuracy and share predicted as class 1 over its valid slots, both [S].

    ``x`` [S, L, nodes, C], ``y`` and ``mask`` [S, L]; forward passes of ``chunk`` slots each
    (the model's mode is left as it is: :func:`train_stacked` validates in eval mode).
    """
    correct = torch.zeros(x.size(0), dtype=torch.long, device=x.device)
    positive = torch.zeros_like(correct)
    for start in range(0, x.size(1), chunk):
        sl = slice(start, start + chunk)
        pred = model(x[:, sl], adj).argmax(dim=-1)
        correct += ((pred == y[:, sl]) & mask[:, sl]).sum(dim=1)
        positive += ((pred == 1) & mask[:, sl]).sum(dim=1)
    n = mask.sum(dim=1)
    return correct / n, positive / n


def train_steps(
    batches: EpochBatches,
    adj: Tensor,
    optimizer: torch.optim.Optimizer,
    loss_sum: Tensor,
    *,
    forward: Callable[[Tensor, Tensor], Tensor] | None = None,
    backprop: Backprop | None = None,
    grad_clip: float | None = None,
    lr_at: Callable[[int], float] | None = None,
    first_step: int = 0,
) -> int:
    """One optimiser step per batch of ``batches``: :func:`train_stacked`'s steps of an epoch.

    Exactly one of ``forward`` and ``backprop`` computes the gradient: ``forward(x, adj)`` gives
    [S, L, classes] log-probabilities (e.g. the model itself), whose members' weighted NLLs are
    summed and back-propagated by autograd; ``backprop(x, y, weights, adj)`` (a stack's own
    gradient, :meth:`~tactilegcn.models.stack.MemberStack.backprop`, on ``node_major`` batches)
    returns the [S] losses with the gradients already in ``.grad``. Then, if ``grad_clip`` is set,
    :func:`clip_member_grad_norms_` over the optimiser's parameters; if ``lr_at`` is set, every
    parameter group's learning rate becomes ``lr_at(global_step)``; then ``optimizer.step()``.

    Args:
        loss_sum: [S], accumulates each member's batch loss times its batch size, in place.
        first_step: the global step (counted over all epochs) of the first batch.

    Returns:
        The global step after the last batch.
    """
    if (forward is None) == (backprop is None):
        raise ValueError("train_steps: give exactly one of forward and backprop")
    params = [p for group in optimizer.param_groups for p in group["params"]]
    global_step = first_step
    for step in range(batches.num_steps):
        xb, yb, w = batches.x[step], batches.y[step], batches.weights[step]
        if backprop is not None:
            member_loss = backprop(xb, yb, w, adj)
        else:
            logp = forward(xb, adj)  # [S, L, classes]
            nll = -logp.gather(-1, yb.unsqueeze(-1)).squeeze(-1)
            member_loss = (nll * w).sum(dim=1)
            optimizer.zero_grad(set_to_none=True)
            member_loss.sum().backward()
        if grad_clip is not None:
            clip_member_grad_norms_(params, grad_clip)
        if lr_at is not None:
            step_lr = lr_at(global_step)
            for group in optimizer.param_groups:
                group["lr"] = step_lr
        optimizer.step()
        global_step += 1
        loss_sum.addcmul_(member_loss.detach(), batches.counts[step])
    return global_step


@dataclass(frozen=True)
class Problem:
    """What stays fixed over a run's epochs, on the model's device: the scaled training source,
    the labels, the operator, the validation slots, and how an epoch's batches are drawn."""

    source: Tensor
    offsets: Tensor | None
    y: Tensor
    adj: Tensor
    x_val: Tensor
    y_val: Tensor
    val_mask: Tensor
    eval_batch_size: int
    draw: Callable[[], BatchSchedule]
    scale: tuple[Tensor, Tensor] | None
    steps: int  # optimiser steps per epoch


def _generators(
    generator: torch.Generator | Sequence[torch.Generator], blocks: Sequence[int] | None, s: int
) -> tuple[list[torch.Generator], list[int]]:
    if isinstance(generator, torch.Generator):
        return [generator], [s]
    generators = list(generator)
    if blocks is None or len(blocks) != len(generators) or sum(blocks) != s:
        raise ValueError(
            f"{len(generators)} generators need blocks: one size per generator, "
            f"summing to the {s} members, got {blocks}"
        )
    return generators, [int(b) for b in blocks]


def adam(model: MemberStack, lr: float, weight_decay: float) -> torch.optim.Adam:
    """One Adam over every member's parameters (exactly one Adam per member: it is
    element-wise). The fused kernel updates each parameter in a single pass instead of ~10
    element-wise ops; with tens of members the step otherwise dominates (about 2x on a CPU)."""
    device = next(model.parameters()).device
    fused = True if device.type in ("cpu", "cuda") else None
    return torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay, fused=fused)


def _resume(state: TrainState, checkpoint: Checkpoint) -> None:
    saved = checkpoint.load(state.model.num_members, state.epochs)
    if saved is None:
        return
    state.restore(saved)
    checkpoint.resumed_epoch, checkpoint.prior_seconds = state.epoch, state.prior_seconds
    log.info("resumed from %s after epoch %d of %d", checkpoint.path, state.epoch, state.epochs)


def _check_run(
    members: int,
    train_idx: Sequence[Tensor],
    val_idx: Sequence[Tensor],
    backward: str,
    augment: NoiseAugment | None,
    blocks: list[int],
) -> None:
    if backward not in BACKWARDS:
        raise ValueError(f"backward: expected one of {BACKWARDS}, got {backward!r}")
    if len(train_idx) != members or len(val_idx) != members:
        raise ValueError(
            f"need one train and one val index tensor per member ({members}), "
            f"got {len(train_idx)} and {len(val_idx)}"
        )
    if augment is not None and augment.blocks != blocks:
        raise ValueError(f"augment blocks {augment.blocks} != member blocks {blocks}")


def _problem(
    model: MemberStack,
    x: Tensor,
    y: Tensor,
    train_idx: Sequence[Tensor],
    val_idx: Sequence[Tensor],
    adj: Tensor,
    scale: tuple[Tensor, Tensor] | None,
    generators: list[torch.Generator],
    blocks: list[int],
    batch_size: int,
    eval_batch_size: int | None,
    noisy: bool,
) -> Problem:
    param = next(model.parameters())
    device, dtype, s = param.device, param.dtype, model.num_members
    x = x.to(device=device, dtype=dtype)
    y = y.to(device=device, dtype=torch.long)
    source, offsets = scaled_source(x, scale, s)
    # Shuffling happens on the generator's device; move the ids there once, not every epoch.
    train_idx = [t.to(device=generators[0].device, dtype=torch.long) for t in train_idx]

    def draw() -> BatchSchedule:
        if len(generators) == 1:
            return batch_schedule(train_idx, batch_size, generators[0])
        return block_schedule(train_idx, batch_size, generators, blocks)

    val_index, val_mask = pad_indices(val_idx, device)
    steps = steps_per_epoch([int(t.numel()) for t in train_idx], batch_size)
    return Problem(
        source=source,
        offsets=offsets,
        y=y,
        adj=adj.to(device=device, dtype=dtype),
        x_val=source[member_rows(val_index, offsets)],
        y_val=y[val_index],
        val_mask=val_mask,
        eval_batch_size=eval_batch_size_for(s, device)
        if eval_batch_size is None
        else eval_batch_size,
        draw=draw,
        scale=scale,
        steps=steps * 2 if noisy else steps,  # each batch clean, then noisy
    )


def run_epoch(
    state: TrainState,
    problem: Problem,
    backprop: Backprop | None,
    grad_clip: float | None,
    lr_at: Callable[[int], float] | None,
) -> None:
    """One epoch of :func:`train_stacked`: a fresh shuffle, its steps, then validation (eval
    mode); the epoch's loss, accuracy and predicted-slip share go into ``state``'s history."""
    model, epoch = state.model, state.epoch
    model.train()
    sched = problem.draw()
    node_major = backprop is not None
    batches = gather_batches(
        sched, problem.source, problem.y, problem.offsets, node_major=node_major
    )
    if state.augment is not None:
        noisy = state.augment.features(sched.index.to(problem.y.device), problem.scale)
        batches = interleave_noisy(batches, noisy, node_major=node_major)
    loss_sum = state.train_loss[epoch]
    state.global_step = train_steps(
        batches,
        problem.adj,
        state.optimizer,
        loss_sum,
        forward=model if backprop is None else None,
        backprop=backprop,
        grad_clip=grad_clip,
        lr_at=lr_at,
        first_step=state.global_step,
    )
    loss_sum.div_(batches.counts.sum(dim=0))  # samples seen by each member this epoch
    model.eval()
    state.val_acc[epoch], state.val_pos_rate[epoch] = member_accuracy(
        model, problem.x_val, problem.y_val, problem.val_mask, problem.adj, problem.eval_batch_size
    )
    state.epoch = epoch + 1


def lr_at_steps(
    lr: float, schedule: str, warmup_epochs: float, epochs: int, steps: int
) -> Callable[[int], float] | None:
    """The learning rate of each global step (:func:`lr_factor`), or None when it is constant."""
    total_steps, warmup_steps = epochs * steps, round(warmup_epochs * steps)
    lr_factor(0, total_steps, schedule, warmup_steps)  # validates the schedule's name
    if schedule == "constant" and warmup_steps == 0:
        return None

    def lr_at(step: int) -> float:
        return lr * lr_factor(step, total_steps, schedule, warmup_steps)

    return lr_at


def train_stacked(
    model: MemberStack,
    x: Tensor,
    y: Tensor,
    train_idx: Sequence[Tensor],
    val_idx: Sequence[Tensor],
    adj: Tensor,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    weight_decay: float,
    generator: torch.Generator | Sequence[torch.Generator],
    scale: tuple[Tensor, Tensor] | None = None,
    on_epoch: EpochCallback | Sequence[EpochCallback] = (),
    eval_batch_size: int | None = None,
    lr_schedule: str = "constant",
    warmup_epochs: float = 0.0,
    grad_clip: float | None = None,
    checkpoint: Checkpoint | None = None,
    backward: str = "manual",
    blocks: Sequence[int] | None = None,
    augment: NoiseAugment | None = None,
) -> StackedHistory:
    """Train all members of ``model`` together with one Adam, each on its own folds; the
    per-epoch history, on the CPU.

    Every epoch draws a fresh :func:`batch_schedule` (the only use of ``generator``; or one
    generator per block of members, ``blocks``, each shuffling its block alone), takes one step
    per chunk (:func:`run_epoch`: member ``i``'s loss is the mean NLL over its valid samples, the
    step minimises their sum) and validates each member on its own ``val_idx`` in eval mode.
    Everything runs on the device of ``model``'s parameters; the epoch's inputs are gathered
    once up front and losses accumulate on the device, so the hot loop never waits for it.

    Args:
        x, y: [N, nodes, C] node features (raw, or clean ones under ``augment``), [N] labels.
        train_idx, val_idx: S 1-D tensors of sample ids each, one per member.
        adj: the graph operator, [nodes, nodes] or [S, nodes, nodes].
        scale: per-member ``(shift, factor)``, [S, 1, 1, C] each: member ``i`` sees
            ``(x - shift[i]) * factor[i]`` (the S scaled copies are materialised once).
        on_epoch: callbacks, each called as ``callback(state)`` after every epoch
            (:class:`TrainState`): progress bars, probes of the weights.
        lr_schedule, warmup_epochs: :func:`lr_factor`, stepped per batch.
        grad_clip: each member's gradient clipped to this L2 norm before each step.
        checkpoint: state saved every ``checkpoint.every`` epochs, and resumed from.
        backward: ``manual``, the stack's own gradient where it has one (the GCN's fast path,
            :meth:`~tactilegcn.models.stack.MemberStack.backprop`), else autograd; or
            ``autograd`` always (the reference; equal up to rounding).
        augment: every batch trained twice, clean then as noisy copies of the raw readings
            (:class:`~tactilegcn.training.augment.NoiseAugment`); validation stays clean.
    """
    s, param = model.num_members, next(model.parameters())
    generators, block_sizes = _generators(generator, blocks, s)
    _check_run(s, train_idx, val_idx, backward, augment, block_sizes)
    if augment is not None:
        augment = augment.to(param.device, param.dtype)
    problem = _problem(
        model, x, y, train_idx, val_idx, adj, scale, generators, block_sizes, batch_size,
        eval_batch_size, noisy=augment is not None,
    )  # fmt: skip
    backprop = model.backprop() if backward == "manual" else None
    lr_at = lr_at_steps(lr, lr_schedule, warmup_epochs, epochs, problem.steps)
    callbacks = [on_epoch] if callable(on_epoch) else list(on_epoch)
    state = TrainState.fresh(model, adam(model, lr, weight_decay), generators, augment, epochs)
    if checkpoint is not None:
        _resume(state, checkpoint)
    was_training, start = model.training, time.perf_counter()
    while state.epoch < epochs:
        run_epoch(state, problem, backprop, grad_clip, lr_at)
        for callback in callbacks:
            callback(state)
        if checkpoint is not None and state.epoch % checkpoint.every == 0 and state.epoch < epochs:
            checkpoint.save(state.snapshot(state.prior_seconds + time.perf_counter() - start))
    model.train(was_training)
    return state.history()
