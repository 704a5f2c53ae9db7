"""The statistics behind the report's claims: object-level intervals, paired tests, verdicts.

The test sets hold 10 objects per orientation, and the grasps of one object are not independent
(one model errs on most of an object's grasps or on few). So intervals resample objects, not
grasps: an (orientation, object) pair is a cluster, and each orientation's objects are drawn
with replacement within that orientation, bringing all their grasps. Two models scored on the
same grasps, or two configurations trained on the same folds, are compared with paired tests.
:func:`verdict` words a comparison so that only a significant paired test is called a win.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as st

POSITIVE_LABEL = 1  # slip: the same positive class as tactilegcn.evaluation.scoring
ALPHA = 0.05


def _clusters(objects: np.ndarray, orientations: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Each grasp's cluster id, and per orientation the ids of its clusters."""
    pairs = np.stack([np.asarray(orientations).astype(str), np.asarray(objects).astype(str)], 1)
    names, cluster = np.unique(pairs, axis=0, return_inverse=True)
    return cluster.ravel(), [np.flatnonzero(names[:, 0] == o) for o in np.unique(names[:, 0])]


def _resample_weights(per_orientation: list[np.ndarray], n_boot: int, seed: int) -> np.ndarray:
    """[n_boot, n_clusters]: how often each cluster is drawn, objects drawn within orientations."""
    rng = np.random.default_rng(seed)
    n_clusters = sum(len(ids) for ids in per_orientation)
    weights = np.zeros((n_boot, n_clusters))
    rows = np.arange(n_boot)[:, None]
    for ids in per_orientation:
        drawn = ids[rng.integers(0, len(ids), size=(n_boot, len(ids)))]
        np.add.at(weights, (np.broadcast_to(rows, drawn.shape), drawn), 1.0)
    return weights


def _per_cluster(values: np.ndarray, cluster: np.ndarray, n_clusters: int) -> np.ndarray:
    return np.bincount(cluster, weights=values.astype(float), minlength=n_clusters)


def object_bootstrap_ci(
    y_true: np.ndarray,
    y_pred: np.ndarray,
    objects: np.ndarray,
    orientations: np.ndarray,
    n_boot: int,
    seed: int,
) -> dict[str, list[float]]:
    """95 % percentile intervals of accuracy, precision, recall, F1 (slip positive), over objects.

    Each resample draws, within each orientation, as many (orientation, object) clusters as it
    has, with replacement, and takes all grasps of every drawn cluster. Precision (recall) of a
    resample without predicted (true) slips is 0, as in :func:`tactilegcn.evaluation.scoring.score`.
    """
    t = np.asarray(y_true) == POSITIVE_LABEL
    p = np.asarray(y_pred) == POSITIVE_LABEL
    cluster, per_orientation = _clusters(objects, orientations)
    n_c = int(cluster.max()) + 1
    w = _resample_weights(per_orientation, n_boot, seed)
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
    orientations: np.ndarray,
    n_boot: int,
    seed: int,
) -> dict[str, Any]:
    """Accuracy of A minus B on the same grasps, with a paired bootstrap over test objects.

    Both models are scored on every resample (the same drawn objects), so what the objects share
    cancels. ``p`` is two-sided: twice the share of resampled differences on the other side of 0
    from the observed one (0 included), at most 1.
    """
    y = np.asarray(y_true)
    a_right = np.asarray(pred_a) == y
    b_right = np.asarray(pred_b) == y
    cluster, per_orientation = _clusters(objects, orientations)
    n_c = int(cluster.max()) + 1
    w = _resample_weights(per_orientation, n_boot, seed)
    n = w @ _per_cluster(np.ones(len(y)), cluster, n_c)
    diffs = (w @ _per_cluster(a_right, cluster, n_c) - w @ _per_cluster(b_right, cluster, n_c)) / n
    diff = float(a_right.mean() - b_right.mean())
    other_side = np.mean(diffs <= 0) if diff >= 0 else np.mean(diffs >= 0)
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return {
        "diff": diff,
        "ci95": [float(lo), float(hi)],
        "p": float(min(1.0, 2.0 * other_side)),
        "n_objects": n_c,
        "n": len(y),
        "n_boot": n_boot,
    }


def mcnemar_exact(y_true: np.ndarray, pred_a: np.ndarray, pred_b: np.ndarray) -> dict[str, Any]:
    """Exact McNemar test: the grasps only one model gets right, against a fair coin."""
    y = np.asarray(y_true)
    a_right, b_right = np.asarray(pred_a) == y, np.asarray(pred_b) == y
    a_only, b_only = int((a_right & ~b_right).sum()), int((~a_right & b_right).sum())
    discordant = a_only + b_only
    p = st.binomtest(a_only, discordant, 0.5).pvalue if discordant else 1.0
    return {"a_only": a_only, "b_only": b_only, "p": float(p), "n": len(y)}


def paired_folds(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Two configurations' accuracies on the same folds (fold i of ``a`` is fold i of ``b``).

    Returns the mean and SD of the differences a - b, n, wins/losses/ties of a, the paired
    t-test's p and the sign test's p (exact binomial on wins against losses, ties dropped; 1
    when every fold ties). Where every difference is the same, scipy's t is undefined; its
    limit is taken: p = 1 when they are all 0, p = 0 otherwise (t grows without bound).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(
            f"paired_folds: need two equal-length 1-d sequences, got {a.shape}, {b.shape}"
        )
    d = a - b
    wins, losses = int((d > 0).sum()), int((d < 0).sum())
    if len(d) < 2:
        t_p = float("nan")
    elif np.ptp(d) == 0:
        t_p = 1.0 if d[0] == 0 else 0.0
    else:
        t_p = float(st.ttest_rel(a, b).pvalue)
    sign_p = float(st.binomtest(wins, wins + losses, 0.5).pvalue) if wins + losses else 1.0
    return {
        "diff": float(d.mean()),
        "sd": float(d.std(ddof=1)) if len(d) > 1 else float("nan"),
        "n": len(d),
        "wins": wins,
        "losses": losses,
        "ties": len(d) - wins - losses,
        "t_p": t_p,
        "sign_p": sign_p,
    }


def oneway_anova(groups: Mapping[Any, Sequence[float]]) -> dict[str, Any]:
    """One-way ANOVA over the groups (scipy's ``f_oneway``): F, p and n per group."""
    values = [np.asarray(v, float) for v in groups.values()]
    res = st.f_oneway(*values)
    return {
        "F": float(res.statistic),
        "p": float(res.pvalue),
        "n": {k: len(v) for k, v in zip(groups, values, strict=True)},
    }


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


def verdict(
    p: float,
    diff: float,
    a: str,
    b: str,
    test: str,
    n: int | str,
    alpha: float = ALPHA,
    floor: float | None = None,
) -> str:
    """One sentence on A against B: "A beats B" only when the paired test's p < alpha.

    Args:
        p: the paired test's two-sided p.
        diff: A minus B (its sign names the winner when the test is significant).
        test: the test's name, as the sentence gives it.
        n: what was paired (a count, or words such as "20 objects, 1149 grasps").
        floor: the smallest p the test can show (a bootstrap's 1 / resamples).
    """
    stats_text = f"({test}, n = {n}, {format_p(p, floor)})"
    if significant(p, alpha):
        winner, loser = (a, b) if diff > 0 else (b, a)
        return f"{winner} beats {loser} by {abs(diff):.3f} {stats_text}."
    return f"{a} and {b} tie (within noise): difference {diff:+.3f} {stats_text}."
