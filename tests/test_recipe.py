"""The committed training recipe is the one the committed recipe search chose."""

from __future__ import annotations

import pytest

from tactilegcn.config.compose import compose_config
from tactilegcn.experiments.trials import RECIPE_KEYS
from tactilegcn.report.frozen import load_search, recipe_mismatches


def test_base_recipe_is_the_search_winner(repo_root):
    search = load_search(repo_root / "results")
    if search is None:
        pytest.fail(
            "results/recipe_search/ is missing: the recipe search's record must be committed"
        )
    base = compose_config(repo_root / "conf", ["train=base"])["train"]
    assert recipe_mismatches(base, search.winner) == []
    # the winner trained without collapse at every depth it was tried at
    assert search.winner["eligible"] and search.winner["collapsed"] == 0
    # and every stage the stage definition runs has its summary
    assert set(search.stages) == {"a", "a23", "b", "b23", "b1", "b1_23"}
    # the probes: depth 5 and 10 at k = 0, depth 5 on the complete graph
    assert search.winner["probes"] == "d5/k0 d10/k0 d5/k23"
    for stage, meta in search.stages.items():
        assert meta["sweep"] == f"recipe_search_{stage}"
        assert meta["runs"] == sum(t["stage"] == stage for t in search.trials)
        assert {t["cv"] for t in search.trials} == {"grouped"}  # never the reported folds


def test_recipe_mismatches_compares_numbers_as_numbers():
    best = {k: None for k in RECIPE_KEYS} | {"lr": 0.003, "batch_size": 64, "scaling": "zscore"}
    train = dict(best) | {"lr": 3e-3}
    assert recipe_mismatches(train, best) == []
    assert recipe_mismatches(train | {"batch_size": 32}, best) == [
        "train.batch_size: profile 32, search winner 64"
    ]
