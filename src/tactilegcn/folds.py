"""The paper's cross-validation protocol: ``rounds`` x ``folds``-fold CV, stratified by label."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.model_selection import StratifiedKFold


@dataclass(frozen=True)
class Fold:
    """One train/validation split of one round (indices into the training graphs)."""

    round: int
    fold: int
    train_idx: np.ndarray
    val_idx: np.ndarray


def round_seed(seed: int, round_: int) -> int:
    """A distinct, reproducible shuffle seed per round derived from the config seed."""
    return int(np.random.SeedSequence([seed, round_]).generate_state(1)[0])


def cv_folds(labels: np.ndarray, rounds: int, folds: int, seed: int) -> list[Fold]:
    """Stratified ``folds``-fold splits for each of ``rounds`` rounds, in (round, fold) order.

    The same (labels, rounds, folds, seed) always give the same splits; each round shuffles
    with its own seed, so rounds differ from each other.
    """
    labels = np.asarray(labels)
    if rounds < 1 or folds < 2:
        raise ValueError(f"need rounds >= 1 and folds >= 2, got rounds={rounds}, folds={folds}")
    out = []
    placeholder = np.zeros(len(labels))
    for r in range(rounds):
        splitter = StratifiedKFold(n_splits=folds, shuffle=True, random_state=round_seed(seed, r))
        for f, (tr, va) in enumerate(splitter.split(placeholder, labels)):
            out.append(Fold(r, f, tr.astype(np.int64), va.astype(np.int64)))
    return out
