"""The test-set statistics against scipy/sklearn, hand counts and a loop over resampled objects."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as st

from tactilegcn.evaluation import scoring
from tactilegcn.evaluation.stats import (
    mcnemar_exact,
    object_bootstrap_ci,
    paired_object_bootstrap,
    spearman,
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
    obj = object_bootstrap_ci(y, pred, objects, n_boot=2000, seed=3)["acc"]
    grasp = scoring.bootstrap_ci(y, pred, n_boot=2000, seed=3)["acc"]
    observed = (y == pred).mean()  # (9 * 18 + 0) / 200 = 0.81
    assert observed == pytest.approx(0.81)
    assert obj[0] <= observed <= obj[1] and grasp[0] <= observed <= grasp[1]
    assert obj[1] - obj[0] > 1.5 * (grasp[1] - grasp[0])


def test_object_bootstrap_resamples_physical_objects_across_files():
    # one object recorded in two files: every resample is that object with all 6 grasps, so the
    # interval is a point; a bootstrap over object x file cells could draw one file twice
    y = np.array([1, 1, 0, 0, 1, 0])
    pred = np.array([1, 0, 0, 0, 1, 1])
    objects = np.array(["cup"] * 6)  # palm_down rows 0-3, palm_45 rows 4-5
    ci = object_bootstrap_ci(y, pred, objects, n_boot=200, seed=0)
    hand = {"acc": 4 / 6, "precision": 2 / 3, "recall": 2 / 3, "f1": 2 / 3}  # tp 2, fp 1, fn 1
    for key, value in hand.items():
        assert ci[key] == pytest.approx([value, value]), key
    assert scoring.score(y, pred)["precision"] == pytest.approx(hand["precision"])


def test_the_three_files_of_an_object_are_drawn_together():
    # 2 objects x 2 files: "a" is right in both files, "b" wrong in both. Drawing physical
    # objects, a resample's accuracy is 0, 1/2 or 1 (never 1/4 or 3/4, which drawing the four
    # object x file cells independently gives)
    y = np.zeros(40, int)
    pred = np.r_[np.zeros(10), np.ones(10), np.zeros(10), np.ones(10)].astype(int)
    objects = np.repeat(["a", "b", "a", "b"], 10)
    draws = []
    for seed in range(40):
        lo, hi = object_bootstrap_ci(y, pred, objects, n_boot=1, seed=seed)["acc"]
        draws.append(lo)
    assert set(np.round(draws, 6)) <= {0.0, 0.5, 1.0} and len(set(np.round(draws, 6))) == 3


def test_object_bootstrap_is_determined_by_its_seed():
    rng = np.random.default_rng(0)  # 3 orientations x 10 objects of 7-13 grasps, random errors
    sizes = rng.integers(7, 14, size=30)
    objects = np.repeat([f"o{i % 10}" for i in range(30)], sizes)
    y = rng.integers(0, 2, size=len(objects))
    pred = np.where(rng.random(len(y)) < 0.75, y, 1 - y)
    a = object_bootstrap_ci(y, pred, objects, n_boot=300, seed=5)
    assert a == object_bootstrap_ci(y, pred, objects, n_boot=300, seed=5)
    assert a != object_bootstrap_ci(y, pred, objects, n_boot=300, seed=6)
    assert object_bootstrap_ci(y, y, objects, 50, 0)["acc"] == [1.0, 1.0]


def test_paired_bootstrap_of_identical_predictions_is_a_tie():
    y, pred, objects, orient = clustered_test_set()
    res = paired_object_bootstrap(y, pred, pred, objects, n_boot=500, seed=1)
    assert res["diff"] == 0.0 and res["p"] == 1.0 and res["ci95"] == [0.0, 0.0]
    assert res["n_objects"] == 5 and res["n"] == 200  # 5 objects, each in both files


def test_paired_bootstrap_of_a_model_better_on_every_object():
    y, pred, objects, orient = clustered_test_set()
    res = paired_object_bootstrap(y, y, pred, objects, n_boot=500, seed=1)
    assert res["diff"] == pytest.approx(1 - 0.81)
    assert res["p"] == 0.0  # every resampled difference is above 0
    assert 0 < res["ci95"][0] < res["diff"] < res["ci95"][1]
    flipped = paired_object_bootstrap(y, pred, y, objects, n_boot=500, seed=1)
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


def test_spearman_against_scipy():
    x, y = [1, 2, 3, 4, 5], [2, 1, 4, 3, 5]
    res = spearman(x, y)
    assert res["rho"] == pytest.approx(1 - 6 * 4 / (5 * 24))  # sum d^2 = 4
    assert res["p"] == pytest.approx(st.spearmanr(x, y).pvalue) and res["n"] == 5


def test_object_bootstrap_matches_a_loop_over_resampled_objects():
    from sklearn.metrics import f1_score, precision_score, recall_score

    rng = np.random.default_rng(4)
    sizes = rng.integers(5, 12, size=16)  # 8 objects x 2 files
    objects = np.repeat([f"o{i % 8}" for i in range(16)], sizes)
    y = rng.integers(0, 2, size=len(objects))
    pred = np.where(rng.random(len(y)) < 0.7, y, 1 - y)
    ci = object_bootstrap_ci(y, pred, objects, n_boot=200, seed=9)
    # the same draws: 8 object indices (sorted by name) with replacement, all their grasps
    draws = np.random.default_rng(9)
    names = sorted(set(objects))
    picks = draws.integers(0, len(names), size=(200, len(names)))
    by_loop = {"acc": [], "precision": [], "recall": [], "f1": []}
    for b in range(200):
        rows = np.concatenate([np.flatnonzero(objects == names[j]) for j in picks[b]])
        t, p = y[rows], pred[rows]
        by_loop["acc"].append((t == p).mean())
        by_loop["precision"].append(precision_score(t, p, zero_division=0))
        by_loop["recall"].append(recall_score(t, p, zero_division=0))
        by_loop["f1"].append(f1_score(t, p, zero_division=0))
    for key, values in by_loop.items():
        np.testing.assert_allclose(ci[key], np.percentile(values, [2.5, 97.5]), atol=1e-12)


def test_paired_bootstrap_equivalence_is_the_larger_one_sided_share():
    y, pred, objects, _ = clustered_test_set()
    same = paired_object_bootstrap(y, pred, pred, objects, n_boot=300, seed=2, margin=0.02)
    assert same["p_equivalence"] == 0.0  # every resampled difference is 0, inside +-0.02
    better = paired_object_bootstrap(y, y, pred, objects, n_boot=300, seed=2, margin=0.02)
    # A is right everywhere, B wrong on 19 % of grasps: no resample is within +0.02
    assert better["p_equivalence"] == 1.0
    loose = paired_object_bootstrap(y, y, pred, objects, n_boot=300, seed=2, margin=0.5)
    assert loose["p_equivalence"] == 0.0  # every resampled difference is below 0.5


def test_test_scores_give_object_intervals():
    y, pred, objects, orient = clustered_test_set(("palm_down", "palm_side", "palm_45"))
    out = scoring.test_scores(y, pred, orient, objects, n_boot=500, seed=2)
    assert out["all"]["ci95"] == object_bootstrap_ci(y, pred, objects, 500, 2)
    grasp = scoring.bootstrap_ci(y, pred, 500, 2)["acc"]
    assert np.diff(out["all"]["ci95"]["acc"])[0] > np.diff(grasp)[0]
    assert out["palm_45"]["n"] == 100 and out["palm_45"]["ci95"]["acc"] == pytest.approx([0.9, 0.9])
