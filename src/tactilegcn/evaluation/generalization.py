"""The generalization test: train the chosen network on all training grasps, score the test sets.

One model per round seed (``train.rounds`` of them, trained together as one stack) is trained
for exactly ``train.epochs`` epochs: nothing about the test sets influences training or the
choice of epoch. Each test orientation is scored with accuracy, precision, recall and F1, the
positive class being slip (label 1), and a confusion matrix; mean and std over the models.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any

import torch

from tactilegcn.config.views import resolve
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.scoring import METRICS, evaluate
from tactilegcn.files import progress_enabled
from tactilegcn.tracking.archive import FILENAME, export_runs
from tactilegcn.tracking.configuration import prepare
from tactilegcn.tracking.identity import run_params, run_tags
from tactilegcn.tracking.runs import log_metric_series
from tactilegcn.tracking.serving import log_and_register
from tactilegcn.tracking.store import setup_experiment
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.cv import fit_members
from tactilegcn.training.runtime import resolve_device

log = logging.getLogger(__name__)


def generalize(cfg: Any) -> dict[str, Any]:
    """Train on all training grasps, score each test orientation, log one MLflow run.

    Writes ``{results_dir}/generalization/metrics.json`` naming the run. Returns its payload.
    """
    import mlflow  # lazy: mlflow only when the stage runs

    conf = resolve(cfg)
    gen = conf["pipeline"]["generalization"]
    conf["model"] = {**conf["model"], "depth": int(gen["depth"])}
    conf["graph"] = {**conf["graph"], "k": int(gen["k"])}
    setup = prepare(conf)
    tcfg = setup.train
    device = resolve_device(tcfg.device)
    train_set = load_graphs(setup.graph.k, "train", setup.graph.root)
    test_set = load_graphs(setup.graph.k, "test", setup.graph.root)
    members = tcfg.rounds
    everything = torch.arange(len(train_set))
    name = f"generalization-depth{gen['depth']}-k{gen['k']}"
    experiment_id = setup_experiment(setup.tracking)
    log.info(
        "%s: %d model(s) on all %d training grasps, %d epochs",
        name,
        members,
        len(train_set),
        tcfg.epochs,
    )
    with mlflow.start_run(
        experiment_id=experiment_id,
        run_name=name,
        tags=run_tags(conf, setup.model.widths, train_set.meta["sources"], "generalization"),
    ) as run:
        mlflow.log_params(run_params(conf))
        # the per-epoch "validation" here is accuracy on the training grasps themselves
        fitted = fit_members(
            train_set,
            [everything] * members,
            [everything] * members,
            setup.model,
            tcfg,
            device,
            progress=progress_enabled(),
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
        if gen["register_model"]:
            with tempfile.TemporaryDirectory() as tmp:
                model = log_and_register(fitted, setup.model, tmp)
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
            "profile": tcfg.profile,
            "models": members,
            "epochs": tcfg.epochs,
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
