"""Read this pipeline run's results back from MLflow, for the report.

Which runs belong to the pipeline run comes from the small results files the training stages
wrote (DVC-tracked): the sweeps' parent run ids, the generalization run id and the baselines'
``runs.json``. Everything else (points, test metrics, confusion matrices, the baselines'
details) is read from the MLflow store; a run that is not there raises
:class:`~tactilegcn.tracking.summaries.MissingRunError` naming it.
"""

from __future__ import annotations

import csv
import json
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mlflow
import pandas as pd

from tactilegcn.config.views import tracking_config
from tactilegcn.report import paper
from tactilegcn.tracking.store import tracking_uri
from tactilegcn.tracking.summaries import (
    MissingRunError,
    child_runs,
    missing_run,
    read_json,
    sweep_points,
)

METRICS = ("acc", "precision", "recall", "f1")
OPTIONAL_SWEEPS = ("sweep_gin_connectivity",)


def collect(params: Mapping[str, Any]) -> dict[str, Any]:
    """This pipeline run's results, read from MLflow."""
    results = Path(params["pipeline"]["results_dir"])
    client = mlflow.MlflowClient(tracking_uri(tracking_config(params["tracking"])))
    sweeps = {}
    for stage in ("sweep_depth", "sweep_connectivity", "sweep_gin_connectivity"):
        if stage in OPTIONAL_SWEEPS and not (results / stage / "metrics.json").is_file():
            continue  # a pipeline without that stage: the report leaves its section out
        meta = read_json(results / stage / "metrics.json", stage)
        points = sweep_points(child_runs(client, meta["parent_run_id"], require_finished=True))
        for point in points:
            point.update(fold_accuracies(client, point["run_id"]))
        if len(points) != meta["runs"]:
            raise MissingRunError(
                f"{stage}: MLflow holds {len(points)} run(s) under parent {meta['parent_run_id']}, "
                f"the stage logged {meta['runs']}"
            )
        sweeps[stage] = {
            "profile": meta["profile"],
            "points": points,
            "parent_run_id": meta["parent_run_id"],
        }
    gen_meta = read_json(results / "generalization" / "metrics.json", "generalization")
    run = _finished_run(client, gen_meta["reproduction"]["run_id"])
    champion = _finished_run(client, gen_meta["champion"]["run_id"])
    test: dict[str, dict[str, Any]] = {}
    for group in (*paper.GENERALIZATION, "all"):
        entry = {}
        for key in METRICS:
            for name in (key, f"{key}_std"):
                metric = f"test/{group}/{name}"
                if metric not in run.data.metrics:
                    raise MissingRunError(f"MLflow run {run.info.run_id} lacks metric {metric}")
                entry[name] = run.data.metrics[metric]
        test[group] = entry
    art = _test_metrics(client, run.info.run_id)
    for group, entry in test.items():
        entry["n"] = art["test"][group]["n"]
        entry["confusion"] = art["test"][group]["confusion"]
    profiles = {sweeps[s]["profile"] for s in sweeps} | {run.data.tags.get("tactilegcn.profile")}
    if len(profiles) != 1:
        raise MissingRunError(
            f"results come from different profiles {sorted(profiles)}: rerun "
            f"the pipeline with one profile"
        )
    return {
        "profile": profiles.pop(),
        "sweeps": sweeps,
        "generalization": {
            "run_id": run.info.run_id,
            "test": test,
            "epochs": art["epochs"],
            "models": art["models"],
            "depth": art["depth"],
            "k": art["k"],
            "scaling": art["scaling"],
            "seeds": art["seeds"],
            "ensemble": {g: art["test"][g]["ensemble"] for g in test},
            "acc_per_seed": {g: art["test"][g]["acc_per_seed"] for g in test},
            # the registered model, its recipe chosen by leave-one-session-out validation
            "champion": _test_metrics(client, champion.info.run_id),
        },
    }


def _finished_run(client: Any, run_id: str) -> Any:
    try:
        run = client.get_run(run_id)
    except Exception as exc:
        raise missing_run(client, run_id, "generalization", "generalization") from exc
    if run.info.status != "FINISHED":
        raise MissingRunError(
            f"generalization run {run.info.run_id} is {run.info.status}, not FINISHED: rerun "
            "`dvc repro -f generalization`"
        )
    return run


def _test_metrics(client: Any, run_id: str) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        path = client.download_artifacts(run_id, "test_metrics.json", tmp)
        return json.loads(Path(path).read_text())


FOLDS_ARTIFACT = "folds.csv"  # one row per fold-model: round, fold, val_acc_best, val_acc_final


def fold_accuracies(client: Any, run_id: str) -> dict[str, list[float]]:
    """A configuration run's per-fold-model validation accuracies, in (round, fold) order.

    ``fold_final`` and ``fold_best`` (final and best epoch), ``fold_round`` (each fold-model's
    round) and ``test_share`` (the mean n_validation / n_training of its fold-models, what the
    overlap correction of :func:`tactilegcn.evaluation.repeated.corrected_t` needs), from the
    run's ``folds.csv`` artifact; empty when the run has none (then the report can only give
    the spread of the round means).
    """
    if FOLDS_ARTIFACT not in {a.path for a in client.list_artifacts(run_id)}:
        return {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(client.download_artifacts(run_id, FOLDS_ARTIFACT, tmp))
        with path.open(newline="") as fh:
            rows = sorted(csv.DictReader(fh), key=lambda r: (int(r["round"]), int(r["fold"])))
    shares = [float(r["n_val"]) / float(r["n_train"]) for r in rows if r.get("n_train")]
    return {
        "fold_round": [int(r["round"]) for r in rows],
        "fold_best": [float(r["val_acc_best"]) for r in rows],
        "fold_final": [float(r["val_acc_final"]) for r in rows],
        "test_share": sum(shares) / len(shares) if shares else None,
    }


def load_details(client: Any, parent_run_id: str) -> dict[str, Any]:
    """The parent run's ``baselines.json`` artifact (what the baselines stage measured)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = client.download_artifacts(parent_run_id, "baselines.json", tmp)
        return json.loads(Path(path).read_text())


@dataclass
class BaselineResults:
    """The baselines stage's runs as the report reads them back from MLflow."""

    parent_run_id: str
    run_ids: dict[str, str]
    details: dict[str, Any]  # the parent's baselines.json artifact
    metrics: dict[str, dict[str, float]]  # per method: the child run's logged metrics


def load_results(client: Any, results_dir: str | Path) -> BaselineResults | None:
    """Read ``results/baselines/runs.json``'s runs from MLflow; None when the stage has not run.

    Raises:
        MissingRunError: a run (or its artifact) named there is not in the store.
    """
    path = Path(results_dir) / "baselines" / "runs.json"
    if not path.is_file():
        return None
    meta = read_json(path, "baselines")
    pid = meta["parent_run_id"]
    try:
        details = load_details(client, pid)
    except Exception as exc:
        raise missing_run(client, pid, "baselines (or its baselines.json)", "baselines") from exc
    metrics = {}
    for method, run_id in meta["run_ids"].items():
        try:
            run = client.get_run(run_id)
        except Exception as exc:
            raise missing_run(client, run_id, f"baseline ({method})", "baselines") from exc
        metrics[method] = dict(run.data.metrics)
    return BaselineResults(pid, dict(meta["run_ids"]), details, metrics)


def collect_baselines(params: Mapping[str, Any]) -> BaselineResults | None:
    """:func:`load_results` from the store ``params["tracking"]`` names."""
    client = mlflow.MlflowClient(tracking_uri(tracking_config(params["tracking"])))
    return load_results(client, params["pipeline"]["results_dir"])


def collect_fold_curves(
    params: Mapping[str, Any], points: list[dict[str, Any]], ks: tuple[int, ...]
) -> dict[str, pd.DataFrame]:
    """The ``fold_curves.csv`` artifact of the configuration runs with k in ``ks``, in that
    order, labelled "depth d, k = k"; a run logged without it (``tracking.log_fold_curves``
    off) is left out."""
    client = mlflow.MlflowClient(tracking_uri(tracking_config(params["tracking"])))
    out = {}
    for k in ks:
        for p in (p for p in points if p["k"] == k):
            if "fold_curves.csv" not in {a.path for a in client.list_artifacts(p["run_id"])}:
                continue
            with tempfile.TemporaryDirectory() as tmp:
                path = client.download_artifacts(p["run_id"], "fold_curves.csv", tmp)
                out[f"depth {p['depth']}, k = {k}"] = pd.read_csv(path)
    return out
