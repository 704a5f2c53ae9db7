"""Feature scaling fitted on training samples only (never on held-out labels).

A scaler is a (shift, factor) pair applied as ``(x - shift) * factor`` per finger (feature
column), so one fit per fold can be stacked and applied inside a stacked training step.

Before it, some methods transform each grasp without any fitting (:func:`grasp_features`):

* ``per_grasp`` standardises every grasp on its own, per finger (each finger's 24 electrode
  readings minus their mean, over their standard deviation), which removes the sensor's baseline
  offset;
* ``per_session`` standardises every recording session (one CSV file: one orientation, one day
  of recording) by its own grasps' per-electrode mean and standard deviation — statistics of
  unlabeled readings only, never of labels. The test files were recorded in other sessions than
  the training files, with electrode baselines outside the training range; each session
  calibrated on itself removes that shift. A new session needs at least
  :data:`MIN_SESSION_GRASPS` unlabeled grasps for its statistics (:func:`session_stats`);
* ``per_session_grasp``: ``per_session``, then ``per_grasp``'s per-grasp standardisation.

Then ``zscore``, ``per_grasp``, ``per_session`` and ``per_session_grasp`` z-score the features
per finger with statistics of the training part; ``minmax`` is the authors' per-finger min-max.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from tactilegcn.config.views import SCALINGS

METHODS = SCALINGS  # the scaling methods below implement
SESSION_METHODS = ("per_session", "per_session_grasp")  # need each grasp's recording session
MIN_SESSION_GRASPS = 10  # fewest unlabeled grasps a session's statistics are computed from
_COUNT_FLOOR = 1.0  # standard deviations of raw readings (counts) are floored at 1 count
_UNIT_FLOOR = 1e-3  # ... and of standardised values at 1e-3


def check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"train.scaling: expected one of {METHODS}, got {method!r}")
    return method


def needs_sessions(method: str) -> bool:
    """Whether ``method`` standardises each recording session by its own grasps."""
    return check_method(method) in SESSION_METHODS


def session_stats(readings: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-electrode mean and standard deviation [24, 3] of one session's raw ``readings``.

    Population standard deviation, floored at 1 count (an electrode that never moves).

    Raises:
        ValueError: fewer than :data:`MIN_SESSION_GRASPS` grasps.
    """
    if len(readings) < MIN_SESSION_GRASPS:
        raise ValueError(
            f"a session's calibration needs at least {MIN_SESSION_GRASPS} grasps, "
            f"got {len(readings)}"
        )
    x = torch.as_tensor(readings).double()
    return x.mean(0), x.std(0, correction=0).clamp_min(_COUNT_FLOOR)


def _per_grasp(x: torch.Tensor, floor: float) -> torch.Tensor:
    mean = x.mean(dim=-2, keepdim=True)
    std = x.std(dim=-2, keepdim=True, correction=0).clamp_min(floor)
    return (x - mean) / std


def grasp_session_stats(
    readings: torch.Tensor,
    method: str,
    sessions: Sequence[str] | np.ndarray | None = None,
    calibration: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor] | None:
    """Every grasp's session statistics, mean and SD [N, 24, 3] (float64), for a session method.

    Each grasp gets :func:`session_stats` of its own session's grasps (``sessions``: one name per
    grasp), or every grasp the given ``calibration`` (one session's statistics). None for methods
    that use no session.

    Raises:
        ValueError: a session method without ``sessions`` or ``calibration``, or a session with
            fewer than :data:`MIN_SESSION_GRASPS` grasps.
    """
    if check_method(method) not in SESSION_METHODS:
        return None
    x = torch.as_tensor(readings).double()
    if calibration is not None:
        mean, std = (torch.as_tensor(t).double().expand_as(x) for t in calibration)
        return mean, std
    if sessions is None:
        raise ValueError(
            f"train.scaling={method}: every grasp needs its recording session (or a "
            "session's calibration statistics)"
        )
    names = np.asarray(sessions)
    if len(names) != len(x):
        raise ValueError(f"{len(names)} session names for {len(x)} grasps")
    mean, std = torch.empty_like(x), torch.empty_like(x)
    for name in np.unique(names):
        rows = torch.from_numpy(names == name)
        mean[rows], std[rows] = session_stats(x[rows])
    return mean, std


def sample_transform(
    x: torch.Tensor, method: str, stats: tuple[torch.Tensor, torch.Tensor] | None
) -> torch.Tensor:
    """The fitting-free part of ``method`` on readings ``x`` [..., 24, 3], in ``x``'s dtype.

    ``stats``: each grasp's session mean and SD, broadcastable to ``x``
    (:func:`grasp_session_stats`), required by the session methods and ignored by the others.
    """
    check_method(method)
    if method == "per_grasp":
        return _per_grasp(x, _COUNT_FLOOR)
    if method in SESSION_METHODS:
        if stats is None:
            raise ValueError(f"train.scaling={method}: needs each grasp's session statistics")
        mean, std = (t.to(device=x.device, dtype=x.dtype) for t in stats)
        x = (x - mean) / std
        if method == "per_session_grasp":
            x = _per_grasp(x, _UNIT_FLOOR)
    return x


def grasp_features(
    readings: torch.Tensor,
    method: str,
    sessions: Sequence[str] | np.ndarray | None = None,
    calibration: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """The fitting-free part of ``method`` applied to raw ``readings`` [N, 24, 3], as float32.

    ``per_grasp``: each grasp's finger (a column over the 24 electrodes) minus its mean, over its
    standard deviation (population, floored at 1 count). ``per_session`` /
    ``per_session_grasp``: each session standardised by :func:`session_stats` of its own grasps
    (``sessions``: one session name per grasp), or all of ``readings`` by the given
    ``calibration`` statistics (a session's, from grasps recorded in it); then, for
    ``per_session_grasp``, the per-grasp standardisation. Other methods return the readings.

    Raises:
        ValueError: a session method without ``sessions`` or ``calibration``, or a session with
            fewer than :data:`MIN_SESSION_GRASPS` grasps.
    """
    x = torch.as_tensor(readings).double()
    stats = grasp_session_stats(x, method, sessions, calibration)
    return sample_transform(x, method, stats).float()


def fit_scaler(features: torch.Tensor, method: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Fit per-finger statistics on ``features`` [N, 24, 3] (training samples only).

    Args:
        features: :func:`grasp_features` of the training samples (the raw readings for
            ``minmax``, ``zscore`` and ``none``).
        method: "minmax" (the authors' per-finger min-max to [0, 1]), "zscore" (per-finger
            mean 0, std 1), "none", or one of the sample-wise methods (then z-scored).

    Returns:
        shift, factor: each [3].
    """
    check_method(method)
    flat = features.reshape(-1, features.shape[-1]).double()
    if method == "minmax":
        lo, hi = flat.min(0).values, flat.max(0).values
        shift, factor = lo, 1.0 / (hi - lo).clamp_min(1e-12)
    elif method in ("zscore", "per_grasp", *SESSION_METHODS):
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
