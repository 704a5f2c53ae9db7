"""The report's figures render to PNG files, plot the expected series and refuse bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.report import figures_graphs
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
)
from tactilegcn.report.paper import CONNECTIVITY, DEPTH_WIDTH

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
BEST = "ours, best epoch (paper protocol)"
FINAL = "ours, final epoch (selection-free)"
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


def depth_rows() -> list[dict]:
    return [
        dict(depth=1, width=8, acc_best_epoch=0.87, acc_best_epoch_std=0.01, acc_final=0.85,
             acc_final_std=0.02),
        dict(depth=5, width=32, acc_best_epoch=0.91, acc_best_epoch_std=None, acc_final=0.88,
             acc_final_std=math.nan),
        dict(depth=3, width=16, acc_best_epoch=0.89, acc_best_epoch_std=0.015, acc_final=0.86,
             acc_final_std=0.01),
    ]  # fmt: skip


def k_rows() -> list[dict]:
    return [
        dict(k=k, acc_best_epoch=0.9 - 0.02 * k, acc_best_epoch_std=0.01, acc_final=0.88 - 0.02 * k,
             acc_final_std=None if k == 4 else 0.02)
        for k in (0, 2, 4, 8)
    ]  # fmt: skip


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


# -- accuracy vs depth --------------------------------------------------------------------------
def test_accuracy_vs_depth_with_paper(tmp_path):
    out = tmp_path / "depth.png"
    labels = plot_accuracy_vs_depth(depth_rows(), out)
    widths = sorted({p.width for p in DEPTH_WIDTH})
    assert labels == [f"Width {w}" for w in widths] + [BEST, FINAL, PAPER]
    assert_png(out)


def test_accuracy_vs_depth_dataframe_without_paper_or_std(tmp_path):
    frame = pd.DataFrame(depth_rows()).drop(columns=["acc_best_epoch_std", "acc_final_std"])
    out = tmp_path / "depth.png"
    labels = plot_accuracy_vs_depth(frame, out, paper=None)
    assert labels == ["Width 8", "Width 16", "Width 32", BEST, FINAL]
    assert_png(out)


# -- accuracy vs k ------------------------------------------------------------------------------
def test_accuracy_vs_k_three_series(tmp_path):
    out = tmp_path / "k.png"
    assert plot_accuracy_vs_k(k_rows(), out) == [BEST, FINAL, PAPER]
    assert_png(out)


def test_accuracy_vs_k_dataframe_without_paper(tmp_path):
    out = tmp_path / "k.png"
    assert plot_accuracy_vs_k(pd.DataFrame(k_rows()), out, paper={}) == [BEST, FINAL]
    assert_png(out)
    assert 0 in CONNECTIVITY  # the default overlay starts at the hand-made graph


# -- refusals -----------------------------------------------------------------------------------
@pytest.mark.parametrize("plot", [plot_accuracy_vs_depth, plot_accuracy_vs_k])
def test_accuracy_plots_refuse_empty_rows(plot, tmp_path):
    out = tmp_path / "empty.png"
    with pytest.raises(ValueError, match="empty"):
        plot([], out)
    with pytest.raises(ValueError, match="empty"):
        plot(pd.DataFrame(), out)
    assert not out.exists()


@pytest.mark.parametrize(
    ("plot", "rows", "key"),
    [
        (plot_accuracy_vs_depth, depth_rows(), "width"),
        (plot_accuracy_vs_depth, depth_rows(), "acc_final"),
        (plot_accuracy_vs_k, k_rows(), "k"),
        (plot_accuracy_vs_k, k_rows(), "acc_best_epoch"),
    ],
)
def test_accuracy_plots_name_the_missing_key(plot, rows, key, tmp_path):
    del rows[1][key]
    out = tmp_path / "missing.png"
    with pytest.raises(ValueError, match=f"'{key}'"):
        plot(rows, out)
    assert not out.exists()


def test_accuracy_plots_refuse_duplicates_and_all_missing(tmp_path):
    rows = k_rows()
    rows.append(dict(rows[0]))
    with pytest.raises(ValueError, match="more than one row"):
        plot_accuracy_vs_k(rows, tmp_path / "dup.png")
    blank = [dict(r, acc_best_epoch=None, acc_final=math.nan) for r in k_rows()]
    with pytest.raises(ValueError, match="missing"):
        plot_accuracy_vs_k(blank, tmp_path / "blank.png")
    with pytest.raises(ValueError, match="sequence of mappings"):
        plot_accuracy_vs_depth(depth_rows()[0], tmp_path / "one.png")
    assert list(tmp_path.iterdir()) == []


# -- collapsed configurations and training curves -----------------------------------------------
def test_collapsed_configurations_are_flagged_only_when_present(tmp_path):
    rows = [dict(r, collapsed=0) for r in depth_rows()]
    assert COLLAPSED_LABEL not in plot_accuracy_vs_depth(rows, tmp_path / "a.png")
    rows[-1]["collapsed"] = 3
    assert plot_accuracy_vs_depth(rows, tmp_path / "b.png")[-1] == COLLAPSED_LABEL
    k = [dict(r, collapsed=(2 if r["k"] == 4 else 0)) for r in k_rows()]
    assert plot_accuracy_vs_k(k, tmp_path / "k.png") == [BEST, FINAL, PAPER, COLLAPSED_LABEL]
    assert_png(tmp_path / "b.png")
    with pytest.raises(ValueError, match="collapsed must be >= 0"):
        plot_accuracy_vs_k([dict(r, collapsed=-1) for r in k_rows()], tmp_path / "c.png")


# -- what the graph figures draw ------------------------------------------------------------------
def drawn_figures(monkeypatch, module) -> list:
    """The figures ``module`` saves, kept open for inspection (saved as usual)."""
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
