"""The report's verdicts on small hand-made inputs with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from tactilegcn.report.collect import BaselineResults
from tactilegcn.report.frames import baselines_frame, cross_orientation_frame
from tactilegcn.report.sections import lr01_glorot_collapses
from tactilegcn.report.sections_beyond import baselines_section
from tactilegcn.report.verdicts import (
    cross_orientation_sentence,
    depth_optimum,
    fold_spread,
    graph_comparisons,
    k1_vs_k0,
    load_predictions,
    protocol_agreement,
    protocol_sentence,
    spread_label,
)


def point(depth, k, folds):
    return {"depth": depth, "k": k, "acc_final": float(np.mean(folds)), "acc_final_std": 0.5,
            "acc_best_epoch_std": 0.5, "fold_round": [0] * 5 + [1] * 5, "fold_final": folds,
            "fold_best": [f + 0.01 for f in folds]}  # fmt: skip


NOISE = [0.01, -0.02, 0.015, -0.005, 0.0, 0.02, -0.01, 0.005, -0.015, 0.01]


def test_a_flat_depth_curve_names_no_optimum():
    # the same accuracies up to a reshuffle of the noise: no depth differs
    points = [point(d, 0, [0.88 + NOISE[(i + d) % 10] for i in range(10)]) for d in (1, 2, 3)]
    res = depth_optimum(points)
    groups = [p["fold_final"] for p in points]
    assert res["F"] == pytest.approx(st.f_oneway(*groups).statistic)
    assert res["F"] == pytest.approx(0.0, abs=1e-9)  # equal means: no between-depth variance
    assert res["optimum"] is None and res["within_noise"] == [1, 2, 3]
    assert res["n_per_depth"] == 10


def test_a_clear_depth_optimum_is_named():
    points = [point(d, 0, [acc + n for n in NOISE]) for d, acc in ((1, 0.80), (2, 0.90))]
    res = depth_optimum(points)
    assert res["significant"] and res["optimum"] == 2 and res["within_noise"] == [2]
    assert depth_optimum([{**p, "fold_final": []} for p in points]) is None


def test_spread_is_the_sd_over_fold_models():
    p = point(5, 0, [0.88 + n for n in NOISE])
    (q,) = fold_spread([p])
    assert q["acc_final_std"] == pytest.approx(np.std(p["fold_final"], ddof=1))
    assert spread_label([p], 2) == "SD over n = 10 fold-models (2 round(s) × 5 folds)"
    assert spread_label([{"depth": 1}], 2).startswith("SD of n = 2 round means")


def test_k1_against_k0_pairs_the_same_folds():
    k0 = [0.88 + n for n in NOISE]
    k1 = [a + 0.01 for a in k0]
    k1[0] -= 0.02  # k = 1 loses one fold
    res = k1_vs_k0([point(5, 0, k0), point(5, 1, k1)])
    assert (res["wins"], res["losses"], res["n"]) == (9, 1, 10)
    assert res["t_p"] == pytest.approx(st.ttest_rel(k1, k0).pvalue)
    assert res["sign_p"] == pytest.approx(2 * 11 / 1024)  # 2 * P(X >= 9), X ~ Bin(10, 1/2)


def test_protocol_agreement_is_spearman_per_protocol():
    per_method = {
        f"m{i}": {"cv_random": r, "cv_grouped": g, "test_all": t}
        for i, (r, g, t) in enumerate(
            [(0.9, 0.70, 0.71), (0.8, 0.72, 0.73), (0.85, 0.74, 0.72), (0.95, 0.76, 0.75)]
        )
    }
    frame = protocol_agreement(per_method)
    assert list(frame["protocol"]) == ["cv_random", "cv_grouped"]  # no cv_session given
    test = [m["test_all"] for m in per_method.values()]
    for row in frame.itertuples():
        ref = st.spearmanr([m[row.protocol] for m in per_method.values()], test)
        assert row.spearman_rho == pytest.approx(ref.statistic) and row.p == pytest.approx(
            ref.pvalue
        )
        assert row.n == 4
    text = protocol_sentence(frame)
    assert "`cv_grouped` cannot rank methods for the test (Spearman rho = 0.80, n = 4" in text


def predictions_csv(tmp_path):
    """3 orientations x 4 objects x 10 grasps: gcn right on all, no-edges wrong on 2 grasps of
    every object (24 discordant grasps, all for gcn), complete right on all but 1 grasp."""
    rows = []
    for o in ("palm_down", "palm_side", "palm_45"):
        for j in range(4):
            for g in range(10):
                y = g % 2
                no_edges = y if g >= 2 else 1 - y
                complete = 1 - y if not rows else y
                rows.append({"grasp": len(rows), "orientation": o, "object": f"obj{j}",
                             "slipped": y, "pred:gcn": y, "pred:gcn_no_edges": no_edges,
                             "pred:gcn_complete": complete, "p:gcn": 0.9})  # fmt: skip
    path = tmp_path / "baselines" / "test_predictions.csv"
    path.parent.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(path, index=False)
    return tmp_path


def test_graph_comparisons_on_a_synthetic_predictions_file(tmp_path):
    assert load_predictions(tmp_path) is None
    preds = load_predictions(predictions_csv(tmp_path))
    no_edges, complete = graph_comparisons(preds, n_boot=400, seed=0)
    assert no_edges["b"] == "gcn_no_edges" and no_edges["bootstrap"]["diff"] == pytest.approx(0.2)
    assert no_edges["bootstrap"]["p"] == 0.0 and no_edges["bootstrap"]["n_objects"] == 12
    assert no_edges["mcnemar"]["a_only"] == 24 and no_edges["mcnemar"]["p"] == pytest.approx(
        2 * 0.5**24
    )
    assert (complete["mcnemar"]["a_only"], complete["mcnemar"]["b_only"]) == (1, 0)
    assert complete["mcnemar"]["p"] == 1.0  # one discordant grasp: two-sided p of 1 of 1


def fake_baselines():
    methods = ("logreg", "gcn_no_edges", "gcn_complete", "gcn")
    metrics, details = {}, {}
    for i, m in enumerate(methods):
        entry = {"cv_random": 0.9 - 0.01 * i, "cv_grouped": 0.75 + 0.01 * i}
        for g, acc in (("palm_down", 0.70), ("palm_45", 0.75), ("palm_side", 0.72), ("all", 0.73)):
            for key in ("acc", "precision", "recall", "f1"):
                entry[f"test/{g}/{key}"] = acc + 0.01 * i
                entry[f"test/{g}/{key}_ci_low"] = acc - 0.05
                entry[f"test/{g}/{key}_ci_high"] = acc + 0.05
        for o, acc in (("palm_down", 0.52), ("palm_45", 0.60), ("palm_side", 0.48)):
            entry[f"cross/{o}"] = acc
        metrics[m] = entry
        details[m] = {"scaling": "zscore", "params": {}, "test": {g: {"confusion": [[1, 0], [0, 1]]}
                      for g in ("palm_down", "palm_45", "palm_side", "all")}}  # fmt: skip
    cfg = {
        "train_folds": 5,
        "selection_seed": 1,
        "rounds": 1,
        "bootstrap": 400,
        "seeds": 5,
        "scalings": ["zscore", "per_session"],
    }
    return BaselineResults("p" * 32, {m: m for m in methods}, {"config": cfg, "methods": details},
                           metrics)  # fmt: skip


def test_cross_orientation_sentence_compares_with_the_own_orientation_test():
    b = fake_baselines()
    cross = cross_orientation_frame(b)
    own = {
        m: {o: b.metrics[m][f"test/{o}/acc"] for o in ("palm_down", "palm_45")} for m in b.run_ids
    }
    text = cross_orientation_sentence(cross, own)
    # 12 cells; near chance (0.4-0.6): 0.52, 0.60, 0.48 per method; 8 compared, all below
    assert text.startswith("12 of 12 held-out accuracies are within 0.1 of chance (0.5); 8 of 8")
    assert 'the paper\'s "robust to novel orientations" is not supported' in text
    own["gcn"]["palm_45"] = 0.55  # one held-out value above its own-orientation test
    assert "not supported" not in cross_orientation_sentence(cross, own)


def test_baselines_section_renders_the_verdicts(tmp_path):
    b = fake_baselines()
    frame = baselines_frame(b)
    assert [c for c in frame.columns if c.startswith("test_")][:3] == [
        "test_palm_down", "test_palm_45", "test_palm_side"
    ]  # fmt: skip
    missing = "\n".join(baselines_section(b, frame))
    assert "Not available (run the baselines stage)" in missing
    assert "predate the object bootstrap" in missing
    preds = load_predictions(predictions_csv(tmp_path))
    text = "\n".join(baselines_section(b, frame, predictions=preds, seed=0))
    assert (
        "). The hand-made graph beats no edges by 0.200 (paired object bootstrap, n = 12 objects, "
        "120 grasps, p < 0.0025)." in text
    )
    assert "(exact McNemar, 24 : 0 discordant grasps, n = 120, p = 1.2e-07)" in text
    assert "The hand-made graph and the complete graph (k = 23) tie (within noise)" in text
    assert "over test objects within each orientation (n = 10 objects per orientation)" in text
    assert "| cv_grouped | " in text and "cannot rank methods for the test" in text
    assert "within 0.1 of chance" in text


def test_lr01_glorot_collapses_are_counted_per_scaling():
    trials = [
        {"lr": 0.01, "init": "glorot", "scaling": "zscore", "collapsed": 0},
        {"lr": 0.01, "init": "glorot", "scaling": "zscore", "collapsed": 0},
        {"lr": 0.01, "init": "glorot", "scaling": "none", "collapsed": 3},
        {"lr": 0.01, "init": "kaiming", "scaling": "none", "collapsed": 2},
        {"lr": 0.001, "init": "glorot", "scaling": "minmax", "collapsed": 5},
    ]
    assert lr01_glorot_collapses(trials) == {"none": (1, 1), "zscore": (0, 2)}


def test_session_cv_is_ranked_against_the_test_over_every_method_and_scaling():
    from scipy import stats as st

    b = fake_baselines()
    cv, test = [], []
    for i, m in enumerate(b.run_ids):
        b.metrics[m]["cv_session"] = 0.6 + 0.02 * i
        for j, s in enumerate(("zscore", "per_session")):
            c, t = 0.6 + 0.05 * j + 0.01 * i, 0.7 + 0.04 * j - 0.002 * i * i
            b.metrics[m][f"scaling/{s}/cv_session"] = c
            b.metrics[m][f"scaling/{s}/test/all/acc"] = t
            cv.append(c)
            test.append(t)
    text = "\n".join(baselines_section(b, baselines_frame(b)))
    rho = st.spearmanr(cv, test).statistic
    assert f"Spearman rho = {rho:.2f}, n = 8 (method, scaling) pairs" in text
    assert "| cv_session | " in text  # session CV in the per-method rank table too
