"""The champion across families: its candidates, rule and leave-one-session-out scores, against
hand-built cases whose answers are known."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tactilegcn.config.views import ConfigError
from tactilegcn.evaluation.families import (
    Member,
    candidate_sessions,
    candidates_of,
    choose,
    members_of,
    shared_statistic,
    validate,
)
from tactilegcn.evaluation.stats import session_mean_draws
from tactilegcn.training.folds import Fold

CLASSIC = {"name": "lr", "classical": "logreg", "params": {"C": 1.0}, "scaling": "per_session"}


def test_members_and_candidates_follow_the_spec_in_order():
    spec = {
        "members": [CLASSIC, {"name": "gcn", "family": "gcn"}],
        "ensembles": [["gcn", "lr"], ["lr", "gcn"]],  # one ensemble, twice: listed once
    }
    members = members_of(spec, "per_session_grasp")
    assert [(m.name, m.scaling, m.family, m.method) for m in members] == [
        ("lr", "per_session", None, "logreg"),
        ("gcn", "per_session_grasp", "gcn", None),
    ]
    assert candidates_of(spec, members) == [("lr",), ("gcn",), ("lr", "gcn")]


@pytest.mark.parametrize(
    ("members", "ensembles", "needle"),
    [
        ([{"name": "x", "family": "gcn", "classical": "logreg"}], [], "exactly one"),
        ([{"name": "x"}], [], "exactly one"),
        ([{**CLASSIC, "classical": "xgboost"}], [], "classical"),
        ([CLASSIC, CLASSIC], [], "members[1].name"),
        ([{**CLASSIC, "name": "a+b"}], [], "members[0].name"),
        ([], [], "at least one"),
        ([CLASSIC], [["lr", "nope"]], "ensembles[0]"),
        ([CLASSIC], [["lr", "lr"]], "ensembles[0]"),
    ],
)
def test_a_bad_spec_names_its_entry(members, ensembles, needle):
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        spec = {"members": members, "ensembles": ensembles}
        candidates_of(spec, members_of(spec, "per_session"))


def test_statistics_must_be_shared_to_share_a_calibration():
    mean_sd = Member("a", "per_session")
    robust = Member("b", "per_session_grasp_robust")
    free = Member("c", "zscore")
    assert shared_statistic([mean_sd, free]) == "mean_sd"
    assert shared_statistic([free]) is None
    assert shared_statistic([mean_sd, robust]) is False


def row(members, loso, eligible=True):
    return {"members": members, "loso": loso, "eligible": eligible}


def test_the_rule_prefers_the_simplest_near_tie():
    order = ["lr", "gb", "gcn"]
    table = [row(["lr"], 0.80), row(["gcn"], 0.84), row(["gb", "gcn"], 0.843), row(["gb"], 0.838)]
    assert choose(table, 0.005, order) == 3  # gb: one member, within 0.005 of 0.843
    assert choose(table, 0.001, order) == 2  # only the best is near enough
    # two single members tie: the one listed earlier
    assert choose([row(["gcn"], 0.8), row(["gb"], 0.8)], 0.0, order) == 1
    # an ineligible candidate never wins, however high
    assert choose([row(["lr"], 0.7), row(["gb", "gcn"], 0.9, False)], 0.0, order) == 0
    with pytest.raises(ValueError, match="no eligible"):
        choose([row(["gb", "gcn"], 0.9, False)], 0.0, order)


def test_session_mean_draws_against_hand_values():
    sessions = np.array(["a"] * 4 + ["b"] * 4 + ["c"] * 4)
    objects = np.array(["o1", "o2", "o3", "o4"] * 3)
    right = np.stack([np.ones(12), sessions == "a"])
    draws = session_mean_draws(right, sessions, objects, 500, 0)
    assert draws.shape == (2, 500)
    assert np.allclose(draws[0], 1.0)  # always right
    assert np.allclose(draws[1], 1 / 3)  # right on one whole file of three, whatever is drawn


def fake_train():
    """Two sessions of 4 grasps each; labels 0, 1, 0, 1 in each; objects o1..o4 in both."""
    labels = np.array([0, 1, 0, 1, 0, 1, 0, 1])
    return SimpleNamespace(
        readings=torch.zeros(8, 24, 3),
        labels=torch.from_numpy(labels),
        objects=["o1", "o2", "o3", "o4"] * 2,
        sessions=["s1"] * 4 + ["s2"] * 4,
    )


def constant(p):
    return lambda x, stats: np.asarray(p, dtype=float)


def test_validate_scores_candidates_and_places_the_gcn():
    train = fake_train()
    folds = [
        Fold(0, 0, np.arange(4, 8), np.arange(0, 4)),  # s1 held out
        Fold(0, 1, np.arange(0, 4), np.arange(4, 8)),  # s2 held out
    ]
    members = [
        Member("lr", "per_session", method="logreg"),
        Member("gcn", "per_session", family="gcn"),
    ]
    right, wrong = [0.1, 0.9, 0.2, 0.8], [0.9, 0.1, 0.8, 0.2]
    held = {
        "lr": [("s1", constant(right)), ("s2", constant(right))],  # every grasp right
        "gcn": [("s1", constant(right)), ("s2", constant(wrong))],  # s2 all wrong
    }
    spec = {"tie_margin": 0.0, "bootstrap": 200}
    record = validate(train, folds, members, held, [("lr",), ("gcn",), ("lr", "gcn")], spec, 0)
    table = {r["name"]: r for r in record["candidates"]}
    assert table["lr"]["loso_folds"] == [1.0, 1.0] and table["gcn"]["loso_folds"] == [1.0, 0.0]
    # the ensemble on s2: mean probability 0.5 everywhere, so "stable": right on labels 0 only
    assert table["lr+gcn"]["loso_folds"] == [1.0, 0.5]
    assert table["lr+gcn"]["loso"] == pytest.approx(0.75)
    assert record["winner"] == "lr" and record["loso"] == 1.0 and record["ci95"] == [1.0, 1.0]
    assert record["vs_gcn"]["diff"] == pytest.approx(0.5)
    lo, hi = record["vs_gcn"]["ci95"]
    assert lo == hi == pytest.approx(0.5)  # s2's accuracy is 0 or 1 on any draw of objects


def test_an_ensembles_held_out_sessions_vote_by_mean_probability():
    train = fake_train()
    folds = [Fold(0, 0, np.arange(4, 8), np.arange(0, 4))]
    members = [Member("a", "per_session", method="logreg"), Member("b", "zscore", method="logreg")]
    held = {
        "a": [("s1", constant([0.9, 0.9, 0.0, 0.4]))],
        "b": [("s1", constant([0.0, 0.3, 0.0, 0.8]))],
    }
    (session,) = candidate_sessions(train, folds, members, held)
    assert session.name == "s1" and session.scaling == "per_session"  # the calibrating member's
    assert list(session.predict(train.readings[:4], None)) == [0, 1, 0, 1]  # means .45 .6 0 .6
    assert session.accuracy(None) == 1.0
