"""Unsupervised domain adaptation to a new recording session: one member, trained and adapted.

A new session's readings are shifted against the training sessions' (the electrodes' baselines
move between recordings). Its readings are at hand before its grasps are labeled, and these
methods use them — never its labels. A method is named in
``pipeline.generalization.adaptation.methods`` (:data:`~tactilegcn.config.choices.ADAPTATIONS`):

* ``none``: cross-entropy on the labeled source sessions alone, the reference;
* ``coral``: Deep CORAL (Sun & Saenko, ECCV 2016 workshops): cross-entropy plus ``weight`` times
  ``||C_s - C_t||_F^2 / (4 d^2)``, the distance between the feature covariances of a source and a
  target batch, on the ``d`` hidden features the head reads (``embed``);
* ``dann``: DANN (Ganin et al., JMLR 2016): a domain classifier on the hidden features, trained
  through a gradient-reversal layer to tell every source session and the new one apart (the
  training files as domains, the new session one more); the reversal's coefficient rises as
  ``weight * (2 / (1 + exp(-10 p)) - 1)`` over training (``p`` from 0 to 1), the paper's schedule,
  so the features learn what the domain classifier cannot separate;
* ``adabn``: AdaBN (Li et al., 2018): trained as ``none``; before predicting, every batch-norm
  layer's statistics are recomputed on the new session's readings (families with batch norm);
* ``tent``: TENT (Wang et al., ICLR 2021): ``adabn``, then the batch-norm layers' affine
  parameters (nothing else) minimise the mean prediction entropy on the new session's readings for
  ``tent_epochs`` passes; the statistics stay the new session's.

A member adapts when it splits ``forward`` into ``embed(x, op)`` (hidden features) and
``classify(h)`` (:mod:`tactilegcn.models.dense`). Every member trains with autograd on its own
(the stacked GCN's hand-written backward knows none of these losses), on inputs already scaled:
the per-session statistics of :mod:`~tactilegcn.training.scaling` are computed from each
session's own readings, the new one's included, and the scaler is fitted on the source alone.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.config.choices import ADAPTATIONS
from tactilegcn.config.views import ConfigError
from tactilegcn.training.loop import lr_factor


class Domains(NamedTuple):
    """What an adaptation trains on: scaled inputs [*, 24, 3], the source's labels and sessions
    (``domain``: 0 .. D-1, one per training file), and the new session's unlabeled inputs."""

    source: Tensor
    labels: Tensor
    domain: Tensor
    target: Tensor

    @property
    def num_domains(self) -> int:
        """Source sessions plus the new one."""
        return int(self.domain.max()) + 2


@dataclass(frozen=True)
class AdaptRecipe:
    """How one member trains: the profile's optimiser and schedule at ``epochs``, the method and
    its ``weight`` (CORAL's loss weight, DANN's largest reversal coefficient), TENT's passes and
    learning rate, and the seed of the member's initialisation and batches."""

    method: str
    epochs: int
    batch_size: int
    lr: float
    weight_decay: float
    lr_schedule: str
    warmup_epochs: float
    weight: float = 1.0
    tent_epochs: int = 1
    tent_lr: float = 1e-3
    seed: int = 0


def coral_loss(source: Tensor, target: Tensor) -> Tensor:
    """Deep CORAL's loss: ``||C_s - C_t||_F^2 / (4 d^2)`` of two feature batches [n, d]
    (covariances with the unbiased ``n - 1``, as the paper writes them)."""
    d = source.shape[1]
    return (_covariance(source) - _covariance(target)).pow(2).sum() / (4 * d * d)


def _covariance(h: Tensor) -> Tensor:
    centred = h - h.mean(0, keepdim=True)
    return centred.T @ centred / max(h.shape[0] - 1, 1)


class _Reverse(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, coefficient: float) -> Tensor:
        ctx.coefficient = coefficient
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:
        return -ctx.coefficient * grad, None


def reverse_gradient(x: Tensor, coefficient: float) -> Tensor:
    """The identity forward; backward multiplies the gradient by ``-coefficient`` (DANN's
    gradient-reversal layer)."""
    return _Reverse.apply(x, float(coefficient))


def dann_coefficient(progress: float, weight: float) -> float:
    """DANN's reversal schedule: ``weight * (2 / (1 + exp(-10 p)) - 1)``, 0 at the start."""
    return weight * (2.0 / (1.0 + math.exp(-10.0 * progress)) - 1.0)


@dataclass(frozen=True)
class Method:
    """An adaptation method: the objective its member trains with (``trains``: ``adabn`` and
    ``tent`` change a ``none`` member at prediction only, so the three share one trained member)
    and whether it adapts batch-norm layers."""

    name: str
    trains: str
    batch_norm: bool = False


for _method in (
    Method("none", "none"),
    Method("coral", "coral"),
    Method("dann", "dann"),
    Method("adabn", "none", batch_norm=True),
    Method("tent", "none", batch_norm=True),
):
    ADAPTATIONS.register(_method.name)(_method)


def batch_norms(member: torch.nn.Module) -> list[torch.nn.modules.batchnorm._BatchNorm]:
    return [m for m in member.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]


def check_adaptable(member: torch.nn.Module, method: str, family: str) -> None:
    """A clear error where ``method`` cannot adapt ``member`` (the config names both)."""
    spec = ADAPTATIONS.get(method)
    if not all(callable(getattr(member, n, None)) for n in ("embed", "classify")):
        raise ConfigError(
            f"adaptation {method}: the {family} member has no embed()/classify() split "
            "(tactilegcn.models.dense: the member contract)"
        )
    if spec.batch_norm and not batch_norms(member):
        raise ConfigError(
            f"adaptation {method} adapts batch-norm layers and the {family} member has none; "
            "name it only for families with batch norm (e.g. gin with batch_norm: true)"
        )


def training_method(method: str) -> str:
    """The objective ``method``'s member trains with (:attr:`Method.trains`)."""
    return ADAPTATIONS.get(method).trains


def _batches(n: int, size: int, generator: torch.Generator) -> Iterator[Tensor]:
    perm = torch.randperm(n, generator=generator)
    for start in range(0, n, size):
        yield perm[start : start + size]


def fit_adapted(
    member: torch.nn.Module, op: Tensor, data: Domains, recipe: AdaptRecipe
) -> torch.nn.Module:
    """``member`` trained by ``recipe.method``'s training objective (in place; returned).

    Each step reads a source batch (a fresh permutation per epoch) and, for ``coral`` and
    ``dann``, as many target grasps drawn at random; source and target pass ``embed``
    separately. Adam with the profile's weight decay and learning-rate schedule.
    """
    method = training_method(recipe.method)
    generator = torch.Generator().manual_seed(recipe.seed)
    domain_head = None
    params = list(member.parameters())
    if method == "dann":
        hidden = int(member.hidden_channels)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(recipe.seed)
            domain_head = torch.nn.Sequential(
                torch.nn.Linear(hidden, hidden // 2),
                torch.nn.ReLU(),
                torch.nn.Linear(hidden // 2, data.num_domains),
            )
        params += list(domain_head.parameters())
    opt = torch.optim.Adam(params, lr=recipe.lr, weight_decay=recipe.weight_decay)
    per_epoch = math.ceil(len(data.source) / recipe.batch_size)
    total, warmup = recipe.epochs * per_epoch, round(recipe.warmup_epochs * per_epoch)
    step, new_domain = 0, data.num_domains - 1
    member.train()
    with torch.random.fork_rng(devices=[]):  # augmentation draws from torch's generator
        torch.manual_seed(recipe.seed)
        for _ in range(recipe.epochs):
            for idx in _batches(len(data.source), recipe.batch_size, generator):
                for group in opt.param_groups:
                    group["lr"] = recipe.lr * lr_factor(step, total, recipe.lr_schedule, warmup)
                hs = member.embed(data.source[idx], op)
                loss = F.nll_loss(member.classify(hs), data.labels[idx])
                if method != "none":
                    pick = torch.randint(len(data.target), (len(idx),), generator=generator)
                    ht = member.embed(data.target[pick], op)
                    if method == "coral":
                        loss = loss + recipe.weight * coral_loss(hs, ht)
                    else:
                        c = dann_coefficient(step / max(total - 1, 1), recipe.weight)
                        logits = domain_head(reverse_gradient(torch.cat([hs, ht]), c))
                        new = torch.full((len(idx),), new_domain, dtype=torch.long)
                        loss = loss + F.cross_entropy(logits, torch.cat([data.domain[idx], new]))
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                step += 1
    member.eval()
    return member


def adapt_batch_norm(member: torch.nn.Module, target: Tensor, op: Tensor) -> None:
    """AdaBN: every batch-norm layer's running statistics replaced by the target's (one pass over
    all its grasps; the rest of the member in eval mode, no augmentation)."""
    norms = batch_norms(member)
    member.eval()
    saved = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # the first (only) batch's statistics, as they are
        m.train()
    with torch.no_grad():
        member(target, op)
    for m, momentum in zip(norms, saved, strict=True):
        m.momentum = momentum
        m.eval()


def _tent(member: torch.nn.Module, target: Tensor, op: Tensor, recipe: AdaptRecipe) -> None:
    """TENT's entropy minimisation on the batch-norm affine parameters, statistics fixed."""
    affine = [p for m in batch_norms(member) for p in (m.weight, m.bias) if p is not None]
    for p in member.parameters():
        p.requires_grad_(False)
    for p in affine:
        p.requires_grad_(True)
    opt = torch.optim.Adam(affine, lr=recipe.tent_lr)
    generator = torch.Generator().manual_seed(recipe.seed)
    for _ in range(recipe.tent_epochs):
        for idx in _batches(len(target), recipe.batch_size, generator):
            logp = member(target[idx], op)
            entropy = -(logp.exp() * logp).sum(-1).mean()
            opt.zero_grad(set_to_none=True)
            entropy.backward()
            opt.step()
    for p in member.parameters():
        p.requires_grad_(True)


def predict_adapted(
    member: torch.nn.Module, op: Tensor, target: Tensor, recipe: AdaptRecipe
) -> Tensor:
    """Slip probabilities [M] of the new session's grasps under ``recipe.method``: the trained
    member as it is, or (``adabn``, ``tent``) a copy adapted to ``target`` first."""
    if ADAPTATIONS.get(recipe.method).batch_norm:
        member = copy.deepcopy(member)
        adapt_batch_norm(member, target, op)
        if recipe.method == "tent":
            _tent(member, target, op, recipe)
    member.eval()
    with torch.no_grad():
        logp = torch.cat(
            [member(target[start : start + 1024], op) for start in range(0, len(target), 1024)]
        )
    return logp.exp()[:, 1]
