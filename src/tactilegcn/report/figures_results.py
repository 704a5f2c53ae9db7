"""The report's plots of the paper's two accuracy studies: accuracy vs depth and vs connectivity,
the paper's curve beside ours at the laptop budget and at the paper's budget.

Each function renders one PNG (:mod:`tactilegcn.report.figures_common`) and returns the legend
labels in order, so callers and tests can check what was drawn. At most five series: the paper,
and best-epoch and final-epoch accuracy at each of our two budgets. The paper's depth figure
draws one line per last-layer width (two depths each); so does ours, as five unjoined segments.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from tactilegcn.report.figures_common import FONT, pyplot, save_png
from tactilegcn.report.paper import CONNECTIVITY, DEPTH_WIDTH, DepthWidthPoint
from tactilegcn.report.sweep_data import Sweep

PAPER_DEPTH_LABEL = "paper (IJCNN 2019), one line per width"
PAPER_K_LABEL = "paper (IJCNN 2019)"
COLLAPSED_LABEL = "collapsed fold-models (count)"
DEPTH_TITLE = "Validation accuracy vs network depth (and width), k = 0"
K_TITLE = "Validation accuracy vs connectivity, depth 5 (8-8-16-16-32)"
DEPTH_XLABEL = "Network depth [GCN layers]"
K_XLABEL = "Connectivity [k nearest neighbours; 0 = hand-made graph]"
ACC_YLABEL = "Validation accuracy [fraction]"
_PAPER = {"color": "0.2", "linestyle": "--", "marker": "D", "mfc": "white"}
_BUDGET = {"best": ("#d62728", "o", "-"), "final": ("#ff9896", "s", ":")}
_LAPTOP = {"best": ("#1f77b4", "o", "-"), "final": ("#9ecae1", "s", ":")}
_DODGE = {"laptop": -0.14, "budget": 0.14}


def series_labels(laptop: Sweep, budget: Sweep | None) -> list[str]:
    """Our series' legend labels, in the order drawn."""
    out = [
        f"laptop best epoch (bars: SD over {laptop_n(laptop)} fold-models)",
        "laptop final epoch",
    ]
    if budget is not None and len(budget.points):
        out += [
            "paper's budget, best epoch (bars: 95 % interval over rounds)",
            "paper's budget, final epoch",
        ]
    return out


def laptop_n(sweep: Sweep) -> int:
    return (
        int(sweep.table.shape[0]) if sweep.table is not None else int(sweep.points["members"].max())
    )


def _draw(
    ax,
    sweep: Sweep,
    which: str,
    style: Mapping[str, tuple[str, str, str]],
    dodge: float,
    label: str,
    bars: str,
) -> None:
    p = sweep.points
    x = p["x"].to_numpy(float) + dodge
    y = p[f"acc_{'best_epoch' if which == 'best' else 'final'}"].to_numpy(float)
    color, marker, line = style[which]
    if bars == "sd":
        err = p[f"sd_{which}"].to_numpy(float)
        yerr = np.where(np.isfinite(err), err, 0.0)
    else:
        lo, hi = p[f"lo_{which}"].to_numpy(float), p[f"hi_{which}"].to_numpy(float)
        yerr = np.vstack([np.nan_to_num(y - lo), np.nan_to_num(hi - y)])
    ax.errorbar(
        x,
        y,
        yerr=yerr,
        color=color,
        marker=marker,
        linestyle=line,
        markersize=5.5,
        capsize=2.5,
        elinewidth=1.0,
        linewidth=1.3,
        label=label,
        zorder=3,
    )


def _ring_collapsed(ax, sweeps: Sequence[tuple[Sweep, float]]) -> bool:
    flagged = False
    for sweep, dodge in sweeps:
        p = sweep.points
        dead = p[p["collapsed"] > 0]
        for row in dead.itertuples(index=False):
            ax.plot(
                row.x + dodge,
                row.acc_final,
                "o",
                ms=13,
                mfc="none",
                mec="#d62728",
                mew=1.6,
                zorder=4,
            )
            ax.annotate(
                f"{row.collapsed} collapsed",
                (row.x + dodge, row.acc_final),
                xytext=(0, -14),
                textcoords="offset points",
                ha="center",
                fontsize=7,
                color="#d62728",
            )
            flagged = True
    return flagged


def _ours(ax, laptop: Sweep, budget: Sweep | None) -> list[str]:
    labels = series_labels(laptop, budget)
    _draw(ax, laptop, "best", _LAPTOP, _DODGE["laptop"], labels[0], "sd")
    _draw(ax, laptop, "final", _LAPTOP, _DODGE["laptop"], labels[1], "sd")
    drawn = [(laptop, _DODGE["laptop"])]
    if budget is not None and len(budget.points):
        _draw(ax, budget, "best", _BUDGET, _DODGE["budget"], labels[2], "ci")
        _draw(ax, budget, "final", _BUDGET, _DODGE["budget"], labels[3], "ci")
        drawn.append((budget, _DODGE["budget"]))
    if _ring_collapsed(ax, drawn):
        ax.plot([], [], "o", ms=10, mfc="none", mec="#d62728", mew=1.6, label=COLLAPSED_LABEL)
        labels.append(COLLAPSED_LABEL)
    return labels


def _finish(
    ax,
    fig,
    title: str,
    xlabel: str,
    xticks: Sequence[int],
    pending: Sequence[int],
    labels: Sequence[str],
    path: str | os.PathLike,
) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ACC_YLABEL)
    ax.set_xticks(list(xticks))
    ax.grid(True, color="0.9", linewidth=0.6)
    ax.set_axisbelow(True)
    if pending:
        ax.text(
            0.01,
            0.02,
            "paper's budget pending at " + ", ".join(map(str, pending)),
            transform=ax.transAxes,
            fontsize=7.5,
            color="0.35",
        )
    # in the order drawn (matplotlib would put plain lines before error-bar containers)
    handles = dict(zip(*reversed(ax.get_legend_handles_labels()), strict=True))
    ax.legend(
        [handles[label] for label in labels],
        list(labels),
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        frameon=False,
        fontsize=8,
    )
    save_png(fig, path)


def plot_accuracy_vs_depth(
    laptop: Sweep,
    budget: Sweep | None,
    path: str | os.PathLike,
    paper: Sequence[DepthWidthPoint] = DEPTH_WIDTH,
) -> list[str]:
    """Validation accuracy per depth at k = 0: the paper's width series (unjoined, labelled by
    width), ours at the laptop budget (SD bars) and at the paper's budget (95 % round
    intervals, where run). Returns the legend labels."""
    plt = pyplot()
    with plt.rc_context(FONT):
        fig, ax = plt.subplots(figsize=(9.6, 4.6), layout="constrained")
        widths = sorted({p.width for p in paper})
        for i, w in enumerate(widths):
            seg = sorted((p for p in paper if p.width == w), key=lambda p: p.depth)
            ax.plot(
                [p.depth for p in seg],
                [p.acc for p in seg],
                color=_PAPER["color"],
                linestyle=_PAPER["linestyle"],
                marker=_PAPER["marker"],
                mfc=_PAPER["mfc"],
                ms=6,
                lw=1.2,
                label=PAPER_DEPTH_LABEL if i == 0 else None,
                zorder=2,
            )
            ax.annotate(
                f"w{w}",
                (np.mean([p.depth for p in seg]), max(p.acc for p in seg)),
                xytext=(0, 7),
                textcoords="offset points",
                ha="center",
                fontsize=7.5,
                color=_PAPER["color"],
            )
        labels = [PAPER_DEPTH_LABEL, *_ours(ax, laptop, budget)]
        xticks = sorted({*(p.depth for p in paper), *laptop.points["x"].astype(int)})
        pending = budget.pending if budget is not None else []
        _finish(ax, fig, DEPTH_TITLE, DEPTH_XLABEL, xticks, pending, labels, path)
    return labels


def plot_accuracy_vs_k(
    laptop: Sweep,
    budget: Sweep | None,
    path: str | os.PathLike,
    paper: Mapping[int, float] = CONNECTIVITY,
) -> list[str]:
    """Validation accuracy per k at depth 5: the paper's curve, ours at both budgets."""
    plt = pyplot()
    with plt.rc_context(FONT):
        fig, ax = plt.subplots(figsize=(9.6, 4.4), layout="constrained")
        ks = sorted(paper)
        ax.plot(
            ks,
            [paper[k] for k in ks],
            color=_PAPER["color"],
            linestyle=_PAPER["linestyle"],
            marker=_PAPER["marker"],
            mfc=_PAPER["mfc"],
            ms=6,
            lw=1.2,
            label=PAPER_K_LABEL,
            zorder=2,
        )
        labels = [PAPER_K_LABEL, *_ours(ax, laptop, budget)]
        xticks = sorted({*ks, *laptop.points["x"].astype(int)})  # every k swept (0, 1, 3, ...)
        pending = budget.pending if budget is not None else []
        _finish(ax, fig, K_TITLE, K_XLABEL, xticks, pending, labels, path)
    return labels


__all__ = ["COLLAPSED_LABEL", "plot_accuracy_vs_depth", "plot_accuracy_vs_k", "series_labels"]
