"""Baselines: is a GCN better than a plain classifier, and what generalizes to new objects?

Every method sees the same data the GCN sees (the 72 readings of a grasp: index finger
electrodes 1..24, then middle, then thumb, as the CSV columns), the same folds and the same
scaling options (:mod:`tactilegcn.training.scaling`, fitted on training parts only):

* classical (scikit-learn, on the 72 flattened, scaled readings): ``logreg``, ``svm_rbf``,
  ``random_forest``, ``hist_gb``, ``mlp``;
* the GCN of the reproduction sections (``gcn``: depth ``baselines.gcn_depth`` on the hand-made
  graph, the training recipe of ``train``) and two graph ablations that change the graph alone:
  ``gcn_no_edges`` (self loops only: every node sees its own electrode) and ``gcn_complete``
  (k = 23: every node averages all 24 electrodes);
* the other model families of ``models`` (``conf/model/<name>.yaml``: ``gin``, ``sage``,
  ``cheb``, ``resgcn``, ``tactile_cnn``), on the hand-made graph with the GCN's recipe, folds,
  seeds and statistics; they choose their scaling among ``baselines.family_scalings``.

Every method is evaluated under every scaling of ``baselines.scalings`` (``by_scaling``):

* a classical method's hyper-parameters for that scaling: the grid point (:data:`GRIDS`) with the
  best mean accuracy over ``train.folds`` object-grouped folds seeded with
  ``baselines.selection_seed`` (never the reported folds); the GCN's epochs and recipe are the
  profile's (``train``), fixed before any of this runs;
* ``cv_session``: mean validation accuracy over the leave-one-session-out folds (train on two
  training files, validate on the third: the only protocol whose validation session is new, as
  the test sessions are), GCNs at their final epoch;
* ``test_<orientation>`` / ``test_all``: trained on all training grasps, scored on the test sets;
  for the GCNs the ensemble (mean probability) of ``baselines.seeds`` models, each seed also
  scored alone. Accuracy, precision, recall and F1 (slip is the positive class) come with 95 %
  intervals from a bootstrap over the physical test objects, and confusion matrices.

Each method's reported scaling is the one with the best ``cv_session`` (no test set involved);
with it fixed, it also gets

* ``cv_random`` / ``cv_grouped``: mean validation accuracy over ``baselines.rounds`` x
  ``train.folds`` folds seeded with ``train.seed`` (random folds: the first rounds of the
  sweeps' own folds; grouped: by object, :func:`tactilegcn.training.folds.cv_folds`);
* for ``baselines.cross_orientation`` methods: trained on the training grasps of two
  orientations, tested on the third orientation's test grasps (GCNs: the ensemble of
  ``baselines.cross_seeds`` models);
* its test predictions, per grasp, in ``test_predictions.csv`` (the paired comparisons), and its
  grouped-CV out-of-fold predictions per training grasp in ``cv_grouped_predictions.csv``
  (per-object accuracy on the training objects).
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mlflow
import pandas as pd

from tactilegcn.config.views import (
    SCALINGS,
    TEST_GROUPS,
    ConfigError,
    ModelConfig,
    data_config,
    model_config,
    run_config,
)
from tactilegcn.evaluation.baseline_data import load_data
from tactilegcn.evaluation.classical import CLASSICAL, GRIDS, run_classical
from tactilegcn.evaluation.gcn_baselines import GCN_GRAPHS, run_gcn, run_network
from tactilegcn.files import atomic_path
from tactilegcn.tracking.archive import FILENAME, export_runs
from tactilegcn.tracking.headlines import rebuild
from tactilegcn.tracking.provenance import TEST_CONTEXTS, dataset_records, log_datasets, source_tags
from tactilegcn.tracking.runs import PARENT_TAG, log_metric_series
from tactilegcn.tracking.store import setup_experiment, stage_tracking
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.members import check_model
from tactilegcn.training.runtime import resolve_device

log = logging.getLogger(__name__)

METHODS = CLASSICAL + tuple(GCN_GRAPHS)
PREDICTIONS = "test_predictions.csv"
GROUPED_PREDICTIONS = "cv_grouped_predictions.csv"
METRIC_KEYS = (
    "cv_random",
    "cv_grouped",
    "cv_session",
    "test_palm_down",
    "test_palm_45",
    "test_palm_side",
    "test_all",
)


def summary_metrics(results: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``{method: {cv_random, cv_grouped, cv_session, test_<orientation>, test_all, scaling,
    by_scaling: {scaling: {cv_session, test_<orientation>, test_all}}}}``."""
    return {
        method: {
            "cv_random": r["cv_random"],
            "cv_grouped": r["cv_grouped"],
            "cv_session": r["cv_session"],
            **{f"test_{g}": r["test"][g]["acc"] for g in TEST_GROUPS},
            "scaling": r["scaling"],
            "by_scaling": {
                s: {
                    "cv_session": entry["cv_session"],
                    **{f"test_{g}": entry["test"][g]["acc"] for g in TEST_GROUPS},
                }
                for s, entry in r["by_scaling"].items()
            },
        }
        for method, r in results.items()
    }


def predictions_frame(data: Any, results: Mapping[str, Mapping[str, Any]]) -> Any:
    """Per test grasp: its orientation, object, truth, and each method's ``pred:``/``p:``."""

    columns: dict[str, Any] = {
        "grasp": range(len(data.test_labels)),
        "orientation": data.test_orientations,
        "object": data.test_objects,
        "slipped": data.test_labels,
    }
    for method, r in results.items():
        columns[f"pred:{method}"] = r["test_pred"]
        if r["test_p"] is not None:
            columns[f"p:{method}"] = r["test_p"]
    return pd.DataFrame(columns)


def grouped_predictions_frame(data: Any, results: Mapping[str, Mapping[str, Any]]) -> Any:
    """Per training grasp: its session, object, truth and each method's out-of-fold prediction
    by the object-grouped fold-model (round 0) that held it out (``pred:<method>``)."""

    columns: dict[str, Any] = {
        "grasp": range(len(data.train_labels)),
        "orientation": data.train_orientations,
        "object": data.train_objects,
        "slipped": data.train_labels,
    }
    for method, r in results.items():
        columns[f"pred:{method}"] = r["cv_grouped_pred"]
    return pd.DataFrame(columns)


def family_configs(params: Mapping[str, Any]) -> dict[str, ModelConfig]:
    """The model families of ``models`` (``conf/model/<name>.yaml``) as typed configs."""
    return {name: model_config(node, f"models.{name}") for name, node in params["models"].items()}


def check_config(b: Mapping[str, Any], families: Mapping[str, ModelConfig] | None = None) -> None:
    families = families or {}
    known = METHODS + tuple(families)
    unknown = sorted(set(b["methods"]) - set(known))
    if unknown:
        raise ConfigError(
            f"pipeline.baselines.methods: unknown {unknown}; expected some of {known}"
        )
    for key in ("scalings", "family_scalings"):
        for s in b[key]:
            SCALINGS.check(s, f"pipeline.baselines.{key}")
    for name in b["methods"]:
        if name in families:
            check_model(families[name])
    unknown = sorted(set(b["cross_orientation"]) - set(b["methods"]))
    if unknown:
        raise ConfigError(
            f"pipeline.baselines.cross_orientation: {unknown} are not in pipeline.baselines.methods"
        )
    trees = b["trees"]
    if isinstance(trees, bool) or not isinstance(trees, int) or trees < 1:
        raise ConfigError(f"pipeline.baselines.trees: a whole number >= 1, got {trees!r}")


def _run_metrics(r: Mapping[str, Any]) -> dict[str, float]:
    out = {
        "cv_random": r["cv_random"],
        "cv_grouped": r["cv_grouped"],
        "cv_session": r["cv_session"],
        "time/s": r["seconds"],
    }
    for s, entry in r["by_scaling"].items():
        out[f"scaling/{s}/cv_session"] = entry["cv_session"]
        for g, scores in entry["test"].items():
            out[f"scaling/{s}/test/{g}/acc"] = scores["acc"]
    for g, entry in r["test"].items():
        for key in ("acc", "precision", "recall", "f1"):
            out[f"test/{g}/{key}"] = entry[key]
            lo, hi = entry["ci95"][key]
            out[f"test/{g}/{key}_ci_low"], out[f"test/{g}/{key}_ci_high"] = lo, hi
    for o, acc in r["cross_orientation"].items():
        out[f"cross/{o}/acc"] = acc
    for s in r["selection"]:
        name = "selection/" + "/".join(f"{k}:{v}" for k, v in s.items() if k != "selection_acc")
        out[name] = s["selection_acc"]
    return out


def _log_result(method: str, r: Mapping[str, Any]) -> None:
    log.info(
        "baselines: %s (%s %s): cv random %.3f, grouped %.3f, session %.3f; test all %.3f (%.0f s)",
        method,
        r["scaling"],
        r["params"],
        r["cv_random"],
        r["cv_grouped"],
        r["cv_session"],
        r["test"]["all"]["acc"],
        r["seconds"],
    )


def _log_method_run(
    client: Any,
    experiment_id: str,
    method: str,
    r: Mapping[str, Any],
    cfg: Mapping[str, Any],
    tags: Mapping[str, str],
    datasets: Any,
) -> str:
    """One method's MLflow run: its datasets, choices, metrics and result file; its id."""
    b = cfg["pipeline"]["baselines"]
    run = client.create_run(experiment_id, run_name=method, tags=dict(tags))
    log_datasets(client, run.info.run_id, datasets)
    for key, value in {
        "method": method,
        "scaling": r["scaling"],
        "selection_seed": b["selection_seed"],
        "rounds": b["rounds"],
        "folds": cfg["train"]["folds"],
        "seed": cfg["train"]["seed"],
        **{f"param.{k}": v for k, v in r["params"].items()},
    }.items():
        client.log_param(run.info.run_id, key, str(value))
    log_metric_series(client, run.info.run_id, ((k, v, 0) for k, v in _run_metrics(r).items()))
    with tempfile.TemporaryDirectory() as tmp:
        write_json(Path(tmp) / "baseline.json", r)
        client.log_artifacts(run.info.run_id, tmp)
    client.set_terminated(run.info.run_id)
    return run.info.run_id


def baselines_stage(params: Mapping[str, Any]) -> dict[str, Any]:
    """Run every configured method, log one MLflow run each under a parent, write results."""

    cfg = dict(params)
    b = cfg["pipeline"]["baselines"]
    families = family_configs(cfg)
    check_config(b, families)
    setup = run_config(cfg)
    jobs = int(cfg["pipeline"]["jobs"])
    device = resolve_device(setup.train.device)
    data = load_data(setup.graph.root)
    experiment_id = setup_experiment(stage_tracking(setup.tracking, "baselines"))
    client = mlflow.MlflowClient()
    common_tags = {
        "tactilegcn.profile": str(cfg["train"]["profile"]),
        **source_tags("pipeline/baselines.py"),
    }
    parent = client.create_run(
        experiment_id, run_name="baselines", tags={"tactilegcn.kind": "baselines", **common_tags}
    )
    pid = parent.info.run_id
    datasets = dataset_records(data_config(cfg), TEST_CONTEXTS)
    results: dict[str, dict[str, Any]] = {}
    run_ids: dict[str, str] = {}
    try:
        for method in b["methods"]:
            log.info("baselines: %s ...", method)
            if method in CLASSICAL:
                r = run_classical(method, data, b, setup.train, jobs)
            elif method in GCN_GRAPHS:
                r = run_gcn(method, data, b, setup.train, setup.model, setup.graph.root, device)
            else:  # a model family on the hand-made graph, at its own config's depth
                fb = {**b, "scalings": b["family_scalings"]}
                model = families[method]
                r = run_network(method, data, fb, setup.train, model, 0, setup.graph.root, device)
                r["model"] = {"target": model.target, **model.kwargs()}
            results[method] = r
            _log_result(method, r)
            tags = {"tactilegcn.kind": "baseline", PARENT_TAG: pid, **common_tags}
            run_ids[method] = _log_method_run(client, experiment_id, method, r, cfg, tags, datasets)
        details = {
            "parent_run_id": pid,
            "profile": str(cfg["train"]["profile"]),
            "run_ids": run_ids,
            "config": {**b, "train_folds": cfg["train"]["folds"], "seed": cfg["train"]["seed"]},
            "grids": {m: list(g) for m, g in GRIDS.items()},
            "methods": results,
        }
        with tempfile.TemporaryDirectory() as tmp:
            write_json(Path(tmp) / "baselines.json", details)
            client.log_artifacts(pid, tmp)
    finally:
        client.set_terminated(pid)
    out_dir = Path(cfg["pipeline"]["results_dir"]) / "baselines"
    write_json(out_dir / "metrics.json", summary_metrics(results))
    rebuild(out_dir, "baselines")  # headline.json, from metrics.json alone
    with atomic_path(out_dir / PREDICTIONS) as tmp:
        predictions_frame(data, results).to_csv(tmp, index=False)
    with atomic_path(out_dir / GROUPED_PREDICTIONS) as tmp:
        grouped_predictions_frame(data, results).to_csv(tmp, index=False)
    write_json(out_dir / "runs.json", {"parent_run_id": pid, "run_ids": run_ids})
    export_runs(client, [pid], out_dir / FILENAME)
    return details
