"""The champion section's tables and sentences, on small inputs with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from tactilegcn.evaluation.stats import format_p, mcnemar_exact, paired_object_bootstrap
from tactilegcn.report import sections_champion as sc


def frame() -> pd.DataFrame:
    rows = []
    for o in ("palm_down", "palm_45", "palm_side"):
        for obj in ("cup", "box"):
            for i in range(4):
                slipped = i % 2
                pred = slipped if (obj == "cup" or i < 2) else 1 - slipped  # box: 2 of 4 right
                repro = slipped if o != "palm_side" else 0  # reproduction: all stable on side
                rows.append(
                    {"orientation": o, "object": obj, "slipped": slipped, "pred": pred,
                     "pred:reproduction": repro}
                )  # fmt: skip
    return pd.DataFrame(rows)


def test_per_object_accuracy_by_hand():
    table = sc.per_object_table(frame())
    assert (
        list(table["orientation"].astype(str))
        == ["palm_down"] * 2 + ["palm_45"] * 2 + ["palm_side"] * 2
    )
    side = table[table["orientation"] == "palm_side"].set_index("object")
    assert side.loc["cup", "champion"] == 1.0 and side.loc["box", "champion"] == 0.5
    assert side.loc["cup", "reproduction"] == 0.5  # 2 of 4 grasps are stable
    assert (table["grasps"] == 4).all() and (table["slip share"] == 0.5).all()


def test_paired_champion_is_mcnemar_on_the_same_grasps():
    f = frame()
    paired = sc.paired_champion(f, n_boot=200, seed=0)
    side = f[f["orientation"] == "palm_side"]
    expect = mcnemar_exact(side["slipped"], side["pred"], side["pred:reproduction"])
    assert paired["palm_side"]["mcnemar"] == expect
    # champion 6 of 8 right on palm_side, reproduction 4 of 8
    assert paired["palm_side"]["bootstrap"]["diff"] == pytest.approx(0.25)
    assert paired["all"]["bootstrap"]["n"] == 24 and paired["all"]["bootstrap"]["n_objects"] == 6


def test_selection_table_has_one_column_per_held_out_session():
    selection = {
        "candidates": [
            {"scaling": "zscore", "augment": "none", "k": 0, "epochs": 4, "cv_session": 0.6,
             "cv_session_folds": [0.5, 0.6, 0.7], "sessions": ["palm_down", "palm_side", "palm_45"],
             "collapsed": 1},
        ]
    }  # fmt: skip
    table = sc.selection_table(selection)
    assert list(table.columns) == [
        "scaling", "augment", "k", "epochs", "cv_session", "held_out_palm_down",
        "held_out_palm_side", "held_out_palm_45", "collapsed",
    ]  # fmt: skip
    assert table.iloc[0]["held_out_palm_side"] == 0.6
    assert table.iloc[0]["augment"] == "none"


def _cand(scaling, augment, k, folds):
    return {"scaling": scaling, "augment": augment, "k": k, "epochs": 4,
            "cv_session": sum(folds) / 3, "cv_session_folds": folds,
            "sessions": ["palm_down", "palm_side", "palm_45"], "collapsed": 0}  # fmt: skip


def test_the_augmentation_is_compared_fold_by_fold_with_the_same_recipe_without_it():
    selection = {
        "candidates": [
            _cand("zscore", "none", 0, [0.60, 0.70, 0.50]),
            _cand("zscore", "noise", 0, [0.62, 0.71, 0.55]),
            _cand("per_session", "none", 1, [0.80, 0.80, 0.80]),
            _cand("per_session", "noise", 1, [0.81, 0.79, 0.82]),
            _cand("per_grasp", "noise", 1, [0.9, 0.9, 0.9]),  # no partner: left out
        ]
    }
    effect = sc.augmentation_effect(selection)
    fold_diffs = [0.02, 0.01, 0.05, 0.01, -0.01, 0.02]  # by hand, pair by pair, fold by fold
    recipe_diffs = np.array([0.08 / 3, 0.02 / 3])  # each pair's mean over its 3 folds
    assert effect["n"] == 2 and effect["diff"] == pytest.approx(recipe_diffs.mean())
    assert (effect["wins"], effect["losses"]) == (2, 0)
    assert effect["folds"]["n"] == 6 and (effect["folds"]["wins"], effect["folds"]["losses"]) == (
        5,
        1,
    )
    assert effect["folds"]["diff"] == pytest.approx(sum(fold_diffs) / 6)
    # paired t by hand over the recipes: mean / (sd / sqrt(n)), two-sided, 1 degree of freedom
    t = recipe_diffs.mean() / (recipe_diffs.std(ddof=1) / np.sqrt(2))
    assert effect["t_p"] == pytest.approx(2 * st.t.sf(abs(t), 1), rel=1e-6)
    text = sc.augmentation_sentence(selection)
    assert "n = 2 recipes" in text and "on 5 of their 6 held-out folds, worse on 1" in text
    assert sc.augmentation_effect({"candidates": selection["candidates"][:1]}) is None


def _gen(accs: dict[str, float]) -> dict:
    def test(acc):
        return {g: {"n": 10, "acc": a, "acc_std": 0.0, "acc_per_seed": [a],
                    "ensemble": {"acc": a, "ci95": {"acc": [a - 0.1, a + 0.1]}}}
                for g, a in acc.items()}  # fmt: skip

    selection = {"protocol": "session", "rule": "r", "rounds": 1, "candidates": []}
    repro = test({g: 0.5 for g in accs})
    return {
        "depth": 5, "epochs": 4, "scaling": "zscore", "k": 0, "seeds": 1,
        "test": repro, "ensemble": {g: e["ensemble"] for g, e in repro.items()},
        "acc_per_seed": {g: e["acc_per_seed"] for g, e in repro.items()},
        "champion": {"scaling": "per_session", "k": 1, "epochs": 4, "seeds": 1,
                     "selection": selection,
                     "test": test(accs)},
    }  # fmt: skip


def test_the_target_sentence_says_what_was_reached(tmp_path):
    hit = {"palm_down": 0.8, "palm_45": 0.79, "palm_side": 0.85, "all": 0.83}
    text = "\n".join(sc.champion_section(_gen(hit), tmp_path, None, [], None, 100, 0))
    assert "all grasps 0.830 (reached); every orientation reached." in text
    miss = {**hit, "palm_45": 0.77, "all": 0.81}
    text = "\n".join(sc.champion_section(_gen(miss), tmp_path, None, [], None, 100, 0))
    assert "all grasps 0.810 (not reached); below on palm_45 (0.770)." in text


def test_ranking_or_threshold_names_the_largest_gap():
    scores = {
        "reproduction": {"palm_side": {"auc": 0.85, "ece": 0.3, "acc": 0.5}},
        "champion": {"palm_side": {"auc": 0.88, "ece": 0.05, "acc": 0.84}},
    }
    text = "\n".join(sc._diagnostics_lines(scores))
    assert "reproduction on palm_side (AUC 0.850, accuracy 0.500, ECE 0.300)" in text
    assert "it is the threshold" in text


def test_grouped_object_table_by_hand():
    f = pd.DataFrame(
        {"object": ["a"] * 4 + ["b"] * 2, "slipped": [0, 1, 0, 1, 1, 1],
         "pred:gcn": [0, 1, 1, 1, 0, 0], "pred:logreg": [0, 1, 0, 1, 1, 0]}
    )  # fmt: skip
    table = sc.grouped_object_table(f)
    assert list(table["object"]) == ["b", "a"]  # sorted by the GCN's accuracy
    assert list(table["gcn"]) == [0.0, 0.75] and list(table["logreg"]) == [0.5, 1.0]
    assert list(table["grasps"]) == [2, 4]


def test_champion_against_baselines_refuses_other_grasps():
    f = frame()
    base = f[["orientation", "object", "slipped"]].assign(**{"pred:logreg": f["slipped"]})
    table = sc.against_baselines(f, base, n_boot=200, seed=0)
    row = table.iloc[0]
    assert row["method"] == "logreg" and row["test_all"] == 1.0
    assert row["champion minus method [95 % CI]"].startswith("-0.250")  # 18 of 24 right
    boot = paired_object_bootstrap(
        f["slipped"].to_numpy(), f["pred"].to_numpy(), f["slipped"].to_numpy(),
        f["object"].to_numpy(), f["orientation"].to_numpy(), 200, 0,
    )  # fmt: skip
    assert row["p"] == format_p(boot["p"], floor=1 / 200).removeprefix("p = ").removeprefix("p ")
    assert row["verdict"] == ("logreg better" if boot["p"] < 0.05 else "tie")
    with pytest.raises(ValueError, match="same test grasps"):
        sc.against_baselines(f, base.assign(slipped=1 - base["slipped"]), 200, 0)
