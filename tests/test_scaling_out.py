"""Beyond one process: the submitit launcher (locally) and the SLURM launcher's config (a real
`mlflow server` shared by parallel sweeps: tests/test_tracking_server.py)."""

from __future__ import annotations

import os
import subprocess
import sys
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
