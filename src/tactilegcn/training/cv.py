"""Cross-validated training of one configuration: every fold-model at once, in one stack.

:func:`cross_validate` trains all ``rounds x folds`` fold-models of a configuration together
(one stacked network, one Adam) and returns their per-epoch histories, summarised under the
paper's protocol and a selection-free one (:meth:`CVResult.summary`). :func:`fit_members` trains
members on any index sets (the generalization models, the baselines' GCNs); :func:`fit_blocks`
stacks several configurations that differ only in their graph. Logging the result is
:mod:`tactilegcn.tracking.configuration`'s job.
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
from tactilegcn.models.ensemble import MemberEnsemble
from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.augment import NoiseAugment
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.collapse import collapsed, majority_rate
from tactilegcn.training.folds import Fold, cv_folds
from tactilegcn.training.loop import StackedHistory, train_stacked
from tactilegcn.training.members import build_members, graph_operator
from tactilegcn.training.runtime import flush_denormals
from tactilegcn.training.scaling import fit_stacked_scalers, grasp_features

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

    model: StackedDenseGCN | MemberEnsemble
    history: StackedHistory
    adj: torch.Tensor
    scale: tuple[torch.Tensor, torch.Tensor]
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
        shift, factor = (t.to(param.device) for t in self.scale)
        feats = grasp_features(readings, self.scaling, sessions, calibration).to(param.device)
        x = (feats.unsqueeze(0) - shift) * factor  # each member's scaling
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
) -> FittedMembers:
    """Train one stacked member per (train_idx, val_idx) pair on ``graphs``, together.

    With ``checkpoint``, training saves its state every ``checkpoint.every`` epochs and resumes
    from the file if it exists; the returned ``seconds`` then include the restored epochs' time.
    """
    block = MemberBlock(graphs, train_idx, val_idx, train_cfg.seed)
    return fit_blocks([block], model_cfg, train_cfg, device, progress, checkpoint)[0]


def fit_blocks(
    blocks: list[MemberBlock],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    progress: bool = False,
    checkpoint: Checkpoint | None = None,
    desc: str = "epochs",
) -> list[FittedMembers]:
    """Train the members of several blocks (configurations) as one stack; one result per block.

    Each block is initialised, scaled and shuffled exactly as :func:`fit_members` would do for it
    alone (its own seed, generators and normalised adjacency), so its members compute what they
    would in a run of their own, up to floating point rounding; only the time is shared (each
    block's ``seconds`` is its share of the stack's time, by members). The blocks must hold the
    same grasps (graphs of one split, differing in their edges) and equally many members with
    training sets of equal sizes.
    """
    ref = blocks[0].graphs
    for j, block in enumerate(blocks[1:], 1):
        if not (
            torch.equal(block.graphs.readings, ref.readings)
            and torch.equal(block.graphs.labels, ref.labels)
            and list(block.graphs.sessions) == list(ref.sessions)
        ):
            raise ValueError(f"block {j} holds other grasps than block 0: cannot share one stack")
    nodes = ref.readings.shape[1]
    scaling = train_cfg.scaling
    features = grasp_features(ref.readings, scaling, ref.sessions)
    models, adjs, scales, generators = [], [], [], []
    for block in blocks:
        model, op = _block_model(block, model_cfg, train_cfg, ref.readings.shape[-1], nodes)
        models.append(model)
        adjs.append(op)
        # scaling statistics come from each member's training part only
        scales.append(fit_stacked_scalers(features, block.train_idx, scaling))
        generators.append(torch.Generator().manual_seed(block.seed + 1))
    sizes = [m.num_members for m in models]
    augment = None
    if train_cfg.augment == "noise":  # the noise's own generators: the shuffles stay as they are
        augment = NoiseAugment.build(
            ref.readings,
            scaling,
            train_cfg.noise_counts,
            ref.sessions,
            seeds=[block.seed + 2 for block in blocks],
            blocks=sizes,
        )
    elif train_cfg.augment != "none":
        raise ValueError(f"train.augment: expected none or noise, got {train_cfg.augment!r}")
    if len(blocks) == 1:
        stack, adj, scale = models[0], adjs[0], scales[0]
    else:
        stack = concat_members(models) if model_cfg.is_gcn else _concat_ensembles(models)
        adj = torch.cat([a.expand(n, nodes, nodes) for a, n in zip(adjs, sizes, strict=True)])
        scale = tuple(torch.cat(parts) for parts in zip(*scales, strict=True))
    stack.to(device)
    epochs = train_cfg.epochs
    bar = tqdm(total=epochs, desc=desc, unit="ep", disable=not progress, leave=False)

    def on_epoch(epoch: int, loss: torch.Tensor, acc: torch.Tensor) -> None:
        if progress:
            bar.set_postfix(loss=f"{float(loss.mean()):.4f}", val_acc=f"{float(acc.mean()):.4f}")
        bar.update(1)

    flush_denormals()
    start = time.perf_counter()
    # a family's random draws in forward (augmentation) come from torch's global generator:
    # seeded here, forked so the caller's stays as it was (the GCN draws nothing from it)
    cuda = [device] if device.type == "cuda" else []
    with bar, torch.random.fork_rng(devices=cuda):
        torch.manual_seed(blocks[0].seed + 3)
        history = train_stacked(
            stack,
            features,
            ref.labels,
            [t for block in blocks for t in block.train_idx],
            [t for block in blocks for t in block.val_idx],
            adj,
            epochs=epochs,
            batch_size=train_cfg.batch_size,
            lr=train_cfg.lr,
            weight_decay=train_cfg.weight_decay,
            generator=generators[0] if len(blocks) == 1 else generators,
            scale=scale,
            on_epoch=on_epoch,
            lr_schedule=train_cfg.lr_schedule,
            warmup_epochs=train_cfg.warmup_epochs,
            grad_clip=train_cfg.grad_clip,
            checkpoint=checkpoint,
            blocks=None if len(blocks) == 1 else sizes,
            augment=augment,
            backward="manual" if model_cfg.is_gcn else "autograd",
        )
    seconds = time.perf_counter() - start + (checkpoint.prior_seconds if checkpoint else 0.0)
    if len(blocks) == 1:
        return [FittedMembers(stack, history, adj, scale, seconds, scaling)]
    out, first = [], 0
    for model, block_adj, block_scale, n in zip(models, adjs, scales, sizes, strict=True):
        part = slice(first, first + n)
        if not model_cfg.is_gcn:  # the block's trained members, in an ensemble of their own
            model = MemberEnsemble([stack.member(i) for i in range(first, first + n)])
        with torch.no_grad():  # the block's trained weights, back in a model of its own
            for mine, stacked in zip(model.parameters(), stack.parameters(), strict=True):
                mine.copy_(stacked[part])
        block_history = StackedHistory(
            history.train_loss[:, part], history.val_acc[:, part], history.val_pos_rate[:, part]
        )
        share = seconds * n / sum(sizes)
        out.append(FittedMembers(model, block_history, block_adj, block_scale, share, scaling))
        first += n
    return out


def _block_model(
    block: MemberBlock, cfg: ModelConfig, train_cfg: TrainConfig, channels: int, nodes: int
) -> tuple[StackedDenseGCN | MemberEnsemble, torch.Tensor]:
    """A block's members, initialised from its seed, and its graph's operator: the GCN's stacked
    twin and normalised adjacency, or a family's members (``_target_``) and operator."""
    count = len(block.train_idx)
    if not cfg.is_gcn:
        members = build_members(cfg, count, block.seed, train_cfg.init, channels, nodes)
        op = graph_operator(cfg, block.graphs.edge_index, nodes)
        return MemberEnsemble(members), op
    model = StackedDenseGCN(
        count,
        in_channels=channels,
        widths=cfg.widths,
        num_nodes=nodes,
        hidden_channels=cfg.hidden_channels,
        head_activation=cfg.head_activation,
    )
    model.reset_parameters(torch.Generator().manual_seed(block.seed), init=train_cfg.init)
    return model, normalized_adjacency(block.graphs.edge_index, nodes)


def _concat_ensembles(ensembles: list[MemberEnsemble]) -> MemberEnsemble:
    return MemberEnsemble([e.member(i) for e in ensembles for i in range(e.num_members)])


def concat_members(models: list[StackedDenseGCN]) -> StackedDenseGCN:
    """One stack holding the members of ``models`` (one architecture) in order, weights copied."""
    ref = models[0]
    out = StackedDenseGCN(
        sum(m.num_members for m in models),
        in_channels=ref.in_channels,
        widths=ref.widths,
        num_nodes=ref.num_nodes,
        hidden_channels=ref.hidden_channels,
        num_classes=ref.num_classes,
        head_activation=ref.head_activation,
    )
    with torch.no_grad():
        for name, param in out.named_parameters():
            param.copy_(torch.cat([dict(m.named_parameters())[name] for m in models]))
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
