"""The test-set diagnostics: prediction files, ECE, AUC and their three figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tactilegcn.report import figures_test
from tactilegcn.report.figures_test import (
    CHAMPION,
    RELIABILITY_MODELS,
    REPRODUCTION,
    ROC_MODELS,
    calibration_size_summary,
    expected_calibration_error,
    plot_calibration_size,
    plot_reliability,
    plot_test_roc,
    read_test_predictions,
    reliability_bins,
    scores_by_orientation,
    wilson_interval,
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


Z = 1.959964  # the normal's 97.5 % quantile


def wilson_by_hand(k: int, n: int, z: float = Z) -> tuple[float, float]:
    """The Wilson score interval as the two p with (k/n - p)^2 = z^2 p (1 - p) / n: the roots
    of (1 + z^2/n) p^2 - (2 k/n + z^2/n) p + (k/n)^2 = 0."""
    r = k / n
    a, b, c = 1 + z**2 / n, -(2 * r + z**2 / n), r**2
    disc = math.sqrt(b**2 - 4 * a * c)
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


def test_wilson_interval_against_the_closed_form():
    lo, hi = wilson_interval(3, 10)
    assert (float(lo), float(hi)) == pytest.approx(wilson_by_hand(3, 10), abs=1e-12)
    assert (float(lo), float(hi)) == pytest.approx((0.1078, 0.6032), abs=5e-5)
    # the same as scipy's Wilson interval of a binomial proportion
    from scipy.stats import binomtest

    ci = binomtest(3, 10).proportion_ci(confidence_level=0.95, method="wilson")
    assert (float(lo), float(hi)) == pytest.approx((ci.low, ci.high), abs=1e-7)
    # arrays in, arrays out; every interval brackets its rate and lies in [0, 1]
    k, n = np.array([0, 1, 3, 5, 10, 0, 1, 5]), np.array([10, 10, 10, 10, 10, 1, 1, 5])
    lo, hi = wilson_interval(k, n)
    assert lo.shape == hi.shape == (8,)
    expected = [wilson_by_hand(a, b) for a, b in zip(k, n, strict=True)]
    np.testing.assert_allclose(np.column_stack([lo, hi]), expected, atol=1e-12)
    # no successes: from 0 to (z^2/n) / (1 + z^2/n); all successes: from 1 / (1 + z^2/n) to 1
    lo, hi = wilson_interval([0, 10], [10, 10])
    assert lo[0] == pytest.approx(0, abs=1e-15) and hi[1] == pytest.approx(1, abs=1e-15)
    assert hi[0] == pytest.approx((Z**2 / 10) / (1 + Z**2 / 10))
    assert lo[1] == pytest.approx(1 / (1 + Z**2 / 10))


@pytest.mark.parametrize("n", [1, 5, 7, 10])
def test_wilson_interval_brackets_the_rate_within_0_and_1(n):
    # every count of successes, the ends (0 and n) included: lo <= k/n <= hi, 0 <= lo, hi <= 1
    k = np.arange(n + 1)
    lo, hi = wilson_interval(k, np.full(n + 1, n))
    rate = k / n
    # the counts of successes where a bound fails, none expected
    assert k[lo > rate].tolist() == []
    assert k[hi < rate].tolist() == []
    assert k[lo < 0].tolist() == []
    assert k[hi > 1].tolist() == []


def test_reliability_bins_carry_the_wilson_interval_of_each_bin():
    # bin 0: 0 of 1 slipped; bin 1: 1 of 1; bin 6: 2 of 3; bin 9: 1 of 2
    slipped = [0, 1, 1, 0, 1, 1, 0]
    p_slip = [0.05, 0.15, 0.61, 0.62, 0.65, 0.95, 1.0]
    bins = reliability_bins(slipped, p_slip)
    assert bins.columns.tolist() == ["mean_p", "rate", "n", "lo", "hi"]
    assert bins.index.tolist() == [0, 1, 6, 9] and bins["n"].tolist() == [1, 1, 3, 2]
    assert bins["rate"].tolist() == pytest.approx([0, 1, 2 / 3, 0.5])
    assert bins.loc[6, "mean_p"] == pytest.approx(0.62666667)
    for b, (k, n) in {0: (0, 1), 1: (1, 1), 6: (2, 3), 9: (1, 2)}.items():
        assert (bins.loc[b, "lo"], bins.loc[b, "hi"]) == pytest.approx(
            wilson_by_hand(k, n), abs=1e-12
        )
    assert (bins["lo"] <= bins["rate"]).all() and (bins["rate"] <= bins["hi"]).all()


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
    (champion,) = [c for c in top.containers if c.get_label().startswith(CHAMPION)]
    line, _, (bars,) = champion.lines
    xy = np.asarray(line.get_xydata(), dtype=np.float64)
    np.testing.assert_allclose(xy[:, 0], [0.1, 0.35, 0.4, 0.8])  # mean p per bin
    np.testing.assert_allclose(xy[:, 1], [0, 1, 0, 1])  # slip rate per bin
    # one grasp per bin: the Wilson interval of 0 of 1 and of 1 of 1
    no, yes = wilson_by_hand(0, 1), wilson_by_hand(1, 1)
    np.testing.assert_allclose(
        [(seg[0][1], seg[1][1]) for seg in bars.get_segments()], [no, yes, no, yes], atol=1e-12
    )
    only_pred = {"svm_rbf": frames["svm_rbf"]}
    with pytest.raises(ValueError, match="no model with probabilities"):
        plot_test_roc(only_pred, tmp_path / "x.png")


def test_reproduction_gcn_is_read_from_the_champion_file(tmp_path):
    gen, _ = write_predictions(tmp_path)
    frame = pd.read_csv(gen)
    frame["pred:reproduction"], frame["p:reproduction"] = 1 - frame["pred"], 0.5
    frame.to_csv(tmp_path / "with_repro.csv", index=False)
    frames = read_test_predictions(tmp_path / "with_repro.csv")
    assert REPRODUCTION == "reproduction GCN (z-score, k = 0)"
    assert list(frames) == [CHAMPION, REPRODUCTION]
    assert frames[REPRODUCTION]["pred"].tolist() == (1 - frame["pred"]).tolist()
    assert (frames[REPRODUCTION]["p_slip"] == 0.5).all()


def many_models(tmp_path) -> dict[str, pd.DataFrame]:
    """Eight models with probabilities, in this order; only some are drawn."""
    champion = read_test_predictions(write_predictions(tmp_path)[0])[CHAMPION]
    names = [
        "random_forest",
        CHAMPION,
        "svm_rbf",
        REPRODUCTION,
        "hist_gb",
        "logreg",
        "mlp",
        "tactile_cnn",
    ]
    return {m: champion.assign(p_slip=(champion["p_slip"] + 0.01 * i) % 1.0)
            for i, m in enumerate(names)}  # fmt: skip


def test_roc_draws_only_its_models(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_test)
    labels = plot_test_roc(many_models(tmp_path), tmp_path / "roc.png")
    drawn = [CHAMPION, REPRODUCTION, "hist_gb", "logreg", "tactile_cnn"]  # in the frames' order
    assert set(drawn) <= set(ROC_MODELS) and not {"random_forest", "svm_rbf", "mlp"} & set(
        ROC_MODELS
    )
    models = [label.split(": ", 1)[1].rsplit(" (AUC", 1)[0] for label in labels]
    assert models == drawn * 3  # three orientations
    # what the panels show: the chance line and one ROC curve per drawn model
    for ax in figs[0].axes:
        shown = [t.get_text().rsplit(" (AUC", 1)[0] for t in ax.get_legend().get_texts()]
        assert shown == ["chance", *drawn]


def test_reliability_draws_only_its_models(tmp_path, monkeypatch):
    figs = drawn_figures(monkeypatch, figures_test)
    labels = plot_reliability(many_models(tmp_path), tmp_path / "rel.png")
    drawn = [CHAMPION, REPRODUCTION, "logreg"]  # in the frames' order
    assert set(drawn) == set(RELIABILITY_MODELS)
    models = [label.split(": ", 1)[1].rsplit(" (ECE", 1)[0] for label in labels]
    assert models == drawn * 3
    tops = figs[0].axes[:3]  # the first row: one reliability diagram per orientation
    for ax in tops:
        assert [c.get_label().rsplit(" (ECE", 1)[0] for c in ax.containers] == drawn
    with pytest.raises(ValueError, match="no model with probabilities"):
        plot_reliability({"mlp": many_models(tmp_path)["mlp"]}, tmp_path / "x.png")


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
