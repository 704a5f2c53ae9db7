"""The test-set diagnostics: prediction files, ECE, AUC and their three figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tactilegcn.report import figures_test
from tactilegcn.report.figures_test import (
    CHAMPION,
    calibration_size_summary,
    expected_calibration_error,
    plot_calibration_size,
    plot_reliability,
    plot_test_roc,
    read_test_predictions,
    reliability_bins,
    scores_by_orientation,
)
from tests.test_figures import assert_png, drawn_figures


def test_ece_against_a_hand_computation():
    # bins of width 0.1: [0.05] -> |0 - 0.05|; [0.15] -> |1 - 0.15|; [0.95, 1.0] -> |0.5 - 0.975|
    ece = expected_calibration_error([0, 1, 1, 0], [0.05, 0.15, 0.95, 1.0])
    assert ece == pytest.approx(0.25 * 0.05 + 0.25 * 0.85 + 0.5 * 0.475)  # 0.4625
    assert expected_calibration_error([0, 1], [0.0, 1.0]) == 0.0  # certain and right
    assert expected_calibration_error([1, 1], [0.0, 0.0]) == 1.0  # certain and wrong
    # two bins: [0.3, 0.4] fall in the first, [0.6, 0.9] in the second
    assert expected_calibration_error([0, 1, 1, 1], [0.3, 0.4, 0.6, 0.9], bins=2) == (
        pytest.approx(0.5 * abs(0.5 - 0.35) + 0.5 * abs(1.0 - 0.75))
    )
    with pytest.raises(ValueError, match="as many labels"):
        expected_calibration_error([0, 1], [0.5])
    bins = reliability_bins([0, 1, 1, 0], [0.05, 0.15, 0.95, 1.0])
    assert bins.index.tolist() == [0, 1, 9] and bins["n"].tolist() == [1, 1, 2]
    assert bins.loc[9, "rate"] == 0.5 and bins.loc[9, "mean_p"] == pytest.approx(0.975)


def write_predictions(tmp_path):
    """Four grasps per orientation; the champion and two baselines (one without p)."""
    rows = []
    for o in ("palm_side", "palm_down", "palm_45"):
        for i, (y, p) in enumerate(zip((0, 0, 1, 1), (0.1, 0.4, 0.35, 0.8), strict=True)):
            rows.append(
                {
                    "grasp": len(rows),
                    "orientation": o,
                    "object": f"o{i}",
                    "slipped": y,
                    "p_slip": p,
                    "pred": int(p > 0.5),
                }
            )
    gen = pd.DataFrame(rows)
    gen.to_csv(tmp_path / "gen.csv", index=False)
    base = gen[["grasp", "orientation", "object", "slipped"]].copy()
    base["pred:logreg"], base["p:logreg"] = gen["slipped"], gen["slipped"] * 0.8 + 0.1
    base["pred:svm_rbf"] = 1  # a method without probabilities
    base.to_csv(tmp_path / "base.csv", index=False)
    return tmp_path / "gen.csv", tmp_path / "base.csv"


def test_scores_per_model_and_orientation(tmp_path):
    frames = read_test_predictions(*write_predictions(tmp_path))
    assert list(frames) == [CHAMPION, "logreg", "svm_rbf"]
    table = scores_by_orientation(frames)
    assert list(table[CHAMPION]) == ["palm_down", "palm_45", "palm_side"]
    champion = table[CHAMPION]["palm_45"]
    assert champion["auc"] == pytest.approx(0.75)  # 3 of the 4 (slip, stable) pairs ranked right
    assert champion["acc"] == pytest.approx(0.75)  # predictions 0, 0, 0, 1
    # one grasp per bin: 0.1 -> |0 - 0.1|, 0.35 -> |1 - 0.35|, 0.4 -> |0 - 0.4|, 0.8 -> |1 - 0.8|
    assert champion["ece"] == pytest.approx(0.25 * (0.1 + 0.65 + 0.4 + 0.2))
    assert table["logreg"]["palm_down"] == pytest.approx({"auc": 1.0, "ece": 0.1, "acc": 1.0})
    svm = table["svm_rbf"]["palm_side"]
    assert math.isnan(svm["auc"]) and math.isnan(svm["ece"]) and svm["acc"] == 0.5


def test_prediction_files_are_checked(tmp_path):
    gen, base = write_predictions(tmp_path)
    pd.read_csv(gen).drop(columns="p_slip").to_csv(tmp_path / "no_p.csv", index=False)
    with pytest.raises(ValueError, match=r"no_p.csv: lacks the column\(s\) \['p_slip'\]"):
        read_test_predictions(tmp_path / "no_p.csv")
    pd.read_csv(gen).assign(orientation="palm_up").to_csv(tmp_path / "up.csv", index=False)
    with pytest.raises(ValueError, match="unknown orientation"):
        read_test_predictions(tmp_path / "up.csv")
    pd.read_csv(base).assign(**{"p:logreg": 1.5}).to_csv(tmp_path / "p.csv", index=False)
    with pytest.raises(ValueError, match=r"p:logreg must lie in \[0, 1\]"):
        read_test_predictions(None, tmp_path / "p.csv")


def test_roc_and_reliability_figures(tmp_path, monkeypatch):
    frames = read_test_predictions(*write_predictions(tmp_path))
    labels = plot_test_roc(frames, tmp_path / "roc.png")
    assert_png(tmp_path / "roc.png")
    # one panel per orientation, the models with probabilities only, AUC in the legend
    assert labels[:2] == [f"palm_down: {CHAMPION} (AUC 0.750)", "palm_down: logreg (AUC 1.000)"]
    assert len(labels) == 6 and not any("svm_rbf" in label for label in labels)
    figs = drawn_figures(monkeypatch, figures_test)
    labels = plot_reliability(frames, tmp_path / "rel.png")
    assert labels[0].startswith(f"palm_down: {CHAMPION} (ECE 0.33")
    top = figs[0].axes[0]
    champion = [ln for ln in top.get_lines() if ln.get_label().startswith(CHAMPION)][0]
    np.testing.assert_allclose(champion.get_xdata(), [0.1, 0.35, 0.4, 0.8])  # mean p per bin
    np.testing.assert_allclose(champion.get_ydata(), [0, 1, 0, 1])  # slip rate per bin
    only_pred = {"svm_rbf": frames["svm_rbf"]}
    with pytest.raises(ValueError, match="no model with probabilities"):
        plot_test_roc(only_pred, tmp_path / "x.png")


def test_calibration_size_median_and_spread(tmp_path):
    rows = [
        {"n": n, "draw": d, "orientation": o, "acc": acc}
        for o in ("palm_side", "palm_down")
        for n, accs in ((10, (0.6, 0.7, 0.9)), (5, (0.5, 0.55, 0.8)))
        for d, acc in enumerate(accs)
    ]
    rows += [{"n": "all", "draw": 0, "orientation": o, "acc": 0.95} for o in ("palm_down",)]
    pd.DataFrame(rows).to_csv(tmp_path / "cal.csv", index=False)
    summary = calibration_size_summary(pd.read_csv(tmp_path / "cal.csv", dtype={"n": str}))
    down = summary[summary["orientation"] == "palm_down"]
    assert down["n"].tolist() == ["5", "10", "all"]  # by size, "all" last
    assert down["median"].tolist() == pytest.approx([0.55, 0.7, 0.95])
    assert down["low"].tolist() == pytest.approx([0.5, 0.6, 0.95])
    assert down["high"].tolist() == pytest.approx([0.8, 0.9, 0.95])
    assert down["draws"].tolist() == [3, 3, 1]
    out = tmp_path / "cal.png"
    assert plot_calibration_size(tmp_path / "cal.csv", out) == ["palm_down", "palm_side"]
    assert_png(out)
    with pytest.raises(ValueError, match=r"lacks the column\(s\) \['draw'\]"):
        calibration_size_summary(pd.DataFrame(rows).drop(columns="draw"))
