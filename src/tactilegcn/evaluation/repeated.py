"""Statistics of configurations trained on the same cross-validation folds (repeated measures).

Every configuration of a sweep is trained on the same fold-models (fold i is the same split for
every depth and k: :func:`tactilegcn.training.folds.cv_folds` draws folds from the labels and
the seed only). So a sweep is a table ``[fold-models, configurations]`` and its configurations
are compared **within** fold-models:

* :func:`friedman` and :func:`rm_anova`: does the configuration matter at all (a one-way ANOVA
  that ignores the pairing calls the depth sweep flat, p = 0.40, where Friedman gives 0.0015);
* :func:`page_trend`: does accuracy change monotonically along an ordered factor (k);
* :func:`corrected_t`: two configurations on the same folds. The fold-models of k-fold CV share
  most of their training data, so their differences are positively correlated and a plain
  paired t-test is too confident; Nadeau & Bengio (Machine Learning 52, 2003) inflate the
  variance of the mean difference from ``var / n`` to ``var * (1/n + n_test/n_train)``. With
  ``margin``, also the two one-sided tests (TOST) for equivalence within +-margin on the same
  corrected standard error.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats as st


def _table(values: Any) -> np.ndarray:
    table = np.asarray(values, dtype=float)
    if table.ndim != 2 or table.shape[0] < 2 or table.shape[1] < 2:
        raise ValueError(
            f"need a [fold-models, configurations] table with at least 2 of each, got shape "
            f"{table.shape}"
        )
    if not np.isfinite(table).all():
        raise ValueError("the table holds a missing or infinite accuracy")
    return table


def friedman(values: Any) -> dict[str, Any]:
    """Friedman's test over ``values[fold-model, configuration]`` (scipy's, tie-corrected;
    3 configurations or more)."""
    table = _table(values)
    if table.shape[1] < 3:
        raise ValueError(f"Friedman's test needs 3 configurations or more, got {table.shape[1]}")
    res = st.friedmanchisquare(*table.T)
    ranks = st.rankdata(table, axis=1).mean(0)
    return {
        "test": "Friedman",
        "chi2": float(res.statistic),
        "df": table.shape[1] - 1,
        "p": float(res.pvalue),
        "n": table.shape[0],
        "k": table.shape[1],
        "mean_ranks": [float(r) for r in ranks],
    }


def rm_anova(values: Any) -> dict[str, Any]:
    """One-way repeated-measures ANOVA over ``values[fold-model, configuration]``.

    F = MS(configurations) / MS(residual), the residual being what is left after the
    configuration and fold-model means (df (k - 1) and (k - 1)(n - 1)); no sphericity
    correction (:func:`friedman` is the test that assumes nothing of the kind).
    """
    table = _table(values)
    n, k = table.shape
    grand = table.mean()
    ss_conf = n * ((table.mean(0) - grand) ** 2).sum()
    ss_block = k * ((table.mean(1) - grand) ** 2).sum()
    ss_error = ((table - grand) ** 2).sum() - ss_conf - ss_block
    df1, df2 = k - 1, (k - 1) * (n - 1)
    if ss_error <= 0:  # every fold-model differs by the same offsets: F is unbounded
        f_value, p = (float("inf"), 0.0) if ss_conf > 0 else (float("nan"), 1.0)
    else:
        f_value = (ss_conf / df1) / (ss_error / df2)
        p = float(st.f.sf(f_value, df1, df2))
    return {
        "test": "repeated-measures ANOVA",
        "F": float(f_value),
        "df": [df1, df2],
        "p": p,
        "n": n,
        "k": k,
    }


def page_trend(values: Any, decreasing: bool = False) -> dict[str, Any]:
    """Page's L test for a monotone trend along the columns (in their order) of
    ``values[fold-model, configuration]``; ``decreasing`` tests the falling alternative."""
    table = _table(values)
    res = st.page_trend_test(table[:, ::-1] if decreasing else table)
    return {
        "test": "Page's trend test",
        "L": float(res.statistic),
        "p": float(res.pvalue),
        "n": table.shape[0],
        "k": table.shape[1],
        "direction": "decreasing" if decreasing else "increasing",
    }


def corrected_t(
    a: Sequence[float],
    b: Sequence[float],
    test_share: float,
    margin: float | None = None,
) -> dict[str, Any]:
    """The corrected resampled t-test (Nadeau & Bengio) of ``a - b`` over paired fold-models.

    Args:
        a, b: the two configurations' accuracies, fold-model i of one paired with i of the other.
        test_share: n_test / n_train of one fold-model (k-fold CV: 1 / (k - 1)).
        margin: with it, the TOST p for equivalence within +-margin (``p_equivalence``).

    Returns ``diff`` (mean of a - b), ``sd``, ``n``, ``t``, ``df``, two-sided ``p`` and the
    corrected 95 % interval ``ci95``. Where every difference is the same the variance is 0: p
    is 1 when they are all 0, else 0 (t grows without bound), and the interval is the point.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1 or len(a) < 2:
        raise ValueError(
            f"corrected_t: need two equal-length 1-d sequences of 2 or more, got {a.shape}, "
            f"{b.shape}"
        )
    if test_share <= 0:
        raise ValueError(f"corrected_t: test_share must be > 0, got {test_share}")
    d = a - b
    n, mean, var = len(d), float(d.mean()), float(d.var(ddof=1))
    se = float(np.sqrt(var * (1.0 / n + test_share)))
    df = n - 1
    out: dict[str, Any] = {
        "test": "corrected resampled t (Nadeau-Bengio)",
        "diff": mean,
        "sd": float(np.sqrt(var)),
        "n": n,
        "df": df,
        "test_share": float(test_share),
        "wins": int((d > 0).sum()),
        "losses": int((d < 0).sum()),
    }
    if se == 0:
        out.update(
            t=float("nan") if mean == 0 else float(np.sign(mean) * np.inf),
            p=1.0 if mean == 0 else 0.0,
            ci95=[mean, mean],
        )
        if margin is not None:
            out.update(margin=float(margin), p_equivalence=0.0 if abs(mean) < margin else 1.0)
        return out
    t = mean / se
    half = float(st.t.ppf(0.975, df)) * se
    out.update(t=float(t), p=float(2 * st.t.sf(abs(t), df)), ci95=[mean - half, mean + half])
    if margin is not None:
        p_low = float(st.t.sf((mean + margin) / se, df))  # H0: diff <= -margin
        p_high = float(st.t.cdf((mean - margin) / se, df))  # H0: diff >= +margin
        out.update(margin=float(margin), p_equivalence=max(p_low, p_high))
    return out


def round_interval(values: Sequence[float], rounds: Sequence[int]) -> dict[str, Any]:
    """Mean and 95 % t-interval over the means of the CV rounds (each round is one complete
    partition of the data, so round means are closer to independent than fold-models)."""
    values, rounds = np.asarray(values, float), np.asarray(rounds)
    means = np.array([values[rounds == r].mean() for r in np.unique(rounds)])
    mean = float(values.mean())
    if len(means) < 2:
        return {"mean": mean, "ci95": None, "rounds": len(means)}
    half = float(st.t.ppf(0.975, len(means) - 1) * means.std(ddof=1) / np.sqrt(len(means)))
    return {"mean": mean, "ci95": [mean - half, mean + half], "rounds": len(means)}
