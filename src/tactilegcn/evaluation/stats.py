"""The test-set statistics behind the report's claims: object-level intervals and paired tests.

The test sets hold 10 physical objects, each recorded in all three test files (palm_down,
palm_45, palm_side), and the grasps of one object are not independent (one model errs on most
of an object's grasps or on few, in every file). So intervals resample the **physical
objects**: each resample draws as many objects as the grasps hold, with replacement, and takes
every grasp of each drawn object in every file. Scored on one file, that is its 10 objects; on
all three files together, still 10 (not 30 object x file cells, whose errors are correlated).
Two models scored on the same grasps are compared with the same draws (paired). The statistics
of configurations trained on shared CV folds are in :mod:`tactilegcn.evaluation.repeated`; how
a comparison is worded, in :mod:`tactilegcn.evaluation.comparison`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats as st

POSITIVE_LABEL = 1  # slip: the same positive class as tactilegcn.evaluation.scoring
ALPHA = 0.05


def _clusters(objects: np.ndarray) -> tuple[np.ndarray, int]:
    """Each grasp's physical object as an integer id (sorted by name), and how many there are."""
    names, cluster = np.unique(np.asarray(objects).astype(str), return_inverse=True)
    return cluster.ravel(), len(names)


def _resample_weights(n_clusters: int, n_boot: int, seed: int) -> np.ndarray:
    """[n_boot, n_clusters]: how often each object is drawn (n_clusters draws with replacement)."""
    rng = np.random.default_rng(seed)
    drawn = rng.integers(0, n_clusters, size=(n_boot, n_clusters))
    weights = np.zeros((n_boot, n_clusters))
    np.add.at(weights, (np.arange(n_boot)[:, None].repeat(n_clusters, 1), drawn), 1.0)
    return weights


def _per_cluster(values: np.ndarray, cluster: np.ndarray, n_clusters: int) -> np.ndarray:
    return np.bincount(cluster, weights=values.astype(float), minlength=n_clusters)


def object_bootstrap_ci(
    y_true: np.ndarray,
    y_pred: np.ndarray,
    objects: np.ndarray,
    n_boot: int,
    seed: int,
) -> dict[str, list[float]]:
    """95 % percentile intervals of accuracy, precision, recall, F1 (slip positive), over objects.

    Each resample draws as many physical objects as ``objects`` names, with replacement, and
    takes all grasps of every drawn object (in every test file the grasps come from). Precision
    (recall) of a resample without predicted (true) slips is 0, as in
    :func:`tactilegcn.evaluation.scoring.score`.
    """
    t = np.asarray(y_true) == POSITIVE_LABEL
    p = np.asarray(y_pred) == POSITIVE_LABEL
    cluster, n_c = _clusters(objects)
    w = _resample_weights(n_c, n_boot, seed)
    tp = w @ _per_cluster(t & p, cluster, n_c)
    fp = w @ _per_cluster(~t & p, cluster, n_c)
    fn = w @ _per_cluster(t & ~p, cluster, n_c)
    right = w @ _per_cluster(t == p, cluster, n_c)
    n = w @ _per_cluster(np.ones_like(t), cluster, n_c)
    acc = right / n
    precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 0.0)
    recall = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
    denom = precision + recall
    f1 = np.where(denom > 0, 2 * precision * recall / np.where(denom > 0, denom, 1), 0.0)
    out = {}
    for name, values in (("acc", acc), ("precision", precision), ("recall", recall), ("f1", f1)):
        lo, hi = np.percentile(values, [2.5, 97.5])
        out[name] = [float(lo), float(hi)]
    return out


def paired_object_bootstrap(
    y_true: np.ndarray,
    pred_a: np.ndarray,
    pred_b: np.ndarray,
    objects: np.ndarray,
    n_boot: int,
    seed: int,
    margin: float | None = None,
) -> dict[str, Any]:
    """Accuracy of A minus B on the same grasps, with a paired bootstrap over physical objects.

    Both models are scored on every resample (the same drawn objects), so what the objects share
    cancels. ``p`` is two-sided: twice the share of resampled differences on the other side of 0
    from the observed one (0 included), at most 1. With ``margin``, ``p_equivalence`` is the
    two one-sided tests' p for equivalence within +-margin: the larger of the shares of
    resampled differences at or beyond -margin and +margin (equivalent at level alpha when the
    (1 - 2 alpha) percentile interval lies inside the margins).
    """
    y = np.asarray(y_true)
    a_right = np.asarray(pred_a) == y
    b_right = np.asarray(pred_b) == y
    cluster, n_c = _clusters(objects)
    w = _resample_weights(n_c, n_boot, seed)
    n = w @ _per_cluster(np.ones(len(y)), cluster, n_c)
    diffs = (w @ _per_cluster(a_right, cluster, n_c) - w @ _per_cluster(b_right, cluster, n_c)) / n
    diff = float(a_right.mean() - b_right.mean())
    other_side = np.mean(diffs <= 0) if diff >= 0 else np.mean(diffs >= 0)
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    out = {
        "diff": diff,
        "ci95": [float(lo), float(hi)],
        "p": float(min(1.0, 2.0 * other_side)),
        "n_objects": n_c,
        "n": len(y),
        "n_boot": n_boot,
    }
    if margin is not None:
        out["margin"] = float(margin)
        out["p_equivalence"] = float(max(np.mean(diffs <= -margin), np.mean(diffs >= margin)))
    return out


def mcnemar_exact(y_true: np.ndarray, pred_a: np.ndarray, pred_b: np.ndarray) -> dict[str, Any]:
    """Exact McNemar test: the grasps only one model gets right, against a fair coin."""
    y = np.asarray(y_true)
    a_right, b_right = np.asarray(pred_a) == y, np.asarray(pred_b) == y
    a_only, b_only = int((a_right & ~b_right).sum()), int((~a_right & b_right).sum())
    discordant = a_only + b_only
    p = st.binomtest(a_only, discordant, 0.5).pvalue if discordant else 1.0
    return {"a_only": a_only, "b_only": b_only, "p": float(p), "n": len(y)}


def spearman(x: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """Spearman's rank correlation (scipy's ``spearmanr``): rho, two-sided p, n."""
    res = st.spearmanr(np.asarray(x, float), np.asarray(y, float))
    return {"rho": float(res.statistic), "p": float(res.pvalue), "n": len(x)}


def format_p(p: float, floor: float | None = None) -> str:
    """``p = 0.012``; ``p < floor`` when a resampling p is 0 (it is below one resample's share)."""
    if not np.isfinite(p):
        return "p undefined"
    if floor is not None and p < floor:
        return f"p < {floor:g}"
    return f"p = {p:.3f}" if p >= 0.001 else f"p = {p:.1e}"


def significant(p: float, alpha: float = ALPHA) -> bool:
    """True only for a finite p below alpha (an undefined p is never a finding)."""
    return bool(np.isfinite(p) and p < alpha)


def session_mean_draws(
    right: np.ndarray, sessions: np.ndarray, objects: np.ndarray, n_boot: int, seed: int
) -> np.ndarray:
    """Bootstrap draws [C, n_boot] of C candidates' mean-over-sessions accuracy, over objects.

    ``right`` [C, N]: whether each candidate got each grasp right, the grasps of held-out
    sessions (``sessions``: one name per grasp). Each resample draws the physical objects with
    replacement and takes every grasp of each drawn object in every session; a session's
    accuracy is over its drawn grasps, the statistic their unweighted mean (as leave-one-session-
    out validation averages its folds). All candidates share the draws (paired).
    """
    right, sessions = np.atleast_2d(np.asarray(right, dtype=float)), np.asarray(sessions)
    cluster, n_c = _clusters(objects)
    w = _resample_weights(n_c, n_boot, seed)
    means = np.zeros((len(right), n_boot))
    names = np.unique(sessions)
    for name in names:
        mask = sessions == name
        n = w @ _per_cluster(np.ones(int(mask.sum())), cluster[mask], n_c)  # [B]
        hits = np.stack([w @ _per_cluster(r[mask], cluster[mask], n_c) for r in right])
        means += hits / np.maximum(n, 1)[None, :]
    return means / len(names)
