"""Feature scaling fitted on training samples only (never on held-out data).

A scaler is a (shift, factor) pair applied as ``(x - shift) * factor`` per finger (feature
column), so one fit per fold can be stacked and applied inside a stacked training step.

``per_grasp`` first standardises every grasp on its own, per finger (each finger's 24 electrode
readings minus their mean, over their standard deviation: :func:`grasp_features`), then z-scores
those features with statistics fitted on the training part. The per-grasp step needs no fitting
and removes the sensor's baseline offset, which drifts between recording sessions.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from tactilegcn.config.views import SCALINGS

METHODS = SCALINGS  # the scaling methods below implement


def check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"train.scaling: expected one of {METHODS}, got {method!r}")
    return method


def grasp_features(readings: torch.Tensor, method: str) -> torch.Tensor:
    """The sample-wise part of ``method`` applied to raw ``readings`` [N, 24, 3], as float32.

    Only ``per_grasp`` has one: each grasp's finger (a column over the 24 electrodes) minus its
    mean, over its standard deviation (population, floored at 1 count). Other methods return the
    readings unchanged.
    """
    check_method(method)
    x = readings.double()
    if method == "per_grasp":
        mean = x.mean(dim=-2, keepdim=True)
        std = x.std(dim=-2, keepdim=True, correction=0).clamp_min(1.0)
        x = (x - mean) / std
    return x.float()


def fit_scaler(features: torch.Tensor, method: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Fit per-finger statistics on ``features`` [N, 24, 3] (training samples only).

    Args:
        features: :func:`grasp_features` of the training samples (the raw readings for every
            method but ``per_grasp``).
        method: "minmax" (the authors' per-finger min-max to [0, 1]), "zscore" (per-finger
            mean 0, std 1), "none", or "per_grasp" (z-score of the per-grasp features).

    Returns:
        shift, factor: each [3].
    """
    check_method(method)
    flat = features.reshape(-1, features.shape[-1]).double()
    if method == "minmax":
        lo, hi = flat.min(0).values, flat.max(0).values
        shift, factor = lo, 1.0 / (hi - lo).clamp_min(1e-12)
    elif method in ("zscore", "per_grasp"):
        shift, factor = flat.mean(0), 1.0 / flat.std(0).clamp_min(1e-12)
    elif method == "none":
        shift, factor = torch.zeros(flat.shape[1]), torch.ones(flat.shape[1])
    else:  # allowed by config.views.SCALINGS but not written here
        raise NotImplementedError(f"train.scaling={method!r} has no implementation")
    return shift.float(), factor.float()


def fit_stacked_scalers(
    features: torch.Tensor, train_idx: Sequence[torch.Tensor], method: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """One scaler per member, each fitted on that member's training indices of ``features``.

    Returns:
        shift, factor: each [S, 1, 1, 3], broadcastable over [S, B, 24, 3].
    """
    fits = [fit_scaler(features[idx], method) for idx in train_idx]
    shift = torch.stack([s for s, _ in fits])[:, None, None, :]
    factor = torch.stack([f for _, f in fits])[:, None, None, :]
    return shift, factor


def apply_scaler(x: torch.Tensor, scaler: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    shift, factor = scaler
    return (x - shift) * factor
