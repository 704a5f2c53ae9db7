"""Scoring predictions on the test sets: metrics with slip as the positive class, per orientation,
with percentile-bootstrap intervals (over test objects: :mod:`tactilegcn.evaluation.stats`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

from tactilegcn.config.views import ORIENTATIONS, TEST_GROUPS
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.stats import object_bootstrap_ci

POSITIVE_LABEL = 1  # slip: a missed slip is the costly error for a robot
METRICS = ("acc", "precision", "recall", "f1")


def score(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Accuracy, precision, recall, F1 (positive class: slip) and the confusion matrix."""
    p, r, f1, _ = precision_recall_fscore_support(
        y_true, y_pred, pos_label=POSITIVE_LABEL, average="binary", zero_division=0
    )
    cm = confusion_matrix(y_true, y_pred, labels=[0, 1])  # rows: true stable/slip
    return {
        "acc": float(accuracy_score(y_true, y_pred)),
        "precision": float(p),
        "recall": float(r),
        "f1": float(f1),
        "confusion": cm.tolist(),
    }


def evaluate(predictions: torch.Tensor, test: TactileGraphs) -> dict[str, dict[str, Any]]:
    """Per test orientation (and all together): metrics of every member, their mean and std."""
    labels = test.labels.numpy()
    orient = np.asarray(test.orientations)
    groups = {o: orient == o for o in ORIENTATIONS if (orient == o).any()}
    groups["all"] = np.ones(len(labels), dtype=bool)
    out = {}
    for name, mask in groups.items():
        per_member = [score(labels[mask], pred[mask]) for pred in predictions.numpy()]
        entry: dict[str, Any] = {"n": int(mask.sum())}
        for key in METRICS:
            values = np.array([m[key] for m in per_member])
            entry[key] = float(values.mean())
            entry[f"{key}_std"] = float(values.std(ddof=1)) if len(values) > 1 else 0.0
        entry["confusion"] = np.mean([m["confusion"] for m in per_member], axis=0).tolist()
        entry["confusion_per_model"] = [m["confusion"] for m in per_member]
        out[name] = entry
    return out


def bootstrap_ci(
    y_true: np.ndarray, y_pred: np.ndarray, n_boot: int, seed: int
) -> dict[str, list[float]]:
    """95 % percentile-bootstrap intervals of accuracy, precision, recall, F1 (slip positive)."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(y_true), size=(n_boot, len(y_true)))
    t, p = y_true[idx] == POSITIVE_LABEL, y_pred[idx] == POSITIVE_LABEL
    tp = (t & p).sum(1)
    fp = (~t & p).sum(1)
    fn = (t & ~p).sum(1)
    acc = (t == p).mean(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 0.0)
        recall = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    out = {}
    for name, values in (("acc", acc), ("precision", precision), ("recall", recall), ("f1", f1)):
        lo, hi = np.percentile(values, [2.5, 97.5])
        out[name] = [float(lo), float(hi)]
    return out


def group_mask(orientations: np.ndarray, group: str) -> np.ndarray:
    """The test grasps of one orientation, or all of them for ``all``."""
    return np.ones(len(orientations), bool) if group == "all" else orientations == group


def test_scores(
    y_true: np.ndarray,
    y_pred: np.ndarray,
    orientations: np.ndarray,
    objects: np.ndarray,
    n_boot: int,
    seed: int,
) -> dict[str, dict[str, Any]]:
    """Per test orientation and over all grasps: metrics, confusion matrix, bootstrap CIs.

    95 % intervals: bootstrap over the 10 physical test objects, each bringing its grasps in
    every file scored (:func:`~tactilegcn.evaluation.stats.object_bootstrap_ci`): a grasp-level
    bootstrap would treat the grasps of one object as independent and give too narrow intervals,
    and one over object x file cells would treat an object's three files as independent.
    """
    orientations, objects = np.asarray(orientations), np.asarray(objects)
    out = {}
    for group in TEST_GROUPS:
        mask = group_mask(orientations, group)
        entry: dict[str, Any] = {"n": int(mask.sum()), **score(y_true[mask], y_pred[mask])}
        entry["ci95"] = object_bootstrap_ci(y_true[mask], y_pred[mask], objects[mask], n_boot, seed)
        out[group] = entry
    return out
