"""Baselines: is a GCN better than a plain classifier, and what generalizes to new objects?

Every method sees the same data the GCN sees (the 72 readings of a grasp: index finger
electrodes 1..24, then middle, then thumb, as the CSV columns), the same folds and the same
scaling options (:mod:`tactilegcn.training.scaling`, fitted on training parts only):

* classical (scikit-learn, on the 72 flattened, scaled readings): ``logreg``, ``svm_rbf``,
  ``random_forest``, ``hist_gb``, ``mlp``;
* the GCN of the reproduction sections (``gcn``: depth ``baselines.gcn_depth`` on the hand-made
  graph, the training recipe of ``train``) and two graph ablations that change the graph alone:
  ``gcn_no_edges`` (self loops only: every node sees its own electrode) and ``gcn_complete``
  (k = 23: every node averages all 24 electrodes).

What is chosen, and on what (never the test sets, never the reported folds):

* each method's hyper-parameters and scaling: the grid point (:data:`GRIDS` x
  ``baselines.scalings``) with the best mean accuracy over ``train.folds`` object-grouped folds
  seeded with ``baselines.selection_seed``; a GCN's members are scored at their final epoch;
* the GCN's epochs and recipe: the profile's (``train``), fixed before any of this runs.

Then, with that choice fixed, each method gets

* ``cv_random`` / ``cv_grouped``: mean validation accuracy over ``baselines.rounds`` x
  ``train.folds`` folds seeded with ``train.seed`` (random folds: the first rounds of the
  sweeps' own folds; grouped: by object, :func:`tactilegcn.folds.cv_folds`), GCNs at their final
  epoch;
* ``test_<orientation>`` / ``test_all``: one model trained on all training grasps, scored on the
  test sets; for the GCNs the ensemble (mean probability) of ``train.rounds`` models, one per
  seed, each of which is also scored alone. Accuracy, precision, recall and F1 (slip is the
  positive class) come with 95 % percentile-bootstrap intervals and confusion matrices;
* for ``baselines.cross_orientation`` methods: trained on the training grasps of two
  orientations, tested on the third orientation's test grasps.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactilegcn.config.views import ORIENTATIONS, ConfigError
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.generalization import POSITIVE_LABEL, score
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.folds import Fold, cv_folds
from tactilegcn.training.scaling import apply_scaler, check_method, fit_scaler, grasp_features

log = logging.getLogger(__name__)

CLASSICAL = ("logreg", "svm_rbf", "random_forest", "hist_gb", "mlp")
GCN_GRAPHS: Mapping[str, int | None] = {"gcn_no_edges": None, "gcn_complete": 23, "gcn": 0}
METHODS = CLASSICAL + tuple(GCN_GRAPHS)
METRIC_KEYS = (
    "cv_random",
    "cv_grouped",
    "test_palm_down",
    "test_palm_45",
    "test_palm_side",
    "test_all",
)
# Small hyper-parameter grids (each point also crossed with every baselines.scalings entry).
GRIDS: Mapping[str, tuple[dict[str, Any], ...]] = {
    "logreg": tuple({"C": c} for c in (0.001, 0.01, 0.1, 1.0, 10.0)),
    "svm_rbf": tuple({"C": c} for c in (0.1, 1.0, 10.0)),
    "random_forest": tuple({"min_samples_leaf": m} for m in (1, 5)),
    "hist_gb": tuple({"max_leaf_nodes": n} for n in (15, 31)),
    "mlp": tuple({"alpha": a} for a in (1e-4, 1e-2)),
}
TEST_GROUPS = ORIENTATIONS + ("all",)


def make_estimator(method: str, params: Mapping[str, Any], seed: int) -> Any:
    """A fresh scikit-learn estimator of ``method`` with the grid point ``params``."""
    from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.neural_network import MLPClassifier
    from sklearn.svm import SVC

    if method == "logreg":
        return LogisticRegression(C=float(params["C"]), max_iter=5000)
    if method == "svm_rbf":
        return SVC(C=float(params["C"]), kernel="rbf", gamma="scale")
    if method == "random_forest":
        return RandomForestClassifier(
            n_estimators=200,
            min_samples_leaf=int(params["min_samples_leaf"]),
            n_jobs=1,
            random_state=seed,
        )
    if method == "hist_gb":
        return HistGradientBoostingClassifier(
            max_leaf_nodes=int(params["max_leaf_nodes"]), max_iter=200, random_state=seed
        )
    if method == "mlp":
        return MLPClassifier(
            hidden_layer_sizes=(128,),
            alpha=float(params["alpha"]),
            max_iter=300,
            early_stopping=True,  # its validation split is taken from the training part
            random_state=seed,
        )
    raise ConfigError(f"baselines: unknown classical method {method!r}; expected {CLASSICAL}")


def flat_features(
    train_readings: torch.Tensor, eval_readings: torch.Tensor, scaling: str
) -> tuple[np.ndarray, np.ndarray]:
    """Scale with statistics of ``train_readings`` only; both as [N, 72] (ff 1..24, mf, th)."""
    check_method(scaling)
    train_f = grasp_features(train_readings, scaling)
    scaler = fit_scaler(train_f, scaling)
    eval_f = grasp_features(eval_readings, scaling)

    def flat(x: torch.Tensor) -> np.ndarray:
        return apply_scaler(x, scaler).permute(0, 2, 1).reshape(len(x), -1).double().numpy()

    return flat(train_f), flat(eval_f)


def _fit_predict(
    method: str,
    params: Mapping[str, Any],
    scaling: str,
    seed: int,
    train_readings: torch.Tensor,
    train_labels: np.ndarray,
    eval_readings: torch.Tensor,
) -> np.ndarray:
    """Train a classical model on the training part, predict the evaluation part."""
    x_train, x_eval = flat_features(train_readings, eval_readings, scaling)
    model = make_estimator(method, params, seed)
    model.fit(x_train, train_labels)
    return np.asarray(model.predict(x_eval), dtype=np.int64)


def bootstrap_ci(
    y_true: np.ndarray, y_pred: np.ndarray, n_boot: int, seed: int
) -> dict[str, list[float]]:
    """95 % percentile-bootstrap intervals of accuracy, precision, recall, F1 (slip positive)."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(y_true), size=(n_boot, len(y_true)))
    t, p = y_true[idx] == POSITIVE_LABEL, y_pred[idx] == POSITIVE_LABEL
    tp = (t & p).sum(1)
    fp = (~t & p).sum(1)
    fn = (t & ~p).sum(1)
    acc = (t == p).mean(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 0.0)
        recall = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    out = {}
    for name, values in (("acc", acc), ("precision", precision), ("recall", recall), ("f1", f1)):
        lo, hi = np.percentile(values, [2.5, 97.5])
        out[name] = [float(lo), float(hi)]
    return out


def group_mask(orientations: np.ndarray, group: str) -> np.ndarray:
    """The test grasps of one orientation, or all of them for ``all``."""
    return np.ones(len(orientations), bool) if group == "all" else orientations == group


def test_scores(
    y_true: np.ndarray, y_pred: np.ndarray, orientations: np.ndarray, n_boot: int, seed: int
) -> dict[str, dict[str, Any]]:
    """Per test orientation and over all grasps: metrics, confusion matrix, bootstrap CIs."""
    out = {}
    for group in TEST_GROUPS:
        mask = group_mask(orientations, group)
        entry: dict[str, Any] = {"n": int(mask.sum()), **score(y_true[mask], y_pred[mask])}
        entry["ci95"] = bootstrap_ci(y_true[mask], y_pred[mask], n_boot, seed)
        out[group] = entry
    return out


@dataclass
class Data:
    """What every method is trained and tested on (from the graph caches)."""

    train_readings: torch.Tensor  # [N, 24, 3] raw
    train_labels: np.ndarray
    train_objects: np.ndarray
    train_orientations: np.ndarray
    test_readings: torch.Tensor
    test_labels: np.ndarray
    test_orientations: np.ndarray


def load_data(graph_root: str | Path) -> Data:
    train, test = load_graphs(0, "train", graph_root), load_graphs(0, "test", graph_root)
    return Data(
        train.readings,
        train.labels.numpy(),
        np.asarray(train.objects),
        np.asarray(train.orientations),
        test.readings,
        test.labels.numpy(),
        np.asarray(test.orientations),
    )


def _folds(data: Data, rounds: int, folds: int, seed: int, method: str) -> list[Fold]:
    return cv_folds(
        data.train_labels, rounds, folds, seed, method=method, groups=data.train_objects
    )


def _cross_splits(data: Data) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(held-out orientation, its training-grasp complement, its test grasps) per orientation."""
    return [
        (
            o,
            np.flatnonzero(data.train_orientations != o),
            np.flatnonzero(data.test_orientations == o),
        )
        for o in ORIENTATIONS
    ]


def _run_classical(method: str, data: Data, cfg: Mapping[str, Any], jobs: int) -> dict[str, Any]:
    from joblib import Parallel, delayed

    b, seed, n_folds = cfg["baselines"], int(cfg["train"]["seed"]), int(cfg["train"]["folds"])
    readings, labels = data.train_readings, data.train_labels
    start = time.perf_counter()
    selection = _folds(data, 1, n_folds, int(b["selection_seed"]), "grouped")
    grid = [(s, p) for s in b["scalings"] for p in GRIDS[method]]
    tasks = [
        delayed(_fit_predict)(
            method, p, s, seed, readings[f.train_idx], labels[f.train_idx], readings[f.val_idx]
        )
        for s, p in grid
        for f in selection
    ]
    preds = Parallel(n_jobs=jobs)(tasks)
    scores = []
    for i, (s, p) in enumerate(grid):
        accs = [
            float((preds[i * len(selection) + j] == labels[f.val_idx]).mean())
            for j, f in enumerate(selection)
        ]
        scores.append({"scaling": s, **p, "selection_acc": float(np.mean(accs))})
    best = max(range(len(grid)), key=lambda i: (scores[i]["selection_acc"], -i))
    scaling, params = grid[best]
    # the reported folds and the test fit, with the choice fixed
    rounds = int(b["rounds"])
    reported = {
        "cv_random": _folds(data, rounds, n_folds, seed, "random"),
        "cv_grouped": _folds(data, rounds, n_folds, seed, "grouped"),
    }
    cross = _cross_splits(data) if method in b["cross_orientation"] else []
    tasks = [
        delayed(_fit_predict)(
            method,
            params,
            scaling,
            seed,
            readings[f.train_idx],
            labels[f.train_idx],
            readings[f.val_idx],
        )
        for folds in reported.values()
        for f in folds
    ]
    tasks.append(
        delayed(_fit_predict)(method, params, scaling, seed, readings, labels, data.test_readings)
    )
    tasks += [
        delayed(_fit_predict)(
            method, params, scaling, seed, readings[tr], labels[tr], data.test_readings[te]
        )
        for _, tr, te in cross
    ]
    preds = Parallel(n_jobs=jobs)(tasks)
    out: dict[str, Any] = {"scaling": scaling, "params": dict(params), "selection": scores}
    i = 0
    for name, folds in reported.items():
        accs = [float((preds[i + j] == labels[f.val_idx]).mean()) for j, f in enumerate(folds)]
        out[name] = float(np.mean(accs))
        out[f"{name}_folds"] = accs
        i += len(folds)
    test_pred = preds[i]
    out["test"] = test_scores(
        data.test_labels, test_pred, data.test_orientations, int(b["bootstrap"]), seed
    )
    out["cross_orientation"] = {
        o: float((preds[i + 1 + j] == data.test_labels[te]).mean())
        for j, (o, _, te) in enumerate(cross)
    }
    out["seconds"] = time.perf_counter() - start
    return out


@dataclass
class _Graph:
    """The arrays :func:`tactilegcn.training.fit_members` trains on."""

    readings: torch.Tensor
    labels: torch.Tensor
    edge_index: torch.Tensor


def gcn_edge_index(k: int | None, graph_root: str | Path) -> torch.Tensor:
    """The graph of a GCN variant: k's cache topology, or no edges (self loops only)."""
    if k is None:
        return torch.empty(2, 0, dtype=torch.long)
    return load_graphs(k, "train", graph_root).edge_index


def _run_gcn(
    method: str, data: Data, cfg: Mapping[str, Any], device: torch.device
) -> dict[str, Any]:
    from tactilegcn.training.collapse import collapsed, majority_rate
    from tactilegcn.training.cv import fit_members

    b, tcfg = cfg["baselines"], dict(cfg["train"])
    seed, n_folds, rounds = int(tcfg["seed"]), int(tcfg["folds"]), int(b["rounds"])
    model_cfg = {**cfg["model"], "depth": int(b["gcn_depth"])}
    k = GCN_GRAPHS[method]
    graph = _Graph(
        data.train_readings,
        torch.from_numpy(data.train_labels),
        gcn_edge_index(k, cfg["graph"]["root"]),
    )
    start = time.perf_counter()
    labels = data.train_labels

    def idx(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.asarray(a, dtype=np.int64))

    selection = _folds(data, 1, n_folds, int(b["selection_seed"]), "grouped")
    scores = []
    for scaling in b["scalings"]:
        fitted = fit_members(
            graph,
            [idx(f.train_idx) for f in selection],
            [idx(f.val_idx) for f in selection],
            model_cfg,
            {**tcfg, "scaling": scaling},
            device,
        )
        final = fitted.history.val_acc[-1].double().numpy()
        scores.append({"scaling": scaling, "selection_acc": float(final.mean())})
    best = max(range(len(scores)), key=lambda i: (scores[i]["selection_acc"], -i))
    scaling = scores[best]["scaling"]
    # one stack: the reported folds, the test models (one per seed) and the cross-orientation
    # models, all with the chosen recipe
    reported = {
        "cv_random": _folds(data, rounds, n_folds, seed, "random"),
        "cv_grouped": _folds(data, rounds, n_folds, seed, "grouped"),
    }
    everything = np.arange(len(labels))
    n_test = int(tcfg["rounds"])
    cross = _cross_splits(data) if method in b["cross_orientation"] else []
    train_idx = [f.train_idx for folds in reported.values() for f in folds]
    val_idx = [f.val_idx for folds in reported.values() for f in folds]
    train_idx += [everything] * n_test + [tr for _, tr, _ in cross for _ in range(n_test)]
    val_idx += [everything] * n_test + [tr for _, tr, _ in cross for _ in range(n_test)]
    fitted = fit_members(
        graph,
        [idx(a) for a in train_idx],
        [idx(a) for a in val_idx],
        model_cfg,
        {**tcfg, "scaling": scaling},
        device,
    )
    final_acc = fitted.history.val_acc[-1].double().numpy()
    pos_rate = fitted.history.val_pos_rate[-1].numpy()
    out: dict[str, Any] = {"scaling": scaling, "params": {}, "selection": scores}
    m = 0
    for name, folds in reported.items():
        n = len(folds)
        majority = np.array([majority_rate(labels[f.val_idx]) for f in folds])
        out[name] = float(final_acc[m : m + n].mean())
        out[f"{name}_folds"] = [float(a) for a in final_acc[m : m + n]]
        out[f"{name}_collapsed"] = int(
            collapsed(final_acc[m : m + n], pos_rate[m : m + n], majority).sum()
        )
        m += n
    proba = fitted.log_proba(data.test_readings).exp().numpy()  # [S, N_test, 2]
    test_members = proba[m : m + n_test]
    seed_preds = test_members.argmax(-1)
    ensemble = test_members.mean(0).argmax(-1)
    n_boot = int(b["bootstrap"])
    out["test"] = test_scores(data.test_labels, ensemble, data.test_orientations, n_boot, seed)
    out["test_per_model"] = {
        g: [
            float((p[mask] == data.test_labels[mask]).mean())
            for p in seed_preds
            for mask in [group_mask(data.test_orientations, g)]
        ]
        for g in TEST_GROUPS
    }
    out["cross_orientation"] = {}
    for j, (o, _, te) in enumerate(cross):
        members = proba[m + n_test * (1 + j) : m + n_test * (2 + j), te]
        out["cross_orientation"][o] = float(
            (members.mean(0).argmax(-1) == data.test_labels[te]).mean()
        )
    out["members"] = len(train_idx)
    out["epochs"] = int(tcfg["epochs"])
    out["k"] = "none" if k is None else k
    out["seconds"] = time.perf_counter() - start
    return out


def summary_metrics(results: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """``{method: {cv_random, cv_grouped, test_<orientation> for each, test_all}}``."""
    return {
        method: {
            "cv_random": r["cv_random"],
            "cv_grouped": r["cv_grouped"],
            **{f"test_{g}": r["test"][g]["acc"] for g in TEST_GROUPS},
        }
        for method, r in results.items()
    }


def check_config(b: Mapping[str, Any]) -> None:
    unknown = sorted(set(b["methods"]) - set(METHODS))
    if unknown:
        raise ConfigError(
            f"pipeline.baselines.methods: unknown {unknown}; expected some of {METHODS}"
        )
    for s in b["scalings"]:
        try:
            check_method(s)
        except ValueError as exc:
            raise ConfigError(f"pipeline.baselines.scalings: {exc}") from None
    unknown = sorted(set(b["cross_orientation"]) - set(b["methods"]))
    if unknown:
        raise ConfigError(
            f"pipeline.baselines.cross_orientation: {unknown} are not in pipeline.baselines.methods"
        )


def _run_metrics(r: Mapping[str, Any]) -> dict[str, float]:
    out = {"cv_random": r["cv_random"], "cv_grouped": r["cv_grouped"], "time/s": r["seconds"]}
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


def run_baselines(params: Mapping[str, Any]) -> dict[str, Any]:
    """Run every configured method, log one MLflow run each under a parent, write results."""
    import mlflow

    from tactilegcn.tracking.store import (
        PARENT_TAG,
        git_commit,
        log_metric_series,
        setup_experiment,
    )
    from tactilegcn.training.cv import resolve_device

    cfg = dict(params)
    b = cfg["pipeline"]["baselines"]
    cfg["baselines"] = b
    check_config(b)
    jobs = int(cfg["pipeline"].get("jobs") or 1)
    device = resolve_device(str(cfg["train"]["device"]))
    data = load_data(cfg["graph"]["root"])
    experiment_id = setup_experiment(cfg["tracking"])
    client = mlflow.MlflowClient()
    common_tags = {
        "tactilegcn.profile": str(cfg["train"]["profile"]),
        "git.commit": git_commit(),
    }
    parent = client.create_run(
        experiment_id, run_name="baselines", tags={"tactilegcn.kind": "baselines", **common_tags}
    )
    pid = parent.info.run_id
    results: dict[str, dict[str, Any]] = {}
    run_ids: dict[str, str] = {}
    try:
        for method in b["methods"]:
            log.info("baselines: %s ...", method)
            if method in CLASSICAL:
                r = _run_classical(method, data, cfg, jobs)
            else:
                r = _run_gcn(method, data, cfg, device)
            results[method] = r
            log.info(
                "baselines: %s (%s %s): cv random %.3f, grouped %.3f; test all %.3f (%.0f s)",
                method,
                r["scaling"],
                r["params"],
                r["cv_random"],
                r["cv_grouped"],
                r["test"]["all"]["acc"],
                r["seconds"],
            )
            run = client.create_run(
                experiment_id,
                run_name=method,
                tags={"tactilegcn.kind": "baseline", PARENT_TAG: pid, **common_tags},
            )
            run_ids[method] = run.info.run_id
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
            log_metric_series(
                client, run.info.run_id, ((k, v, 0) for k, v in _run_metrics(r).items())
            )
            with tempfile.TemporaryDirectory() as tmp:
                write_json(Path(tmp) / "baseline.json", r)
                client.log_artifacts(run.info.run_id, tmp)
            client.set_terminated(run.info.run_id)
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
    write_json(out_dir / "runs.json", {"parent_run_id": pid, "run_ids": run_ids})
    from tactilegcn.tracking.archive import FILENAME, export_runs

    export_runs(client, [pid], out_dir / FILENAME)
    return details


def load_details(client: Any, parent_run_id: str) -> dict[str, Any]:
    """The parent run's ``baselines.json`` artifact (what :func:`run_baselines` measured)."""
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
    from tactilegcn.tracking.summaries import MissingRunError, read_json

    path = Path(results_dir) / "baselines" / "runs.json"
    if not path.is_file():
        return None
    meta = read_json(path, "baselines")
    pid = meta["parent_run_id"]
    try:
        details = load_details(client, pid)
    except Exception as exc:
        raise MissingRunError(
            f"MLflow store {client.tracking_uri!r} has no baselines run {pid} (or its "
            "baselines.json): rerun `dvc repro -f baselines` or point MLFLOW_TRACKING_URI at its "
            "store"
        ) from exc
    metrics = {}
    for method, run_id in meta["run_ids"].items():
        try:
            run = client.get_run(run_id)
        except Exception as exc:
            raise MissingRunError(
                f"MLflow store {client.tracking_uri!r} has no baseline run {run_id} ({method})"
            ) from exc
        metrics[method] = dict(run.data.metrics)
    return BaselineResults(pid, dict(meta["run_ids"]), details, metrics)
