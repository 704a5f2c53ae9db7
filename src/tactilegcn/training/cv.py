"""Cross-validated training of one configuration: every fold-model at once, in one stack.

:func:`cross_validate` trains all ``rounds x folds`` fold-models of a configuration together
(one stacked network, one Adam) and returns their per-epoch histories, summarised under the
paper's protocol and a selection-free one (:meth:`CVResult.summary`). :func:`fit_members` trains
members on any index sets (the generalization models, the baselines' GCNs); :func:`fit_blocks`
stacks several configurations that differ only in their graph. Logging the result is
:mod:`tactilegcn.experiments.configuration`'s job.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from tactilegcn.config.views import ModelConfig, TrainConfig
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.models.stack import MemberStack
from tactilegcn.training.augment import build_augment
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.collapse import collapsed, majority_rate
from tactilegcn.training.folds import Fold, cv_folds
from tactilegcn.training.loop import train_stacked
from tactilegcn.training.members import build_stack, graph_operator
from tactilegcn.training.runtime import flush_denormals
from tactilegcn.training.scaling import Scaler, scaling_method
from tactilegcn.training.state import EpochCallback, StackedHistory, TrainState

log = logging.getLogger(__name__)


class GraphArrays(Protocol):
    """What training reads of a graph dataset: raw readings, labels, recording sessions and the
    shared edges.

    :class:`~tactilegcn.data.graphs.TactileGraphs` is one; :class:`Arrays` holds them directly
    (e.g. one split's readings with another graph's edges, as the baselines' ablations do).
    """

    readings: torch.Tensor  # [N, nodes, 3] raw readings
    labels: torch.Tensor  # [N] long
    edge_index: torch.Tensor  # [2, E], shared by every graph
    sessions: Sequence[str]  # [N] the recording session (CSV file) of every grasp


@dataclass
class Arrays:
    """A :class:`GraphArrays` made of plain tensors."""

    readings: torch.Tensor
    labels: torch.Tensor
    edge_index: torch.Tensor
    sessions: Sequence[str]


@dataclass
class CVResult:
    """Per-epoch history of every fold-model plus the folds they were trained on."""

    folds: list[Fold]
    history: StackedHistory
    seconds: float
    majority: np.ndarray  # [members] majority-class rate of each fold's validation labels

    @property
    def collapsed(self) -> np.ndarray:
        """[members] bool: fold-models that collapsed (:mod:`tactilegcn.training.collapse`)."""
        return collapsed(
            self.history.val_acc[-1].numpy(), self.history.val_pos_rate[-1].numpy(), self.majority
        )

    def summary(self, rounds: int) -> dict[str, float]:
        """The configuration's summary metrics.

        ``val/acc_best_epoch``: per fold the maximum validation accuracy over epochs (the
        paper's protocol, which selects on validation data), averaged. ``val/acc_final``: the
        last epoch's validation accuracy, averaged (selection-free). ``_std``: standard
        deviation over rounds of the per-round mean (0 with one round). ``val/collapsed``: how
        many of the ``val/members`` fold-models collapsed.
        """
        acc = self.history.val_acc.double().numpy()  # [epochs, members]
        out = {}
        for name, per_member in (("best_epoch", acc.max(0)), ("final", acc[-1])):
            per_round = per_member.reshape(rounds, -1).mean(1)
            out[f"val/acc_{name}"] = float(per_member.mean())
            out[f"val/acc_{name}_std"] = float(per_round.std(ddof=1)) if rounds > 1 else 0.0
        out["val/collapsed"] = float(self.collapsed.sum())
        out["val/members"] = float(acc.shape[1])
        out["train/loss_final"] = float(self.history.train_loss[-1].mean())
        out["time/train_s"] = self.seconds
        return out

    def fold_table(self) -> list[dict[str, Any]]:
        acc, loss = self.history.val_acc.numpy(), self.history.train_loss.numpy()
        pos, dead = self.history.val_pos_rate.numpy(), self.collapsed
        return [
            {
                "round": f.round,
                "fold": f.fold,
                "n_train": len(f.train_idx),
                "n_val": len(f.val_idx),
                "best_epoch": int(acc[:, m].argmax()) + 1,
                "val_acc_best": float(acc[:, m].max()),
                "val_acc_final": float(acc[-1, m]),
                "val_majority_rate": float(self.majority[m]),
                "val_slip_predicted_final": float(pos[-1, m]),
                "collapsed": bool(dead[m]),
                "train_loss_final": float(loss[-1, m]),
            }
            for m, f in enumerate(self.folds)
        ]


@dataclass
class FittedMembers:
    """A trained stack of members with what is needed to apply it to new data."""

    model: MemberStack
    history: StackedHistory
    adj: torch.Tensor
    scale: Scaler
    seconds: float
    scaling: str = "zscore"

    @torch.no_grad()
    def log_proba(
        self,
        readings: torch.Tensor,
        sessions: Sequence[str] | None = None,
        calibration: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Log-probabilities [S, N, 2] of every member for raw ``readings`` [N, 24, 3].

        The per-session scalings need ``sessions`` (the recording session of every grasp, each
        standardised by its own grasps) or ``calibration`` (one session's statistics for all of
        ``readings``: :func:`~tactilegcn.training.scaling.session_stats`).
        """
        param = next(self.model.parameters())
        feats = scaling_method(self.scaling).features(readings, sessions, calibration)
        x = Scaler(*self.scale).transform(feats.to(param.device).unsqueeze(0))  # each member's
        self.model.eval()
        return self.model(x, self.adj.to(param.device)).cpu()

    def predict(
        self, readings: torch.Tensor, sessions: Sequence[str] | None = None
    ) -> torch.Tensor:
        """Class predictions [S, N] of every member for raw ``readings`` [N, 24, 3]."""
        return self.log_proba(readings, sessions).argmax(-1)


@dataclass
class MemberBlock:
    """Members of one configuration inside a stack: its graphs, its folds' indices, its seed."""

    graphs: GraphArrays
    train_idx: list[torch.Tensor]
    val_idx: list[torch.Tensor]
    seed: int


def fit_members(
    graphs: GraphArrays,
    train_idx: list[torch.Tensor],
    val_idx: list[torch.Tensor],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    on_epoch: Sequence[EpochCallback] = (),
) -> FittedMembers:
    """Train one stacked member per (train_idx, val_idx) pair on ``graphs``, together.

    With ``checkpoint``, training saves its state every ``checkpoint.every`` epochs and resumes
    from the file if it exists; the returned ``seconds`` then include the restored epochs' time.
    ``on_epoch``: callbacks after every epoch (:class:`~tactilegcn.training.state.TrainState`).
    """
    block = MemberBlock(graphs, train_idx, val_idx, train_cfg.seed)
    return fit_blocks(
        [block], model_cfg, train_cfg, device, progress, checkpoint, on_epoch=on_epoch
    )[0]


def fit_on_all(
    graphs: GraphArrays,
    seeds: int,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    on_epoch: Sequence[EpochCallback] = (),
) -> FittedMembers:
    """``seeds`` members trained together on every grasp of ``graphs`` (the models that are
    scored on the test files): each member's per-epoch "validation" is its training grasps."""
    everything = torch.arange(len(graphs))
    return fit_members(
        graphs,
        [everything] * seeds,
        [everything] * seeds,
        model_cfg,
        train_cfg,
        device,
        progress,
        on_epoch=on_epoch,
    )


@dataclass
class _Stack:
    """The blocks of :func:`fit_blocks` as one stack: members, operators, scalings, shuffles."""

    model: MemberStack
    adj: torch.Tensor
    scale: Scaler
    generators: list[torch.Generator]
    sizes: list[int]
    block_adjs: list[torch.Tensor]
    block_scales: list[Scaler]


def _stack_blocks(
    blocks: list[MemberBlock],
    features: torch.Tensor,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
) -> _Stack:
    """Each block initialised, scaled (from its members' training parts only) and shuffled as
    it would be alone, then concatenated into one stack."""
    ref = blocks[0].graphs
    channels, nodes = ref.readings.shape[-1], ref.readings.shape[1]
    models, adjs, scales, generators = [], [], [], []
    for block in blocks:
        count = len(block.train_idx)
        models.append(build_stack(model_cfg, count, block.seed, train_cfg.init, channels, nodes))
        adjs.append(graph_operator(model_cfg, block.graphs.edge_index, nodes))
        scales.append(scaling_method(train_cfg.scaling).fit_members(features, block.train_idx))
        generators.append(torch.Generator().manual_seed(block.seed + 1))
    sizes = [m.num_members for m in models]
    if len(blocks) == 1:
        return _Stack(models[0], adjs[0], scales[0], generators, sizes, adjs, scales)
    stack = type(models[0]).concat(models)
    adj = torch.cat([a.expand(n, nodes, nodes) for a, n in zip(adjs, sizes, strict=True)])
    scale = Scaler(*(torch.cat(parts) for parts in zip(*scales, strict=True)))
    return _Stack(stack, adj, scale, generators, sizes, adjs, scales)


def _check_blocks(blocks: list[MemberBlock]) -> None:
    ref = blocks[0].graphs
    for j, block in enumerate(blocks[1:], 1):
        if not (
            torch.equal(block.graphs.readings, ref.readings)
            and torch.equal(block.graphs.labels, ref.labels)
            and list(block.graphs.sessions) == list(ref.sessions)
        ):
            raise ValueError(f"block {j} holds other grasps than block 0: cannot share one stack")


def _progress_bar(epochs: int, desc: str, progress: bool) -> tuple[tqdm, EpochCallback]:
    bar = tqdm(total=epochs, desc=desc, unit="ep", disable=not progress, leave=False)

    def on_epoch(state: TrainState) -> None:
        if progress:
            loss, acc = state.train_loss[state.epoch - 1], state.val_acc[state.epoch - 1]
            bar.set_postfix(loss=f"{float(loss.mean()):.4f}", val_acc=f"{float(acc.mean()):.4f}")
        bar.update(1)

    return bar, on_epoch


def fit_blocks(
    blocks: list[MemberBlock],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    desc: str = "epochs",
    on_epoch: Sequence[EpochCallback] = (),
) -> list[FittedMembers]:
    """Train the members of several blocks (configurations) as one stack; one result per block.

    Each block is initialised, scaled and shuffled exactly as :func:`fit_members` would do for it
    alone (its own seed, generators and graph operator), so its members compute what they
    would in a run of their own, up to floating point rounding; only the time is shared (each
    block's ``seconds`` is its share of the stack's time, by members). The blocks must hold the
    same grasps (graphs of one split, differing in their edges) and equally many members with
    training sets of equal sizes.
    """
    _check_blocks(blocks)
    ref, scaling = blocks[0].graphs, train_cfg.scaling
    features = scaling_method(scaling).features(ref.readings, ref.sessions)
    stack = _stack_blocks(blocks, features, model_cfg, train_cfg)
    seeds = [block.seed + 2 for block in blocks]  # the noise's own: the shuffles stay as they are
    augment = build_augment(
        train_cfg.augment,
        ref.readings,
        scaling,
        train_cfg.noise_counts,
        ref.sessions,
        seeds,
        stack.sizes,
    )
    stack.model.to(device)
    bar, show = _progress_bar(train_cfg.epochs, desc, progress)
    flush_denormals()
    start = time.perf_counter()
    # a family's random draws in forward (augmentation) come from torch's global generator:
    # seeded here, forked so the caller's stays as it was (the GCN draws nothing from it)
    cuda = [device] if device.type == "cuda" else []
    with bar, torch.random.fork_rng(devices=cuda):
        torch.manual_seed(blocks[0].seed + 3)
        history = train_stacked(
            stack.model,
            features,
            ref.labels,
            [t for block in blocks for t in block.train_idx],
            [t for block in blocks for t in block.val_idx],
            stack.adj,
            epochs=train_cfg.epochs,
            batch_size=train_cfg.batch_size,
            lr=train_cfg.lr,
            weight_decay=train_cfg.weight_decay,
            generator=stack.generators[0] if len(blocks) == 1 else stack.generators,
            scale=stack.scale,
            on_epoch=[show, *on_epoch],
            lr_schedule=train_cfg.lr_schedule,
            warmup_epochs=train_cfg.warmup_epochs,
            grad_clip=train_cfg.grad_clip,
            checkpoint=checkpoint,
            blocks=None if len(blocks) == 1 else stack.sizes,
            augment=augment,
        )
    seconds = time.perf_counter() - start + (checkpoint.prior_seconds if checkpoint else 0.0)
    return _split(stack, history, seconds, scaling)


def _split(
    stack: _Stack, history: StackedHistory, seconds: float, scaling: str
) -> list[FittedMembers]:
    """Each block's trained members back in a model of their own, with its history and share
    of the time (by members)."""
    if len(stack.sizes) == 1:
        return [FittedMembers(stack.model, history, stack.adj, stack.scale, seconds, scaling)]
    out, first, total = [], 0, sum(stack.sizes)
    for block_adj, block_scale, n in zip(
        stack.block_adjs, stack.block_scales, stack.sizes, strict=True
    ):
        part = slice(first, first + n)
        model = stack.model.block(first, n)
        block_history = StackedHistory(
            history.train_loss[:, part], history.val_acc[:, part], history.val_pos_rate[:, part]
        )
        out.append(
            FittedMembers(
                model, block_history, block_adj, block_scale, seconds * n / total, scaling
            )
        )
        first += n
    return out


def cross_validate(
    graphs: TactileGraphs,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
) -> CVResult:
    """Train every fold-model of ``rounds x folds`` CV on ``graphs`` together."""
    return cross_validate_group([graphs], model_cfg, train_cfg, device, progress, checkpoint)[0]


def cross_validate_group(
    graphs: list[TactileGraphs],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    desc: str = "epochs",
) -> list[CVResult]:
    """:func:`cross_validate` of one configuration per entry of ``graphs`` (e.g. several k),
    all their fold-models trained as one stack (:func:`fit_blocks`); one result per entry."""
    blocks, fold_lists, majorities = [], [], []
    for g in graphs:
        labels = g.labels.numpy()
        folds = cv_folds(
            labels,
            train_cfg.rounds,
            train_cfg.folds,
            train_cfg.seed,
            method=train_cfg.cv,
            groups=g.objects,
            sessions=g.sessions,
        )
        blocks.append(
            MemberBlock(
                g,
                [torch.from_numpy(f.train_idx) for f in folds],
                [torch.from_numpy(f.val_idx) for f in folds],
                train_cfg.seed,
            )
        )
        fold_lists.append(folds)
        majorities.append(np.array([majority_rate(labels[f.val_idx]) for f in folds]))
    fitted = fit_blocks(blocks, model_cfg, train_cfg, device, progress, checkpoint, desc)
    return [
        CVResult(folds, fit.history, fit.seconds, majority)
        for folds, fit, majority in zip(fold_lists, fitted, majorities, strict=True)
    ]
