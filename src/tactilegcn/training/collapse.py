"""Collapsed fold-models: networks that ended training no better than guessing.

A fold-model counts as collapsed when, after its last epoch, either

* its validation accuracy is at most its fold's majority-class rate plus ``MARGIN`` (0.02), i.e.
  it does not beat always answering the fold's more frequent class by two points, or
* it predicts one class for at least ``ONE_CLASS`` (95 %) of the fold's validation grasps
  (both classes are about half of every fold, so a working model predicts each about half the
  time).

Dead ReLU networks, the failure this guards against, meet both conditions: every input gives the
same output, so the model predicts one class for everything at the majority rate or below.
"""

from __future__ import annotations

import numpy as np

MARGIN = 0.02
ONE_CLASS = 0.95


def majority_rate(labels: np.ndarray) -> float:
    """Share of the more frequent class among ``labels`` (binary, 0/1)."""
    labels = np.asarray(labels)
    if labels.size == 0:
        raise ValueError("majority_rate needs at least one label")
    pos = float((labels == 1).mean())
    return max(pos, 1.0 - pos)


def collapsed(final_acc, final_pos_rate, majority) -> np.ndarray:
    """Per member: did it collapse? All arguments are per-member arrays of equal length.

    Args:
        final_acc: validation accuracy after the last epoch.
        final_pos_rate: share of validation grasps predicted as class 1 after the last epoch.
        majority: :func:`majority_rate` of each member's validation labels.
    """
    acc, pos, maj = (np.asarray(a, dtype=np.float64) for a in (final_acc, final_pos_rate, majority))
    if not acc.shape == pos.shape == maj.shape:
        raise ValueError(f"shapes differ: {acc.shape}, {pos.shape}, {maj.shape}")
    one_class = np.maximum(pos, 1.0 - pos) >= ONE_CLASS
    return (acc <= maj + MARGIN) | one_class
