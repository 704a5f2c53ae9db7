"""Killed runs are never results: SIGINT/SIGTERM end KILLED, SIGKILL is found and marked FAILED."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import mlflow
import pytest
from stores import sqlite_tracking

from tactilegcn.tracking.runs import (
    FAILURE_TAG,
    HOST_TAG,
    PARENT_TAG,
    PID_TAG,
    process_tags,
    reap_dead_runs,
)
from tactilegcn.tracking.store import setup_experiment
from tactilegcn.tracking.summaries import MissingRunError, child_runs


@pytest.fixture
def store(tmp_path):
    conf = sqlite_tracking(tmp_path)
    exp = setup_experiment(conf)
    os.environ.pop("MLFLOW_TRACKING_URI", None)
    return mlflow.MlflowClient(conf.uri), exp


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_runs_of_dead_processes_on_this_host_are_marked_failed(store):
    client, exp = store
    here = process_tags()
    dead = client.create_run(exp, run_name="dead", tags={**here, PID_TAG: str(dead_pid())})
    alive = client.create_run(exp, run_name="alive", tags=here)
    elsewhere = client.create_run(
        exp, run_name="other", tags={HOST_TAG: "another-host", PID_TAG: "1"}
    )
    untagged = client.create_run(exp, run_name="untagged")
    assert reap_dead_runs(client, exp) == [dead.info.run_id]
    assert client.get_run(dead.info.run_id).info.status == "FAILED"
    assert (
        "ended without closing the run" in client.get_run(dead.info.run_id).data.tags[FAILURE_TAG]
    )
    for run in (alive, elsewhere, untagged):
        assert client.get_run(run.info.run_id).info.status == "RUNNING"


def test_a_sweep_with_an_unfinished_run_is_refused_by_name(store):
    client, exp = store
    parent = client.create_run(exp, run_name="depth")
    pid = parent.info.run_id
    ok = client.create_run(exp, run_name="depth1-k0", tags={PARENT_TAG: pid})
    client.set_terminated(ok.info.run_id)
    # the sweep's own summary reads its children while the parent still runs
    assert [r.info.run_id for r in child_runs(client, pid)] == [ok.info.run_id]
    with pytest.raises(MissingRunError, match=rf"depth {pid} \(RUNNING\)"):
        child_runs(client, pid, require_finished=True)  # what the report asks
    killed = client.create_run(exp, run_name="depth2-k0", tags={PARENT_TAG: pid})
    client.set_terminated(killed.info.run_id, "KILLED")
    client.set_terminated(pid)
    with pytest.raises(MissingRunError, match=rf"depth2-k0 {killed.info.run_id} \(KILLED\)"):
        child_runs(client, pid, require_finished=True)


def start_train(repo_root, graph_root, tmp_path, *args):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | {"CI": "true"}
    return subprocess.Popen(
        [
            sys.executable,
            str(repo_root / "train.py"),
            *(a for a in args if a.startswith("-")),
            "train=ci",
            "train.epochs=400",  # far longer than the test waits, unless args say otherwise
            f"graph.root={graph_root}",
            f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
            f"tracking.artifact_root={tmp_path}/mlruns",
            f"hydra.sweep.dir={tmp_path}/multirun",
            f"hydra.run.dir={tmp_path}/outputs",
            *(a for a in args if not a.startswith("-")),
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_foreground_signals,
    )


def _foreground_signals() -> None:
    """In the child: SIGINT as a terminal's foreground job gets it. A shell starts background
    jobs (``cmd &``, e.g. CI started by ``nohup … &``) with SIGINT ignored, the child inherits
    that and Python then installs no KeyboardInterrupt handler: the sweep would run to its end
    (seen: exit 0 65.9 s after SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def created_store(tmp_path) -> str:
    """The SQLite store train.py will use, created (its tables migrated) before train.py starts:
    a reader that opens a store while another process migrates it races MLflow's migrations
    (seen: train.py failing with "AttributeError: dimension_attributes")."""
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    mlflow.MlflowClient(uri).search_experiments()
    return uri


def wait_for_training(client_uri, proc, timeout=120):
    """The first configuration run, once it has logged its params (training under way)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        try:
            runs = mlflow.MlflowClient(client_uri).search_runs(
                ["1"], filter_string="tags.`tactilegcn.kind` = 'configuration'"
            )
        except Exception:  # the sweep's parent or runs not there yet
            runs = []
        if runs and runs[0].data.params:
            time.sleep(2)
            return runs[0]
        time.sleep(0.5)
    raise AssertionError("training did not start")


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_an_interrupted_sweep_ends_killed(repo_root, graph_root, tmp_path, signum):
    uri = created_store(tmp_path)
    proc = start_train(repo_root, graph_root, tmp_path, "-m", "model.depth=1,2", "graph.k=0")
    run = wait_for_training(uri, proc)
    sent = time.time()
    proc.send_signal(signum)
    code = proc.wait(timeout=120)
    client = mlflow.MlflowClient(uri)
    runs = {r.info.run_name: r for r in client.search_runs(["1"])}
    # Seen once: exit 0 with an empty stderr. Say how long after the signal and in which state
    # the runs were, to tell an ignored signal (the sweep ran on to its end) from anything else.
    assert code == 130, (
        f"exit {code} {time.time() - sent:.1f} s after {signum.name} (sent while "
        f"{run.info.run_name} trained); runs: { {n: r.info.status for n, r in runs.items()} }; "
        f"stderr: {proc.stderr.read()[-3000:]}"
    )
    assert runs[run.info.run_name].info.status == "KILLED"
    # the parent, named after the sweep's own overrides (hydra.* and tracking.* are no part)
    assert runs["train=ci epochs=400 depth=1,2 k=0"].info.status == "KILLED"
    assert "depth2-k0" not in runs  # the sweep stopped at its first configuration


@pytest.mark.slow
def test_a_sigkilled_sweep_is_marked_failed_by_the_next(repo_root, graph_root, tmp_path):
    uri = created_store(tmp_path)
    proc = start_train(repo_root, graph_root, tmp_path, "-m", "model.depth=1,2", "graph.k=0")
    run = wait_for_training(uri, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    client = mlflow.MlflowClient(uri)
    assert client.get_run(run.info.run_id).info.status == "RUNNING"  # nobody closed it
    # the next sweep (one configuration, one epoch) finds both runs dead and closes them
    again = start_train(repo_root, graph_root, tmp_path, "-m", "model.depth=1", "train.epochs=1")
    assert again.wait(timeout=300) == 0, again.stderr.read()[-3000:]
    runs = client.search_runs(["1"], filter_string=f"attributes.run_id = '{run.info.run_id}'")
    assert runs[0].info.status == "FAILED"
    parent = client.get_run(run.data.tags[PARENT_TAG])
    assert parent.info.status == "FAILED" and FAILURE_TAG in parent.data.tags


def runs_by(client, **where):
    """Configuration runs, with optional status/name filters."""
    runs = client.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'configuration'")
    return [r for r in runs if all(getattr(r.info, k) == v for k, v in where.items())]


@pytest.mark.slow
def test_a_sigkilled_sweep_resumes_without_retraining(repo_root, graph_root, tmp_path):
    """Fault injection: SIGKILL after the first of 4 configurations, rerun the same command."""
    from tactilegcn.experiments.identity import REUSED_TAG

    def sweep(folder, reuse):
        folder.mkdir(exist_ok=True)
        return start_train(
            repo_root,
            graph_root,
            folder,
            "-m",
            "model.depth=1..4",
            "graph.k=0",
            "train.epochs=3",
            "sweep.name=depth",
            f"sweep.summary={folder}/summary",
            f"sweep.reuse={str(reuse).lower()}",
        )

    uri = created_store(tmp_path)
    proc = sweep(tmp_path, reuse=True)
    deadline = time.time() + 300
    client = mlflow.MlflowClient(uri)
    while True:  # until the first configuration has FINISHED and the second has started
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()[-3000:]
        try:
            second = [r for r in runs_by(client, run_name="depth2-k0") if r.data.params]
        except Exception:
            second = []
        if second:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    first = runs_by(client, run_name="depth1-k0", status="FINISHED")
    assert len(first) == 1 and not (tmp_path / "summary").exists()

    again = sweep(tmp_path, reuse=True)
    assert again.wait(timeout=600) == 0, again.stderr.read()[-3000:]
    parents = client.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'sweep'")
    latest = max(parents, key=lambda r: r.info.start_time)
    assert latest.info.status == "FINISHED"
    children = [r for r in runs_by(client) if r.data.tags[PARENT_TAG] == latest.info.run_id]
    assert sorted(r.info.run_name for r in children) == [f"depth{d}-k0" for d in (1, 2, 3, 4)]
    assert all(r.info.status == "FINISHED" for r in children)
    reused = {r.info.run_name: r.data.tags.get(REUSED_TAG) for r in children}
    assert reused == {  # the first was copied, not trained again; the others were trained
        "depth1-k0": first[0].info.run_id,
        "depth2-k0": None,
        "depth3-k0": None,
        "depth4-k0": None,
    }
    killed = client.get_run(second[0].info.run_id)
    assert killed.info.status == "FAILED" and FAILURE_TAG in killed.data.tags

    # the summary equals an uninterrupted sweep's (its own store, nothing to reuse)
    clean = tmp_path / "clean"
    proc = sweep(clean, reuse=False)
    assert proc.wait(timeout=600) == 0, proc.stderr.read()[-3000:]
    got, want = tmp_path / "summary", clean / "summary"
    assert (got / "points.csv").read_text() == (want / "points.csv").read_text()
    metrics = [json.loads((d / "metrics.json").read_text()) for d in (got, want)]
    for m in metrics:
        del m["parent_run_id"]
    assert metrics[0] == metrics[1]


def two_parallel_sweeps(repo_root, graph_root, tmp_path, *args) -> None:
    """Two joblib sweeps ("left", "right"; 2 workers, 4 configurations each) started together;
    asserts both ended 0."""
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    procs = []
    for name in ("left", "right"):
        (tmp_path / name).mkdir()
        procs.append(
            start_train(
                repo_root,
                graph_root,
                tmp_path,
                "-m",
                "hydra/launcher=joblib",
                "hydra.launcher.n_jobs=2",
                "train.threads=1",
                "train.epochs=2",
                "model.depth=1,2",
                "graph.k=0,3",
                f"sweep.name={name}",
                f"hydra.sweep.dir={tmp_path}/{name}/multirun",
                *args,
            )
        )
    for proc in procs:
        assert proc.wait(timeout=600) == 0, proc.stderr.read()[-3000:]


def assert_two_complete_sweeps(client) -> list:
    """Both sweeps FINISHED, each with its 4 configurations FINISHED exactly once; their runs."""
    parents = client.search_runs(["1"], filter_string="tags.`tactilegcn.kind` = 'sweep'")
    assert sorted(p.info.run_name for p in parents) == ["left", "right"]
    runs = []
    for parent in parents:
        assert parent.info.status == "FINISHED"
        children = [r for r in runs_by(client) if r.data.tags[PARENT_TAG] == parent.info.run_id]
        got = sorted(
            (int(r.data.metrics["model.depth"]), int(r.data.metrics["graph.k"])) for r in children
        )
        assert got == [(1, 0), (1, 3), (2, 0), (2, 3)], parent.info.run_name
        assert all(r.info.status == "FINISHED" for r in children)
        assert all(len(client.get_metric_history(r.info.run_id, "val/acc")) == 2 for r in children)
        runs += children
    return runs


@pytest.mark.slow
def test_two_parallel_sweeps_share_one_sqlite_store(repo_root, graph_root, tmp_path):
    """Two joblib sweeps (2 workers each) at once against one SQLite store: nothing lost."""
    two_parallel_sweeps(repo_root, graph_root, tmp_path)
    assert_two_complete_sweeps(mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db"))


@pytest.mark.slow
def test_a_failing_sweep_callback_fails_the_sweep(repo_root, graph_root, tmp_path):
    """Hydra only warns about a callback's exception; ours end the process with exit code 1."""
    (tmp_path / "file").write_text("not a folder")
    proc = start_train(
        repo_root,
        graph_root,
        tmp_path,
        "-m",
        "model.depth=1",
        "train.epochs=1",
        f"sweep.summary={tmp_path}/file/summary",  # cannot be created
    )
    assert proc.wait(timeout=300) == 1
    err = proc.stderr.read()
    assert "train.py: error: sweep bookkeeping failed: " in err, err[-3000:]
