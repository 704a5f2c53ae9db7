"""The report's figures render to PNG files, plot the expected series and refuse bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.report import figures_graphs, figures_results
from tactilegcn.report.figures_common import pyplot
from tactilegcn.report.figures_graphs import (
    _directed,
    _undirected_pairs,
    plot_sample_graphs,
    plot_tactile_graph_3d,
    shared_value_range,
)
from tactilegcn.report.figures_results import (
    COLLAPSED_LABEL,
    plot_accuracy_vs_depth,
    plot_accuracy_vs_k,
    series_labels,
)
from tactilegcn.report.paper import DepthWidthPoint
from tactilegcn.report.sweep_data import Sweep

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PAPER = "paper (IJCNN 2019)"


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 5_000
    # Written atomically: no temporary file is left beside it.
    assert [p.name for p in path.parent.iterdir() if p.name.endswith(".part")] == []


@pytest.fixture(scope="module")
def coords() -> np.ndarray:
    return taxel_coordinates_in()


# -- the tactile graph --------------------------------------------------------------------------
def test_tactile_graph_3d_writes_png(coords, tmp_path):
    out = tmp_path / "sub" / "graph3d.png"
    assert plot_tactile_graph_3d(coords, edge_index_for(0), out) == ["taxels", "edges"]
    assert_png(out)


def test_undirected_pairs_are_drawn_once():
    edge_index = np.array([[0, 1, 1, 2, 3], [1, 0, 2, 1, 3]])  # 0-1 both ways, 1-2 both, a loop
    assert _undirected_pairs(edge_index, 4) == [(0, 1), (1, 2)]
    hand_made = edge_index_for(0)
    assert len(_undirected_pairs(hand_made, 24)) == hand_made.shape[1] // 2  # it is symmetric
    with pytest.raises(ValueError, match="outside"):
        _undirected_pairs(np.array([[0], [24]]), 24)


def test_sample_graphs_one_panel_per_k_and_finger(coords, tmp_path):
    rng = np.random.default_rng(0)
    readings = rng.integers(1500, 3500, size=(24, 3))
    ks = (0, 2, 4, 8)
    out = tmp_path / "samples.png"
    titles = plot_sample_graphs(
        readings, coords, {k: edge_index_for(k) for k in ks}, out, title="one grasp"
    )
    assert len(titles) == len(ks) * 3
    assert titles[:3] == ["k = 0 · index (ff)", "k = 0 · middle (mf)", "k = 0 · thumb (th)"]
    assert titles[3] == "k = 2 · index (ff)"
    assert_png(out)


def test_sample_graphs_fixed_range_and_constant_readings(coords, tmp_path):
    out = tmp_path / "constant.png"
    titles = plot_sample_graphs(np.full((24, 3), 2000), coords, {1: edge_index_for(1)}, out)
    assert len(titles) == 3
    assert_png(out)
    out = tmp_path / "paper_range.png"
    readings = np.random.default_rng(1).integers(0, 4096, size=(24, 3))
    plot_sample_graphs(readings, coords, {0: edge_index_for(0)}, out, value_range=(0, 4096))
    assert_png(out)


def test_sample_graphs_refuse_bad_input(coords, tmp_path):
    out = tmp_path / "bad.png"
    with pytest.raises(ValueError, match="shape"):
        plot_sample_graphs(np.zeros((24, 2)), coords, {0: edge_index_for(0)}, out)
    with pytest.raises(ValueError, match="edge_indices"):
        plot_sample_graphs(np.zeros((24, 3)), coords, {}, out)
    assert not out.exists()


# -- accuracy vs depth and vs k: the sweeps at both budgets -------------------------------------
PAPER_DEPTH = "paper (IJCNN 2019), one line per width"
LAPTOP_FINAL = "laptop final epoch"
BUDGET_BEST = "paper's budget, best epoch (bars: 95 % interval over rounds)"
BUDGET_FINAL = "paper's budget, final epoch"
LAPTOP_DODGE, BUDGET_DODGE = -0.14, 0.14  # our two budgets sit either side of the paper's x


def laptop_best(n: int) -> str:
    return f"laptop best epoch (bars: SD over {n} fold-models)"


def laptop_of(xs=(1, 3, 5), collapsed=(0, 0, 0), table=None) -> Sweep:
    """Three laptop points: 10 fold-models at most, no SD at the last best-epoch point."""
    frame = pd.DataFrame(
        {
            "x": list(xs),
            "acc_best_epoch": [0.86, 0.90, 0.92],
            "acc_final": [0.84, 0.88, 0.89],
            "sd_best": [0.02, 0.01, math.nan],
            "sd_final": [0.03, 0.02, 0.01],
            "collapsed": list(collapsed),
            "members": [10, 10, 9],
        }
    )
    return Sweep("laptop budget (x)", "x", frame, table, None, [])


BUDGET_COLUMNS = (
    "x",
    "acc_best_epoch",
    "acc_final",
    "lo_best",
    "hi_best",
    "lo_final",
    "hi_final",
    "collapsed",
    "members",
    "best_epoch_mean",
    "wall_s",
    "device",
)


def budget_of(xs=(1, 5), collapsed=(0, 0), pending=()) -> Sweep:
    """Two paper-budget points (no final-epoch interval at the second) and the pending ones."""
    frame = pd.DataFrame(
        {
            "x": list(xs),
            "acc_best_epoch": [0.88, 0.93],
            "acc_final": [0.87, 0.91],
            "lo_best": [0.86, 0.92],
            "hi_best": [0.90, 0.95],
            "lo_final": [0.85, math.nan],
            "hi_final": [0.89, math.nan],
            "collapsed": list(collapsed),
            "members": [50, 50],
            "best_epoch_mean": [300.0, 410.0],
            "wall_s": [100.0, 120.0],
            "device": ["cuda", "cuda"],
        }
    )
    assert tuple(frame.columns) == BUDGET_COLUMNS
    return Sweep("paper's budget (x)", "x", frame, None, None, list(pending))


def all_pending(pending) -> Sweep:
    """A paper-budget sweep with no point done yet."""
    return Sweep("paper's budget (x)", "x", pd.DataFrame(columns=BUDGET_COLUMNS), None, None,
                 list(pending))  # fmt: skip


def series(ax, label: str):
    """The errorbar container drawn with ``label``: (x, y, [(y_low, y_high) per bar])."""
    (c,) = [c for c in ax.containers if c.get_label() == label]
    line, _, (bars,) = c.lines
    return (
        list(line.get_xdata()),
        list(line.get_ydata()),
        [(seg[0][1], seg[1][1]) for seg in bars.get_segments()],
    )


def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_accuracy_vs_depth_labels_and_png(tmp_path):
    out = tmp_path / "depth.png"
    # laptop only: the paper, then the laptop series (n = the most members, 10)
    assert plot_accuracy_vs_depth(laptop_of(), None, out) == [
        PAPER_DEPTH,
        laptop_best(10),
        LAPTOP_FINAL,
    ]
    assert_png(out)
    # the paper-budget series follow once the budget sweep has points
    both = [PAPER_DEPTH, laptop_best(10), LAPTOP_FINAL, BUDGET_BEST, BUDGET_FINAL]
    assert plot_accuracy_vs_depth(laptop_of(), budget_of(), tmp_path / "b.png") == both
    assert_png(tmp_path / "b.png")
    # a budget sweep with no point done draws no series of its own
    labels = plot_accuracy_vs_depth(laptop_of(), all_pending([1, 3, 5]), tmp_path / "c.png")
    assert labels == [PAPER_DEPTH, laptop_best(10), LAPTOP_FINAL]
    # with a fold-model table, n is its number of rows (7 fold-models x 3 points)
    paired = laptop_of(table=np.zeros((7, 3)))
    assert plot_accuracy_vs_depth(paired, None, tmp_path / "d.png")[1] == laptop_best(7)


def test_accuracy_vs_depth_draws_the_paper_as_five_width_segments(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_results)
    labels = plot_accuracy_vs_depth(laptop_of(), budget_of(), tmp_path / "depth.png")
    ax = figs[0].axes[0]
    paper = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    # the paper's figure (tests/test_paper.py checks these against its LaTeX source)
    assert [(list(ln.get_xdata()), list(ln.get_ydata())) for ln in paper] == [
        ([1, 2], [0.867, 0.862]),  # width 8
        ([3, 4], [0.871, 0.899]),  # width 16
        ([5, 6], [0.927, 0.882]),  # width 32
        ([7, 8], [0.874, 0.865]),  # width 48
        ([9, 10], [0.851, 0.844]),  # width 64
    ]
    assert [ln.get_label() == PAPER_DEPTH for ln in paper] == [True, False, False, False, False]
    assert legend_texts(ax) == labels and legend_texts(ax).count(PAPER_DEPTH) == 1
    assert {"w8", "w16", "w32", "w48", "w64"} <= {t.get_text() for t in ax.texts}
    assert list(ax.get_xticks()) == list(range(1, 11))


def test_accuracy_vs_depth_segments_follow_the_given_paper(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_results)
    paper = [DepthWidthPoint(4, 16, 0.70), DepthWidthPoint(1, 8, 0.60),
             DepthWidthPoint(3, 16, 0.65), DepthWidthPoint(2, 8, 0.62)]  # fmt: skip
    plot_accuracy_vs_depth(laptop_of(), None, tmp_path / "depth.png", paper=paper)
    ax = figs[0].axes[0]
    drawn = [(list(ln.get_xdata()), list(ln.get_ydata())) for ln in ax.lines
             if ln.get_linestyle() == "--"]  # fmt: skip
    assert drawn == [([1, 2], [0.60, 0.62]), ([3, 4], [0.65, 0.70])]  # by width, then depth
    assert list(ax.get_xticks()) == [1, 2, 3, 4, 5]  # the paper's depths and ours (1, 3, 5)


def test_accuracy_vs_depth_our_points_and_bars(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_results)
    plot_accuracy_vs_depth(laptop_of(), budget_of(), tmp_path / "depth.png")
    ax = figs[0].axes[0]
    x, y, bars = series(ax, laptop_best(10))
    assert x == pytest.approx([1 + LAPTOP_DODGE, 3 + LAPTOP_DODGE, 5 + LAPTOP_DODGE])
    assert y == pytest.approx([0.86, 0.90, 0.92])
    # mean +- SD; no SD, no bar (zero length)
    assert bars == [
        pytest.approx((0.84, 0.88)),
        pytest.approx((0.89, 0.91)),
        pytest.approx((0.92, 0.92)),
    ]
    x, y, bars = series(ax, LAPTOP_FINAL)
    assert y == pytest.approx([0.84, 0.88, 0.89])
    assert bars[0] == pytest.approx((0.81, 0.87))
    # the paper's budget: its 95 % interval over rounds, asymmetric about the mean
    x, y, bars = series(ax, BUDGET_BEST)
    assert x == pytest.approx([1 + BUDGET_DODGE, 5 + BUDGET_DODGE])
    assert y == pytest.approx([0.88, 0.93])
    assert bars == [pytest.approx((0.86, 0.90)), pytest.approx((0.92, 0.95))]
    _, y, bars = series(ax, BUDGET_FINAL)
    assert y == pytest.approx([0.87, 0.91])
    assert bars == [pytest.approx((0.85, 0.89)), pytest.approx((0.91, 0.91))]  # no interval


def test_pending_paper_budget_points_are_named_on_the_figure(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_results)
    plot_accuracy_vs_depth(laptop_of(), budget_of(pending=[3, 7]), tmp_path / "a.png")
    plot_accuracy_vs_k(laptop_of((0, 1, 3)), all_pending([0, 1, 3]), tmp_path / "b.png")
    plot_accuracy_vs_depth(laptop_of(), budget_of(), tmp_path / "c.png")
    plot_accuracy_vs_depth(laptop_of(), None, tmp_path / "d.png")
    texts = [[t.get_text() for t in f.axes[0].texts] for f in figs]
    assert "paper's budget pending at 3, 7" in texts[0]
    assert "paper's budget pending at 0, 1, 3" in texts[1]
    assert not any("pending" in t for t in texts[2] + texts[3])


def test_collapsed_fold_models_are_ringed_only_when_present(tmp_path, monkeypatch):
    assert COLLAPSED_LABEL not in plot_accuracy_vs_depth(
        laptop_of(), budget_of(), tmp_path / "a.png"
    )
    figs = drawn_figures(monkeypatch, figures_results)
    labels = plot_accuracy_vs_depth(laptop_of(collapsed=(0, 2, 0)), None, tmp_path / "b.png")
    assert labels == [PAPER_DEPTH, laptop_best(10), LAPTOP_FINAL, COLLAPSED_LABEL]
    ax = figs[0].axes[0]
    notes = [t for t in ax.texts if t.get_text() == "2 collapsed"]
    assert len(notes) == 1 and notes[0].xy == pytest.approx((3 + LAPTOP_DODGE, 0.88))
    rings = [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_markerfacecolor() == "none"
             and len(ln.get_xdata())]  # fmt: skip
    assert [(*ln.get_xdata(), *ln.get_ydata()) for ln in rings] == [
        pytest.approx((3 + LAPTOP_DODGE, 0.88))
    ]
    # a collapse at the paper's budget only, and at both budgets: the label once, last
    labels = plot_accuracy_vs_depth(laptop_of(), budget_of(collapsed=(0, 4)), tmp_path / "c.png")
    assert labels[-1] == COLLAPSED_LABEL and labels[-2] == BUDGET_FINAL
    notes = [t for t in figs[1].axes[0].texts if t.get_text() == "4 collapsed"]
    assert len(notes) == 1 and notes[0].xy == pytest.approx((5 + BUDGET_DODGE, 0.91))
    labels = plot_accuracy_vs_k(
        laptop_of((0, 1, 3), collapsed=(1, 0, 0)), budget_of((0, 3), (0, 4)), tmp_path / "d.png"
    )
    assert labels.count(COLLAPSED_LABEL) == 1 and labels[-1] == COLLAPSED_LABEL
    assert_png(tmp_path / "c.png")


def test_collapsed_label_is_last_in_the_drawn_legend(tmp_path, monkeypatch):
    # the returned labels are the legend's, in its order: the collapsed marker's entry last
    figs = drawn_figures(monkeypatch, figures_results)
    labels = plot_accuracy_vs_depth(laptop_of(collapsed=(0, 2, 0)), None, tmp_path / "a.png")
    assert legend_texts(figs[0].axes[0]) == labels
    labels = plot_accuracy_vs_k(laptop_of((0, 1, 3), (1, 0, 0)), None, tmp_path / "b.png")
    assert legend_texts(figs[1].axes[0]) == labels


def test_accuracy_vs_k_labels_and_the_paper_curve(tmp_path, monkeypatch):
    out = tmp_path / "k.png"
    laptop = laptop_of((0, 1, 3))
    assert plot_accuracy_vs_k(laptop, None, out) == [PAPER, laptop_best(10), LAPTOP_FINAL]
    assert_png(out)
    figs = drawn_figures(monkeypatch, figures_results)
    labels = plot_accuracy_vs_k(laptop, budget_of((0, 3)), tmp_path / "k2.png")
    assert labels == [PAPER, laptop_best(10), LAPTOP_FINAL, BUDGET_BEST, BUDGET_FINAL]
    ax = figs[0].axes[0]
    assert legend_texts(ax) == labels
    # the paper's connectivity figure, one joined curve (k = 0 is the hand-made graph)
    (paper,) = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert paper.get_label() == PAPER
    assert list(paper.get_xdata()) == [0, 1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23]
    assert list(paper.get_ydata()) == [0.927, 0.862, 0.866, 0.815, 0.767, 0.737, 0.762, 0.722,
                                       0.646, 0.716, 0.595, 0.689, 0.613]  # fmt: skip
    x, _, _ = series(ax, BUDGET_BEST)
    assert x == pytest.approx([0 + BUDGET_DODGE, 3 + BUDGET_DODGE])
    # another paper curve: drawn by k
    plot_accuracy_vs_k(laptop, None, tmp_path / "k3.png", paper={3: 0.8, 0: 0.9})
    (paper,) = [ln for ln in figs[1].axes[0].lines if ln.get_linestyle() == "--"]
    assert (list(paper.get_xdata()), list(paper.get_ydata())) == ([0, 3], [0.9, 0.8])


def test_series_labels_follow_the_budgets():
    assert series_labels(laptop_of(), None) == [laptop_best(10), LAPTOP_FINAL]
    assert series_labels(laptop_of(), all_pending([1])) == [laptop_best(10), LAPTOP_FINAL]
    assert series_labels(laptop_of(), budget_of())[2:] == [BUDGET_BEST, BUDGET_FINAL]


# -- what the graph figures draw ------------------------------------------------------------------
def drawn_figures(monkeypatch, module) -> list:
    """The figures ``module`` saves, kept open for inspection (saved as usual); those kept by
    earlier tests are closed first."""
    pyplot().close("all")
    figs = []

    def keep(fig, path):
        figs.append(fig)
        fig.savefig(path, format="png")  # save_png would close it

    monkeypatch.setattr(module, "save_png", keep)
    return figs


def test_tactile_graph_3d_has_equal_scale(coords, tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_graphs)
    plot_tactile_graph_3d(coords, edge_index_for(0), tmp_path / "g.png")
    ax = figs[0].axes[0]
    spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    aspect = np.asarray(ax.get_box_aspect())
    # the box's sides in proportion to the axes' spans: one inch is as long on every axis
    np.testing.assert_allclose(aspect / aspect[0], spans / spans[0], rtol=1e-6)
    assert spans.max() / spans.min() > 1.5  # the sensor is not a cube: the test can fail


def test_knn_edges_are_arrows_to_the_nearest_and_k0_lines(coords, tmp_path, monkeypatch):
    from matplotlib.collections import LineCollection
    from matplotlib.patches import FancyArrowPatch

    # hand-made: 0 -> 1 and 1 -> 0 (one pair), 2 -> 1 only (one way)
    both, one_way = _directed(np.array([[0, 1, 2, 3], [1, 0, 1, 3]]), 4)
    assert both == [(0, 1)] and one_way == [(2, 1)]
    figs = drawn_figures(monkeypatch, figures_graphs)
    edges = {0: edge_index_for(0), 1: edge_index_for(1)}
    plot_sample_graphs(np.full((24, 3), 2000.0), coords, edges, tmp_path / "s.png")
    axes = figs[0].axes
    k0, k1 = axes[0], axes[3]
    assert not [p for p in k0.patches if isinstance(p, FancyArrowPatch)]
    (lines,) = [c for c in k0.collections if isinstance(c, LineCollection)]
    assert len(lines.get_segments()) == len(_undirected_pairs(edges[0], 24))
    arrows = [p for p in k1.patches if isinstance(p, FancyArrowPatch)]
    mutual, single = _directed(edges[1], 24)
    assert len(arrows) == len(mutual) + len(single) and single  # k = 1 has one-way edges
    # each one-way arrow starts at a taxel and points at its nearest (edge_index[0] -> [1])
    tails = sorted(
        tuple(np.round(a._posA_posB[0], 9))
        for a in arrows
        if a.get_arrowstyle().__class__.__name__ == "CurveFilledB"
    )
    expected = sorted(tuple(np.round(coords[i][[0, 2]], 9)) for i, _ in single)
    assert tails == expected
    assert "sensor X" in k1.get_xlabel() and "sensor Z" in axes[0].get_ylabel()
    assert "X–Z plane of the sensor frame" in figs[0].get_suptitle()


def test_stable_and_slip_share_one_colour_scale(coords, tmp_path, monkeypatch):
    a, b = np.full((24, 3), 1000.0), np.full((24, 3), 3000.0)
    a[0, 0], b[5, 2] = 900.0, 3500.0
    assert shared_value_range(a, b) == (900.0, 3500.0)
    figs = drawn_figures(monkeypatch, figures_graphs)
    for name, r in (("a", a), ("b", b)):
        plot_sample_graphs(
            r,
            coords,
            {0: edge_index_for(0)},
            tmp_path / f"{name}.png",
            value_range=shared_value_range(a, b),
        )
    bars = [f.axes[-1] for f in figs]  # the colour bar is each figure's last axes
    assert [bar.get_ylim() for bar in bars] == [(900.0, 3500.0)] * 2
