"""How many unlabeled grasps a new session's calibration needs, and how much its class mix
matters, measured by leave-one-session-out validation on the training files only.

A per-session model standardises a recording session by statistics of that session's own
unlabeled grasps; a new session supplies them from some of its grasps (a calibration). Here each
training file plays the new session: the fold-model trained on the other two files predicts the
*whole* held-out file, calibrated by

* :func:`size_rows`: ``n`` grasps of the file drawn at random (several draws per ``n``;
  ``"all"``: the whole file, one draw);
* :func:`mix_rows`: a calibration of fixed size drawn with a given share of slips (label 1).
  Where the file has too few grasps of a class for that share, every grasp of that class is
  taken and the other class fills the calibration to its size: the row records the share
  achieved (``slip_fraction``) next to the one asked for (``slip_target``).

Any model goes through one path: a :class:`HeldOutSession` pairs a held-out file with a
``predict(readings, calibration) -> labels`` of the model that did not see it
(:func:`gcn_held_out` for a GCN stack's fold-models, :func:`classical_held_out` for a
scikit-learn model). A calibration is always the model's own statistic
(:meth:`~tactilegcn.training.scaling.ScalingMethod.calibration_stats`: mean and SD, or median and
MAD scale for the ``_robust`` scalings). :func:`minimum_calibration` derives the fewest
calibration grasps from the size rows. The test files are never read.

Rows: ``size_rows`` gives ``{model, session, n, draw, slip_fraction, acc}`` (``n`` a string: a
number or ``"all"``), ``mix_rows`` ``{model, session, n, slip_target, slip_fraction, draw,
acc}``; :func:`mix_summary` and :func:`minimum_calibration` summarise them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import torch

from tactilegcn.config.choices import SCALINGS
from tactilegcn.config.views import ModelConfig, TrainConfig
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.classical import flat_scaled, make_estimator
from tactilegcn.training.cv import FittedMembers, fit_members
from tactilegcn.training.folds import Fold, cv_folds
from tactilegcn.training.scaling import Scaler, Stats, scaling_method

#: ``predict(readings [N, 24, 3] raw, calibration (location, scale) [24, 3]) -> labels [N]``
Predict = Callable[[torch.Tensor, Stats], np.ndarray]

MINIMUM_RULE = (
    "the smallest calibration size n from which on every measured size's mean accuracy (over "
    "held-out sessions and draws) is at most `tolerance` below the whole-file calibration's, for "
    "every model measured (the largest of the models' sizes)"
)


@dataclass(frozen=True)
class HeldOutSession:
    """A training file held out of a model's training: it plays a new recording session."""

    name: str
    readings: torch.Tensor  # [N, 24, 3] raw
    labels: np.ndarray  # [N], 1 = slip
    predict: Predict  # the model that did not see this file
    scaling: str  # the model's train.scaling: whose statistic a calibration is

    def accuracy(self, pick: np.ndarray | None) -> float:
        """Accuracy on the whole file calibrated by its grasps ``pick`` (None: all of them)."""
        part = self.readings if pick is None else self.readings[torch.from_numpy(pick)]
        stats = scaling_method(self.scaling).calibration_stats(part, minimum=1)
        return float((np.asarray(self.predict(self.readings, stats)) == self.labels).mean())


def _check_session_scaling(scaling: str) -> None:
    if not scaling_method(scaling).needs_sessions:
        raise ValueError(
            f"train.scaling={scaling}: not a per-session scaling, so it takes no calibration"
        )


def _held_out_name(sessions: np.ndarray, fold: Fold) -> str:
    names = np.unique(sessions[fold.val_idx])
    if len(names) != 1:
        raise ValueError(
            f"fold {fold.fold}: its validation grasps come from {len(names)} sessions "
            f"({', '.join(map(str, names))}); a calibration study needs leave-one-session-out "
            "folds (train.cv=session)"
        )
    return str(names[0])


def _member_predict(fitted: FittedMembers, member: int, x: torch.Tensor, stats: Stats):
    return fitted.log_proba(x, calibration=stats)[member].argmax(-1).numpy()


def gcn_held_out(
    fitted: FittedMembers,
    readings: torch.Tensor,
    labels: np.ndarray,
    sessions: Sequence[str] | np.ndarray,
    folds: Sequence[Fold],
) -> list[HeldOutSession]:
    """The held-out sessions of a network stack whose members ``0 .. len(folds) - 1`` were
    trained on ``folds`` in order (``fit_members`` on their train/val indices, as the
    baselines' ``folds_of(data, 1, folds, seed, "session")``); ``readings``, ``labels`` and
    ``sessions``: every training grasp's."""
    _check_session_scaling(fitted.scaling)
    members = int(fitted.history.val_acc.shape[1])
    if len(folds) > members:
        raise ValueError(f"{len(folds)} folds for a stack of {members} members")
    names, labels = np.asarray(sessions), np.asarray(labels)
    return [
        HeldOutSession(
            _held_out_name(names, f),
            torch.as_tensor(readings)[torch.from_numpy(np.asarray(f.val_idx))],
            labels[f.val_idx],
            partial(_member_predict, fitted, j),
            fitted.scaling,
        )
        for j, f in enumerate(folds)
    ]


def _classical_predict(
    estimator: Any, scaler: Scaler, scaling: str, x: torch.Tensor, stats: Stats
) -> np.ndarray:
    features = scaling_method(scaling).features(x, calibration=stats)
    return np.asarray(estimator.predict(flat_scaled(scaler, features)), dtype=np.int64)


def classical_held_out(
    method: str,
    params: Mapping[str, Any],
    scaling: str,
    seed: int,
    readings: torch.Tensor,
    labels: np.ndarray,
    sessions: Sequence[str] | np.ndarray,
    folds: Sequence[Fold],
    *,
    trees: int,
) -> list[HeldOutSession]:
    """One classical fold-model (:func:`~tactilegcn.evaluation.classical.make_estimator`) per
    leave-one-session-out fold, trained on the other files (each standardised by its own
    grasps), paired with its held-out file; arguments as ``fit_predict`` takes them."""
    _check_session_scaling(scaling)
    names, labels = np.asarray(sessions), np.asarray(labels)
    scaling_fn = scaling_method(scaling)
    features = scaling_fn.features(readings, names)
    out = []
    for f in folds:
        scaler = scaling_fn.fit(features[f.train_idx])
        estimator = make_estimator(method, params, seed, trees=trees)
        estimator.fit(flat_scaled(scaler, features[f.train_idx]), labels[f.train_idx])
        out.append(
            HeldOutSession(
                _held_out_name(names, f),
                torch.as_tensor(readings)[torch.from_numpy(np.asarray(f.val_idx))],
                labels[f.val_idx],
                partial(_classical_predict, estimator, scaler, scaling),
                scaling,
            )
        )
    return out


def size_rows(
    model: str,
    sessions: Sequence[HeldOutSession],
    sizes: Sequence[int | str],
    draws: int,
    seed: int,
) -> list[dict[str, Any]]:
    """Every held-out session's accuracy calibrated by ``n`` of its grasps at random, ``draws``
    draws per ``n`` (``"all"``: the whole file, one draw); a numpy Generator seeded ``seed``.

    Raises:
        ValueError: a size that is not ``"all"`` or an integer in 2 .. the file's grasps.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for s in sessions:
        for n in sizes:
            if n == "all":
                picks: list[np.ndarray | None] = [None]
            else:
                k = _size(n, len(s.labels), f"the grasps of session {s.name}")
                picks = [np.sort(rng.choice(len(s.labels), k, replace=False)) for _ in range(draws)]
            for draw, pick in enumerate(picks):
                chosen = s.labels if pick is None else s.labels[pick]
                rows.append(
                    {
                        "model": model,
                        "session": s.name,
                        "n": str(n),
                        "draw": draw,
                        "slip_fraction": float(chosen.mean()),
                        "acc": s.accuracy(pick),
                    }
                )
    return rows


def _size(n: Any, available: int, where: str) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 2 <= n <= available:
        raise ValueError(
            f"calibration size {n!r}: expected 'all' or an integer in 2..{available} ({where})"
        )
    return int(n)


def mix_pick(
    labels: np.ndarray, size: int, slip_fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """Indices of ``size`` grasps of ``labels`` with ``round(slip_fraction * size)`` slips (1),
    the rest stable (0), each class drawn without replacement; a class with too few grasps
    gives all it has and the other class fills the rest (the share achieved is then another).

    Raises:
        ValueError: ``size`` outside 2 .. len(labels), or a fraction outside [0, 1].
    """
    labels = np.asarray(labels)
    if not 0.0 <= slip_fraction <= 1.0:
        raise ValueError(f"slip fraction {slip_fraction!r}: expected a share in [0, 1]")
    _size(size, len(labels), "the grasps drawn from")
    slips, stable = np.flatnonzero(labels == 1), np.flatnonzero(labels != 1)
    k = min(round(slip_fraction * size), len(slips))
    k = max(k, size - len(stable))
    picked = [rng.choice(slips, k, replace=False), rng.choice(stable, size - k, replace=False)]
    return np.sort(np.concatenate(picked))


def mix_rows(
    model: str,
    sessions: Sequence[HeldOutSession],
    size: int,
    slip_fractions: Sequence[float],
    draws: int,
    seed: int,
) -> list[dict[str, Any]]:
    """Every held-out session's accuracy calibrated by ``size`` of its grasps drawn with each
    share of slips (:func:`mix_pick`), ``draws`` draws per share; a Generator seeded ``seed``."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in sessions:
        for fraction in slip_fractions:
            _size(size, len(s.labels), f"the grasps of session {s.name}")
            for draw in range(draws):
                pick = mix_pick(s.labels, size, float(fraction), rng)
                rows.append(
                    {
                        "model": model,
                        "session": s.name,
                        "n": str(size),
                        "slip_target": float(fraction),
                        "slip_fraction": float(s.labels[pick].mean()),
                        "draw": draw,
                        "acc": s.accuracy(pick),
                    }
                )
    return rows


def _means(rows: Sequence[Mapping[str, Any]], key: str) -> dict[tuple[str, Any], float]:
    groups: dict[tuple[str, Any], list[float]] = {}
    for r in rows:
        groups.setdefault((str(r["model"]), r[key]), []).append(float(r["acc"]))
    return {g: float(np.mean(v)) for g, v in groups.items()}


def minimum_calibration(
    rows: Sequence[Mapping[str, Any]], tolerance: float = 0.01
) -> dict[str, Any]:
    """The fewest calibration grasps, derived from :func:`size_rows` of one or more models
    (:data:`MINIMUM_RULE`).

    Per model: its mean accuracy per size over sessions and draws (``by_n``), that of ``"all"``
    (``full``) and its ``minimum``, the smallest measured ``n`` from which on every larger
    measured size is at most ``tolerance`` below ``full`` (the same as the smallest such ``n``
    where accuracy does not fall again with more grasps). The overall ``minimum`` is the
    largest of the models'.

    Returns ``{"rule", "tolerance", "minimum", "by_model": {model: {"full", "by_n", "minimum"}}}``
    (``by_n`` keyed by the size as a string, in increasing order).

    Raises:
        ValueError: no rows, a model without an ``"all"`` row, or one whose largest measured
            size is still more than ``tolerance`` below ``full`` (measure larger sizes).
    """
    if not rows:
        raise ValueError("no calibration-size rows to derive a minimum from")
    means = _means(rows, "n")
    by_model: dict[str, Any] = {}
    for model in dict.fromkeys(str(r["model"]) for r in rows):
        if (model, "all") not in means:
            raise ValueError(f"model {model}: no 'all' calibration row to compare with")
        full = means[model, "all"]
        sizes = sorted(int(n) for m, n in means if m == model and n != "all")
        ok = [full - means[model, str(n)] <= tolerance + 1e-12 for n in sizes]
        if not sizes or not ok[-1]:
            raise ValueError(
                f"model {model}: no measured calibration size is within {tolerance} of the "
                f"whole file's accuracy {full:.4f}; measure larger sizes"
            )
        first = len(sizes) - 1  # ok[-1]: walk down while every size from here on is within
        while first > 0 and ok[first - 1]:
            first -= 1
        by_model[model] = {
            "full": full,
            "by_n": {str(n): means[model, str(n)] for n in sizes},
            "minimum": sizes[first],
        }
    return {
        "rule": MINIMUM_RULE,
        "tolerance": tolerance,
        "minimum": max(m["minimum"] for m in by_model.values()),
        "by_model": by_model,
    }


def mix_summary(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per model and asked-for share of slips (:func:`mix_rows`): the mean accuracy and the
    mean share achieved, over sessions and draws; ``[{model, slip_target, slip_fraction, acc,
    draws}]`` in the rows' order."""
    groups: dict[tuple[str, float], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["model"]), float(r["slip_target"])), []).append(r)
    return [
        {
            "model": model,
            "slip_target": target,
            "slip_fraction": float(np.mean([r["slip_fraction"] for r in group])),
            "acc": float(np.mean([r["acc"] for r in group])),
            "draws": len(group),
        }
        for (model, target), group in groups.items()
    ]


STATISTIC_RULE = (
    "the champion's scaling keeps mean and SD unless its median/MAD twin (`_robust`) has the "
    "higher mean accuracy over every class-mix calibration (all slip shares, held-out sessions "
    "and draws); ties to mean and SD"
)


def robust_twin(scaling: str) -> str | None:
    """The median/MAD twin of a per-session scaling (``per_session`` -> ``per_session_robust``),
    None where there is none (or ``scaling`` is robust already)."""
    twin = f"{scaling}_robust"
    return twin if twin in SCALINGS else None


def calibration_study(
    train: TactileGraphs,
    recipe: Mapping[str, Any],
    spec: Mapping[str, Any],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    keep: dict[str, FittedMembers] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The calibration study of ``pipeline.generalization.calibration_study`` on the training
    files, for the champion's recipe (``recipe``: scaling, augment, epochs), its robust twin and
    the classical model the spec names: each model's leave-one-session-out fold-models, their
    size and class-mix rows, each model's minimum, and the statistic the champion keeps.

    Returns ``({"rule", "statistic_rule", "statistic", "scaling", "minimum", "sizes",
    "by_model", "mix"}, rows)``; rows carry a ``study`` column (``size`` or ``mix``). ``keep``
    receives the network fold-models by model name (``champion``, ``champion_robust``).
    """
    labels, sessions = train.labels.numpy(), np.asarray(train.sessions)
    folds = cv_folds(labels, 1, train_cfg.folds, train_cfg.seed, "session", sessions=sessions)
    idx = [torch.from_numpy(np.asarray(f.train_idx)) for f in folds]
    val = [torch.from_numpy(np.asarray(f.val_idx)) for f in folds]
    scalings = {"champion": str(recipe["scaling"])}
    twin = robust_twin(scalings["champion"])
    if twin is not None:
        scalings["champion_robust"] = twin
    held: dict[str, list[HeldOutSession]] = {}
    for name, scaling in scalings.items():
        cfg = replace(
            train_cfg, scaling=scaling, epochs=int(recipe["epochs"]), augment=str(recipe["augment"])
        )
        fitted = fit_members(train, idx, val, model_cfg, cfg, device)
        if keep is not None:
            keep[name] = fitted
        held[name] = gcn_held_out(fitted, train.readings, labels, sessions, folds)
    classical = spec["classical"]
    held[str(classical["method"])] = classical_held_out(
        str(classical["method"]), dict(classical["params"]), str(classical["scaling"]),
        train_cfg.seed, train.readings, labels, sessions, folds, trees=int(classical["trees"]),
    )  # fmt: skip
    draws, seed = int(spec["draws"]), train_cfg.seed
    rows = []
    for name, sessions_of in held.items():
        size = size_rows(name, sessions_of, list(spec["sizes"]), draws, seed)
        mix = mix_rows(
            name, sessions_of, int(spec["mix_size"]), list(spec["mix_fractions"]), draws, seed
        )
        rows += [{"study": "size", **r} for r in size] + [{"study": "mix", **r} for r in mix]
    minimum = minimum_calibration(
        [r for r in rows if r["study"] == "size"], float(spec["tolerance"])
    )
    mix = mix_summary([r for r in rows if r["study"] == "mix"])
    mix_mean = {
        m: float(np.mean([r["acc"] for r in rows if r["study"] == "mix" and r["model"] == m]))
        for m in held
    }
    robust = twin is not None and mix_mean["champion_robust"] > mix_mean["champion"]
    chosen = "champion_robust" if robust else "champion"
    summary = {
        "rule": minimum["rule"],
        "tolerance": minimum["tolerance"],
        "statistic_rule": STATISTIC_RULE,
        "statistic": "median_mad" if robust else "mean_sd",
        "scaling": scalings[chosen],
        "minimum": minimum["by_model"][chosen]["minimum"],
        "minimum_all_models": minimum["minimum"],
        "sessions": [h.name for h in held["champion"]],
        "models": {m: {"scaling": s} for m, s in scalings.items()}
        | {str(classical["method"]): {"scaling": str(classical["scaling"])}},
        "by_model": minimum["by_model"],
        "mix_mean": mix_mean,
        "mix": mix,
    }
    return summary, rows
