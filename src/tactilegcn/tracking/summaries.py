"""Reading runs back from MLflow, and the small per-stage results files DVC tracks.

A training stage writes ``{results_dir}/{stage}/metrics.json`` naming the MLflow run(s) it
logged; the report resolves those names in MLflow, so it never mixes runs of other pipeline runs
or profiles, and fails loudly when the store lacks one. Beside it, ``headline.json`` holds the
stage's headline numbers only, derived from ``metrics.json`` (:mod:`tactilegcn.tracking.headlines`):
that is the stage's DVC ``metrics:`` file, so ``dvc metrics show`` fits a terminal and
``dvc metrics diff`` shows what changed at a glance; ``metrics.json`` (every detail, run ids,
strings) is a plain output.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path
from tactilegcn.tracking.headlines import rebuild

SUMMARY = {  # metric key in MLflow -> column in the points tables
    "val/acc_best_epoch": "acc_best_epoch",
    "val/acc_best_epoch_std": "acc_best_epoch_std",
    "val/acc_final": "acc_final",
    "val/acc_final_std": "acc_final_std",
    "val/collapsed": "collapsed",
    "val/members": "members",
}
COUNTS = ("collapsed", "members")  # columns that hold whole numbers


class MissingRunError(ProjectError, LookupError):
    """MLflow lacks a run (or a metric) that a results file refers to."""


def missing_run(
    client: Any, run_id: str, what: str = "", stage: str = "<stage>"
) -> MissingRunError:
    """The error for a run that the store lacks: which store, which run, and what to do."""
    return MissingRunError(
        f"MLflow store {client.tracking_uri!r} has no {what + ' ' if what else ''}run {run_id}: "
        f"rerun the stage that logged it (`dvc repro -f {stage}`) or point MLFLOW_TRACKING_URI "
        "at its store"
    )


def write_json(path: str | Path, payload: Mapping[str, Any]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")


def read_json(path: str | Path, stage: str) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise MissingRunError(
            f"{path}: results of stage '{stage}' not found; run `dvc repro {stage}`"
        )
    return json.loads(path.read_text())


def child_runs(client: Any, parent_run_id: str, require_finished: bool = False) -> list[Any]:
    """The configuration runs nested under a sweep's parent run, all of them FINISHED.

    ``require_finished`` also requires the parent to be FINISHED (the report; a sweep writing
    its summary calls this while its parent still runs).
    """
    try:
        parent = client.get_run(parent_run_id)
    except Exception as exc:  # MlflowException: RESOURCE_DOES_NOT_EXIST
        raise missing_run(client, parent_run_id) from exc
    runs = list(
        client.search_runs(
            [parent.info.experiment_id],
            filter_string=f"tags.`mlflow.parentRunId` = '{parent_run_id}'",
            max_results=10_000,
        )
    )
    # a killed or failed run is never a result (its metrics stop wherever it stopped)
    unfinished = [r for r in runs if r.info.status != "FINISHED"]
    if require_finished and parent.info.status != "FINISHED":
        unfinished.insert(0, parent)
    if unfinished:
        named = ", ".join(
            f"{r.info.run_name} {r.info.run_id} ({r.info.status})" for r in unfinished
        )
        raise MissingRunError(
            f"sweep {parent_run_id}: run(s) not FINISHED: {named}; rerun the stage that logged "
            "them (`dvc repro -f <stage>`)"
        )
    return runs


def sweep_points(runs: Sequence[Any]) -> list[dict[str, Any]]:
    """One row per configuration run: depth, k, last width and the summary metrics."""
    rows = []
    for run in runs:
        m, tags = run.data.metrics, run.data.tags
        missing = [key for key in ("model.depth", "graph.k", *SUMMARY) if key not in m]
        if missing:
            raise MissingRunError(f"MLflow run {run.info.run_id} lacks metric(s) {missing}")
        widths = tags.get("model.widths", "")
        rows.append(
            {
                "depth": int(m["model.depth"]),
                "k": int(m["graph.k"]),
                "width": int(widths.split("-")[-1]) if widths else None,
                **{
                    col: int(m[key]) if col in COUNTS else float(m[key])
                    for key, col in SUMMARY.items()
                },
                "run_id": run.info.run_id,
            }
        )
    return sorted(rows, key=lambda r: (r["depth"], r["k"]))


def write_sweep_summary(
    client: Any, parent_run_id: str, name: str, profile: str, out_dir: str | Path
) -> dict[str, Any]:
    """Write ``metrics.json`` (every point), ``headline.json`` (for ``dvc metrics``) and
    ``points.csv`` (for ``dvc plots``)."""

    points = sweep_points(child_runs(client, parent_run_id))
    if not points:
        raise MissingRunError(f"sweep {name!r} (parent run {parent_run_id}) logged no runs")
    out_dir = Path(out_dir)
    best = max(points, key=lambda r: r["acc_final"])
    payload = {
        "sweep": name,
        "profile": profile,
        "parent_run_id": parent_run_id,
        "runs": len(points),
        "best_final": {k: best[k] for k in ("depth", "k", "acc_final", "acc_best_epoch")},
        "points": {
            f"depth{r['depth']}_k{r['k']}": {
                key: value
                for key, value in r.items()
                if key not in ("depth", "k", "run_id", "width") and not is_nan(value)
            }
            for r in points
        },
    }
    write_json(out_dir / "metrics.json", payload)
    rebuild(out_dir, "sweep")
    frame = pd.DataFrame(points).drop(columns=["run_id"])
    with atomic_path(out_dir / "points.csv") as tmp:
        frame.to_csv(tmp, index=False)
    return payload


def is_nan(value: Any) -> bool:
    """A float NaN (an empty cell, a metric a run did not log)."""
    return isinstance(value, float) and math.isnan(value)
