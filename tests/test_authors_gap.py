"""The recipe or the data/code: which points are furthest from the paper, and what the authors'
protocol there says (hand-made sweeps, values chosen so each rule's case is known by hand)."""

from __future__ import annotations

import pandas as pd
import pytest

from tactilegcn.report.authors_gap import (
    Distance,
    authors_bullet,
    authors_table,
    distances,
    furthest,
    share_closed,
    verdict,
)
from tactilegcn.report.sweep_data import Sweep


def sweep(xs, best) -> Sweep:
    frame = pd.DataFrame({"x": xs, "acc_best_epoch": best})
    return Sweep("x", "x", frame, None, None, [])


PAPER = {0: 0.927, 1: 0.862, 19: 0.595}


def test_the_paper_budget_replaces_the_laptop_where_done():
    laptop = sweep([0, 1, 19], [0.891, 0.904, 0.757])
    budget = sweep([0], [0.912])
    found = distances(laptop, budget, PAPER)
    assert [(d.x, d.ours, d.budget) for d in found] == [
        (0, 0.912, "paper's budget"),
        (1, 0.904, "laptop budget"),
        (19, 0.757, "laptop budget"),
    ]
    assert furthest(found).x == 19  # +0.162
    assert distances(laptop, None, {1: 0.862})[0].diff == pytest.approx(0.042)
    # a tie goes to the lower value
    tie = [Distance(3, 0.9, 0.85, "b"), Distance(1, 0.8, 0.85, "b")]
    assert furthest(tie).x == 1 and furthest([]) is None


@pytest.mark.parametrize(
    "authors, ours, expected",
    [
        (0.605, 0.757, "the recipe"),  # within 0.015 of the paper's 0.595
        (0.70, 0.757, "not the recipe"),  # above the paper, as ours is
        (0.55, 0.757, "the recipe, and more"),  # below the paper, ours above
        (0.877, 0.912, "not the recipe"),  # the headline: both below the paper's 0.927
    ],
)
def test_verdict(authors, ours, expected):
    paper = 0.927 if ours == 0.912 else 0.595
    assert verdict(authors, ours, paper, 0.015) == expected


@pytest.mark.parametrize(
    "authors, ours, paper, expected",
    [
        (0.692, 0.757, 0.595, 0.065 / 0.162),  # k = 19: 40 % of the way from ours to the paper
        (0.865, 0.907, 0.862, 0.042 / 0.045),  # depth 2: almost all of it
        (0.550, 0.757, 0.595, 0.207 / 0.162),  # past the paper: more than all of it
        (0.877, 0.912, 0.927, -0.035 / 0.015),  # further from the paper than ours
        (0.800, 0.800, 0.800, None),  # ours on the paper: nothing to close
    ],
)
def test_share_closed(authors, ours, paper, expected):
    got = share_closed(authors, ours, paper)
    assert got == (None if expected is None else pytest.approx(expected))


AUTHORS_RUN = {"batch_size": 1, "lr": 0.0001, "scaling": "none", "epochs": 512, "rounds": 1,
               "folds": 5}  # fmt: skip


def test_table_and_bullet_name_each_point_and_the_furthest_now():
    found = {
        "depth": [Distance(2, 0.907, 0.862, "paper's budget"), Distance(5, 0.912, 0.927, "p")],
        "k": [Distance(19, 0.757, 0.595, "laptop budget")],
    }
    authors = pd.DataFrame(
        [
            {"point": "depth2-k0", "depth": 2, "k": 0, "status": "done", "acc_best_epoch": 0.87,
             "acc_best_epoch_sd": 0.01, "acc_final": 0.86, "collapsed": 0, "members": 5,
             **AUTHORS_RUN},
            {"point": "depth5-k19", "depth": 5, "k": 19, "status": "pending"},
        ]
    )  # fmt: skip
    table = authors_table(authors, found, 0.015)
    assert list(table["point"]) == ["depth2-k0", "depth5-k19"]
    first = table.iloc[0]
    assert (first["paper"], first["ours_best_epoch"]) == (0.862, 0.907)
    assert first["verdict"] == "the recipe"  # |0.87 - 0.862| = 0.008 <= 0.015
    assert first["authors_collapsed"] == "0/5"
    text = authors_bullet(table, found)
    assert "depth2-k0: 0.870 ± 0.010 against the paper's 0.862 and our 0.907" in text
    assert first["share_closed"] == pytest.approx(0.037 / 0.045)
    assert "**the recipe** (closes 82 % of our distance)" in text
    assert "depth5-k19 pending" in text
    assert "protocol (batch 1, raw readings, lr 1e-4, 512 epochs, 1 x 5 folds; best" in text
    # furthest now: depth 2 (+0.045) and k = 19 (+0.162), both listed
    assert "depth 2 (+0.045, paper's budget; listed)" in text
    assert "k = 19 (+0.162, laptop budget; listed)" in text
    del found["k"][0]
    found["k"].append(Distance(23, 0.723, 0.613, "laptop budget"))
    assert "k = 23 (+0.110, laptop budget; not listed)" in authors_bullet(table, found)


def test_the_bullet_spells_what_each_run_ran():
    """The protocol comes from each run's own row; runs that differ are named one by one."""
    found = {"depth": [Distance(2, 0.907, 0.862, "p"), Distance(5, 0.912, 0.927, "p")], "k": []}
    done = {"status": "done", "k": 0, "acc_best_epoch": 0.87, "acc_best_epoch_sd": 0.01,
            "acc_final": 0.86, "collapsed": 0, "members": 5}  # fmt: skip
    authors = pd.DataFrame(
        [
            {"point": "depth2-k0", "depth": 2, **done, **AUTHORS_RUN},
            {"point": "depth5-k0", "depth": 5, **done, **AUTHORS_RUN, "lr": 0.01,
             "scaling": "minmax"},
        ]
    )  # fmt: skip
    text = authors_bullet(authors_table(authors, found, 0.015), found)
    assert (
        "(the runs differ: depth2-k0: batch 1, raw readings, lr 1e-4, 512 epochs, 1 x 5 folds; "
        "depth5-k0: batch 1, `minmax` scaling, lr 0.01, 512 epochs, 1 x 5 folds;" in text
    )
    assert "batch 1, raw readings" not in authors_bullet(
        authors_table(authors.iloc[1:], found, 0.015), found
    )
