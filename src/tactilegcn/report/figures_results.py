"""The report's plots of the paper's two accuracy studies: accuracy vs depth and vs connectivity.

Every function renders one PNG (:mod:`tactilegcn.report.figures_common`) and returns the labels
of the series it plotted, in legend order, so callers and tests can check what was drawn. Titles
and axis labels follow the paper's.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tactilegcn.report.figures_common import (
    FONT,
    as_integer,
    as_number,
    as_records,
    float_column,
    pyplot,
    save_png,
)
from tactilegcn.report.paper import CONNECTIVITY, DEPTH_WIDTH, DepthWidthPoint

BEST_LABEL = "ours, best epoch (paper protocol)"
FINAL_LABEL = "ours, final epoch (selection-free)"
PAPER_LABEL = "paper (IJCNN 2019)"

DEPTH_TITLE = "Validation Accuracy vs Network Depth (and Width)"
DEPTH_XLABEL = "Network Depth [layers]"
K_TITLE = "Validation Accuracy vs Connectivity"
K_XLABEL = "Connectivity [k]"
ACC_YLABEL = "Accuracy [%/100]"

# Marker and line style per series; colour carries width (depth figure) or nothing (k figure).
_STYLE = {
    BEST_LABEL: {"marker": "o", "linestyle": "-", "filled": True},
    FINAL_LABEL: {"marker": "s", "linestyle": ":", "filled": True},
    PAPER_LABEL: {"marker": "D", "linestyle": "--", "filled": False},
}
_SERIES_COLOR = {BEST_LABEL: "tab:blue", FINAL_LABEL: "tab:orange", PAPER_LABEL: "0.25"}
_NEUTRAL = "0.35"
# Our two series are shifted sideways by this much (in x units) so their error bars do not hide
# one another; the paper's points stay at their true x.
_DODGE = {
    BEST_LABEL: -0.12,
    FINAL_LABEL: 0.12,
    PAPER_LABEL: 0.0,
}  # the trend lines of the depth figure, whose points are coloured by width


def _ours(
    records: list[dict[str, Any]], x_key: str, what: str
) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]], list[dict[str, Any]]]:
    """Sorted x values and (mean, std) per protocol, refusing duplicate x and all-missing data."""
    xs = [as_integer(r, x_key, what) for r in records]
    dupes = sorted({x for x in xs if xs.count(x) > 1})
    if dupes:
        raise ValueError(f"{what}: more than one row for {x_key} = {dupes}")
    order = np.argsort(xs, kind="stable")
    records = [records[i] for i in order]
    series = {
        BEST_LABEL: (
            float_column(records, "acc_best_epoch"),
            float_column(records, "acc_best_epoch_std"),
        ),
        FINAL_LABEL: (float_column(records, "acc_final"), float_column(records, "acc_final_std")),
    }
    if not any(np.isfinite(mean).any() for mean, _ in series.values()):
        raise ValueError(f"{what}: every accuracy is missing (None/NaN), there is nothing to plot")
    return np.array(xs)[order], series, records


def _style_handle(label: str, color: str):
    from matplotlib.lines import Line2D  # lazy: matplotlib only when drawing

    style = _STYLE[label]
    return Line2D(
        [],
        [],
        color=color,
        marker=style["marker"],
        linestyle=style["linestyle"],
        markerfacecolor=color if style["filled"] else "white",
        markeredgecolor=color,
        markersize=6,
    )


def _errorbars(ax, x: np.ndarray, mean: np.ndarray, std: np.ndarray, color: Any) -> None:
    """Error bars only where a std exists: NaN/None std means "not measured", not zero."""
    ok = np.isfinite(mean) & np.isfinite(std)
    if ok.any():
        ax.errorbar(
            x[ok], mean[ok], yerr=std[ok], fmt="none", ecolor=color, elinewidth=1.1, capsize=3
        )


def _finish_accuracy_axes(ax, title: str, xlabel: str, xticks: Sequence[int]) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ACC_YLABEL)
    ax.set_xticks(list(xticks))
    ax.grid(True, color="0.9", linewidth=0.6)
    ax.set_axisbelow(True)


# -- the accuracy studies -----------------------------------------------------------------------
COLLAPSED_LABEL = "configuration with collapsed fold-models (count)"
_COLLAPSED_COLOR = "#d62728"


def _collapsed_counts(records: Sequence[Mapping[str, Any]], what: str) -> np.ndarray:
    # The optional `collapsed` column: fold-models that collapsed per configuration (0 if absent).
    out = []
    for r in records:
        value = r.get("collapsed")
        if value is None or (isinstance(value, float) and math.isnan(value)):
            out.append(0)
        elif as_number(value) < 0:
            raise ValueError(f"{what}: collapsed must be >= 0, got {value!r}")
        else:
            out.append(int(as_number(value)))
    return np.array(out, dtype=np.int64)


def _flag_collapsed(ax, xs: np.ndarray, ys: np.ndarray, counts: np.ndarray) -> bool:
    """Ring every configuration with collapsed members in red and write the count above it."""
    sel = counts > 0
    if not sel.any():
        return False
    ax.plot(
        xs[sel],
        ys[sel],
        linestyle="none",
        marker="o",
        markersize=15,
        markerfacecolor="none",
        markeredgecolor=_COLLAPSED_COLOR,
        markeredgewidth=1.8,
        zorder=4,
    )
    for x, y, n in zip(xs[sel], ys[sel], counts[sel], strict=True):
        ax.annotate(
            f"{n} collapsed",
            (x, y),
            xytext=(0, -16),
            textcoords="offset points",
            ha="center",
            va="top",
            fontsize=8,
            color=_COLLAPSED_COLOR,
        )
    return True


def _collapsed_handle():
    from matplotlib.lines import Line2D  # lazy: matplotlib only when drawing

    return Line2D(
        [],
        [],
        linestyle="none",
        marker="o",
        markersize=11,
        markerfacecolor="none",
        markeredgecolor=_COLLAPSED_COLOR,
        markeredgewidth=1.8,
    )


def plot_accuracy_vs_depth(
    rows: Any,
    path: str | os.PathLike,
    paper: Sequence[DepthWidthPoint] | None = DEPTH_WIDTH,
) -> list[str]:
    """Validation accuracy per network depth, coloured by the last layer's width, with the paper's.

    Args:
        rows: mappings (or a DataFrame), one per depth, with keys ``depth``, ``width`` (features
            of the last GCN layer), ``acc_best_epoch`` and ``acc_final``; ``acc_best_epoch_std``
            and ``acc_final_std`` (std over rounds) are optional, None/NaN or absent meaning no
            error bar; ``collapsed`` (fold-models that collapsed) is optional, and a depth with
            any is ringed in red with its count.
        path: the PNG to write.
        paper: the paper's (depth, width, acc) points to overlay; None or empty for none.

    Returns:
        The legend labels: one "Width w" per width (ours and the paper's, ascending), then the
        series styles: ours best epoch, ours final epoch and, when overlaid, the paper; last,
        :data:`COLLAPSED_LABEL` when a depth has collapsed fold-models.

    Raises:
        ValueError: ``rows`` is empty, a row lacks a needed key, or a depth repeats.
    """
    what = "plot_accuracy_vs_depth"
    records = as_records(rows, ("depth", "width", "acc_best_epoch", "acc_final"), what)
    depth, series, records = _ours(records, "depth", what)
    width = np.array([as_integer(r, "width", what) for r in records])
    dead = _collapsed_counts(records, what)
    paper = list(paper or ())

    plt = pyplot()
    from matplotlib.lines import Line2D  # lazy: matplotlib only when drawing

    widths = sorted({*width.tolist(), *(p.width for p in paper)})
    cmap = plt.get_cmap("tab10")
    color = {w: cmap(i % 10) for i, w in enumerate(widths)}
    styles = [BEST_LABEL, FINAL_LABEL] + ([PAPER_LABEL] if paper else [])

    with plt.rc_context(FONT):
        fig, ax = plt.subplots(figsize=(9.0, 4.6))
        points = {label: (depth, mean, std, width) for label, (mean, std) in series.items()}
        if paper:
            p_depth = np.array([p.depth for p in paper])
            p_acc = np.array([p.acc for p in paper], dtype=np.float64)
            p_width = np.array([p.width for p in paper])
            points[PAPER_LABEL] = (p_depth, p_acc, np.full(len(paper), np.nan), p_width)
        for label in styles:
            xs, mean, std, ws = points[label]
            xs = xs + _DODGE[label]
            style = _STYLE[label]
            ax.plot(xs, mean, color=_NEUTRAL, linestyle=style["linestyle"], lw=1.0, zorder=1)
            for w in np.unique(ws):
                sel = ws == w
                _errorbars(ax, xs[sel], mean[sel], std[sel], color[w])
                ax.plot(
                    xs[sel],
                    mean[sel],
                    linestyle="none",
                    marker=style["marker"],
                    markersize=6.5,
                    color=color[w],
                    markerfacecolor=color[w] if style["filled"] else "white",
                    markeredgewidth=1.4,
                    zorder=3,
                )
        final_mean = series[FINAL_LABEL][0]
        flagged = _flag_collapsed(ax, depth + _DODGE[FINAL_LABEL], final_mean, dead)
        xticks = sorted({*depth.tolist(), *(p.depth for p in paper)})
        _finish_accuracy_axes(ax, DEPTH_TITLE, DEPTH_XLABEL, xticks)

        handles = [
            Line2D([], [], linestyle="none", marker="s", markersize=8, color=color[w])
            for w in widths
        ]
        handles += [_style_handle(label, _NEUTRAL) for label in styles]
        labels = [f"Width {w}" for w in widths] + styles
        if flagged:
            handles.append(_collapsed_handle())
            labels.append(COLLAPSED_LABEL)
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        save_png(fig, path)
    return labels


def plot_accuracy_vs_k(
    rows: Any,
    path: str | os.PathLike,
    paper: Mapping[int, float] | None = CONNECTIVITY,
) -> list[str]:
    """Validation accuracy per graph connectivity k (0 = hand-made graph), with the paper's.

    Args:
        rows: mappings (or a DataFrame), one per k, with keys ``k``, ``acc_best_epoch`` and
            ``acc_final``; ``acc_best_epoch_std`` and ``acc_final_std`` are optional, None/NaN
            or absent meaning no error bar; ``collapsed`` is optional, and a k with collapsed
            fold-models is ringed in red with its count.
        path: the PNG to write.
        paper: the paper's k -> accuracy curve to overlay; None or empty for none.

    Returns:
        The legend labels: ours best epoch, ours final epoch and, when overlaid, the paper; last,
        :data:`COLLAPSED_LABEL` when a k has collapsed fold-models.

    Raises:
        ValueError: ``rows`` is empty, a row lacks a needed key, or a k repeats.
    """
    what = "plot_accuracy_vs_k"
    records = as_records(rows, ("k", "acc_best_epoch", "acc_final"), what)
    ks, series, records = _ours(records, "k", what)
    dead = _collapsed_counts(records, what)
    paper = dict(paper or {})

    plt = pyplot()
    labels = [BEST_LABEL, FINAL_LABEL] + ([PAPER_LABEL] if paper else [])

    with plt.rc_context(FONT):
        fig, ax = plt.subplots(figsize=(9.0, 4.2))
        points = {label: (ks, mean, std) for label, (mean, std) in series.items()}
        if paper:
            p_k = np.array(sorted(paper))
            p_acc = np.array([paper[k] for k in p_k], dtype=np.float64)
            points[PAPER_LABEL] = (p_k, p_acc, np.full(len(p_k), np.nan))
        handles = []
        for label in labels:
            xs, mean, std = points[label]
            xs = xs + _DODGE[label]
            c = _SERIES_COLOR[label]
            _errorbars(ax, xs, mean, std, c)
            style = _STYLE[label]
            (line,) = ax.plot(
                xs,
                mean,
                color=c,
                marker=style["marker"],
                linestyle=style["linestyle"],
                markersize=6,
                markerfacecolor=c if style["filled"] else "white",
                markeredgewidth=1.3,
                linewidth=1.4,
                label=label,
                zorder=3,
            )
            handles.append(line)
        if _flag_collapsed(ax, ks + _DODGE[FINAL_LABEL], series[FINAL_LABEL][0], dead):
            handles.append(_collapsed_handle())
            labels = [*labels, COLLAPSED_LABEL]
        lo, hi = min(*ks.tolist(), *paper), max(*ks.tolist(), *paper)
        # Every k on a short axis, every other one (as the paper) on a long one.
        xticks = list(range(lo, hi + 1, 1 if hi - lo <= 12 else 2))
        _finish_accuracy_axes(ax, K_TITLE, K_XLABEL, xticks)
        # Outside the axes, as in the depth figure: inside it could hide points wherever they lie.
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        save_png(fig, path)
    return labels


__all__ = [
    "COLLAPSED_LABEL",
    "plot_accuracy_vs_depth",
    "plot_accuracy_vs_k",
]
