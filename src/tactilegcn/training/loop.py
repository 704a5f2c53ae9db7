"""Train many TactileGCN members (e.g. all folds of a cross-validation) in one loop.

All members of a :class:`~tactilegcn.models.stacked_gcn.StackedDenseGCN` take one optimiser step
together on one mini-batch each. One ``torch.optim.Adam`` over all stacked parameters is exactly
equivalent to one Adam per member: Adam is element-wise, and member ``i``'s parameters receive
gradient only from member ``i``'s loss when the members' losses are summed. Weight decay (L2 added
to the gradient) is element-wise as well.

The batching rule is shared with lone training through
:func:`tactilegcn.training.batches.batch_schedule`, so a member can be retrained alone (e.g.
through plain PyG) on exactly the same batches.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from tactilegcn.config.views import LR_SCHEDULES
from tactilegcn.models.backward import StackedBackprop
from tactilegcn.models.stacked_gcn import StackedDenseGCN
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

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StackedHistory:
    """Per-epoch metrics of :func:`train_stacked`, float tensors on the CPU.

    Attributes:
        train_loss: [epochs, S] mean training NLL of each member over the samples of the epoch
            (each taken with the weights it had when its batch was used).
        val_acc: [epochs, S] accuracy of each member on its validation indices after the epoch.
        val_pos_rate: [epochs, S] share of each member's validation grasps it predicted as
            class 1 (slip) after the epoch; 0 or 1 means it predicts one class for everything.
    """

    train_loss: Tensor
    val_acc: Tensor
    val_pos_rate: Tensor


SCHEDULES = LR_SCHEDULES  # what lr_factor implements
BACKWARDS = ("manual", "autograd")


def lr_factor(step: int, total_steps: int, schedule: str, warmup_steps: int = 0) -> float:
    """Multiplier of the base learning rate before optimiser step ``step`` (0-based).

    A linear warm-up over the first ``warmup_steps`` steps (from ``1 / warmup_steps`` to 1),
    then ``constant`` (1) or ``cosine`` (half a cosine from 1 down to 0 at the last step).
    """
    if schedule not in SCHEDULES:
        raise ValueError(f"train.lr_schedule: expected one of {SCHEDULES}, got {schedule!r}")
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if schedule == "constant":
        return 1.0
    if schedule == "cosine":
        span = max(total_steps - warmup_steps, 1)
        return 0.5 * (1.0 + math.cos(math.pi * (step - warmup_steps) / span))
    raise NotImplementedError(f"train.lr_schedule={schedule!r} has no implementation")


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
    model: StackedDenseGCN,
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
    backprop: Callable[[Tensor, Tensor, Tensor, Tensor], Tensor] | None = None,
    grad_clip: float | None = None,
    lr_at: Callable[[int], float] | None = None,
    first_step: int = 0,
) -> int:
    """One optimiser step per batch of ``batches``: :func:`train_stacked`'s steps of an epoch.

    Exactly one of ``forward`` and ``backprop`` computes the gradient: ``forward(x, adj)`` gives
    [S, L, classes] log-probabilities (e.g. the model itself), whose members' weighted NLLs are
    summed and back-propagated by autograd; ``backprop(x, y, weights, adj)`` (a
    :class:`~tactilegcn.models.StackedBackprop`, ``node_major`` batches) returns the [S] losses
    with the gradients already in ``.grad``. Then, if ``grad_clip`` is set,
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


def train_stacked(
    model: StackedDenseGCN,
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
    on_epoch: Callable[[int, Tensor, Tensor], None] | None = None,
    eval_batch_size: int | None = None,
    lr_schedule: str = "constant",
    warmup_epochs: float = 0.0,
    grad_clip: float | None = None,
    checkpoint: Checkpoint | None = None,
    backward: str = "manual",
    blocks: Sequence[int] | None = None,
    augment: NoiseAugment | None = None,
) -> StackedHistory:
    """Train all members of ``model`` together with one Adam, each on its own folds.

    Every epoch draws a fresh :func:`batch_schedule` (the only use of ``generator``), then takes
    one step per chunk: member ``i``'s loss is the mean NLL over its valid samples of the chunk
    and the step minimises the sum of the members' losses. Afterwards each member's accuracy on
    its own validation indices is measured in eval mode.

    The hot loop never waits for the device: the epoch's inputs are gathered once up front and
    losses are accumulated on the device. Everything runs on the device of ``model``'s
    parameters (``x``, ``y``, ``adj`` and ``scale`` are moved there once).

    Args:
        model: the stacked members (S of them), trained in place.
        x: [N, num_nodes, C] raw node features of all samples.
        y: [N] long labels.
        train_idx: S 1-D tensors of training sample ids, one per member.
        val_idx: S 1-D tensors of validation sample ids, one per member.
        adj: [num_nodes, num_nodes] or [S, num_nodes, num_nodes] propagation matrices
            (:func:`~tactilegcn.models.gcn.normalized_adjacency`).
        epochs: number of epochs.
        batch_size: nominal batch size (of the member with the most training samples).
        lr: Adam learning rate.
        weight_decay: Adam weight decay (L2).
        generator: RNG for the per-epoch shuffles; or one per block of members (``blocks``),
            each shuffling its block alone (:func:`block_schedule`).
        scale: optional per-member feature scaling ``(shift, factor)``, both [S, 1, 1, C]; member
            ``i`` sees ``(x - shift[i]) * factor[i]``. The scaled copies of ``x`` (S x N samples)
            are materialised once.
        on_epoch: called as ``on_epoch(epoch, train_loss, val_acc)`` after each epoch, with the
            0-based epoch and [S] tensors on the model's device (reading them synchronises).
        eval_batch_size: validation samples per member per forward pass; None:
            :func:`eval_batch_size_for` the model's members and device.
        lr_schedule: ``constant`` or ``cosine`` (see :func:`lr_factor`), stepped per batch.
        warmup_epochs: length of the linear learning-rate warm-up, in epochs (may be fractional).
        grad_clip: if set, each member's gradient is clipped to this L2 norm before each step
            (:func:`clip_member_grad_norms_`).
        checkpoint: if set, state is saved every ``checkpoint.every`` epochs and training
            resumes from the file when it exists (:class:`Checkpoint`).
        backward: ``manual`` (:class:`~tactilegcn.models.backward.StackedBackprop`: the gradient
            written out by hand into preallocated buffers, the fast path) or ``autograd`` (the
            model's forward and ``loss.backward()``, the reference); equal up to rounding.
        blocks: sizes of consecutive member blocks, one per generator, when ``generator`` is a
            sequence (e.g. several configurations trained in one stack).
        augment: if set, every batch is trained twice, as it is and then as noisy copies built
            from the raw readings (:class:`~tactilegcn.training.augment.NoiseAugment`; ``x``
            then holds the clean features). An epoch takes twice the steps; the training loss
            averages over both copies; validation stays clean.

    Returns:
        The per-epoch history, on the CPU.
    """
    if backward not in BACKWARDS:
        raise ValueError(f"backward: expected one of {BACKWARDS}, got {backward!r}")
    s = model.num_members
    if len(train_idx) != s or len(val_idx) != s:
        raise ValueError(
            f"need one train and one val index tensor per member ({s}), "
            f"got {len(train_idx)} and {len(val_idx)}"
        )
    if isinstance(generator, torch.Generator):
        generators, blocks = [generator], [s]
    else:
        generators = list(generator)
        if blocks is None or len(blocks) != len(generators) or sum(blocks) != s:
            raise ValueError(
                f"{len(generators)} generators need blocks: one size per generator, "
                f"summing to the {s} members, got {blocks}"
            )
        blocks = [int(b) for b in blocks]
    param = next(model.parameters())
    device, dtype = param.device, param.dtype
    x = x.to(device=device, dtype=dtype)
    y = y.to(device=device, dtype=torch.long)
    adj = adj.to(device=device, dtype=dtype)
    if eval_batch_size is None:
        eval_batch_size = eval_batch_size_for(s, device)
    if augment is not None:
        if augment.blocks != blocks:
            raise ValueError(f"augment blocks {augment.blocks} != member blocks {blocks}")
        augment = augment.to(device, dtype)

    source, offsets = scaled_source(x, scale, s)

    # Shuffling happens on the generator's device; move the ids there once, not every epoch.
    train_idx = [t.to(device=generators[0].device, dtype=torch.long) for t in train_idx]

    def draw() -> BatchSchedule:
        if len(generators) == 1:
            return batch_schedule(train_idx, batch_size, generators[0])
        return block_schedule(train_idx, batch_size, generators, blocks)

    val_index, val_mask = pad_indices(val_idx, device)
    x_val, y_val = source[member_rows(val_index, offsets)], y[val_index]

    # The fused kernel updates each parameter in a single pass instead of ~10 elementwise ops;
    # with tens of members the optimiser step otherwise dominates (about 2x overall on CPU).
    fused = True if device.type in ("cpu", "cuda") else None
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay, fused=fused)
    backprop = StackedBackprop(model) if backward == "manual" else None
    steps = steps_per_epoch([int(t.numel()) for t in train_idx], batch_size)
    if augment is not None:
        steps *= 2  # each batch clean, then noisy
    total_steps, warmup_steps = epochs * steps, round(warmup_epochs * steps)
    lr_factor(0, total_steps, lr_schedule, warmup_steps)  # validates the schedule's name
    varying_lr = lr_schedule != "constant" or warmup_steps > 0

    def lr_at(step: int) -> float:
        return lr * lr_factor(step, total_steps, lr_schedule, warmup_steps)

    global_step = 0
    train_loss = torch.zeros(epochs, s, device=device, dtype=dtype)
    val_acc = torch.zeros(epochs, s, device=device, dtype=dtype)
    val_pos = torch.zeros(epochs, s, device=device, dtype=dtype)
    was_training = model.training
    first_epoch, prior_seconds = 0, 0.0
    state = checkpoint.load(s, epochs) if checkpoint is not None else None
    if state is not None:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        gen_states = state["generator"]  # one state, or one per block
        if len(generators) == 1:
            gen_states = [gen_states]
        for gen, gen_state in zip(generators, gen_states, strict=True):
            gen.set_state(gen_state)
        if augment is not None:
            augment.set_generator_states(state["noise_generators"])
        if "torch_rng" in state:  # a family's augmentation draws from the global generator
            torch.set_rng_state(state["torch_rng"])
        first_epoch, global_step = int(state["epoch"]), int(state["global_step"])
        prior_seconds = float(state["seconds"])
        for key, into in (
            ("train_loss", train_loss),
            ("val_acc", val_acc),
            ("val_pos_rate", val_pos),
        ):
            into[:first_epoch] = state[key].to(device=device, dtype=dtype)
        checkpoint.resumed_epoch, checkpoint.prior_seconds = first_epoch, prior_seconds
        log.info("resumed from %s after epoch %d of %d", checkpoint.path, first_epoch, epochs)
    start = time.perf_counter()

    for epoch in range(first_epoch, epochs):
        model.train()
        sched = draw()
        batches = gather_batches(sched, source, y, offsets, node_major=backprop is not None)
        if augment is not None:
            noisy = augment.features(sched.index.to(device), scale)
            batches = interleave_noisy(batches, noisy, node_major=backprop is not None)
        loss_sum = train_loss[epoch]
        global_step = train_steps(
            batches,
            adj,
            optimizer,
            loss_sum,
            forward=model if backprop is None else None,
            backprop=backprop,
            grad_clip=grad_clip,
            lr_at=lr_at if varying_lr else None,
            first_step=global_step,
        )
        loss_sum.div_(batches.counts.sum(dim=0))  # samples seen by each member this epoch

        model.eval()
        val_acc[epoch], val_pos[epoch] = member_accuracy(
            model, x_val, y_val, val_mask, adj, eval_batch_size
        )
        if on_epoch is not None:
            on_epoch(epoch, train_loss[epoch], val_acc[epoch])
        done = epoch + 1
        if checkpoint is not None and done % checkpoint.every == 0 and done < epochs:
            checkpoint.save(
                {
                    "members": s,
                    "epochs": epochs,
                    "epoch": done,
                    "global_step": global_step,
                    "seconds": prior_seconds + time.perf_counter() - start,
                    "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "generator": generators[0].get_state()
                    if len(generators) == 1
                    else [gen.get_state() for gen in generators],
                    **(
                        {"noise_generators": augment.generator_states()}
                        if augment is not None
                        else {}
                    ),
                    "torch_rng": torch.get_rng_state(),
                    "train_loss": train_loss[:done].cpu(),
                    "val_acc": val_acc[:done].cpu(),
                    "val_pos_rate": val_pos[:done].cpu(),
                }
            )

    model.train(was_training)
    return StackedHistory(
        train_loss=train_loss.cpu(), val_acc=val_acc.cpu(), val_pos_rate=val_pos.cpu()
    )
