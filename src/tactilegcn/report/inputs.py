"""Everything the report reads, loaded once before anything is written.

The runs of this pipeline run come back from MLflow (:mod:`tactilegcn.report.collect`: a run
missing from the store stops the report here, naming it); the frozen stages' records and the
per-grasp predictions come from ``results/`` (:mod:`tactilegcn.report.frozen`). The sections
(:mod:`tactilegcn.report.sections`) read only this object.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.config.views import data_config, tracking_config
from tactilegcn.data.drift import baseline_drift
from tactilegcn.report.collect import BaselineResults, collect, collect_baselines
from tactilegcn.report.frozen import (
    AuthorsResults,
    BudgetResults,
    ProtocolResults,
    SearchResults,
    load_authors,
    load_budget,
    load_protocol,
    load_search,
)
from tactilegcn.report.provenance import Provenance, provenance, run_experiment, run_link
from tactilegcn.report.tables import dataset_mismatches, dataset_table
from tactilegcn.report.test_history import scoring_history
from tactilegcn.tracking.store import tracking_uri
from tactilegcn.tracking.summaries import read_json


@dataclass(frozen=True)
class Settings:
    """The statistics' settings (``pipeline.statistics``, fixed before any number they judge)."""

    margin: float  # equivalence margin of the TOST
    tolerance: float  # "matches the paper" within this
    n_boot: int  # resamples of the object bootstrap
    seed: int
    mlflow_ui: str  # where run links point


@dataclass
class ReportInputs:
    """The report's inputs: the composed params, this run's results, the frozen records."""

    params: Mapping[str, Any]
    profile: str
    sweeps: dict[str, dict[str, Any]]  # stage -> points (with fold-models), parent run id
    generalization: dict[str, Any]  # collected from MLflow (collect()["generalization"])
    gen_metrics: dict[str, Any]  # results/generalization/metrics.json
    gen_predictions: pd.DataFrame | None  # results/generalization/test_predictions.csv
    calibration_size: pd.DataFrame | None
    calibration_loso: pd.DataFrame | None  # results/generalization/calibration_loso.csv
    baselines: BaselineResults | None
    base_predictions: pd.DataFrame | None  # results/baselines/test_predictions.csv
    grouped_predictions: pd.DataFrame | None  # results/baselines/cv_grouped_predictions.csv
    search: SearchResults | None
    authors: AuthorsResults | None
    protocol: ProtocolResults | None
    budget: BudgetResults | None
    dataset: pd.DataFrame
    dataset_mismatches: list[str]
    drift: dict[str, float]
    history: pd.DataFrame
    settings: Settings
    provenance: Provenance
    out: Path

    @property
    def results(self) -> Path:
        return Path(self.params["pipeline"]["results_dir"])

    @property
    def tables(self) -> Path:
        return self.out / "tables"

    @property
    def figures(self) -> Path:
        return self.out / "figures"

    def link(self, run_id: str) -> str:
        uri = tracking_uri(tracking_config(self.params["tracking"]))
        return run_link(run_id, self.settings.mlflow_ui, run_experiment(uri, run_id))

    def sweep_parent(self, stage: str) -> str | None:
        """A pipeline sweep's parent run id (its configurations nested under it), if it ran."""
        return self.sweeps[stage]["parent_run_id"] if stage in self.sweeps else None

    def run_note(self, run_id: str | None, what: str = "run") -> str:
        """``; run [`abcd1234`](...)`` to append inside brackets; empty without a run id."""
        return f"; {what} {self.link(run_id)}" if run_id else ""

    @property
    def train(self) -> Mapping[str, Any]:
        return self.params["train"]

    def points(self, stage: str) -> list[dict[str, Any]]:
        return self.sweeps[stage]["points"] if stage in self.sweeps else []


def _csv(path: Path, **kwargs: Any) -> pd.DataFrame | None:
    return pd.read_csv(path, **kwargs) if path.is_file() else None


def load_inputs(params: Mapping[str, Any]) -> ReportInputs:
    """Read every input of the report (MLflow first: a missing run fails before any file)."""
    found = collect(params)
    results = Path(params["pipeline"]["results_dir"])
    stats = params["pipeline"]["statistics"]
    data = data_config(params)
    dataset = dataset_table(data)
    return ReportInputs(
        params=params,
        profile=found["profile"],
        sweeps=found["sweeps"],
        generalization=found["generalization"],
        gen_metrics=read_json(results / "generalization" / "metrics.json", "generalization"),
        gen_predictions=_csv(results / "generalization" / "test_predictions.csv"),
        calibration_size=_csv(
            results / "generalization" / "calibration_size.csv", dtype={"n": str}
        ),
        calibration_loso=_csv(
            results / "generalization" / "calibration_loso.csv", dtype={"n": str}
        ),
        baselines=collect_baselines(params),
        base_predictions=_csv(results / "baselines" / "test_predictions.csv"),
        grouped_predictions=_csv(results / "baselines" / "cv_grouped_predictions.csv"),
        search=load_search(results),
        authors=load_authors(results),
        protocol=load_protocol(results),
        budget=load_budget(results),
        dataset=dataset,
        dataset_mismatches=dataset_mismatches(dataset),
        drift=baseline_drift(data),
        history=scoring_history(results),
        settings=Settings(
            margin=float(stats["equivalence_margin"]),
            tolerance=float(stats["paper_tolerance"]),
            n_boot=int(params["pipeline"]["generalization"]["bootstrap"]),
            seed=int(params["train"]["seed"]),
            mlflow_ui=str(stats["mlflow_ui"]),
        ),
        provenance=provenance(),
        out=Path(params["pipeline"]["report_dir"]),
    )
