"""The report's figures render to PNG files, plot the expected series and refuse bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.report.figures_graphs import (
    _undirected_pairs,
    plot_sample_graphs,
    plot_tactile_graph_3d,
)
from tactilegcn.report.figures_results import (
    COLLAPSED_LABEL,
    plot_accuracy_vs_depth,
    plot_accuracy_vs_k,
    plot_training_curves,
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


def test_training_curves(tmp_path):
    curves = [{"run_id": r, "epoch": e, "val_acc": 0.5 + 0.1 * e} for r in "ab" for e in (1, 2)]
    out = tmp_path / "curves.png"
    assert plot_training_curves(curves, {"a": "lr 0.01", "b": "lr 1e-4"}, out, "t", 0.927) == [
        "lr 0.01",
        "lr 1e-4",
        PAPER,
    ]
    assert_png(out)
    with pytest.raises(ValueError, match="no curve for run c"):
        plot_training_curves(curves, {"c": "x"}, tmp_path / "x.png", "t")
