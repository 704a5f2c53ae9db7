"""The frozen DVC stage ``paper_protocol``: the paper's protocol run in full at its headline
point (depth 5, k = 0), and how much of the paper's numbers is selection.

Its two sweeps (``conf/experiment/paper_protocol_*.yaml``) train

* ``ours``: our recipe with the paper's budget (``train=paper``: 10 x 5-fold CV, 512 epochs);
* ``authors-*``: the authors' protocol at its full 512 epochs (batch size 1, Glorot, constant
  learning rate), one round of 5 folds, with their code's lr 1e-4 on raw readings and with the
  paper's lr 0.01 and their min-max flag;

and write trial summaries into ``results/paper_protocol/{ours,authors}/``. This step then reads
their runs back from MLflow and writes ``results/paper_protocol/``:

* ``metrics.json``: per run ``rounds``, ``folds``, ``epochs``, ``batch_size``, ``lr``,
  ``scaling``, ``acc_best_epoch`` (per fold-model the best validation epoch, averaged: the paper's
  number), ``acc_final`` (the last epoch), ``gap`` (best minus final), ``best_epoch_mean``,
  ``collapsed``, ``wall_s`` (the run's wall time on this machine) and ``train_s``; and
  ``test_selection``, the test-epoch diagnostic (:mod:`tactilegcn.evaluation.epoch_selection`);
* ``fold_curves.csv.gz``: every fold-model's validation accuracy and training loss per epoch;
* ``test_epochs.csv``: the diagnostic's test accuracies per model, epoch, test group and member.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import pandas as pd
import torch

from tactilegcn.config.views import resolve, tracking_config
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.epoch_selection import ROLES, probe_model, recipe_of
from tactilegcn.evaluation.selection_stats import matches_generalization, selection_summary
from tactilegcn.experiments.configuration import prepare
from tactilegcn.experiments.trials import read_trials
from tactilegcn.files import atomic_path
from tactilegcn.tracking.store import tracking_uri
from tactilegcn.tracking.summaries import MissingRunError, read_json, write_json
from tactilegcn.training.runtime import resolve_device

log = logging.getLogger(__name__)

PROTOCOL_DIR = "paper_protocol"  # results/<this>
SWEEP_DIRS = ("ours", "authors")  # its sweeps' trial summaries, results/<PROTOCOL_DIR>/<dir>
FOLD_CURVES = "fold_curves.csv.gz"
TEST_EPOCHS = "test_epochs.csv"
RUN_KEYS = (
    "depth",
    "k",
    "rounds",
    "folds",
    "epochs",
    "batch_size",
    "lr",
    "scaling",
    "lr_schedule",
    "init",
)


def run_label(sweep: str, trial: Mapping[str, Any]) -> str:
    """``ours``, or ``authors-lr0.0001-none`` for an authors'-protocol run."""
    if sweep == "ours":
        return "ours"
    return f"authors-lr{float(trial['lr']):g}-{trial['scaling']}"


def fold_statistics(curves: Any) -> dict[str, Any]:
    """From one run's fold curves (member, epoch, val_acc): the best-epoch and final accuracies
    (means over fold-models), the gap, and the best epochs (first epoch of each maximum)."""
    acc = curves.pivot(index="epoch", columns="member", values="val_acc").sort_index()
    values = acc.to_numpy(dtype=float)  # [epochs, members]
    best_at = values.argmax(0) + 1
    best, final = values.max(0), values[-1]
    return {
        "members": int(values.shape[1]),
        "acc_best_epoch": float(best.mean()),
        "acc_final": float(final.mean()),
        "gap": float(best.mean() - final.mean()),
        "acc_best_epoch_std": float(best.std(ddof=1)) if len(best) > 1 else 0.0,
        "acc_final_std": float(final.std(ddof=1)) if len(final) > 1 else 0.0,
        "best_epoch_mean": float(best_at.mean()),
        "best_epoch_median": float(np.median(best_at)),
        "best_epoch_min": int(best_at.min()),
        "best_epoch_max": int(best_at.max()),
    }


def _fold_curves(client: Any, run_id: str) -> Any:

    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = client.download_artifacts(run_id, "fold_curves.csv", tmp)
        except Exception as exc:  # absent artifact: MLflow raises its own error types
            raise MissingRunError(
                f"run {run_id}: no fold_curves.csv artifact (tracking.log_fold_curves must be on "
                f"for the paper_protocol sweeps): {exc}"
            ) from exc
        return pd.read_csv(path)


def protocol_runs(client: Any, root: str | Path) -> tuple[list[dict[str, Any]], Any]:
    """Every run of the stage's sweeps, summarised, and all their fold curves (with ``run``)."""

    root = Path(root)
    runs, tables = [], []
    for sweep in SWEEP_DIRS:
        if not (root / sweep / "trials.csv").is_file():
            raise MissingRunError(
                f"{root / sweep}/trials.csv: missing; run "
                f"`python train.py -m +experiment=paper_protocol_{sweep}` first"
            )
        for trial in read_trials([root / sweep]):
            label = run_label(sweep, trial)
            curves = _fold_curves(client, trial["run_id"])
            stats = fold_statistics(curves)
            if abs(stats["acc_best_epoch"] - float(trial["acc_best_epoch"])) > 1e-6:
                raise MissingRunError(
                    f"run {trial['run_id']}: fold curves give best-epoch accuracy "
                    f"{stats['acc_best_epoch']:.6f}, its metric {trial['acc_best_epoch']:.6f}"
                )
            info = client.get_run(trial["run_id"]).info
            runs.append(
                {
                    "run": label,
                    "run_id": trial["run_id"],
                    **{key: trial[key] for key in RUN_KEYS},
                    **stats,
                    "collapsed": int(trial["collapsed"]),
                    "wall_s": (info.end_time - info.start_time) / 1000.0,
                    "train_s": float(trial["train_s"]),
                }
            )
            tables.append(curves.assign(run=label))
    return runs, pd.concat(tables, ignore_index=True)


def test_selection(params: Mapping[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The test-epoch diagnostic for the generalization stage's two models (see
    :mod:`~tactilegcn.evaluation.epoch_selection`): its summary and its per-epoch rows."""

    conf = resolve(params)
    gen_path = Path(conf["pipeline"]["results_dir"]) / "generalization" / "metrics.json"
    gen = read_json(gen_path, "generalization")
    if gen["profile"] != conf["train"]["profile"]:
        raise MissingRunError(
            f"{gen_path}: trained with profile {gen['profile']!r}, params.yaml has "
            f"{conf['train']['profile']!r}: rerun `dvc repro generalization` first"
        )
    conf["model"] = {**conf["model"], "depth": int(gen["depth"])}
    setup = prepare(conf)
    device = resolve_device(setup.train.device)
    summary: dict[str, Any] = {"profile": gen["profile"], "models": {}}
    rows: list[dict[str, Any]] = []
    for role in ROLES:
        recipe = recipe_of(gen[role], role)
        k = int(recipe["k"])
        log.info("test-epoch diagnostic: %s (%s), every epoch on the test sets", role, recipe)
        train_set = load_graphs(k, "train", setup.graph.root)
        test = load_graphs(k, "test", setup.graph.root)
        found, seconds = probe_model(train_set, test, setup, recipe, device)
        scores = selection_summary(found)
        same, worst = matches_generalization(scores, gen[role])
        if not same:
            log.warning(
                "%s: the last epoch differs from the generalization stage's by %.4f", role, worst
            )
        summary["models"][role] = {
            **recipe,
            # the run it re-trains (not a run of this stage: no restorable citation)
            "generalization_run": gen[role]["run_id"],
            "train_s": seconds,
            "final_matches_generalization": same,
            "final_max_difference": worst,
            "groups": scores,
        }
        rows += [{"model": role, **row} for row in found]
    return summary, rows


def paper_protocol_stage(params: Mapping[str, Any]) -> dict[str, Any]:
    """Summarise the stage's sweeps and run the test-epoch diagnostic (see the module doc)."""

    root = Path(str(params["pipeline"]["results_dir"])) / PROTOCOL_DIR
    client = mlflow.MlflowClient(tracking_uri(tracking_config(params["tracking"])))
    runs, curves = protocol_runs(client, root)
    for run in runs:
        log.info(
            "%s: %d x %d folds, %d epochs: best-epoch %.4f, final %.4f (gap %.4f), "
            "best epoch %.0f on average, %d collapsed, %.0f s",
            run["run"],
            run["rounds"],
            run["folds"],
            run["epochs"],
            run["acc_best_epoch"],
            run["acc_final"],
            run["gap"],
            run["best_epoch_mean"],
            run["collapsed"],
            run["wall_s"],
        )
    selection, rows = test_selection(params)
    with atomic_path(root / FOLD_CURVES) as tmp:
        curves.to_csv(tmp, index=False, compression="gzip")
    with atomic_path(root / TEST_EPOCHS) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    payload = {
        "machine": {"cpus": os.cpu_count(), "torch": torch.__version__},
        "runs": runs,
        "test_selection": selection,
    }
    write_json(root / "metrics.json", payload)
    return payload
