"""One configuration as one MLflow run: ``train(cfg)``, the testable entry point of ``train.py``.

It checks the config, copies a FINISHED run of the same config key (``sweep.reuse``) or logs
results the stacked launcher already trained (handed in as ``stacked``), or else cross-validates
the configuration (:func:`tactilegcn.training.cv.cross_validate`) with checkpoints, and logs
params, tags, the summary and per-epoch metrics, the per-fold table and curves, and the
learning-curve figure.
A run interrupted by SIGINT/SIGTERM ends KILLED, never FINISHED.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any

import mlflow
import pandas as pd
import yaml

from tactilegcn.config.checks import check_config
from tactilegcn.config.views import RunConfig, data_config, resolve, run_config
from tactilegcn.data.graphs import load_graphs
from tactilegcn.experiments.identity import (
    CONFIG_KEY_TAG,
    RESUMED_TAG,
    STACK_TAG,
    reuse_finished_run,
    run_checkpoint,
    run_params,
    run_tags,
)
from tactilegcn.experiments.stacked_results import StackedResults
from tactilegcn.files import progress_enabled
from tactilegcn.tracking.curves import fold_curves, learning_curve_figure
from tactilegcn.tracking.provenance import CV_CONTEXTS, dataset_records, log_datasets
from tactilegcn.tracking.runs import log_metric_series, reap_dead_runs
from tactilegcn.tracking.store import server_errors_named, setup_experiment, tracking_uri
from tactilegcn.training.cv import CVResult, cross_validate
from tactilegcn.training.members import check_model, model_widths, run_prefix
from tactilegcn.training.runtime import resolve_device, use_threads

log = logging.getLogger(__name__)


def prepare(cfg: Any) -> RunConfig:
    """The composed config checked and parsed once, with the process set up as it asks.

    A bad value stops here, before any run is created (:func:`check_config` names the field).
    """
    conf = resolve(cfg)
    check_config(conf)
    run = run_config(conf)
    check_model(run.model)  # a family's options: its constructor named them or not
    use_threads(run.train.threads)
    return run


def run_name(run: RunConfig) -> str:
    """``depth5-k0`` for the paper's GCN, ``gin-depth5-k0`` for another family."""
    name = f"depth{run.model.depth}-k{run.graph.k}"
    return run_prefix(run.model) + name


def train(cfg: Any, stacked: StackedResults | None = None) -> dict[str, float]:
    """Cross-validate one configuration and log it as an MLflow run; its summary metrics.

    ``stacked``: what the stacked launcher trained for this job's group; a result under this
    configuration's key is logged as it is, not trained again.
    """
    run = prepare(cfg)
    with server_errors_named(tracking_uri(run.tracking)):  # a server gone: one named error
        return _train(run, stacked)


def _train(run: RunConfig, stacked_group: StackedResults | None) -> dict[str, float]:
    conf, tcfg, mcfg = run.conf, run.train, run.model
    device = resolve_device(tcfg.device)
    graphs = load_graphs(run.graph.k, "train", run.graph.root)
    name = run_name(run)
    experiment_id = setup_experiment(run.tracking)
    client = mlflow.MlflowClient()
    reap_dead_runs(client, experiment_id)
    widths = model_widths(mcfg)
    tags = run_tags(conf, widths, graphs.meta["sources"], "configuration", "train.py")
    if conf["sweep"]["reuse"]:
        reused = reuse_finished_run(client, experiment_id, name, tags)
        if reused is not None:
            return reused
    stacked = stacked_group.get(tags[CONFIG_KEY_TAG]) if stacked_group is not None else None
    checkpoint = None if stacked else run_checkpoint(tcfg, tags[CONFIG_KEY_TAG])
    if stacked is not None:
        log.info("%s: trained in one stack (%s); logging it", name, stacked[1][STACK_TAG])
    else:
        log.info(
            "%s: %d x %d-fold CV, %d epochs, %s widths %s, on %s",
            name,
            tcfg.rounds,
            tcfg.folds,
            tcfg.epochs,
            mcfg.family,
            "-".join(map(str, widths)),
            device,
        )
    with mlflow.start_run(experiment_id=experiment_id, run_name=name, tags=tags) as active:
        try:
            mlflow.log_params(run_params(conf))
            datasets = dataset_records(data_config(conf), CV_CONTEXTS)
            log_datasets(client, active.info.run_id, datasets)
            if stacked is not None:  # trained already, in one stack with other configurations
                result, stack_tags = stacked
                mlflow.set_tags(stack_tags)
            else:
                progress = progress_enabled()
                result = cross_validate(graphs, mcfg, tcfg, device, progress, checkpoint)
            if checkpoint is not None and checkpoint.resumed_epoch:
                mlflow.set_tag(RESUMED_TAG, str(checkpoint.resumed_epoch))
            summary = result.summary(tcfg.rounds)
            _log_results(active.info.run_id, run, result, summary)
        except KeyboardInterrupt:  # SIGINT, or SIGTERM (train.py turns it into this)
            mlflow.end_run("KILLED")  # not FAILED, which MLflow would set
            log.warning("%s: interrupted, run %s ended KILLED", name, active.info.run_id)
            raise
    if checkpoint is not None:
        checkpoint.remove()  # the run is FINISHED and logged: a rerun is a new run
    log.info(
        "%s: val/acc_best_epoch %.4f, val/acc_final %.4f (%.1f s)",
        name,
        summary["val/acc_best_epoch"],
        summary["val/acc_final"],
        result.seconds,
    )
    return summary


def _log_results(run_id: str, run: RunConfig, result: CVResult, summary: dict[str, float]) -> None:
    client = mlflow.MlflowClient()
    acc, loss = result.history.val_acc.numpy(), result.history.train_loss.numpy()

    def series():
        yield "model.depth", run.model.depth, 0
        yield "graph.k", run.graph.k, 0
        for key, value in summary.items():
            yield key, value, 0
        for epoch in range(acc.shape[0]):
            yield "val/acc", acc[epoch].mean(), epoch + 1
            yield "train/loss", loss[epoch].mean(), epoch + 1

    log_metric_series(client, run_id, series())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "config.yaml").write_text(yaml.safe_dump(run.conf, sort_keys=False))
        pd.DataFrame(result.fold_table()).to_csv(tmp / "folds.csv", index=False)
        if run.tracking.log_fold_curves:
            # per-fold curves as a table, not as metrics: the UI's metric charts then start with
            # the fold means (train/, val/) instead of 2 charts per fold-model
            fold_curves(result.folds, acc, loss).to_csv(tmp / "fold_curves.csv", index=False)
        learning_curve_figure(acc, loss, tmp / "learning_curve.png")
        client.log_artifacts(run_id, str(tmp))
