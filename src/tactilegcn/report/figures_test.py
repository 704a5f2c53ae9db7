"""The report's test-set diagnostics: ROC curves, reliability diagrams, calibration-set size.

The inputs are per-grasp prediction files (the champion ensemble's and the baselines'), read by
:func:`read_test_predictions` into one frame per model with columns ``orientation``,
``slipped`` (1 = slip), ``p_slip`` (NaN for a method without probabilities) and ``pred``.
Slip is the positive class throughout. Each plot renders one PNG
(:mod:`tactilegcn.report.figures_common`) and returns its legend labels.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.report.figures_baselines import ORIENTATIONS
from tactilegcn.report.figures_common import FONT, pyplot, save_png

CHAMPION = "gcn (champion ensemble)"
GENERALIZATION_COLUMNS = ("grasp", "orientation", "object", "slipped", "p_slip", "pred")
BASELINE_COLUMNS = ("grasp", "orientation", "object", "slipped")
BINS = 10
REPRODUCTION = "reproduction GCN (z-score, k = 0)"
#: the models the figures draw, at most six (one colour each): the champion, the reproduction
#: GCN, the baselines' GCN, and one model of each other kind (linear, trees, image CNN)
ROC_MODELS = (CHAMPION, REPRODUCTION, "gcn", "logreg", "hist_gb", "tactile_cnn")
#: the reliability diagram's, with a 95 % interval per bin (more would hide one another)
RELIABILITY_MODELS = (CHAMPION, REPRODUCTION, "logreg")


def _read(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    frame = pd.read_csv(path)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: lacks the column(s) {missing} (needs {list(columns)})")
    unknown = sorted(set(frame["orientation"]) - set(ORIENTATIONS))
    if unknown:
        raise ValueError(f"{path}: unknown orientation(s) {unknown}, expected {ORIENTATIONS}")
    if not frame["slipped"].isin((0, 1)).all():
        raise ValueError(f"{path}: slipped must be 0 or 1")
    return frame


def _model(frame: pd.DataFrame, pred: str, p: str | None, path: Path) -> pd.DataFrame:
    out = frame[["orientation", "slipped"]].copy()
    out["pred"] = frame[pred].astype(int)
    out["p_slip"] = frame[p].astype(float) if p is not None else math.nan
    if p is not None and not out["p_slip"].between(0.0, 1.0).all():
        raise ValueError(f"{path}: {p} must lie in [0, 1]")
    return out


def read_test_predictions(
    generalization_csv: str | os.PathLike | None, baselines_csv: str | os.PathLike | None = None
) -> dict[str, pd.DataFrame]:
    """Per model (the champion first, the reproduction GCN, then each baseline method) its test
    predictions.

    Args:
        generalization_csv: the champion's ``test_predictions.csv`` (columns
            :data:`GENERALIZATION_COLUMNS`), or None.
        baselines_csv: the baselines' ``test_predictions.csv`` (columns
            :data:`BASELINE_COLUMNS`, ``pred:<method>`` per method and ``p:<method>`` for those
            with probabilities), or None.

    Raises:
        ValueError: a file lacks a column, names an unknown orientation or holds a label other
            than 0/1 or a probability outside [0, 1].
    """
    frames = {}
    if generalization_csv is not None:
        path = Path(generalization_csv)
        frame = _read(path, GENERALIZATION_COLUMNS)
        frames[CHAMPION] = _model(frame, "pred", "p_slip", path)
        if "pred:reproduction" in frame.columns:  # the paper's reproduction GCN, same grasps
            frames[REPRODUCTION] = _model(frame, "pred:reproduction", "p:reproduction", path)
    if baselines_csv is not None:
        path = Path(baselines_csv)
        frame = _read(path, BASELINE_COLUMNS)
        for column in frame.columns:
            if column.startswith("pred:"):
                method = column.removeprefix("pred:")
                p = f"p:{method}" if f"p:{method}" in frame.columns else None
                frames[method] = _model(frame, column, p, path)
    return frames


def expected_calibration_error(slipped: Any, p_slip: Any, bins: int = BINS) -> float:
    """ECE of the slip probability: bins of equal width on [0, 1]; per bin |observed slip rate
    (the bin's accuracy as a forecast) - mean predicted probability (its confidence)|,
    weighted by the bin's share of grasps. A probability of exactly 1 falls in the last bin."""
    y = np.asarray(slipped, dtype=np.float64)
    p = np.asarray(p_slip, dtype=np.float64)
    if len(y) == 0 or len(y) != len(p):
        raise ValueError(f"need as many labels as probabilities (> 0), got {len(y)} and {len(p)}")
    which = np.clip((p * bins).astype(int), 0, bins - 1)
    ece = 0.0
    for b in np.unique(which):
        sel = which == b
        ece += sel.mean() * abs(y[sel].mean() - p[sel].mean())
    return float(ece)


def _has_p(frame: pd.DataFrame) -> bool:
    return bool(frame["p_slip"].notna().all())


def scores_by_orientation(frames: Mapping[str, pd.DataFrame], bins: int = BINS) -> dict[str, Any]:
    """{model: {orientation: {"auc", "ece", "acc"}}}; AUC and ECE are NaN without probabilities
    (AUC also where a test set holds one class only)."""
    from sklearn.metrics import roc_auc_score  # lazy: sklearn only when test files exist

    table: dict[str, Any] = {}
    for model, frame in frames.items():
        table[model] = {}
        for o in ORIENTATIONS:
            f = frame[frame["orientation"] == o]
            if f.empty:
                continue
            y, both = f["slipped"].to_numpy(), f["slipped"].nunique() == 2
            has_p = _has_p(f)
            table[model][o] = {
                "auc": float(roc_auc_score(y, f["p_slip"])) if has_p and both else math.nan,
                "ece": expected_calibration_error(y, f["p_slip"], bins) if has_p else math.nan,
                "acc": float((f["pred"].to_numpy() == y).mean()),
            }
    return table


def _styles(models: list[str]) -> dict[str, dict[str, Any]]:
    plt = pyplot()
    cmap = plt.get_cmap("tab10")
    out, i = {}, 0
    for m in models:
        if m == CHAMPION:
            out[m] = {"color": "black", "lw": 2.2, "zorder": 5}
        else:
            out[m] = {"color": cmap(i % 10), "lw": 1.2, "zorder": 3}
            i += 1
    return out


def _panels(
    frames: Mapping[str, pd.DataFrame], what: str, shown: Sequence[str] | None = None
) -> tuple[list[str], list[str]]:
    models = [m for m, f in frames.items() if _has_p(f) and (shown is None or m in shown)]
    if not models:
        raise ValueError(f"{what}: no model with probabilities")
    present = set().union(*(set(frames[m]["orientation"]) for m in models))
    return models, [o for o in ORIENTATIONS if o in present]


def plot_test_roc(frames: Mapping[str, pd.DataFrame], path: str | os.PathLike) -> list[str]:
    """ROC curve per test file (one panel per orientation), one curve per model of
    :data:`ROC_MODELS` with its AUC.

    Models without probabilities are left out. Returns the legend labels, panel by panel, as
    ``"<orientation>: <model> (AUC 0.xxx)"``.
    """
    from sklearn.metrics import roc_curve  # lazy: sklearn only when test files exist

    models, orientations = _panels(frames, "plot_test_roc", ROC_MODELS)
    scores, style, plt = scores_by_orientation(frames), _styles(models), pyplot()
    labels = []
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            1,
            len(orientations),
            figsize=(4.6 * len(orientations), 6.4),
            squeeze=False,
            layout="constrained",
        )
        for ax, o in zip(axes[0], orientations, strict=True):
            ax.plot([0, 1], [0, 1], color="0.5", ls="--", lw=1.0, label="chance")
            for m in models:
                f = frames[m][frames[m]["orientation"] == o]
                auc = scores[m].get(o, {}).get("auc", math.nan)
                if f.empty or not math.isfinite(auc):
                    continue
                fpr, tpr, _ = roc_curve(f["slipped"], f["p_slip"])
                ax.plot(fpr, tpr, label=f"{m} (AUC {auc:.3f})", **style[m])
                labels.append(f"{o}: {m} (AUC {auc:.3f})")
            # no suptitle: with equal aspect, constrained layout sets it over the middle title
            ax.set(xlim=(0, 1), ylim=(0, 1.01), aspect="equal", title=f"ROC, {o} test set")
            ax.set_xlabel("false positive rate (stable called slip)")
            ax.set_ylabel("true positive rate (slip detected)")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), frameon=False)
        save_png(fig, path)
    return labels


def wilson_interval(successes: Any, n: Any, z: float = 1.959964) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score 95 % interval of a binomial rate (arrays of successes and trials)."""
    k, n = np.asarray(successes, dtype=np.float64), np.asarray(n, dtype=np.float64)
    rate = k / n
    centre = (rate + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * np.sqrt(rate * (1 - rate) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    # the interval holds the rate and lies in [0, 1]; rounding must not put an end past either
    return np.clip(np.minimum(centre - half, rate), 0, 1), np.clip(
        np.maximum(centre + half, rate), 0, 1
    )


def reliability_bins(slipped: Any, p_slip: Any, bins: int = BINS) -> pd.DataFrame:
    """Per non-empty bin of equal width: mean predicted probability, observed slip rate, count
    and the rate's Wilson 95 % interval (``lo``, ``hi``)."""
    p = np.asarray(p_slip, dtype=np.float64)
    frame = pd.DataFrame(
        {
            "bin": np.clip((p * bins).astype(int), 0, bins - 1),
            "p": p,
            "y": np.asarray(slipped, dtype=np.float64),
        }
    )
    out = frame.groupby("bin").agg(
        mean_p=("p", "mean"), rate=("y", "mean"), n=("y", "size"), slips=("y", "sum")
    )
    out["lo"], out["hi"] = wilson_interval(out["slips"], out["n"])
    return out.drop(columns="slips")


def plot_reliability(frames: Mapping[str, pd.DataFrame], path: str | os.PathLike) -> list[str]:
    """Reliability diagram per orientation (10 bins; per bin the observed slip rate with its
    Wilson 95 % interval, marker area by the bin's grasps; ECE in the legend) over the histogram
    of the predicted slip probabilities, for :data:`RELIABILITY_MODELS`. Returns the legend
    labels, panel by panel, as ``"<orientation>: <model> (ECE 0.xxx)"``."""
    models, orientations = _panels(frames, "plot_reliability", RELIABILITY_MODELS)
    scores, style, plt = scores_by_orientation(frames), _styles(models), pyplot()
    edges = np.linspace(0.0, 1.0, BINS + 1)
    labels = []
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            2,
            len(orientations),
            figsize=(4.6 * len(orientations), 9.4),
            squeeze=False,
            sharex=True,
            height_ratios=(3, 1.3),
            layout="constrained",
        )
        for col, o in enumerate(orientations):
            top, hist = axes[0, col], axes[1, col]
            top.plot([0, 1], [0, 1], color="0.5", ls="--", lw=1.0, label="perfect calibration")
            for m in models:
                f = frames[m][frames[m]["orientation"] == o]
                if f.empty:
                    continue
                b = reliability_bins(f["slipped"], f["p_slip"])
                label = f"{m} (ECE {scores[m][o]['ece']:.3f})"
                top.errorbar(
                    b["mean_p"],
                    b["rate"],
                    yerr=[(b["rate"] - b["lo"]).clip(0), (b["hi"] - b["rate"]).clip(0)],
                    capsize=2,
                    elinewidth=0.8,
                    label=label,
                    **style[m],
                )
                top.scatter(
                    b["mean_p"],
                    b["rate"],
                    s=4 + 0.6 * b["n"],
                    color=style[m]["color"],
                    alpha=0.6,
                    zorder=style[m]["zorder"],
                )
                hist.hist(
                    f["p_slip"],
                    bins=edges,
                    histtype="step",
                    color=style[m]["color"],
                    lw=style[m]["lw"],
                )
                labels.append(f"{o}: {label}")
            top.set(xlim=(0, 1), ylim=(0, 1), title=f"{o} test set")
            top.set_ylabel("observed slip rate in the bin (95 % Wilson interval)")
            top.grid(alpha=0.3)
            hist.set_xlabel("predicted slip probability (10 bins)")
            hist.set_ylabel("grasps")
            hist.grid(alpha=0.3)
            # Below the histogram: inside the diagram it would cover some model's bins.
            handles, texts = top.get_legend_handles_labels()
            hist.legend(
                handles, texts, loc="upper center", bbox_to_anchor=(0.5, -0.32), frameon=False
            )
        fig.suptitle(
            "Reliability on the test objects: calibration (top; marker area: grasps in the bin), "
            "predictions (bottom)"
        )
        save_png(fig, path)
    return labels


def calibration_size_summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Per orientation and calibration-set size n: median, min and max accuracy over draws.

    ``n`` is a number of calibration grasps or ``"all"`` (the whole session), sorted last.
    """
    missing = [c for c in ("n", "draw", "orientation", "acc") if c not in rows.columns]
    if missing:
        raise ValueError(f"calibration size: lacks the column(s) {missing}")
    frame = rows.assign(n=rows["n"].astype(str))
    sizes = sorted({n for n in frame["n"] if n != "all"}, key=float) + (
        ["all"] if (frame["n"] == "all").any() else []
    )
    grouped = frame.groupby(["orientation", "n"])["acc"]
    out = grouped.agg(median="median", low="min", high="max", draws="size").reset_index()
    out["order"] = out["n"].map({n: i for i, n in enumerate(sizes)})
    out["orientation"] = pd.Categorical(
        out["orientation"], [o for o in ORIENTATIONS if o in set(out["orientation"])]
    )
    return out.sort_values(["orientation", "order"]).reset_index(drop=True)


def plot_calibration_size(path_csv: str | os.PathLike, path_png: str | os.PathLike) -> list[str]:
    """Test accuracy vs the number of calibration grasps, per orientation: the median over
    draws (line) and their range (band); "all" (the whole session) at the right end.

    Returns the orientations drawn."""
    summary = calibration_size_summary(pd.read_csv(path_csv, dtype={"n": str}))
    orientations = list(summary["orientation"].cat.categories)
    sizes = summary.drop_duplicates("order").sort_values("order")["n"].tolist()
    plt = pyplot()
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            1,
            len(orientations),
            figsize=(4.4 * len(orientations), 4.0),
            squeeze=False,
            sharey=True,
            layout="constrained",
        )
        for ax, o in zip(axes[0], orientations, strict=True):
            s = summary[summary["orientation"] == o]
            part, whole = s[s["n"] != "all"], s[s["n"] == "all"]
            draws = "/".join(str(d) for d in sorted(set(part["draws"])))
            ax.fill_between(
                part["order"],
                part["low"],
                part["high"],
                color="tab:blue",
                alpha=0.2,
                lw=0,
                label="range over draws",
            )
            ax.plot(
                part["order"],
                part["median"],
                marker="o",
                color="tab:blue",
                label=f"median over {draws} draws",
            )
            if len(whole):
                ax.errorbar(
                    whole["order"],
                    whole["median"],
                    yerr=[whole["median"] - whole["low"], whole["high"] - whole["median"]],
                    fmt="*",
                    markersize=11,
                    color="tab:red",
                    capsize=3,
                    label="whole session",
                )
            ax.set_xticks(range(len(sizes)), sizes)
            ax.set_xlabel("calibration grasps (ordinal axis)")
            ax.set_title(f"{o} test set")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", frameon=True, framealpha=0.85)
        axes[0, 0].set_ylabel("test accuracy")
        fig.suptitle("Accuracy vs the size of the calibration set")
        save_png(fig, path_png)
    return orientations


__all__ = [
    "CHAMPION",
    "calibration_size_summary",
    "expected_calibration_error",
    "plot_calibration_size",
    "plot_reliability",
    "plot_test_roc",
    "read_test_predictions",
    "reliability_bins",
    "scores_by_orientation",
]
