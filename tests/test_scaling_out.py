"""Beyond one process: the submitit launcher (locally) and a real `mlflow server`."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest


def sweep(repo_root: Path, tmp_path: Path, graph_root: Path, env: dict, *args: str) -> None:
    cmd = [
        sys.executable,
        str(repo_root / "train.py"),
        "-m",
        *args,
        "train=ci",
        "train.epochs=1",
        f"graph.root={graph_root}",
        f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
        f"tracking.artifact_root={tmp_path}/mlruns",
        f"hydra.sweep.dir={tmp_path}/multirun",
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"train.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"


def base_env() -> dict:
    return {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"CI": "true"}


@pytest.mark.slow
def test_submitit_local_launcher(repo_root, graph_root, tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    import mlflow

    sweep(
        repo_root,
        tmp_path,
        graph_root,
        base_env(),
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "model.depth=1,2",
    )
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    runs = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    parents = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "configuration"]
    assert len(parents) == 1 and len(children) == 2
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}
    assert {int(r.data.metrics["model.depth"]) for r in children} == {1, 2}


def test_slurm_launcher_config_composes(repo_root):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(repo_root / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    assert launcher.gpus_per_node == 1 and launcher.timeout_min == 60


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rest(base: str, path: str, body: dict | None = None) -> dict:
    req = urllib.request.Request(
        base + path,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
        method="GET" if body is None else "POST",
    )
    with urllib.request.urlopen(req, timeout=30) as resp:
        return json.loads(resp.read())


@pytest.fixture
def mlflow_server(tmp_path):
    """A real `mlflow server` on 127.0.0.1 with a SQLite backend, stopped after the test."""
    from test_tracking_server import start_server, stop_server

    proc, uri = start_server(tmp_path, env=base_env())
    yield uri
    stop_server(proc)


@pytest.mark.slow
def test_parallel_sweep_against_mlflow_server(repo_root, graph_root, tmp_path, mlflow_server):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    env = base_env() | {"MLFLOW_TRACKING_URI": mlflow_server}
    sweep(
        repo_root,
        tmp_path,
        graph_root,
        env,
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "train.threads=1",
        "model.depth=1,2",
    )
    exp = rest(mlflow_server, "/api/2.0/mlflow/experiments/get-by-name?experiment_name=tactilegcn")
    found = rest(
        mlflow_server,
        "/api/2.0/mlflow/runs/search",
        {"experiment_ids": [exp["experiment"]["experiment_id"]], "max_results": 100},
    )
    runs = found["runs"]

    def tags(run):
        return {t["key"]: t["value"] for t in run["data"].get("tags", [])}

    parents = [r for r in runs if tags(r).get("tactilegcn.kind") == "sweep"]
    children = [r for r in runs if tags(r).get("tactilegcn.kind") == "configuration"]
    assert len(parents) == 1 and len(children) == 2
    parent_id = parents[0]["info"]["run_id"]
    assert {tags(r)["mlflow.parentRunId"] for r in children} == {parent_id}
    depths = sorted(
        int(m["value"]) for r in children for m in r["data"]["metrics"] if m["key"] == "model.depth"
    )
    assert depths == [1, 2]
    # the local SQLite store stayed untouched: the server got everything
    assert not (tmp_path / "mlflow.db").exists()
