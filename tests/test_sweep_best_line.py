"""A finished sweep ends with one line naming its best configuration, read off what its parent
run holds (the ``best/*`` metrics and the best run's tags), so the line and MLflow agree."""

from __future__ import annotations

import copy
import dataclasses
import logging

import mlflow
import pytest
from omegaconf import OmegaConf
from stores import sqlite_tracking

from tactilegcn.experiments.sweep import best_line, close_sweep, open_sweep
from tactilegcn.tracking.runs import PARENT_RUN_ENV, PARENT_TAG


@pytest.fixture(scope="module")
def sweep_config(tmp_path_factory, project_params):
    """The project's config on one scratch SQLite store, with a multirun's overrides."""
    root = tmp_path_factory.mktemp("best_line")
    params = copy.deepcopy(project_params)
    params["tracking"] = dataclasses.asdict(sqlite_tracking(root))
    params["graph"]["root"] = str(root / "graphs")
    (root / "graphs" / "k0").mkdir(parents=True)

    def make(overrides, name=None):
        config = OmegaConf.create({**params, "hydra": {"overrides": {"task": overrides}}})
        config.sweep.name = name
        return config

    return make


def child(client, parent, depth: int, acc: float, std: float | None, status="FINISHED") -> str:
    run = client.create_run(
        parent.info.experiment_id,
        run_name=f"depth{depth}-k0",
        tags={PARENT_TAG: parent.info.run_id},
    )
    rid = run.info.run_id
    client.log_param(rid, "model.depth", str(depth))
    metrics = {"val/acc_final": acc, "model.depth": depth, "graph.k": 0}
    if std is not None:
        metrics["val/acc_final_std"] = std
    for key, value in metrics.items():
        client.log_metric(rid, key, value)
    client.set_terminated(rid, status)
    return rid


def test_a_finished_sweep_logs_its_best_configuration_in_one_line(
    sweep_config, monkeypatch, caplog
):
    monkeypatch.delenv(PARENT_RUN_ENV, raising=False)
    config = sweep_config(["model.depth=4,5,6", "sweep.name=depth"], name="depth")
    pid = open_sweep(config)
    client = mlflow.MlflowClient(config.tracking.uri)
    parent = client.get_run(pid)
    child(client, parent, 4, 0.8402, 0.0151)
    best = child(client, parent, 5, 0.85149, 0.01249)
    child(client, parent, 6, 0.8301, 0.02)
    child(client, parent, 7, 0.99, 0.0, status="KILLED")  # no result
    with caplog.at_level(logging.INFO, logger="tactilegcn.experiments.sweep"):
        close_sweep(config, pid)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("sweep depth:")]
    assert lines == [
        f"sweep depth: best depth5-k0 acc_final 0.851 ± 0.012 (run {best[:8]}), of 3 finished "
        "configurations"
    ]
    # the same numbers as the parent's best/* metrics (what MLflow shows)
    parent = client.get_run(pid)
    assert parent.data.metrics["best/acc_final"] == pytest.approx(0.85149)
    assert parent.data.metrics["best/acc_final_std"] == pytest.approx(0.01249)
    assert parent.data.tags["tactilegcn.best_run_id"] == best
    assert best_line(parent) == lines[0]


def test_a_sweep_without_a_finished_configuration_says_so(sweep_config, monkeypatch, caplog):
    monkeypatch.delenv(PARENT_RUN_ENV, raising=False)
    config = sweep_config(["model.depth=1,2"])
    pid = open_sweep(config)
    client = mlflow.MlflowClient(config.tracking.uri)
    child(client, client.get_run(pid), 1, 0.9, None, status="FAILED")
    with caplog.at_level(logging.INFO, logger="tactilegcn.experiments.sweep"):
        close_sweep(config, pid)
    name = client.get_run(pid).info.run_name
    assert f"sweep {name}: no best configuration (0 finished configurations)" in caplog.messages


def test_the_line_of_a_best_run_without_a_spread():
    run = mlflow.entities.Run(
        mlflow.entities.RunInfo(
            "p" * 32, "0", "root", "FINISHED", 0, 1, "active", run_name="k", artifact_uri=""
        ),
        mlflow.entities.RunData(
            metrics=[mlflow.entities.Metric("best/acc_final", 0.9, 0, 0),
                     mlflow.entities.Metric("sweep/runs", 1.0, 0, 0)],
            tags=[mlflow.entities.RunTag("tactilegcn.best_run_id", "a" * 32)],
        ),
    )  # fmt: skip
    assert best_line(run) == (
        "sweep k: best aaaaaaaa acc_final 0.900 (run aaaaaaaa), of 1 finished configuration"
    )
