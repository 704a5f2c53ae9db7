"""The frozen stages' results as the report reads them: the recipe search, the authors' protocol.

Both stages are long measurements that ``dvc repro`` never reruns (``frozen: true``). When they
ran, their sweeps wrote summaries from their MLflow runs (:mod:`tactilegcn.tracking.trials`) into
``results/``, which is committed; those files are the record the report renders, so it renders
the same on a fresh clone whose MLflow store never saw the runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tactilegcn.tracking.summaries import MissingRunError, read_json
from tactilegcn.tracking.trials import RECIPE_KEYS, best_eligible, rank_recipes, read_trials

SEARCH_STAGES = ("a", "a23", "b", "b23", "b1", "b1_23")  # results/recipe_search/<stage>
SEARCH_DIR = "recipe_search"
AUTHORS_DIR = "authors_protocol"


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
    import pandas as pd  # lazy: pandas only for tables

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
