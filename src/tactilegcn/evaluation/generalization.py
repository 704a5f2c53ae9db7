"""The generalization test: train the chosen network on all training grasps, score the test sets.

One model per round seed (``train.rounds`` of them, trained together as one stack) is trained
for exactly ``train.epochs`` epochs: nothing about the test sets influences training or the
choice of epoch. Each test orientation is scored with accuracy, precision, recall and F1, the
positive class being slip (label 1), and a confusion matrix; mean and std over the models.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

from tactilegcn.config.views import ORIENTATIONS
from tactilegcn.data.graphs import TactileGraphs, load_graphs
from tactilegcn.tracking.serving import log_and_register
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.cv import fit_members, prepare, resolve_device, run_params, run_tags

log = logging.getLogger(__name__)

POSITIVE_LABEL = 1  # slip: a missed slip is the costly error for a robot
METRICS = ("acc", "precision", "recall", "f1")


def score(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Accuracy, precision, recall, F1 (positive class: slip) and the confusion matrix."""
    p, r, f1, _ = precision_recall_fscore_support(
        y_true, y_pred, pos_label=POSITIVE_LABEL, average="binary", zero_division=0
    )
    cm = confusion_matrix(y_true, y_pred, labels=[0, 1])  # rows: true stable/slip
    return {
        "acc": float(accuracy_score(y_true, y_pred)),
        "precision": float(p),
        "recall": float(r),
        "f1": float(f1),
        "confusion": cm.tolist(),
    }


def evaluate(predictions: torch.Tensor, test: TactileGraphs) -> dict[str, dict[str, Any]]:
    """Per test orientation (and all together): metrics of every member, their mean and std."""
    labels = test.labels.numpy()
    orient = np.asarray(test.orientations)
    groups = {o: orient == o for o in ORIENTATIONS if (orient == o).any()}
    groups["all"] = np.ones(len(labels), dtype=bool)
    out = {}
    for name, mask in groups.items():
        per_member = [score(labels[mask], pred[mask]) for pred in predictions.numpy()]
        entry: dict[str, Any] = {"n": int(mask.sum())}
        for key in METRICS:
            values = np.array([m[key] for m in per_member])
            entry[key] = float(values.mean())
            entry[f"{key}_std"] = float(values.std(ddof=1)) if len(values) > 1 else 0.0
        entry["confusion"] = np.mean([m["confusion"] for m in per_member], axis=0).tolist()
        entry["confusion_per_model"] = [m["confusion"] for m in per_member]
        out[name] = entry
    return out


def generalize(cfg: Any) -> dict[str, Any]:
    """Train on all training grasps, score each test orientation, log one MLflow run.

    Writes ``{results_dir}/generalization/metrics.json`` naming the run. Returns its payload.
    """
    import mlflow

    from tactilegcn.tracking.store import log_metric_series, setup_experiment

    conf = prepare(cfg)
    gen = conf["pipeline"]["generalization"]
    conf["model"] = {**conf["model"], "depth": int(gen["depth"])}
    conf["graph"] = {**conf["graph"], "k": int(gen["k"])}
    tcfg, gcfg = conf["train"], conf["graph"]
    device = resolve_device(str(tcfg["device"]))
    train_set = load_graphs(gcfg["k"], "train", gcfg["root"])
    test_set = load_graphs(gcfg["k"], "test", gcfg["root"])
    members = int(tcfg["rounds"])
    everything = torch.arange(len(train_set))
    name = f"generalization-depth{gen['depth']}-k{gen['k']}"
    experiment_id = setup_experiment(conf["tracking"])
    log.info(
        "%s: %d model(s) on all %d training grasps, %d epochs",
        name,
        members,
        len(train_set),
        tcfg["epochs"],
    )
    with mlflow.start_run(
        experiment_id=experiment_id, run_name=name, tags=run_tags(conf, train_set, "generalization")
    ) as run:
        mlflow.log_params(run_params(conf))
        # the per-epoch "validation" here is accuracy on the training grasps themselves
        fitted = fit_members(
            train_set,
            [everything] * members,
            [everything] * members,
            conf["model"],
            tcfg,
            device,
            progress=not os.environ.get("CI"),
        )
        results = evaluate(fitted.predict(test_set.readings), test_set)
        # the registered model is the ensemble of the round models (mean slip probability)
        ensemble = fitted.log_proba(test_set.readings).exp().mean(0).argmax(-1)
        for group, entry in evaluate(ensemble.unsqueeze(0), test_set).items():
            results[group]["ensemble"] = {k: entry[k] for k in (*METRICS, "confusion")}
        loss, acc = fitted.history.train_loss.numpy(), fitted.history.val_acc.numpy()

        def series():
            yield "model.depth", gen["depth"], 0
            yield "graph.k", gen["k"], 0
            for group, entry in results.items():
                for key in METRICS:
                    yield f"test/{group}/{key}", entry[key], 0
                    yield f"test/{group}/{key}_std", entry[f"{key}_std"], 0
                    yield f"test/{group}/{key}_ensemble", entry["ensemble"][key], 0
            for epoch in range(loss.shape[0]):
                yield "train/loss", loss[epoch].mean(), epoch + 1
                yield "train/acc", acc[epoch].mean(), epoch + 1

        client = mlflow.MlflowClient()
        log_metric_series(client, run.info.run_id, series())
        model = None
        if gen.get("register_model", True):
            with tempfile.TemporaryDirectory() as tmp:
                model = log_and_register(fitted, conf["model"], tmp)
            log.info(
                "%s: logged as %s, registered as %s version %s (%s)",
                name,
                model["model_uri"],
                model["registered_model"],
                model["version"],
                model["alias_uri"],
            )
        payload = {
            "run_id": run.info.run_id,
            "profile": str(tcfg["profile"]),
            "models": members,
            "epochs": int(tcfg["epochs"]),
            "depth": int(gen["depth"]),
            "k": int(gen["k"]),
            "positive_class": "slip (1)",
            "model": model,
            "test": results,
        }
        with tempfile.TemporaryDirectory() as tmp:
            write_json(Path(tmp) / "test_metrics.json", payload)
            client.log_artifacts(run.info.run_id, tmp)
    out = Path(conf["pipeline"]["results_dir"]) / "generalization" / "metrics.json"
    write_json(out, payload)
    from tactilegcn.tracking.archive import FILENAME, export_runs

    export_runs(mlflow.MlflowClient(), [payload["run_id"]], out.parent / FILENAME)
    for group, entry in results.items():
        log.info(
            "%s: acc %.3f precision %.3f recall %.3f f1 %.3f",
            group,
            entry["acc"],
            entry["precision"],
            entry["recall"],
            entry["f1"],
        )
    return payload
