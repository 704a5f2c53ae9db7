"""Feature scaling fitted on training samples only (never on held-out data).

A scaler is a (shift, factor) pair applied as ``(x - shift) * factor`` per finger (feature
column), so one fit per fold can be stacked and applied inside a stacked training step.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

METHODS = ("minmax", "zscore", "none")


def fit_scaler(readings: torch.Tensor, method: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Fit per-finger statistics on ``readings`` [N, 24, 3] (training samples only).

    Args:
        method: "minmax" (the authors' per-finger min-max to [0, 1]), "zscore" (per-finger
            mean 0, std 1) or "none".

    Returns:
        shift, factor: each [3].
    """
    flat = readings.reshape(-1, readings.shape[-1]).double()
    if method == "minmax":
        lo, hi = flat.min(0).values, flat.max(0).values
        shift, factor = lo, 1.0 / (hi - lo).clamp_min(1e-12)
    elif method == "zscore":
        shift, factor = flat.mean(0), 1.0 / flat.std(0).clamp_min(1e-12)
    elif method == "none":
        shift, factor = torch.zeros(flat.shape[1]), torch.ones(flat.shape[1])
    else:
        raise ValueError(f"train.scaling: expected one of {METHODS}, got {method!r}")
    return shift.float(), factor.float()


def fit_stacked_scalers(
    readings: torch.Tensor, train_idx: Sequence[torch.Tensor], method: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """One scaler per member, each fitted on that member's training indices.

    Returns:
        shift, factor: each [S, 1, 1, 3], broadcastable over [S, B, 24, 3].
    """
    fits = [fit_scaler(readings[idx], method) for idx in train_idx]
    shift = torch.stack([s for s, _ in fits])[:, None, None, :]
    factor = torch.stack([f for _, f in fits])[:, None, None, :]
    return shift, factor


def apply_scaler(x: torch.Tensor, scaler: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    shift, factor = scaler
    return (x - shift) * factor
