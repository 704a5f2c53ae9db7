"""Test-epoch selection, measured: what the authors' code reports beside a fixed epoch.

The authors' code keeps, per test set, the maximum test accuracy over all epochs
(``../shared/reference/README.md``): the test set chooses the epoch. This module retrains the
generalization stage's two models (the paper-reproduction GCN and the champion, each recipe as
``results/generalization/metrics.json`` records it) on all training grasps exactly as that stage
does, and scores the three test sets after *every* epoch. It is a **diagnostic of the paper's
protocol, never used to choose anything**: the generalization stage's reported numbers stay the
fixed last epoch.

The per-epoch scores come through the training loop's epoch callback: :class:`EpochProbe`
keeps a copy of the members' weights after every epoch but the last; the last epoch's weights
are the fitted model itself. So the training is the generalization stage's
own, batch for batch, and its last epoch must give that stage's test accuracies (checked:
``final_matches_generalization``; the arithmetic is :mod:`~tactilegcn.evaluation.selection_stats`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from tactilegcn.config.views import ORIENTATIONS, TEST_GROUPS
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.selection_stats import RECIPE
from tactilegcn.files import progress_enabled
from tactilegcn.training.cv import FittedMembers, fit_on_all
from tactilegcn.training.state import TrainState

log = logging.getLogger(__name__)

ROLES = ("reproduction", "champion")  # the generalization stage's models, in its order


@dataclass
class EpochProbe:
    """An epoch callback of the training loop that keeps a copy of the members' weights after
    every epoch but the last (``weights[epoch]``, 1-based; the last is the fitted model)."""

    weights: dict[int, dict[str, torch.Tensor]] = field(default_factory=dict)

    def __call__(self, state: TrainState) -> None:
        if state.epoch < state.epochs:
            self.weights[state.epoch] = {
                name: t.detach().clone() for name, t in state.model.state_dict().items()
            }


def group_masks(test: TactileGraphs) -> dict[str, np.ndarray]:
    """Boolean masks of the test grasps of each test group (each orientation, and all)."""
    orient = np.asarray(test.orientations)
    masks = {g: orient == g for g in ORIENTATIONS}
    masks["all"] = np.ones(len(orient), dtype=bool)
    return {g: masks[g] for g in TEST_GROUPS}


def epoch_accuracies(
    fitted: FittedMembers, probe: EpochProbe, test: TactileGraphs
) -> list[dict[str, Any]]:
    """Per epoch and test group: every member's accuracy and the ensemble's (mean probability).

    Rows: ``epoch`` (1-based), ``group``, ``member`` (an int, or ``"ensemble"``), ``acc``.
    """
    labels = test.labels.numpy()
    masks = group_masks(test)
    final = {name: t.detach().clone() for name, t in fitted.model.state_dict().items()}
    epochs = fitted.history.val_acc.shape[0]
    missing = sorted(set(range(1, epochs)) - set(probe.weights))
    if missing:
        raise ValueError(f"epoch probe: no weights for epochs {missing[:5]} of {epochs}")
    rows: list[dict[str, Any]] = []
    try:
        for epoch in range(1, epochs + 1):
            fitted.model.load_state_dict(probe.weights[epoch] if epoch < epochs else final)
            proba = fitted.log_proba(test.readings, test.sessions).exp().numpy()  # [S, N, 2]
            correct = proba.argmax(-1) == labels  # [S, N]
            ensemble = proba.mean(0).argmax(-1) == labels
            for group, mask in masks.items():
                for m, acc in enumerate(correct[:, mask].mean(1)):
                    rows.append({"epoch": epoch, "group": group, "member": m, "acc": float(acc)})
                rows.append(
                    {
                        "epoch": epoch,
                        "group": group,
                        "member": "ensemble",
                        "acc": float(ensemble[mask].mean()),
                    }
                )
    finally:
        fitted.model.load_state_dict(final)
    return rows


def recipe_of(entry: Mapping[str, Any], role: str) -> dict[str, Any]:
    """A generalization model's training recipe from its ``metrics.json`` entry."""
    missing = [key for key in RECIPE if key not in entry]
    if missing:
        raise KeyError(f"results/generalization/metrics.json: {role} lacks {missing}")
    return {key: entry[key] for key in RECIPE}


def probe_model(
    train_set: TactileGraphs,
    test: TactileGraphs,
    setup: Any,
    recipe: Mapping[str, Any],
    device: torch.device,
) -> tuple[list[dict[str, Any]], float]:
    """Train one generalization model (all training grasps, its seeds) and score every epoch.

    Returns the rows of :func:`epoch_accuracies` and the training time in seconds.
    """
    seeds = int(recipe["seeds"])
    probe = EpochProbe()
    train_cfg = replace(
        setup.train,
        scaling=str(recipe["scaling"]),
        epochs=int(recipe["epochs"]),
        augment=str(recipe["augment"]),
    )
    fitted = fit_on_all(  # as the stage
        train_set,
        seeds,
        setup.model,
        train_cfg,
        device,
        progress=progress_enabled(),
        on_epoch=[probe],
    )
    return epoch_accuracies(fitted, probe, test), fitted.seconds
