"""`train.py -m` sweeps: a parent MLflow run with one child per configuration."""

from __future__ import annotations

import os
import subprocess
import sys

import mlflow
import pytest


def run_train(repo_root, tmp_path, graph_root, *args: str) -> str:
    cmd = [
        sys.executable,
        str(repo_root / "train.py"),
        *args,
        "train=ci",
        "train.epochs=2",
        f"graph.root={graph_root}",
        f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
        f"tracking.artifact_root={tmp_path}/mlruns",
        f"hydra.sweep.dir={tmp_path}/multirun",
        f"hydra.run.dir={tmp_path}/outputs",
    ]
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"CI": "true"}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"train.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc.stdout + proc.stderr


def sweep_runs(tmp_path):
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    runs = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    parents = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "configuration"]
    assert len(parents) == 1, [r.data.tags for r in runs]
    return parents[0], children


@pytest.mark.slow
def test_smoke_multirun_with_inclusive_range_through_joblib_workers(
    repo_root, graph_root, tmp_path
):
    # the sweep syntax and the joblib launcher's parallel workers (2, one torch thread each, as
    # the pipeline's sweeps run) in one sweep: each worker's runs nest under the one parent
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    out = run_train(
        repo_root,
        tmp_path,
        graph_root,
        "-m",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "train.threads=1",
        "model.depth=1..2",
        "graph.k=0,3",
    )
    assert "Joblib.Parallel(n_jobs=2" in out
    parent, children = sweep_runs(tmp_path)
    assert len(children) == 4
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent.info.run_id}
    got = {(int(r.data.metrics["model.depth"]), int(r.data.metrics["graph.k"])) for r in children}
    assert got == {(1, 0), (1, 3), (2, 0), (2, 3)}
    for r in children:
        for key in (
            "val/acc_best_epoch",
            "val/acc_final",
            "val/acc_best_epoch_std",
            "val/acc_final_std",
        ):
            assert 0.0 <= r.data.metrics[key] <= 1.0
        assert r.info.status == "FINISHED"
    assert parent.info.status == "FINISHED"
    # no timestamped folders: Hydra writes only under the fixed sweep dir
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mlflow.db", "mlruns", "multirun"]


@pytest.mark.slow
def test_single_run_has_no_parent_and_logs_grouped_cv(repo_root, graph_root, tmp_path):
    # `python train.py train.cv=grouped train=ci`: one run, no parent, the protocol logged
    run_train(repo_root, tmp_path, graph_root, "train.cv=grouped", "model.depth=1")
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    assert "mlflow.parentRunId" not in run.data.tags
    assert run.data.params["train.cv"] == "grouped"
    assert run.data.tags["tactilegcn.cv"] == "grouped"
    assert run.data.metrics["val/members"] == 5


@pytest.mark.slow
def test_authors_profile_one_epoch_records_batch_size_one(repo_root, graph_root, tmp_path):
    # The check: `python train.py train=authors train.rounds=1 train.epochs=1` runs (all
    # five fold-models stacked at batch size 1: 3746 steps) and its run records batch size 1.
    cmd = [
        sys.executable, str(repo_root / "train.py"), "train=authors", "train.rounds=1",
        "train.epochs=1", f"graph.root={graph_root}",
        f"tracking.uri=sqlite:///{tmp_path}/mlflow.db", f"tracking.artifact_root={tmp_path}/mlruns",
        f"hydra.run.dir={tmp_path}/outputs",
    ]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"CI": "true"}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    p = run.data.params
    assert (p["train.profile"], p["train.batch_size"], p["train.scaling"]) == (
        "authors",
        "1",
        "none",
    )
    assert (p["train.lr"], p["train.epochs"], p["train.rounds"]) == ("0.01", "1", "1")
    assert run.data.metrics["val/members"] == 5
