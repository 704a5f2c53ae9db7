"""Sweeps against a local ``mlflow server``: parallel writers lose nothing, and a server that
goes away mid-sweep is one named error after bounded retries, not a hang."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import pytest
from test_failures import (
    assert_two_complete_sweeps,
    runs_by,
    start_train,
    two_parallel_sweeps,
)
from test_serving import free_port

from tactilegcn.tracking.runs import PARENT_TAG
from tactilegcn.tracking.store import TrackingUnavailable, server_answers, server_errors_named

#: Environment of the servers the tests start: without MLflow's job execution (on by default
#: since MLflow 3), which starts a job runner and eight Huey consumers beside every server,
#: each importing mlflow: about ten extra processes and their CPU time per server, for
#: features (GenAI jobs) no test uses.
SERVER_ENV = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


def start_server(
    folder: Path, port: int | None = None, env: dict | None = None
) -> tuple[subprocess.Popen, str]:
    """``mlflow server`` on a SQLite store in ``folder`` (a free port unless given); its URI.

    Its output goes to ``folder/server.log``, shown if it does not come up.
    """
    port = port or free_port()
    uri = f"http://127.0.0.1:{port}"
    with open(folder / "server.log", "a") as log:
        proc = subprocess.Popen(
            [
                str(Path(sys.executable).with_name("mlflow")),
                "server",
                "--backend-store-uri",
                f"sqlite:///{folder}/server.db",
                "--artifacts-destination",
                (folder / "server-artifacts").as_uri(),
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--workers",
                "2",
            ],
            cwd=folder,
            env=(os.environ if env is None else env) | SERVER_ENV,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its workers go with it when the test kills the group
        )
    deadline = time.time() + 120
    while not server_answers(uri, timeout=1):
        if proc.poll() is not None or time.time() > deadline:
            stop_server(proc)
            tail = (folder / "server.log").read_text()[-3000:]
            raise RuntimeError(f"mlflow server did not start in 120 s:\n{tail}")
        time.sleep(0.5)
    return proc, uri


def stop_server(proc: subprocess.Popen) -> None:
    """Kill the server and its workers (SIGKILL: a server that goes away without a word)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.fixture
def server(tmp_path):
    proc, uri = start_server(tmp_path)
    yield proc, uri
    stop_server(proc)


def on_server(uri, *args):
    return (f"tracking.uri={uri}", "tracking.artifact_root=null", *args)


@pytest.mark.slow
def test_two_parallel_sweeps_share_one_server(repo_root, graph_root, tmp_path, server):
    _, uri = server
    two_parallel_sweeps(repo_root, graph_root, tmp_path, *on_server(uri))
    assert not (tmp_path / "mlflow.db").exists()  # everything went to the server
    client = mlflow.MlflowClient(uri)
    for run in assert_two_complete_sweeps(client):
        names = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert {"folds.csv", "fold_curves.csv", "learning_curve.png"} <= names
    # an error while the server answers is not the server's: it passes through as it is
    with pytest.raises(ValueError, match="not the server"), server_errors_named(uri):
        raise ValueError("not the server")


@pytest.mark.slow
def test_a_server_gone_mid_sweep_is_one_error_after_bounded_retries(
    repo_root, graph_root, tmp_path, server
):
    proc_server, uri = server
    args = on_server(uri, "-m", "model.depth=1,2,3", "train.epochs=2", "sweep.name=depth")
    proc = start_train(repo_root, graph_root, tmp_path, *args)
    client = mlflow.MlflowClient(uri)
    deadline = time.time() + 300
    while True:  # until the first configuration has FINISHED
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()[-3000:]
        try:
            if runs_by(client, run_name="depth1-k0", status="FINISHED"):
                break
        except Exception:
            pass
        time.sleep(0.2)
    stop_server(proc_server)
    gone = time.time()
    try:
        code = proc.wait(timeout=180)  # MLflow's own retries alone would wait ~4 min per call
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("train.py hung on a dead tracking server") from None
    waited = time.time() - gone
    stderr = proc.stderr.read()
    assert code == 1, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"train.py: error: tracking.uri={uri}: the MLflow tracking server"), (
        stderr[-3000:]
    )
    assert "does not answer (gave up after 3 retries: " in last
    print(f"train.py gave up {waited:.1f} s after the server died: {last}")
    assert waited < 120, waited

    # the server back (same store), the same command with reuse: the sweep completes
    from tactilegcn.experiments.identity import REUSED_TAG

    proc_server, _ = start_server(tmp_path, int(uri.rsplit(":", 1)[1]))
    try:
        first = runs_by(client, run_name="depth1-k0", status="FINISHED")
        again = start_train(repo_root, graph_root, tmp_path, *args, "sweep.reuse=true")
        assert again.wait(timeout=300) == 0, again.stderr.read()[-3000:]
        parents = client.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'sweep'")
        old, new = sorted(parents, key=lambda r: r.info.start_time)
        assert old.info.status == "FAILED" and new.info.status == "FINISHED"
        children = {
            r.info.run_name: r
            for r in runs_by(client)
            if r.data.tags[PARENT_TAG] == new.info.run_id
        }
        assert sorted(children) == ["depth1-k0", "depth2-k0", "depth3-k0"]
        assert all(r.info.status == "FINISHED" for r in children.values())
        assert children["depth1-k0"].data.tags[REUSED_TAG] == first[0].info.run_id
        assert REUSED_TAG not in children["depth2-k0"].data.tags
    finally:
        stop_server(proc_server)


def test_errors_of_a_dead_server_are_named():
    uri = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    named = pytest.raises(TrackingUnavailable, match=rf"tracking.uri={uri}: .* does not answer")
    with named, server_errors_named(uri):
        raise ConnectionError("refused")
    # a local store: the error as it is
    with pytest.raises(ConnectionError), server_errors_named("sqlite:///x.db"):
        raise ConnectionError("refused")
