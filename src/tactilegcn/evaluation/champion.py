"""The champion's recipe, chosen by leave-one-session-out validation, and its calibration curve.

The test files were recorded in other sessions than the training files, and the sensor's
electrode baselines moved between sessions; a validation that keeps every session on both sides
(random or object-grouped folds) cannot see that shift. Leave-one-session-out validation
(``train.cv=session``: train on two training files, validate on the third) can, so the champion's
recipe — scaling, augmentation, graph and epochs — is the candidate with the highest mean final
validation accuracy over the held-out sessions (:func:`select_recipe`; ties go to the earlier
candidate). Nothing about the test sets is used.

:func:`calibration_curve` measures how many unlabeled grasps a new session needs: each test file
calibrated by ``n`` of its own grasps drawn at random, several draws per ``n``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from tactilegcn.config.views import AUGMENTS, SCALINGS, ConfigError, ModelConfig, TrainConfig
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.training.cv import FittedMembers, cross_validate_group
from tactilegcn.training.scaling import scaling_method

log = logging.getLogger(__name__)

SELECTION_RULE = (
    "the candidate (scaling x augmentation x graph k x epochs) with the highest mean final-epoch "
    "validation accuracy over leave-one-session-out folds (train on two training files, validate "
    "on the third; train.cv=session), ties to the earlier candidate; the test sets are never used"
)


@dataclass(frozen=True)
class Candidate:
    scaling: str
    k: int
    epochs: int
    augment: str = "none"  # train.augment

    @property
    def name(self) -> str:
        noise = " + noise" if self.augment != "none" else ""
        return f"{self.scaling}{noise} k={self.k} {self.epochs} epochs"

    @property
    def slug(self) -> str:
        """The candidate in a name or a metric key: ``per_session-noise/k1/epochs16``."""
        noise = "-noise" if self.augment != "none" else ""
        return f"{self.scaling}{noise}/k{self.k}/epochs{self.epochs}"

    def record(self) -> dict[str, Any]:
        return {
            "scaling": self.scaling,
            "augment": self.augment,
            "k": self.k,
            "epochs": self.epochs,
        }


def candidates_of(spec: Mapping[str, Any], epochs: int) -> list[Candidate]:
    """``pipeline.generalization.candidates`` ({scaling: [...], augment: [...], k: [...],
    epochs_share: [...]}), in that nesting order (scaling outermost); a share of the profile's
    ``epochs`` (``train.epochs``) is rounded, at least 1."""
    shares = [float(f) for f in spec["epochs_share"]]
    if not shares or any(not 0 < f <= 1 for f in shares):
        raise ConfigError(
            f"pipeline.generalization.candidates.epochs_share: shares of train.epochs in (0, 1], "
            f"got {spec['epochs_share']}"
        )
    counts = list(dict.fromkeys(max(1, round(f * epochs)) for f in shares))
    augments = [str(a) for a in spec["augment"]]
    bad = [a for a in augments if a not in AUGMENTS]
    if bad or not augments:
        raise ConfigError(
            f"pipeline.generalization.candidates.augment: expected some of {list(AUGMENTS)}, "
            f"got {spec['augment']}"
        )
    where = "pipeline.generalization.candidates"
    return [
        Candidate(SCALINGS.check(str(s), f"{where}.scaling"), int(k), n, a)
        for s in spec["scaling"]
        for a in augments
        for k in spec["k"]
        for n in counts
    ]


def select_recipe(
    train_sets: Mapping[int, TactileGraphs],
    candidates: Sequence[Candidate],
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    device: torch.device,
    rounds: int,
) -> dict[str, Any]:
    """Session-CV every candidate (one stack per scaling, augmentation and epochs, its k's as
    blocks); the winner.

    Returns ``{"protocol": "session", "rule", "rounds", "winner": {scaling, augment, k, epochs},
    "candidates": [{scaling, augment, k, epochs, cv_session, cv_session_folds, sessions,
    collapsed}]}`` in candidate order.
    """
    cfg = replace(train_cfg, cv="session", rounds=rounds)
    scored: dict[Candidate, dict[str, Any]] = {}
    stacks = dict.fromkeys((c.scaling, c.augment, c.epochs) for c in candidates)
    for scaling, augment, epochs in stacks:
        ks = [
            c.k
            for c in candidates
            if (c.scaling, c.augment, c.epochs) == (scaling, augment, epochs)
        ]
        results = cross_validate_group(
            [train_sets[k] for k in ks],
            model_cfg,
            replace(cfg, scaling=scaling, epochs=epochs, augment=augment),
            device,
        )
        for k, result in zip(ks, results, strict=True):
            final = result.history.val_acc[-1].double().numpy()
            held = [train_sets[k].sessions[int(f.val_idx[0])] for f in result.folds]
            cand = Candidate(scaling, k, epochs, augment)
            scored[cand] = {
                **cand.record(),
                "cv_session": float(final.mean()),
                "cv_session_folds": [float(a) for a in final],
                "sessions": held,
                "collapsed": int(result.collapsed.sum()),
            }
            log.info("selection: %s: session CV %.4f", cand.name, final.mean())
    table = [scored[c] for c in candidates]
    best = max(range(len(table)), key=lambda i: (table[i]["cv_session"], -i))
    return {
        "protocol": "session",
        "rule": SELECTION_RULE,
        "rounds": rounds,
        "winner": candidates[best].record(),
        "candidates": table,
    }


def calibration_curve(
    fitted: FittedMembers,
    test: TactileGraphs,
    sizes: Sequence[int | str],
    draws: int,
    seed: int,
) -> list[dict[str, Any]]:
    """Ensemble accuracy on each test file calibrated by ``n`` random grasps of that file.

    ``sizes``: numbers of calibration grasps, or ``"all"`` (the whole file, one draw), each
    calibration by the model's own statistic (``calibration_stats``). Rows
    ``{n, draw, orientation, acc}``; empty when the model's scaling is not per-session.
    """
    method = scaling_method(fitted.scaling)
    if not method.needs_sessions:
        return []
    rng = np.random.default_rng(seed)
    sessions = np.asarray(test.sessions)
    labels = test.labels.numpy()
    rows = []
    for name in dict.fromkeys(sessions.tolist()):
        idx = np.flatnonzero(sessions == name)
        readings = test.readings[idx]
        for n in sizes:
            if n == "all":
                picks = [None]
            else:
                picks = [rng.choice(len(idx), int(n), replace=False) for _ in range(draws)]
            for draw, pick in enumerate(picks):
                cal = method.calibration_stats(readings if pick is None else readings[pick])
                proba = fitted.log_proba(readings, calibration=cal).exp().mean(0)
                acc = float((proba.argmax(-1).numpy() == labels[idx]).mean())
                rows.append({"n": str(n), "draw": draw, "orientation": name, "acc": acc})
    return rows
