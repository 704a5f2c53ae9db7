"""Feature scaling fitted on training samples only (never on held-out labels).

A scaling (``train.scaling``) is a :class:`ScalingMethod` registered under its name in
:data:`tactilegcn.config.choices.SCALINGS`; :func:`scaling_method` looks it up. It has two parts:

1. :meth:`ScalingMethod.features`: a fitting-free transform of each grasp
   (:meth:`~ScalingMethod.sample`), the raw readings themselves for ``minmax``, ``zscore`` and
   ``none``;
2. :meth:`ScalingMethod.fit`: per-finger parameters fitted on the training part's features, a
   :class:`Scaler` ``(shift, factor)`` whose :meth:`Scaler.transform` applies
   ``(x - shift) * factor`` per finger (feature column). One fit per fold-model stacks
   (:meth:`ScalingMethod.fit_members`) and applies inside a stacked training step.

Training, prediction (:class:`~tactilegcn.training.cv.FittedMembers`), the noise augmentation
and the served model (:mod:`tactilegcn.tracking.serving`, which saves the scaler as its
``shift`` and ``factor`` tensors and the method's name) all go through these two parts.

The fitting-free parts:

* ``per_grasp`` standardises every grasp on its own, per finger (each finger's 24 electrode
  readings minus their mean, over their standard deviation), which removes the sensor's baseline
  offset;
* ``per_session`` standardises every recording session (one CSV file: one orientation, one day
  of recording) by its own grasps' per-electrode mean and standard deviation — statistics of
  unlabeled readings only, never of labels. The test files were recorded in other sessions than
  the training files, with electrode baselines outside the training range; each session
  calibrated on itself removes that shift. A new session needs at least
  :data:`MIN_SESSION_GRASPS` unlabeled grasps for its statistics (:func:`session_stats`);
* ``per_session_grasp``: ``per_session``, then ``per_grasp``'s per-grasp standardisation;
* ``per_session_robust`` and ``per_session_grasp_robust``: the same with each session's
  per-electrode median and MAD-based scale (``1.4826 * MAD``, floored as the SD is:
  :func:`robust_session_stats`) in place of its mean and SD, statistics that a calibration set
  with an unusual share of slips moves less. A method's own statistic
  (:meth:`ScalingMethod.calibration_stats`) serves its training sessions and its calibrations
  alike.

Then ``zscore``, ``per_grasp``, ``per_session`` and ``per_session_grasp`` z-score the features
per finger with statistics of the training part; ``minmax`` is the authors' per-finger min-max.

A new scaling is a subclass registered under its name (``@SCALINGS.register("name")``) that
overrides :meth:`~ScalingMethod.sample` and/or :meth:`~ScalingMethod.fit_flat`; a built-in one
also adds its name to ``SCALINGS``'s list in :mod:`tactilegcn.config.choices`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar, NamedTuple

import numpy as np
import torch
from torch import Tensor

from tactilegcn.config.choices import SCALINGS

MIN_SESSION_GRASPS = 10  # fewest unlabeled grasps a session's statistics are computed from
# (by default: a served model carries its own minimum, derived by the calibration study)
MAD_TO_SD = 1.4826  # 1 / Phi^-1(3/4): the MAD of a normal sample times this estimates its SD
_COUNT_FLOOR = 1.0  # standard deviations of raw readings (counts) are floored at 1 count
_UNIT_FLOOR = 1e-3  # ... and of standardised values at 1e-3

Stats = tuple[Tensor, Tensor]  # each grasp's session mean and SD
Sessions = Sequence[str] | np.ndarray | None


class Scaler(NamedTuple):
    """A fitted scaling: ``(x - shift) * factor`` per finger.

    ``shift`` and ``factor`` are [C] for one fit, or [S, 1, 1, C] for one fit per member
    (:meth:`ScalingMethod.fit_members`), which broadcast over members-first inputs
    ([S, N, nodes, C]: a member's features unsqueezed at 0, or [steps, S, L, nodes, C]).
    A tuple: ``shift, factor = scaler`` unpacks it.
    """

    shift: Tensor
    factor: Tensor

    def transform(self, x: Tensor) -> Tensor:
        """``(x - shift) * factor``, the parameters moved to ``x``'s device and dtype."""
        shift, factor = (t.to(device=x.device, dtype=x.dtype) for t in self)
        return (x - shift) * factor

    def flat(self, features: Tensor) -> np.ndarray:
        """``features`` [N, 24, 3] scaled, as [N, 72] float64 in the dataset's column order (ff
        1..24, mf 1..24, th 1..24): a classical model's input."""
        x = self.transform(features)
        return x.permute(0, 2, 1).reshape(len(features), -1).double().numpy()


class ScalingMethod:
    """One ``train.scaling``: a fitting-free part per grasp, then per-finger parameters fitted
    on training features. Subclasses override :meth:`sample` (default: the readings unchanged)
    and :meth:`fit_flat`; ``needs_sessions`` when :meth:`sample` reads each grasp's session."""

    needs_sessions: ClassVar[bool] = False
    #: what :meth:`calibration_stats` computes: ``mean_sd`` or ``median_mad``; models whose
    #: scalings share it can share one session's calibration
    statistic: ClassVar[str] = "mean_sd"

    def __init__(self, name: str) -> None:
        self.name = name

    def sample(self, x: Tensor, stats: Stats | None) -> Tensor:
        """The fitting-free part on readings ``x`` [..., 24, 3], in ``x``'s dtype.

        ``stats``: each grasp's session mean and SD, broadcastable to ``x``
        (:meth:`session_stats_of`), for the session methods; the others ignore it.
        """
        return x

    def fit_flat(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        """Per-finger ``(shift, factor)`` [C] of training features ``flat`` [M, C] (float64)."""
        raise NotImplementedError(f"{type(self).__name__} must define fit_flat")

    def calibration_stats(self, readings: Tensor, minimum: int = MIN_SESSION_GRASPS) -> Stats:
        """One session's statistics [24, 3] from its raw ``readings`` (float64): the location
        and scale this method standardises by, :func:`session_stats` (mean and SD) unless a
        subclass says otherwise; at least ``minimum`` grasps (ValueError)."""
        return session_stats(readings, minimum)

    def session_stats_of(
        self, readings: Tensor, sessions: Sessions = None, calibration: Stats | None = None
    ) -> Stats | None:
        """Every grasp's session statistics, mean and SD [N, 24, 3] (float64), for a session
        method: :func:`session_stats` of its own session's grasps (``sessions``: one name per
        grasp), or for every grasp the given ``calibration`` (one session's statistics). None for
        methods that use no session.

        Raises:
            ValueError: a session method without ``sessions`` or ``calibration``, or a session
                with fewer than :data:`MIN_SESSION_GRASPS` grasps.
        """
        if not self.needs_sessions:
            return None
        x = torch.as_tensor(readings).double()
        if calibration is not None:
            mean, std = (torch.as_tensor(t).double().expand_as(x) for t in calibration)
            return mean, std
        if sessions is None:
            raise ValueError(
                f"train.scaling={self.name}: every grasp needs its recording session (or a "
                "session's calibration statistics)"
            )
        names = np.asarray(sessions)
        if len(names) != len(x):
            raise ValueError(f"{len(names)} session names for {len(x)} grasps")
        mean, std = torch.empty_like(x), torch.empty_like(x)
        for name in np.unique(names):
            rows = torch.from_numpy(names == name)
            mean[rows], std[rows] = self.calibration_stats(x[rows])
        return mean, std

    def features(
        self, readings: Tensor, sessions: Sessions = None, calibration: Stats | None = None
    ) -> Tensor:
        """The fitting-free part applied to raw ``readings`` [N, 24, 3], as float32 (computed
        in float64); ``sessions`` / ``calibration`` as :meth:`session_stats_of` takes them."""
        x = torch.as_tensor(readings).double()
        stats = self.session_stats_of(x, sessions, calibration)
        return self.sample(x, stats).float()

    def fit(self, features: Tensor) -> Scaler:
        """The scaler of training ``features`` [N, 24, 3] (:meth:`features` of training samples
        only), per finger: shift and factor [3], float32."""
        flat = features.reshape(-1, features.shape[-1]).double()
        shift, factor = self.fit_flat(flat)
        return Scaler(shift.float(), factor.float())

    def fit_members(self, features: Tensor, train_idx: Sequence[Tensor]) -> Scaler:
        """One scaler per member, each fitted on that member's training indices of
        ``features``: shift and factor [S, 1, 1, 3], broadcastable over [S, B, 24, 3]."""
        fits = [self.fit(features[idx]) for idx in train_idx]
        shift = torch.stack([s for s, _ in fits])[:, None, None, :]
        factor = torch.stack([f for _, f in fits])[:, None, None, :]
        return Scaler(shift, factor)


def scaling_method(name: str) -> ScalingMethod:
    """The registered scaling ``name`` (a ConfigError, a ValueError, names the allowed ones)."""
    return SCALINGS.get(name)(name)


def _per_grasp(x: Tensor, floor: float) -> Tensor:
    mean = x.mean(dim=-2, keepdim=True)
    std = x.std(dim=-2, keepdim=True, correction=0).clamp_min(floor)
    return (x - mean) / std


@SCALINGS.register("minmax")
class MinMax(ScalingMethod):
    """The authors' per-finger min-max to [0, 1] of the raw readings."""

    def fit_flat(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        lo, hi = flat.min(0).values, flat.max(0).values
        return lo, 1.0 / (hi - lo).clamp_min(1e-12)


@SCALINGS.register("none")
class Unscaled(ScalingMethod):
    """The raw readings as they are."""

    def fit_flat(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        return torch.zeros(flat.shape[1]), torch.ones(flat.shape[1])


@SCALINGS.register("zscore")
class ZScore(ScalingMethod):
    """Per-finger mean 0, standard deviation 1 over the training part's features."""

    def fit_flat(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        return flat.mean(0), 1.0 / flat.std(0).clamp_min(1e-12)


@SCALINGS.register("per_grasp")
class PerGrasp(ZScore):
    """Each grasp's fingers standardised over their 24 electrodes, then :class:`ZScore`."""

    def sample(self, x: Tensor, stats: Stats | None) -> Tensor:
        return _per_grasp(x, _COUNT_FLOOR)


@SCALINGS.register("per_session")
class PerSession(ZScore):
    """Each recording session standardised by its own grasps' statistics, then :class:`ZScore`."""

    needs_sessions = True

    def sample(self, x: Tensor, stats: Stats | None) -> Tensor:
        if stats is None:
            raise ValueError(f"train.scaling={self.name}: needs each grasp's session statistics")
        mean, std = (t.to(device=x.device, dtype=x.dtype) for t in stats)
        return (x - mean) / std


@SCALINGS.register("per_session_grasp")
class PerSessionGrasp(PerSession):
    """:class:`PerSession`, then each grasp standardised as :class:`PerGrasp` does."""

    def sample(self, x: Tensor, stats: Stats | None) -> Tensor:
        return _per_grasp(super().sample(x, stats), _UNIT_FLOOR)


class _RobustStats:
    """Mixin: the session statistics are :func:`robust_session_stats` (median, MAD scale)."""

    statistic: ClassVar[str] = "median_mad"

    def calibration_stats(self, readings: Tensor, minimum: int = MIN_SESSION_GRASPS) -> Stats:
        return robust_session_stats(readings, minimum)


@SCALINGS.register("per_session_robust")
class PerSessionRobust(_RobustStats, PerSession):
    """:class:`PerSession` by each session's median and MAD scale (:func:`robust_session_stats`)."""


@SCALINGS.register("per_session_grasp_robust")
class PerSessionGraspRobust(_RobustStats, PerSessionGrasp):
    """:class:`PerSessionGrasp` by each session's median and MAD scale."""


def needs_sessions(method: str) -> bool:
    """Whether ``method`` standardises each recording session by its own grasps."""
    return scaling_method(method).needs_sessions


def _session_readings(readings: Tensor, minimum: int) -> Tensor:
    if len(readings) < minimum:
        raise ValueError(
            f"a session's calibration needs at least {minimum} grasps, got {len(readings)}"
        )
    return torch.as_tensor(readings).double()


def session_stats(readings: Tensor, minimum: int = MIN_SESSION_GRASPS) -> Stats:
    """Per-electrode mean and standard deviation [24, 3] of one session's raw ``readings``.

    Population standard deviation, floored at 1 count (an electrode that never moves).

    Raises:
        ValueError: fewer than ``minimum`` grasps (default :data:`MIN_SESSION_GRASPS`).
    """
    x = _session_readings(readings, minimum)
    return x.mean(0), x.std(0, correction=0).clamp_min(_COUNT_FLOOR)


def robust_session_stats(readings: Tensor, minimum: int = MIN_SESSION_GRASPS) -> Stats:
    """Per-electrode median and MAD-based scale [24, 3] of one session's raw ``readings``.

    The median averages the two middle values of an even count; the scale is
    :data:`MAD_TO_SD` times the median absolute deviation from it (an SD for normal readings),
    floored at 1 count as :func:`session_stats` floors the SD.

    Raises:
        ValueError: fewer than ``minimum`` grasps (default :data:`MIN_SESSION_GRASPS`).
    """
    x = _session_readings(readings, minimum)
    median = x.quantile(0.5, dim=0)
    mad = (x - median).abs().quantile(0.5, dim=0)
    return median, (MAD_TO_SD * mad).clamp_min(_COUNT_FLOOR)


# Shorthands by name, for callers that hold a method's name only.


def grasp_features(
    readings: Tensor, method: str, sessions: Sessions = None, calibration: Stats | None = None
) -> Tensor:
    """:meth:`ScalingMethod.features` of the scaling ``method``."""
    return scaling_method(method).features(readings, sessions, calibration)


def fit_scaler(features: Tensor, method: str) -> Scaler:
    """:meth:`ScalingMethod.fit` of the scaling ``method``."""
    return scaling_method(method).fit(features)


def fit_stacked_scalers(features: Tensor, train_idx: Sequence[Tensor], method: str) -> Scaler:
    """:meth:`ScalingMethod.fit_members` of the scaling ``method``."""
    return scaling_method(method).fit_members(features, train_idx)


def apply_scaler(x: Tensor, scaler: tuple[Tensor, Tensor]) -> Tensor:
    """:meth:`Scaler.transform` of a ``(shift, factor)`` pair."""
    return Scaler(*scaler).transform(x)
