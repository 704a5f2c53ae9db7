"""The model-family sections' verdicts on hand-made results whose answers are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.stats as st

from tactilegcn.report.sections_models import (
    families_section,
    oversmoothing,
    oversmoothing_section,
    oversmoothing_sentences,
)

FOLDS = 10


def points(accs: dict[int, list[float]], depth: int = 5) -> list[dict]:
    return [
        {
            "depth": depth,
            "k": k,
            "fold_final": list(v),
            "fold_round": [i // 5 for i in range(FOLDS)],
        }
        for k, v in accs.items()
    ]


def noisy(mean: float, seed: int) -> list[float]:
    return list(mean + np.random.default_rng(seed).normal(0, 0.005, FOLDS))


def test_gin_flat_where_the_gcn_falls_is_over_smoothing(tmp_path):
    gcn = points({0: noisy(0.89, 0), 5: noisy(0.85, 1), 23: noisy(0.72, 2)})
    gin = points({0: noisy(0.88, 3), 5: noisy(0.88, 4), 23: noisy(0.875, 5)})
    res = oversmoothing(gcn, gin)
    assert list(res["table"]["k"]) == [0, 5, 23] and (res["low"], res["high"]) == (0, 23)
    # the difference in differences against scipy's paired t-test on the same folds
    d_gin = np.subtract(gin[2]["fold_final"], gin[0]["fold_final"])
    d_gcn = np.subtract(gcn[2]["fold_final"], gcn[0]["fold_final"])
    assert res["did"]["t_p"] == pytest.approx(st.ttest_rel(d_gin, d_gcn).pvalue)
    assert res["did"]["diff"] == pytest.approx((d_gin - d_gcn).mean())
    text = " ".join(oversmoothing_sentences(res))
    assert "the drop with k is over-smoothing" in text
    # the single k where they differ are named, with the sign of GIN minus GCN
    assert "differ at k = 0 (-0.011" in text and "k = 5 (+0.028" in text
    assert "k = 23 (+0.155" in text and "they tie at" not in text
    lines, table = oversmoothing_section(gcn, gin, tmp_path)
    assert (tmp_path / "gin_vs_gcn_k.png").stat().st_size > 0 and len(table) == 3
    assert lines[0] == "## Over-smoothing? GIN against the GCN over k"


def test_gin_falling_as_the_gcn_does_is_the_graphs_not_the_averaging():
    gcn = points({0: noisy(0.89, 0), 23: noisy(0.72, 2)})
    gin = points({0: noisy(0.88, 3), 23: noisy(0.71, 6)})
    text = " ".join(oversmoothing_sentences(oversmoothing(gcn, gin)))
    assert "a property of the dense tactile graphs" in text and "tie" in text


def test_no_common_ks_or_folds_means_no_section(tmp_path):
    gcn = points({0: noisy(0.89, 0), 23: noisy(0.72, 2)})
    assert oversmoothing(gcn, points({1: noisy(0.9, 1)})) is None
    assert oversmoothing_section(gcn, [], tmp_path) == ([], None)


def predictions_frame(right_gcn: np.ndarray, right_other: np.ndarray) -> pd.DataFrame:
    n = len(right_gcn)
    y = np.arange(n) % 2
    orient = np.array(["palm_down", "palm_45", "palm_side"])[np.arange(n) % 3]
    objects = np.array([f"obj{i % 30}" for i in range(n)])
    return pd.DataFrame(
        {
            "orientation": orient,
            "object": objects,
            "slipped": y,
            "pred:gcn": np.where(right_gcn, y, 1 - y),
            "pred:gin": np.where(right_other, y, 1 - y),
        }
    )


def metrics_of(acc: float) -> dict[str, float]:
    m = {"cv_random": 0.9, "cv_grouped": 0.85, "cv_session": 0.8}
    for g in ("palm_down", "palm_45", "palm_side", "all"):
        m[f"test/{g}/acc"] = acc
    m["test/all/acc_ci_low"], m["test/all/acc_ci_high"] = acc - 0.03, acc + 0.03
    return m


CONFIG = {"bootstrap": 500, "seeds": 5, "family_scalings": ["per_session"]}


def test_a_family_right_on_every_grasp_beats_the_gcn_and_an_equal_one_ties():
    n = 600
    rng = np.random.default_rng(0)
    gcn_right = rng.random(n) < 0.75
    details = {
        "gcn": {"scaling": "per_session"},
        "gin": {"scaling": "per_session", "model": {"target": "tactilegcn.models.gin.GIN"}},
    }
    metrics = {"gcn": metrics_of(0.75), "gin": metrics_of(1.0)}
    frame = predictions_frame(gcn_right, np.ones(n, bool))
    lines, table = families_section(metrics, details, frame, ["gin"], CONFIG, seed=0)
    assert table.loc[1, "class"] == "GIN" and table.loc[1, "minus_gcn"] == pytest.approx(
        1.0 - gcn_right.mean()
    )
    text = "\n".join(lines)
    assert "`gin` beats the GCN" in text and "Beyond noise: `gin`" in text
    # McNemar's discordant counts are the grasps only one of them gets right
    assert f"{int((~gcn_right).sum())} : 0 discordant" in text

    same = predictions_frame(gcn_right, gcn_right)
    lines, _ = families_section(metrics, details, same, ["gin"], CONFIG, seed=0)
    text = "\n".join(lines)
    assert "`gin` and the GCN tie" in text and "No family differs from the GCN" in text


def test_without_predictions_or_families_there_is_no_section():
    metrics = {"gcn": metrics_of(0.75)}
    assert families_section(metrics, {}, None, ["gin"], CONFIG, seed=0) == ([], None)
    assert families_section(metrics, {}, pd.DataFrame(), [], CONFIG, seed=0) == ([], None)
