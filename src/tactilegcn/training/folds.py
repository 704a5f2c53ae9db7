"""Cross-validation folds: ``rounds`` x ``folds``-fold CV, stratified by label.

Three protocols (``train.cv``):

* ``random`` (the paper's): stratified k-fold over all training grasps, so grasps of the same
  object sit in training and validation folds;
* ``grouped``: stratified *group* k-fold with the object as the group (scikit-learn's
  ``StratifiedGroupKFold``): every object's grasps, of all three orientations, are in one
  validation fold only, so validation measures objects the model has never touched, as the
  test sets do;
* ``session``: leave one recording session (training file, orientation) out.

Each method is a function registered under its name in
:data:`tactilegcn.config.choices.CV_METHODS`, giving one round's (train, validation) indices.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

from tactilegcn.config.choices import CV_METHODS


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


Splits = Iterable[tuple[np.ndarray, np.ndarray]]


@CV_METHODS.register("random")
def stratified_splits(
    labels: np.ndarray, folds: int, seed: int, groups: np.ndarray | None, sessions: Any
) -> Splits:
    """``random``: stratified k-fold over all samples, shuffled by ``seed``."""
    splitter = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    return splitter.split(np.zeros(len(labels)), labels)


@CV_METHODS.register("grouped")
def grouped_splits(
    labels: np.ndarray, folds: int, seed: int, groups: np.ndarray | None, sessions: Any
) -> Splits:
    """``grouped``: stratified group k-fold, every group (object) in one validation fold."""
    if groups is None or len(groups) != len(labels):
        raise ValueError("grouped cross-validation needs one group (object) per sample")
    n_groups = len(set(np.asarray(groups).tolist()))
    if n_groups < folds:
        raise ValueError(f"grouped CV: {n_groups} object(s), fewer than folds={folds}")
    splitter = StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed)
    return splitter.split(np.zeros(len(labels)), labels, np.asarray(groups))


@CV_METHODS.register("session")
def session_splits(
    labels: np.ndarray, folds: int, seed: int, groups: np.ndarray | None, sessions: Any
) -> Splits:
    """``session``: leave one recording session out, in first-seen order (``folds`` unused)."""
    if sessions is None or len(sessions) != len(labels):
        raise ValueError("session cross-validation needs one recording session per sample")
    names = list(dict.fromkeys(np.asarray(sessions).tolist()))  # first-seen order
    if len(names) < 2:
        raise ValueError(f"session CV: needs at least 2 recording sessions, got {names}")
    held = [np.asarray(sessions) == name for name in names]
    return ((np.flatnonzero(~m), np.flatnonzero(m)) for m in held)


def cv_folds(
    labels: np.ndarray,
    rounds: int,
    folds: int,
    seed: int,
    method: str = "random",
    groups: Sequence[str] | np.ndarray | None = None,
    sessions: Sequence[str] | np.ndarray | None = None,
) -> list[Fold]:
    """Stratified ``folds``-fold splits for each of ``rounds`` rounds, in (round, fold) order.

    The same (labels, rounds, folds, seed, method, groups) always give the same splits; each
    round shuffles with its own seed, so rounds differ from each other.

    Args:
        method: a name registered in :data:`~tactilegcn.config.choices.CV_METHODS` (see the
            module docstring).
        groups: the group (object) of every sample; required for ``grouped``.
        sessions: the recording session of every sample; required for ``session``.
    """
    labels = np.asarray(labels)
    if rounds < 1 or folds < 2:
        raise ValueError(f"need rounds >= 1 and folds >= 2, got rounds={rounds}, folds={folds}")
    splits_of = CV_METHODS.get(method)
    out = []
    for r in range(rounds):
        splits = splits_of(labels, folds, round_seed(seed, r), groups, sessions)
        for f, (tr, va) in enumerate(splits):
            out.append(Fold(r, f, tr.astype(np.int64), va.astype(np.int64)))
    return out
