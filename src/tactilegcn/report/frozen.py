"""The frozen stages' results as the report reads them: the recipe search, the authors' protocol
(partial, 128 epochs), the paper's protocol in full, and the paper's figures at its budget.

These stages are long measurements that ``dvc repro`` never reruns (``frozen: true``). When they
ran, they wrote summaries from their MLflow runs (:mod:`tactilegcn.experiments.trials`) into
``results/``, which is committed; those files are the record the report renders, so it renders
the same on a fresh clone whose MLflow store never saw the runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.experiments.trials import RECIPE_KEYS, best_eligible, rank_recipes, read_trials
from tactilegcn.tracking.summaries import MissingRunError, read_json

SEARCH_STAGES = ("a", "a23", "b", "b23", "b1", "b1_23")  # results/recipe_search/<stage>
SEARCH_DIR = "recipe_search"
AUTHORS_DIR = "authors_protocol"
PROTOCOL_DIR = "paper_protocol"
BUDGET_DIR = "paper_budget"


@dataclass
class SearchResults:
    """Every trial of every stage of the recipe search that ran, and their ranking."""

    stages: dict[str, dict[str, Any]]  # stage -> its metrics.json
    trials: list[dict[str, Any]]  # all trials, each with "stage"
    ranked: list[dict[str, Any]] = field(default_factory=list)

    @property
    def winner(self) -> dict[str, Any]:
        """The best recipe that trained without collapse within the budget."""
        best = best_eligible(self.ranked)
        if best is None:
            raise MissingRunError("no recipe of the search trained without collapse in budget")
        return best

    @property
    def runs(self) -> int:
        return len(self.trials)


@dataclass
class AuthorsResults:
    """The authors'-protocol runs: one trial per learning rate, with per-epoch curves."""

    meta: dict[str, Any]
    trials: list[dict[str, Any]]
    curves: list[dict[str, Any]]


def load_search(results_dir: str | Path) -> SearchResults | None:
    """The recipe search's committed summaries, or None when the stage never ran."""
    root = Path(results_dir) / SEARCH_DIR
    present = [s for s in SEARCH_STAGES if (root / s / "trials.csv").is_file()]
    if not present:
        return None
    stages, trials = {}, []
    for stage in present:
        stages[stage] = read_json(root / stage / "metrics.json", "recipe_search")
        for row in read_trials([root / stage]):
            trials.append({**row, "stage": stage})
    return SearchResults(stages, trials, rank_recipes(trials))


def load_authors(results_dir: str | Path) -> AuthorsResults | None:
    """The authors'-protocol stage's committed summary, or None when it never ran."""
    root = Path(results_dir) / AUTHORS_DIR
    if not (root / "trials.csv").is_file():
        return None
    meta = read_json(root / "metrics.json", "authors_protocol")
    trials = read_trials([root])
    curves_path = root / "curves.csv"
    if not curves_path.is_file():
        raise MissingRunError(f"{curves_path}: the authors' protocol curves are missing")
    curves = pd.read_csv(curves_path).to_dict("records")
    return AuthorsResults(meta, trials, curves)


def recipe_mismatches(train: Mapping[str, Any], best: Mapping[str, Any]) -> list[str]:
    """Recipe keys where a train config (a profile) differs from the search's winner."""
    out = []
    for key in RECIPE_KEYS:
        ours, theirs = train.get(key), best.get(key)
        same = (
            ours == theirs
            if not isinstance(ours, int | float) or isinstance(ours, bool) or theirs is None
            else abs(float(ours) - float(theirs)) <= 1e-12 * max(1.0, abs(float(theirs)))
        )
        if not same:
            out.append(f"train.{key}: profile {ours!r}, search winner {theirs!r}")
    return out


@dataclass
class ProtocolResults:
    """The paper_protocol stage's summary (``metrics.json``), fold curves and per-epoch test
    accuracies of the test-epoch diagnostic."""

    meta: dict[str, Any]
    curves: pd.DataFrame
    test_epochs: pd.DataFrame


def load_protocol(results_dir: str | Path) -> ProtocolResults | None:
    """The paper_protocol stage's committed summary, or None when it never ran."""
    root = Path(results_dir) / PROTOCOL_DIR
    if not (root / "metrics.json").is_file():
        return None
    meta = read_json(root / "metrics.json", "paper_protocol")
    found = {}
    for name in ("fold_curves.csv.gz", "test_epochs.csv"):
        if not (root / name).is_file():
            raise MissingRunError(f"{root / name}: missing beside {root / 'metrics.json'}")
        found[name] = pd.read_csv(root / name)
    return ProtocolResults(meta, found["fold_curves.csv.gz"], found["test_epochs.csv"])


@dataclass
class BudgetResults:
    """The paper_budget stage's summary: one row per published point (done or pending) and the
    fold-models of the done ones (:mod:`tactilegcn.evaluation.paper_budget`)."""

    points: pd.DataFrame
    fold_models: pd.DataFrame
    # authors.csv: the authors' protocol at the points furthest from the paper
    authors: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=["point", "status"]))

    def done(self, figure: str) -> pd.DataFrame:
        p = self.points
        return p[(p["figure"] == figure) & (p["status"] == "done")]

    def pending(self, figure: str) -> list[str]:
        p = self.points
        return list(p[(p["figure"] == figure) & (p["status"] == "pending")]["point"])


def load_budget(results_dir: str | Path) -> BudgetResults | None:
    """The paper_budget stage's committed summary, or None when it never ran."""
    root = Path(results_dir) / BUDGET_DIR
    if not (root / "points.csv").is_file():
        return None
    points = pd.read_csv(root / "points.csv")
    path = root / "fold_models.csv"
    folds = pd.read_csv(path) if path.is_file() and path.stat().st_size > 1 else pd.DataFrame()
    path = root / "authors.csv"
    authors = pd.read_csv(path) if path.is_file() else pd.DataFrame(columns=["point", "status"])
    return BudgetResults(points, folds, authors)
