"""The per-epoch figures and the baselines' dot plot: what they draw, checked on the figure."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from tactilegcn.report import figures_baselines, figures_curves
from tactilegcn.report.figures_baselines import baseline_rows, plot_baselines
from tactilegcn.report.figures_curves import plot_learning_curves
from tests.test_figures import PAPER, assert_png, drawn_figures


def fold_rows(members: int, epochs: int, acc: float) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "member": m,
                "round": 0,
                "fold": m,
                "epoch": e,
                "val_acc": acc + 0.01 * m,
                "train_loss": 1.0 / e,
            }
            for m in range(members)
            for e in range(1, epochs + 1)
        ]
    )


def test_learning_curves_mean_and_every_fold(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_curves)
    curves = {"depth 5, k = 0": fold_rows(3, 4, 0.8), "depth 5, k = 23": fold_rows(2, 4, 0.7)}
    labels = plot_learning_curves(curves, tmp_path / "lc.png")
    assert labels == ["depth 5, k = 0 (3 fold-models)", "depth 5, k = 23 (2 fold-models)"]
    acc_ax, loss_ax = figs[0].axes
    lines = acc_ax.get_lines()
    assert len(lines) == 3 + 1 + 2 + 1  # per configuration: one thin line per fold, the mean
    mean_k0 = [ln for ln in lines if ln.get_label() == labels[0]][0]
    np.testing.assert_allclose(mean_k0.get_ydata(), 0.81)  # mean of 0.80, 0.81, 0.82
    mean_loss = [ln for ln in loss_ax.get_lines() if ln.get_label() == labels[1]][0]
    np.testing.assert_allclose(mean_loss.get_ydata(), [1, 1 / 2, 1 / 3, 1 / 4])
    with pytest.raises(ValueError, match="no configuration"):
        plot_learning_curves({}, tmp_path / "none.png")
    with pytest.raises(ValueError, match="train_loss"):
        plot_learning_curves({"x": fold_rows(1, 2, 0.5).drop(columns="train_loss")}, tmp_path)


def test_learning_curves_loss_on_a_log_axis(tmp_path, monkeypatch):
    out = tmp_path / "lc.png"
    plot_learning_curves({"a": fold_rows(2, 8, 0.8)}, out)
    assert_png(out)  # written by the module's own (atomic) save_png
    figs = drawn_figures(monkeypatch, figures_curves)
    plot_learning_curves({"a": fold_rows(2, 8, 0.8)}, tmp_path / "kept.png")
    acc_ax, loss_ax = figs[0].axes
    assert loss_ax.get_yscale() == "log" and acc_ax.get_yscale() == "linear"
    # the loss 1/e over epochs 1..8 spans 0.125..1: the log axis holds it with positive limits
    low, high = loss_ax.get_ylim()
    assert 0 < low <= 1 / 8 and high >= 1.0
    assert "log" in loss_ax.get_ylabel()


def test_learning_curves_reference_line_and_label(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_curves)
    curves = {"depth 5, k = 0": fold_rows(3, 4, 0.8)}
    labels = plot_learning_curves(curves, tmp_path / "a.png", reference=0.927)
    assert labels == ["depth 5, k = 0 (3 fold-models)", PAPER]  # the default label, last
    acc_ax, loss_ax = figs[0].axes
    dashed = [ln for ln in acc_ax.get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == 1 and dashed[0].get_label() == PAPER
    assert list(dashed[0].get_ydata()) == [0.927, 0.927]  # horizontal, at the reference
    assert list(dashed[0].get_xdata()) == [0, 1]  # across the whole axis (axes coordinates)
    assert not [ln for ln in loss_ax.get_lines() if ln.get_linestyle() == "--"]
    # one legend (beside the loss axis) for both: the configurations, then the reference
    legend = loss_ax.get_legend()
    assert [t.get_text() for t in legend.get_texts()] == labels
    assert legend.legend_handles[-1].get_linestyle() == "--"
    # a label of one's own; no reference, no line and no label
    labels = plot_learning_curves(curves, tmp_path / "b.png", 0.9, reference_label="target")
    assert labels[-1] == "target"
    assert [t.get_text() for t in figs[1].axes[1].get_legend().get_texts()] == labels
    labels = plot_learning_curves(curves, tmp_path / "c.png")
    assert labels == ["depth 5, k = 0 (3 fold-models)"]
    assert not [ln for ln in figs[2].axes[0].get_lines() if ln.get_linestyle() == "--"]


def baselines() -> SimpleNamespace:
    test = {
        f"test/{g}/{k}": v
        for g in ("all", "palm_down", "palm_45", "palm_side")
        for k, v in (("acc", 0.75), ("acc_ci_low", 0.7), ("acc_ci_high", 0.8))
    }
    return SimpleNamespace(
        run_ids={"logreg": "r1", "gcn": "r2"},
        metrics={
            "logreg": test,
            "gcn": {
                **test,
                "test/palm_45/acc": 0.55,
                "test/palm_45/acc_ci_low": 0.5,
                "test/palm_45/acc_ci_high": 0.6,
            },
        },
        details={
            "methods": {
                "logreg": {"cv_random_folds": [0.8, 0.9], "cv_grouped_folds": [0.7, 0.8, 0.9]},
                "gcn": {
                    "cv_random_folds": [0.85, 0.95],
                    "cv_grouped_folds": [0.6, 0.7, 0.8],
                    "cv_session_folds": [0.6, 0.8],
                },
            }
        },
    )


def test_baselines_dot_plot_with_intervals(tmp_path, monkeypatch):
    rows = baseline_rows(baselines())
    assert rows[1]["cv"]["cv_session"] == [0.6, 0.8] and "cv_session" not in rows[0]["cv"]
    assert rows[1]["test"]["palm_45"] == (0.55, 0.5, 0.6)
    figs = drawn_figures(monkeypatch, figures_baselines)
    assert plot_baselines(rows, tmp_path / "b.png", paper_cv=0.927) == ["logreg", "gcn"]
    cv, test_all, per_orientation = figs[0].axes
    for ax in (cv, test_all, per_orientation):
        assert ax.get_xlim() == (0.4, 1.0)
        assert "0.4" in ax.get_xlabel()
        chance = [ln for ln in ax.get_lines() if ln.get_label() == "chance (0.5)"]
        assert list(chance[0].get_xdata()) == [0.5, 0.5]
    legend = [t.get_text() for t in cv.get_legend().get_texts()]
    assert legend[:3] == [
        "random folds (n = 2 folds)",
        "object-grouped folds (n = 3 folds)",
        "session-grouped folds (n = 2 folds)",
    ]
    # the grouped-CV error bar of logreg: mean 0.8 ± SD 0.1 (sample SD of 0.7, 0.8, 0.9)
    grouped_bars = cv.collections[1].get_segments()
    (x0, _), (x1, _) = grouped_bars[0]
    assert (x0, x1) == pytest.approx((0.7, 0.9))
    # the per-orientation panel: palm_down, palm_45, palm_side, each its own series
    names = [t.get_text() for t in per_orientation.get_legend().get_texts()]
    assert names[:3] == ["palm_down", "palm_45", "palm_side"]
    with pytest.raises(ValueError, match="no methods"):
        plot_baselines([], tmp_path / "none.png")
    rows[0]["test"]["all"] = (0.9, 0.7, 0.8)
    with pytest.raises(ValueError, match="logreg all: 0.9 is outside its interval"):
        plot_baselines(rows, tmp_path / "bad.png")
