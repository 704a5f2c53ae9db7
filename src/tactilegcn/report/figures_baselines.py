"""The report's baselines figure: every method's CV and test accuracy as a dot plot with intervals.

A dot plot needs no zero baseline, so the accuracy axis starts near chance (0.5, drawn dashed)
and says so. Cross-validation shows mean ± SD over the folds (n in the legend), the test sets
the percentile-bootstrap 95 % interval the baselines stage logged.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tactilegcn.report.figures_common import FONT, pyplot, save_png

# test groups in the order they are drawn (the orientations from flat to upright)
ORIENTATIONS = ("palm_down", "palm_45", "palm_side")
# cross-validation schemes: key in the baselines' details (per-fold list: key + "_folds"), label
CV_SCHEMES = (
    ("cv_random", "random folds", "#6baed6", "o"),
    ("cv_grouped", "object-grouped folds", "#08519c", "s"),
    ("cv_session", "session-grouped folds", "#31a354", "^"),
)
_ORIENTATION_STYLE = {
    "palm_down": ("#e6550d", "o"),
    "palm_45": ("#756bb1", "s"),
    "palm_side": ("#636363", "D"),
}
CHANCE = 0.5
X_RANGE = (0.4, 1.0)


def baseline_rows(b: Any) -> list[dict[str, Any]]:
    """Rows for :func:`plot_baselines` from the baselines' MLflow runs (``BaselineResults``)."""
    rows = []
    for method in b.run_ids:
        m, details = b.metrics[method], b.details["methods"][method]
        rows.append(
            {
                "method": method,
                "cv": {
                    key: [float(a) for a in details[f"{key}_folds"]]
                    for key, *_ in CV_SCHEMES
                    if f"{key}_folds" in details
                },
                "test": {
                    g: (m[f"test/{g}/acc"], m[f"test/{g}/acc_ci_low"], m[f"test/{g}/acc_ci_high"])
                    for g in ("all", *ORIENTATIONS)
                },
            }
        )
    return rows


def _dots(ax, y, values, lo, hi, color, marker, label) -> None:
    ok = np.isfinite(lo) & np.isfinite(hi)
    ax.errorbar(
        values[ok],
        y[ok],
        xerr=np.vstack([values[ok] - lo[ok], hi[ok] - values[ok]]),
        fmt="none",
        ecolor=color,
        elinewidth=1.2,
        capsize=2.5,
    )
    ax.plot(values, y, linestyle="none", marker=marker, color=color, markersize=6, label=label)


def _n_folds(counts: set[int]) -> str:
    return "n = " + "/".join(str(n) for n in sorted(counts)) + " folds"


def _checked_accuracies(rows: Sequence[Mapping[str, Any]]) -> list[Any]:
    """Every test and per-fold accuracy of ``rows``, after checking them (see
    :func:`plot_baselines`)."""
    values = [
        a
        for r in rows
        for a in (*np.ravel(list(r["test"].values())), *(x for f in r["cv"].values() for x in f))
    ]
    if any(not 0.0 <= float(a) <= 1.0 for a in values if np.isfinite(a)):
        raise ValueError("plot_baselines: accuracies must lie in [0, 1]")
    for r in rows:
        for g, (acc, lo, hi) in r["test"].items():
            if not lo <= acc <= hi:
                raise ValueError(
                    f"plot_baselines: {r['method']} {g}: {acc} is outside its interval [{lo}, {hi}]"
                )
    return values


def _plot_cv(ax, rows: Sequence[Mapping[str, Any]], y: np.ndarray, paper_cv: float | None) -> None:
    """The cross-validation panel: mean ± SD over folds per scheme, the paper's line."""
    schemes = [s for s in CV_SCHEMES if any(s[0] in r["cv"] for r in rows)]
    for i, (key, label, color, marker) in enumerate(schemes):
        folds = [r["cv"].get(key, []) for r in rows]
        mean = np.array([np.mean(f) if f else np.nan for f in folds])
        sd = np.array([np.std(f, ddof=1) if len(f) > 1 else np.nan for f in folds])
        n = {len(f) for f in folds if f}
        dy = (i - (len(schemes) - 1) / 2) * 0.22
        _dots(ax, y + dy, mean, mean - sd, mean + sd, color, marker, f"{label} ({_n_folds(n)})")
    if paper_cv is not None:
        ax.axvline(paper_cv, color="#08519c", ls=":", lw=1.2, label="paper, validation")


def _plot_test(
    ax_all, ax_or, rows: Sequence[Mapping[str, Any]], y: np.ndarray, paper_test: float | None
) -> None:
    """The test panels: all grasps (with the paper's line) and per orientation, 95 % CIs."""
    test = {g: np.array([r["test"][g] for r in rows], dtype=np.float64) for g in rows[0]["test"]}
    t = test["all"]
    _dots(ax_all, y, t[:, 0], t[:, 1], t[:, 2], "#e6550d", "o", "all test grasps")
    if paper_test is not None:
        ax_all.axvline(paper_test, color="#e6550d", ls=":", lw=1.2, label="paper, test")
    for i, g in enumerate(ORIENTATIONS):
        color, marker = _ORIENTATION_STYLE[g]
        t = test[g]
        _dots(ax_or, y + (i - 1) * 0.22, t[:, 0], t[:, 1], t[:, 2], color, marker, g)


def _finish_axes(axes: Sequence[Any], y: np.ndarray, lo_x: float) -> None:
    """Titles, the chance line, the accuracy axis from ``lo_x``, separators and legends."""
    titles = (
        "Cross-validation: mean ± SD over folds",
        "Test, all grasps: 95 % CI (bootstrap over objects)",
        "Test per orientation: 95 % CI (bootstrap over objects)",
    )
    for ax, title in zip(axes, titles, strict=True):
        ax.axvline(CHANCE, color="0.3", ls="--", lw=1.0, label="chance (0.5)")
        ax.set_xlim(lo_x, 1.0)
        ax.set_xlabel(f"accuracy (axis starts at {lo_x:.1f})")
        ax.set_title(title)
        ax.grid(axis="x", alpha=0.3)
        for yy in y[:-1] + 0.5:  # separate the methods
            ax.axhline(yy, color="0.92", lw=0.8, zorder=0)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False, ncol=1)


def plot_baselines(
    rows: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    paper_cv: float | None = None,
    paper_test: float | None = None,
) -> list[str]:
    """Per method: CV accuracy (mean ± SD over folds), test accuracy on all grasps and per
    orientation (95 % CI), as dots on a shared accuracy axis from 0.4.

    Args:
        rows: mappings with ``method``, ``cv`` (scheme key of :data:`CV_SCHEMES` -> per-fold
            accuracies; schemes no method has are left out) and ``test`` (``"all"`` and each of
            :data:`ORIENTATIONS` -> (accuracy, CI low, CI high)), e.g. :func:`baseline_rows`.
        path: the PNG to write.
        paper_cv, paper_test: the paper's validation and test accuracy, drawn as lines.

    Returns:
        The methods, top to bottom.

    Raises:
        ValueError: no rows, a value outside [0, 1] or a test accuracy outside its interval.
    """
    if not rows:
        raise ValueError("plot_baselines: no methods")
    plt = pyplot()
    names = [str(r["method"]) for r in rows]
    y = np.arange(len(rows), dtype=np.float64)
    values = _checked_accuracies(rows)
    lo_x = min(X_RANGE[0], np.floor(10 * min(values)) / 10)
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            1, 3, figsize=(13.0, 0.42 * len(rows) + 2.6), sharey=True, layout="constrained"
        )
        ax_cv, ax_all, ax_or = axes
        _plot_cv(ax_cv, rows, y, paper_cv)
        _plot_test(ax_all, ax_or, rows, y, paper_test)
        _finish_axes(axes, y, lo_x)
        ax_cv.set_yticks(y, names)
        ax_cv.set_ylim(len(rows) - 0.5, -0.5)  # first method on top
        fig.suptitle(
            "Baselines: cross-validation vs the test (10 new objects, each in all three test files)"
        )
        save_png(fig, path)
    return names


__all__ = ["CV_SCHEMES", "ORIENTATIONS", "baseline_rows", "plot_baselines"]
