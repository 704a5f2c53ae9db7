"""The report's statistics against scipy/sklearn and hand counts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as st

from tactilegcn.evaluation import scoring
from tactilegcn.evaluation.stats import (
    mcnemar_exact,
    object_bootstrap_ci,
    oneway_anova,
    paired_folds,
    paired_object_bootstrap,
    spearman,
    verdict,
)


def clustered_test_set(orientations=("palm_down", "palm_45")):
    """Orientations x 5 objects x 20 grasps; one object of palm_down is wrong on every grasp,
    the other objects on 2 of 20 (hand-made)."""
    y, pred, objects, orient = [], [], [], []
    for o in orientations:
        for j in range(5):
            obj = f"o{j}"
            labels = np.array([0, 1] * 10)
            right = np.ones(20, bool)
            if o == "palm_down" and obj == "o0":
                right[:] = False
            else:
                right[:2] = False
            y += labels.tolist()
            pred += np.where(right, labels, 1 - labels).tolist()
            objects += [obj] * 20
            orient += [o] * 20
    return np.array(y), np.array(pred), np.array(objects), np.array(orient)


def test_object_bootstrap_is_wider_than_the_grasp_bootstrap_when_one_object_fails():
    y, pred, objects, orient = clustered_test_set()
    obj = object_bootstrap_ci(y, pred, objects, orient, n_boot=2000, seed=3)["acc"]
    grasp = scoring.bootstrap_ci(y, pred, n_boot=2000, seed=3)["acc"]
    observed = (y == pred).mean()  # (9 * 18 + 0) / 200 = 0.81
    assert observed == pytest.approx(0.81)
    assert obj[0] <= observed <= obj[1] and grasp[0] <= observed <= grasp[1]
    assert obj[1] - obj[0] > 1.5 * (grasp[1] - grasp[0])


def test_object_bootstrap_draws_objects_within_each_orientation():
    # one object per orientation: every resample is both objects, so the interval is a point;
    # a bootstrap pooling the orientations could draw one object twice
    y = np.array([1, 1, 0, 0, 1, 0])
    pred = np.array([1, 0, 0, 0, 1, 1])
    orient = np.array(["palm_down"] * 4 + ["palm_45"] * 2)
    objects = np.array(["cup"] * 4 + ["cup"] * 2)  # the same name in two orientations: 2 clusters
    ci = object_bootstrap_ci(y, pred, objects, orient, n_boot=200, seed=0)
    hand = {"acc": 4 / 6, "precision": 2 / 3, "recall": 2 / 3, "f1": 2 / 3}  # tp 2, fp 1, fn 1
    for key, value in hand.items():
        assert ci[key] == pytest.approx([value, value]), key
    assert scoring.score(y, pred)["precision"] == pytest.approx(hand["precision"])


def test_object_bootstrap_is_determined_by_its_seed():
    rng = np.random.default_rng(0)  # 3 orientations x 10 objects of 7-13 grasps, random errors
    sizes = rng.integers(7, 14, size=30)
    objects = np.repeat([f"o{i % 10}" for i in range(30)], sizes)
    orient = np.repeat(np.array(["palm_down", "palm_side", "palm_45"]).repeat(10), sizes)
    y = rng.integers(0, 2, size=len(objects))
    pred = np.where(rng.random(len(y)) < 0.75, y, 1 - y)
    a = object_bootstrap_ci(y, pred, objects, orient, n_boot=300, seed=5)
    assert a == object_bootstrap_ci(y, pred, objects, orient, n_boot=300, seed=5)
    assert a != object_bootstrap_ci(y, pred, objects, orient, n_boot=300, seed=6)
    assert object_bootstrap_ci(y, y, objects, orient, 50, 0)["acc"] == [1.0, 1.0]


def test_paired_bootstrap_of_identical_predictions_is_a_tie():
    y, pred, objects, orient = clustered_test_set()
    res = paired_object_bootstrap(y, pred, pred, objects, orient, n_boot=500, seed=1)
    assert res["diff"] == 0.0 and res["p"] == 1.0 and res["ci95"] == [0.0, 0.0]
    assert res["n_objects"] == 10 and res["n"] == 200


def test_paired_bootstrap_of_a_model_better_on_every_object():
    y, pred, objects, orient = clustered_test_set()
    res = paired_object_bootstrap(y, y, pred, objects, orient, n_boot=500, seed=1)
    assert res["diff"] == pytest.approx(1 - 0.81)
    assert res["p"] == 0.0  # every resampled difference is above 0
    assert 0 < res["ci95"][0] < res["diff"] < res["ci95"][1]
    flipped = paired_object_bootstrap(y, pred, y, objects, orient, n_boot=500, seed=1)
    assert flipped["diff"] == pytest.approx(-res["diff"]) and flipped["p"] == 0.0


def test_mcnemar_exact_on_known_discordant_counts():
    y = np.zeros(20, int)
    a = np.zeros(20, int)
    b = np.zeros(20, int)
    b[:7] = 1  # A right, B wrong: 7 grasps
    a[7:9] = 1  # B right, A wrong: 2 grasps
    a[9:12] = b[9:12] = 1  # both wrong: 3, concordant
    res = mcnemar_exact(y, a, b)
    assert (res["a_only"], res["b_only"]) == (7, 2)
    # two-sided exact: 2 * P(X >= 7), X ~ Bin(9, 1/2) = 2 * (36 + 9 + 1) / 512
    assert res["p"] == pytest.approx(92 / 512)
    assert mcnemar_exact(y, a, a)["p"] == 1.0


def test_paired_folds_against_scipy_and_a_hand_sign_test():
    a = [0.90, 0.88, 0.91, 0.85, 0.87]
    b = [0.89, 0.86, 0.90, 0.86, 0.87]
    res = paired_folds(a, b)
    assert (res["wins"], res["losses"], res["ties"], res["n"]) == (3, 1, 1, 5)
    assert res["diff"] == pytest.approx(0.006)
    assert res["sd"] == pytest.approx(np.std(np.subtract(a, b), ddof=1))
    assert res["t_p"] == pytest.approx(st.ttest_rel(a, b).pvalue)
    assert res["sign_p"] == pytest.approx(10 / 16)  # 2 * P(X >= 3), X ~ Bin(4, 1/2)
    same = paired_folds(a, a)
    assert same["sign_p"] == 1.0 and same["t_p"] == 1.0
    assert paired_folds([1.0, 0.75, 0.5], [0.5, 0.25, 0.0])["t_p"] == 0.0  # every fold +0.5
    with pytest.raises(ValueError, match="equal-length"):
        paired_folds(a, b[:3])


def test_oneway_anova_against_a_hand_computation():
    res = oneway_anova({1: [1.0, 2.0, 3.0], 2: [4.0, 5.0, 6.0]})
    # SSB = 3 * 1.5**2 * 2 = 13.5 on 1 df; SSW = 2 + 2 = 4 on 4 df: F = 13.5
    assert res["F"] == pytest.approx(13.5)
    assert res["p"] == pytest.approx(st.f.sf(13.5, 1, 4))
    assert res["n"] == {1: 3, 2: 3}


def test_spearman_against_scipy():
    x, y = [1, 2, 3, 4, 5], [2, 1, 4, 3, 5]
    res = spearman(x, y)
    assert res["rho"] == pytest.approx(1 - 6 * 4 / (5 * 24))  # sum d^2 = 4
    assert res["p"] == pytest.approx(st.spearmanr(x, y).pvalue) and res["n"] == 5


def test_verdict_names_a_winner_only_when_significant():
    assert verdict(0.01, 0.05, "A", "B", "McNemar", 100) == (
        "A beats B by 0.050 (McNemar, n = 100, p = 0.010)."
    )
    assert verdict(0.01, -0.05, "A", "B", "McNemar", 100).startswith("B beats A by 0.050")
    tie = verdict(0.2, 0.05, "A", "B", "paired t-test", "10 folds")
    assert (
        tie
        == "A and B tie (within noise): difference +0.050 (paired t-test, n = 10 folds, p = 0.200)."
    )
    assert "tie (within noise)" in verdict(float("nan"), 0.1, "A", "B", "t", 3)
    assert "p < 0.002" in verdict(0.0, 0.1, "A", "B", "bootstrap", 20, floor=1 / 500)


def test_object_bootstrap_matches_a_loop_over_resampled_objects():
    from sklearn.metrics import f1_score, precision_score, recall_score

    rng = np.random.default_rng(4)
    sizes = rng.integers(5, 12, size=8)
    objects = np.repeat([f"o{i}" for i in range(8)], sizes)
    orient = np.repeat(np.array(["palm_45"] * 3 + ["palm_down"] * 5), sizes)
    y = rng.integers(0, 2, size=len(objects))
    pred = np.where(rng.random(len(y)) < 0.7, y, 1 - y)
    ci = object_bootstrap_ci(y, pred, objects, orient, n_boot=200, seed=9)
    # the same draws: per orientation (sorted by name) its objects' indices, with replacement
    draws = np.random.default_rng(9)
    names = {o: sorted(set(objects[orient == o])) for o in ("palm_45", "palm_down")}
    picks = {o: draws.integers(0, len(n), size=(200, len(n))) for o, n in names.items()}
    by_loop = {"acc": [], "precision": [], "recall": [], "f1": []}
    for b in range(200):
        rows = np.concatenate([
            np.flatnonzero((orient == o) & (objects == names[o][j])) for o in names
            for j in picks[o][b]
        ])  # fmt: skip
        t, p = y[rows], pred[rows]
        by_loop["acc"].append((t == p).mean())
        by_loop["precision"].append(precision_score(t, p, zero_division=0))
        by_loop["recall"].append(recall_score(t, p, zero_division=0))
        by_loop["f1"].append(f1_score(t, p, zero_division=0))
    for key, values in by_loop.items():
        np.testing.assert_allclose(ci[key], np.percentile(values, [2.5, 97.5]), atol=1e-12)


def test_test_scores_give_object_intervals():
    y, pred, objects, orient = clustered_test_set(("palm_down", "palm_side", "palm_45"))
    out = scoring.test_scores(y, pred, orient, objects, n_boot=500, seed=2)
    assert out["all"]["ci95"] == object_bootstrap_ci(y, pred, objects, orient, 500, 2)
    grasp = scoring.bootstrap_ci(y, pred, 500, 2)["acc"]
    assert np.diff(out["all"]["ci95"]["acc"])[0] > np.diff(grasp)[0]
    assert out["palm_45"]["n"] == 100 and out["palm_45"]["ci95"]["acc"] == pytest.approx([0.9, 0.9])
