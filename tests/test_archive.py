"""The committed runs archive: export from one MLflow store, restore into another by run id."""

from __future__ import annotations

import dataclasses
import gzip
import json
import logging
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from urllib.parse import urlparse

import mlflow
import pandas as pd
import pytest
from mlflow.entities import Metric
from stores import sqlite_tracking

from tactilegcn.config.views import data_config
from tactilegcn.experiments.sweep_parent import fill_parent
from tactilegcn.tracking import archive, curves, restore
from tactilegcn.tracking.archive import (
    ArchiveError,
    cited_run_ids,
    export_runs,
    read_archive,
)
from tactilegcn.tracking.provenance import (
    CV_CONTEXTS,
    TEST_CONTEXTS,
    dataset_records,
    datasets_of,
    log_datasets,
)
from tactilegcn.tracking.quiet import known_mlflow_warnings_silenced
from tactilegcn.tracking.restore import restore_archives
from tactilegcn.tracking.runs import PARENT_TAG
from tactilegcn.tracking.store import setup_experiment


def tracking(tmp_path, name):
    return sqlite_tracking(tmp_path, name)


def fold_table(members: int, epochs: int) -> pd.DataFrame:
    rows = [
        {
            "member": m,
            "round": 0,
            "fold": m,
            "epoch": e,
            "val_acc": 0.5 + 0.01 * e + 0.001 * m,
            "train_loss": 1.0 / e,
        }
        for m in range(members)
        for e in range(1, epochs + 1)
    ]
    return pd.DataFrame(rows)


@pytest.fixture
def source(tmp_path, monkeypatch, project_params):
    """A store with a sweep parent, two configuration children and one unrelated run; the
    children logged the data files as MLflow datasets (training / test contexts)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    conf = tracking(tmp_path, "source")
    exp = setup_experiment(conf)
    client = mlflow.MlflowClient(conf.uri)
    parent = client.create_run(exp, run_name="depth", tags={"tactilegcn.kind": "sweep"})
    pid = parent.info.run_id
    children = []
    for depth in (1, 2):
        run = client.create_run(
            exp,
            run_name=f"depth{depth}-k0",
            tags={"tactilegcn.kind": "configuration", PARENT_TAG: pid, "model.widths": "8-8"},
        )
        rid = run.info.run_id
        contexts = CV_CONTEXTS if depth == 1 else TEST_CONTEXTS
        log_datasets(client, rid, dataset_records(data_config(project_params), contexts))
        client.log_param(rid, "model.depth", str(depth))
        table = fold_table(members=3, epochs=4)
        means = table.groupby("epoch")[["val_acc", "train_loss"]].mean()
        metrics = [Metric("model.depth", depth, 1000 + depth, 0)]
        for epoch, row in means.iterrows():
            metrics.append(Metric("val/acc", row["val_acc"], 2000 + epoch, int(epoch)))
            metrics.append(Metric("train/loss", row["train_loss"], 2000 + epoch, int(epoch)))
        client.log_batch(rid, metrics=metrics)
        folder = tmp_path / f"art{depth}"
        (folder / "sub").mkdir(parents=True)
        table.to_csv(folder / "fold_curves.csv", index=False)
        (folder / "config.yaml").write_text(f"model:\n  depth: {depth}\n")
        (folder / "sub" / "note.txt").write_bytes(b"\x00binary\xff")
        (folder / archive.RENDERED).write_bytes(b"not archived: re-rendered")
        client.log_artifacts(rid, str(folder))
        client.set_terminated(rid, "FINISHED", end_time=5000 + depth)
        children.append(rid)
    client.set_terminated(pid, "FINISHED", end_time=9000)
    other = client.create_run(exp, run_name="unrelated").info.run_id
    # mlflow.set_tracking_uri (in setup_experiment) exports MLFLOW_TRACKING_URI, which would
    # point every later store lookup of the test at this one
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    return {"conf": conf, "client": client, "parent": pid, "children": children, "other": other}


def snapshot(client, run_id):
    run = client.get_run(run_id)
    histories = {
        key: sorted((m.step, m.timestamp, m.value) for m in client.get_metric_history(run_id, key))
        for key in run.data.metrics
    }
    info = run.info
    return {
        "info": (info.run_name, info.status, info.start_time, info.end_time, info.user_id),
        "params": run.data.params,
        "tags": run.data.tags,
        "histories": histories,
        "datasets": datasets_of(run),
    }


def local_artifacts(client, run_id):
    root = Path(urlparse(client.get_run(run_id).info.artifact_uri).path)
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_restore_recreates_runs_with_their_ids(source, tmp_path):
    path = tmp_path / "results" / "sweep_depth" / archive.FILENAME
    payload = export_runs(source["client"], [source["parent"]], path)
    ids = [source["parent"], *source["children"]]
    # parent first, then its children by start time (then id); not the unrelated run
    start = {rid: source["client"].get_run(rid).info.start_time for rid in ids[1:]}
    children = sorted(ids[1:], key=lambda rid: (start[rid], rid))
    assert [r["run_id"] for r in payload["runs"]] == [ids[0], *children]
    first = path.read_bytes()
    export_runs(source["client"], [source["parent"]], path)
    assert path.read_bytes() == first  # same runs, same bytes: a rerun leaves git clean

    target = tracking(tmp_path, "target")
    counts = restore_archives([path], target)
    assert counts == {"restored": 3, "present": 0, "models": 0}
    client = mlflow.MlflowClient(target.uri)
    for run_id in ids:
        assert snapshot(client, run_id) == snapshot(source["client"], run_id)
    # the Dataset column: 3 training files, then 3 training + 3 test files, digests kept
    got = [datasets_of(client.get_run(rid)) for rid in source["children"]]
    assert [len(d) for d in got] == [3, 6]
    assert {r["tags"]["mlflow.data.context"] for r in got[1]} == {"training", "test"}
    with pytest.raises(mlflow.exceptions.MlflowException):
        client.get_run(source["other"])
    # nested under the parent, as the UI and the report find them
    kids = client.search_runs(
        [client.get_run(ids[0]).info.experiment_id],
        filter_string=f"tags.`{PARENT_TAG}` = '{ids[0]}'",
    )
    assert sorted(r.info.run_id for r in kids) == sorted(source["children"])
    # artifacts byte for byte (read from disk: both stores hold the same run ids); the learning
    # curve drawn again as a PNG
    for run_id in source["children"]:
        got = local_artifacts(client, run_id)
        want = local_artifacts(source["client"], run_id)
        assert set(got) == {"config.yaml", "fold_curves.csv", "sub/note.txt", archive.RENDERED}
        assert all(
            got[rel] == want[rel] for rel in ("config.yaml", "fold_curves.csv", "sub/note.txt")
        )
        assert got[archive.RENDERED][:8] == b"\x89PNG\r\n\x1a\n"
        assert want[archive.RENDERED] == b"not archived: re-rendered"
    # a second restore finds them all present and writes nothing
    assert restore_archives([path], target) == {"restored": 0, "present": 3, "models": 0}


@pytest.mark.slow
def test_many_figures_are_drawn_in_parallel_as_one_process_draws_them(
    source, tmp_path, monkeypatch
):
    path = tmp_path / "a" / archive.FILENAME
    export_runs(source["client"], [source["parent"]], path)
    again = tmp_path / "b" / archive.FILENAME  # the same runs in a second archive
    again.parent.mkdir()
    again.write_bytes(path.read_bytes())
    one = tracking(tmp_path, "one")
    assert restore_archives([path], one)["restored"] == 3  # 2 figures: drawn in this process
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)  # exported by the restore
    pools = []

    class Pool(curves.ProcessPoolExecutor):
        def __init__(self, workers, **kwargs):
            pools.append(workers)
            super().__init__(workers, **kwargs)

    monkeypatch.setattr(curves, "ProcessPoolExecutor", Pool)
    monkeypatch.setattr(curves, "PARALLEL_FROM", 2)
    monkeypatch.setattr(curves.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    many = tracking(tmp_path, "many")
    # a run in two archives is restored once, from the first
    assert restore_archives([path, again], many) == {"restored": 3, "present": 3, "models": 0}
    assert pools == [2]
    for run_id in source["children"]:
        drawn = local_artifacts(mlflow.MlflowClient(many.uri), run_id)[archive.RENDERED]
        assert drawn[:8] == b"\x89PNG\r\n\x1a\n"
        assert drawn == local_artifacts(mlflow.MlflowClient(one.uri), run_id)[archive.RENDERED]


@pytest.mark.slow
def test_a_failed_restore_leaves_no_half_run(source, tmp_path, monkeypatch):
    path = tmp_path / archive.FILENAME
    export_runs(source["client"], [source["parent"]], path)
    target = tracking(tmp_path, "target")

    def boom(client, run, figure=None):
        raise OSError("disk full")

    monkeypatch.setattr(restore, "_log_artifacts", boom)
    with pytest.raises(OSError, match="disk full"):
        restore_archives([path], target)
    client = mlflow.MlflowClient(target.uri)
    with pytest.raises(mlflow.exceptions.MlflowException):
        client.get_run(source["parent"])
    monkeypatch.undo()
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert restore_archives([path], target)["restored"] == 3


def test_bad_archives_and_stores_are_refused_by_name(source, tmp_path):
    good = tmp_path / archive.FILENAME
    export_runs(source["client"], [source["parent"]], good)
    truncated = tmp_path / "truncated.json.gz"
    truncated.write_bytes(good.read_bytes()[:100])
    with pytest.raises(ArchiveError, match="truncated.json.gz: not a readable runs archive"):
        read_archive(truncated)
    other = tmp_path / "other.json.gz"
    other.write_bytes(gzip.compress(json.dumps({"format": "something"}).encode()))
    with pytest.raises(ArchiveError, match="other.json.gz: not a tactilegcn-mlflow-runs archive"):
        read_archive(other)
    lacking = tmp_path / "lacking.json.gz"
    payload = read_archive(good)
    del payload["runs"][1]["metrics"]
    lacking.write_bytes(gzip.compress(json.dumps(payload).encode()))
    with pytest.raises(ArchiveError, match=r"lacking.json.gz: run #1 lacks \['metrics'\]"):
        read_archive(lacking)
    # a bad archive among good ones: refused before anything is written
    target = tracking(tmp_path, "target")
    with pytest.raises(ArchiveError, match="truncated"):
        restore_archives([good, truncated], target)
    assert not (tmp_path / "target.db").exists()
    server = replace(target, uri="http://127.0.0.1:9/")
    with pytest.raises(ArchiveError, match="needs a SQL tracking store"):
        restore_archives([good], server)


def old_sweep_archive(path):
    """An archive as the pipeline's sweeps wrote it before parents had params and metrics: a
    parent with none and one configuration run (hand-made: no store to export from)."""
    base = {"status": "FINISHED", "start_time": 1000, "end_time": 2000, "user_id": "someone"}
    base |= {"artifacts": {}, "inputs": [], "models": []}
    parent = {**base, "run_id": "a" * 32, "run_name": "depth", "params": {}, "metrics": {}}
    parent["tags"] = {"tactilegcn.kind": "sweep", "tactilegcn.sweep": "depth"}
    child = {**base, "run_id": "b" * 32, "run_name": "depth1-k0", "params": {"model.depth": "1"}}
    child["tags"] = {"tactilegcn.kind": "configuration", PARENT_TAG: "a" * 32}
    child["metrics"] = {"val/acc_final": [[0, 1500, 0.75]]}
    payload = {"format": archive.FORMAT, "version": archive.VERSION, "experiment": "tactilegcn"}
    payload |= {"roots": ["a" * 32], "runs": [parent, child]}
    path.write_bytes(gzip.compress(json.dumps(payload).encode()))
    return path


def test_a_restore_of_an_old_archive_warns_of_nothing_known_and_passes_others_through(
    tmp_path, monkeypatch, caplog
):
    """MLflow's known warnings are silenced while a restore runs (here SQLAlchemy's, raised from
    MLflow's store); an unrelated warning raised during the restore still shows."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    log_artifacts = restore._log_artifacts

    def unrelated(client, run, figure=None):
        warnings.warn("an unrelated warning", UserWarning, stacklevel=1)
        log_artifacts(client, run, figure)

    monkeypatch.setattr(restore, "_log_artifacts", unrelated)
    target = tracking(tmp_path, "target")
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        counts = restore_archives(
            [old_sweep_archive(tmp_path / "old.json.gz")], target, fill_parent=fill_parent
        )
    assert counts == {"restored": 2, "present": 0, "models": 0}
    assert [str(w.message) for w in shown] == ["an unrelated warning"] * 2  # one per run
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    # the parent, archived without a name of its own, params or metrics, gets them derived from
    # its one configuration run, as a sweep ending now derives them, and says so
    client = mlflow.MlflowClient(target.uri)
    parent = client.get_run("a" * 32)
    assert parent.info.run_name == "depth1-k0"  # its one configuration
    assert parent.data.tags["tactilegcn.sweep"] == "depth"  # the sweep's own name, kept
    assert parent.data.metrics == {"sweep/runs": 1.0, "best/acc_final": 0.75}
    assert parent.data.tags["tactilegcn.best_run_id"] == "b" * 32
    derived = parent.data.tags["tactilegcn.restore.derived"]
    assert "name (archived as 'depth')" in derived and "best/* metrics" in derived
    assert client.get_run("b" * 32).data.metrics == {"val/acc_final": 0.75}


def test_the_known_warnings_are_silenced_from_mlflow_only_and_only_inside():
    known = "\x1b[33mAn input example was not provided when logging the model. To ..."

    def warn(text, module, category=UserWarning):
        warnings.warn_explicit(text, category, "x.py", 1, module=module, registry={})

    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        with known_mlflow_warnings_silenced():
            warn(known, "mlflow.pyfunc")  # silenced
            warn("The ``noload`` loader strategy is deprecated", "mlflow.store", DeprecationWarning)
            warn(known, "somewhere.else")  # the same words from elsewhere: shown
            warn("another UserWarning of MLflow's", "mlflow.pyfunc")  # shown
            warn(known, "mlflow.pyfunc", RuntimeWarning)  # another category: shown
        warn(known, "mlflow.pyfunc")  # after the block: shown
    assert [(w.category, w.message.args[0][:12]) for w in shown] == [
        (UserWarning, known[:12]),
        (UserWarning, "another User"),
        (RuntimeWarning, known[:12]),
        (UserWarning, known[:12]),
    ]


def test_cited_run_ids_reads_metrics_and_runs_files(tmp_path):
    (tmp_path / "sweep").mkdir()
    (tmp_path / "sweep" / "metrics.json").write_text(
        json.dumps({"parent_run_id": "a" * 32, "points": {"depth1_k0": {"acc": 0.5}}})
    )
    (tmp_path / "baselines").mkdir()
    (tmp_path / "baselines" / "metrics.json").write_text(json.dumps({"logreg": {"acc": 0.7}}))
    (tmp_path / "baselines" / "runs.json").write_text(
        json.dumps({"parent_run_id": "b" * 32, "run_ids": {"logreg": "c" * 32}})
    )
    assert cited_run_ids(tmp_path) == {
        (tmp_path / "baselines" / "runs.json").as_posix(): ["b" * 32, "c" * 32],
        (tmp_path / "sweep" / "metrics.json").as_posix(): ["a" * 32],
    }


@pytest.mark.slow
def test_cli_names_a_cited_run_that_no_archive_holds(source, tmp_path, make_params, repo_root):
    results = tmp_path / "results"
    export_runs(source["client"], [source["parent"]], results / "sweep_depth" / archive.FILENAME)
    (results / "sweep_depth" / "metrics.json").write_text(
        json.dumps({"parent_run_id": source["parent"]})
    )
    (results / "generalization").mkdir()
    (results / "generalization" / "metrics.json").write_text(json.dumps({"run_id": "f" * 32}))
    target = tracking(tmp_path, "target")
    params = make_params(
        tracking=dataclasses.asdict(target), pipeline={"results_dir": str(results)}
    )
    env = {"PATH": "/usr/bin:/bin", "CI": "true"}
    proc = subprocess.run(
        [sys.executable, "-m", "tactilegcn.cli", "--params", str(params), "restore-runs"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert f"{'f' * 32} (" in proc.stderr and "generalization/metrics.json" in proc.stderr
    assert "Traceback" not in proc.stderr
    client = mlflow.MlflowClient(target.uri)
    assert client.get_run(source["parent"]).info.status == "FINISHED"
