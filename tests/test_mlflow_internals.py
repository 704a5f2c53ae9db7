"""The one door to MLflow's internals (tracking/mlflow_internals.py) on the stores it meets:
SQLite in process, an ``mlflow server``, and PostgreSQL where it is installed. Also: only
"not found" means a run is absent, and a lost insert race is told by its class, not its words."""

from __future__ import annotations

import base64
import gzip
import json
import os
import shutil
import sqlite3
import subprocess
import tempfile
import uuid
from pathlib import Path

import mlflow
import pytest
import sqlalchemy
from mlflow.entities import Dataset, DatasetInput
from mlflow.exceptions import MlflowException, RestException
from stores import sqlite_tracking

from tactilegcn.tracking import provenance
from tactilegcn.tracking.archive import FORMAT, VERSION
from tactilegcn.tracking.mlflow_internals import (
    NotASqlStore,
    hard_delete_run,
    insert_run,
    is_write_conflict,
    log_artifacts_at,
    sql_store,
)
from tactilegcn.tracking.restore import restore_archives
from tactilegcn.tracking.runs import find_run, is_not_found

# SQLite turns a trigger's RAISE(ABORT) into a constraint error (IntegrityError), worded as the
# test likes: nothing in it says "UNIQUE" or "duplicate"
REFUSE_DATASETS = (
    "CREATE TRIGGER refuse BEFORE INSERT ON datasets BEGIN SELECT RAISE(ABORT, 'refused'); END"
)


def archived_run(**changes) -> dict:
    """One run as an archive holds it (the fields :func:`read_archive` requires, and a file)."""
    run = {
        "run_id": uuid.uuid4().hex,
        "run_name": "restored",
        "status": "FINISHED",
        "start_time": 1_700_000_000_000,
        "end_time": 1_700_000_100_000,
        "user_id": "someone",
        "params": {"model.depth": "3"},
        "tags": {"note": "archived"},
        "metrics": {"val/acc": [[1, 1_700_000_000_500, 0.75]]},
        "artifacts": {"sub/note.txt": base64.b64encode(b"kept").decode()},
    }
    return run | changes


def write_archive(path: Path, runs: list[dict]) -> Path:
    payload = {"format": FORMAT, "version": VERSION, "experiment": None, "runs": runs}
    path.write_bytes(gzip.compress(json.dumps(payload).encode()))
    return path


def dataset() -> list[DatasetInput]:
    return [DatasetInput(Dataset("f.csv", uuid.uuid4().hex, "local", "{}"))]


def backend_down(monkeypatch) -> None:
    """Every run read fails in the database itself (as a locked or unreachable one does); MLflow's
    session maker wraps the SQLAlchemy error as its own, as it does any backend error."""
    import sqlalchemy.exc
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    def locked(self, session, run_uuid, eager=False):
        raise sqlalchemy.exc.OperationalError("SELECT runs", {}, Exception("database is locked"))

    monkeypatch.setattr(SqlAlchemyStore, "_get_run", locked)


def test_a_run_is_absent_only_when_the_store_says_not_found(tmp_path, monkeypatch):
    client = mlflow.MlflowClient(sqlite_tracking(tmp_path).uri)
    run_id = client.create_run(client.create_experiment("e")).info.run_id
    assert find_run(client, run_id).info.run_id == run_id
    assert find_run(client, uuid.uuid4().hex) is None
    backend_down(monkeypatch)
    with pytest.raises(MlflowException, match="database is locked") as err:
        find_run(client, run_id)
    assert not is_not_found(err.value)


def test_a_restore_stops_at_a_store_error_other_than_not_found(tmp_path, monkeypatch):
    """A store that fails to read is not an empty store: nothing is inserted over its runs."""
    target = sqlite_tracking(tmp_path)
    run = archived_run()
    path = write_archive(tmp_path / "runs.json.gz", [run])
    restore_archives([path], target)  # the experiment exists; the run is restored
    client = mlflow.MlflowClient(target.uri)
    other = archived_run()
    path = write_archive(tmp_path / "more.json.gz", [run, other])
    with monkeypatch.context() as patch:
        backend_down(patch)
        with pytest.raises(MlflowException, match="database is locked"):
            restore_archives([path], target)
    assert find_run(client, other["run_id"]) is None
    assert restore_archives([path], target) == {"restored": 1, "present": 1, "models": 0}


def check_restore_and_delete(uri: str, tracking, run: dict) -> None:
    """A restored run keeps its id, data and file; a hard delete removes it so its id is free."""
    path = write_archive(Path(tempfile.mkdtemp()) / "runs.json.gz", [run])
    assert restore_archives([path], tracking)["restored"] == 1
    client = mlflow.MlflowClient(uri)
    got = client.get_run(run["run_id"])
    info = got.info
    assert (info.run_name, info.status, info.user_id) == ("restored", "FINISHED", "someone")
    assert (got.info.start_time, got.info.end_time) == (run["start_time"], run["end_time"])
    assert got.data.params == run["params"] and got.data.metrics == {"val/acc": 0.75}
    local = client.download_artifacts(run["run_id"], "sub/note.txt", tempfile.mkdtemp())
    assert Path(local).read_bytes() == b"kept"
    experiment = client.get_experiment(got.info.experiment_id)
    store = sql_store(uri, experiment.artifact_location)
    hard_delete_run(store, run["run_id"])
    assert find_run(client, run["run_id"]) is None
    insert_run(store, experiment.experiment_id, experiment.artifact_location, run)
    assert client.get_run(run["run_id"]).info.status == "RUNNING"


def test_internals_on_sqlite(tmp_path):
    tracking = sqlite_tracking(tmp_path)
    check_restore_and_delete(tracking.uri, tracking, archived_run())
    with pytest.raises(NotASqlStore):
        sql_store("http://127.0.0.1:5000", str(tmp_path))


def test_a_lost_insert_race_is_told_by_its_class_not_its_words(tmp_path):
    client = mlflow.MlflowClient(sqlite_tracking(tmp_path).uri)
    run_id = client.create_run(client.create_experiment("e")).info.run_id
    with sqlite3.connect(tmp_path / "mlflow.db") as db:
        db.execute(REFUSE_DATASETS)
    with pytest.raises(MlflowException) as err:
        client.log_inputs(run_id, datasets=dataset())
    assert "UNIQUE" not in str(err.value) and err.value.error_code == "BAD_REQUEST"
    assert is_write_conflict(err.value)
    # the words alone are not the class; nor is another database error
    assert not is_write_conflict(MlflowException("UNIQUE constraint failed: datasets.name"))
    assert not is_write_conflict(RestException({"error_code": "BAD_REQUEST", "message": "x"}))
    with pytest.raises(MlflowException) as err:
        client.log_inputs(uuid.uuid4().hex, datasets=dataset())
    assert is_not_found(err.value) and not is_write_conflict(err.value)


@pytest.mark.slow
def test_internals_through_an_mlflow_server(tmp_path, monkeypatch):
    from test_tracking_server import start_server, stop_server

    proc, uri = start_server(tmp_path)
    before = mlflow.get_tracking_uri()
    try:
        client = mlflow.MlflowClient(uri)
        run = client.create_run(client.create_experiment("e")).info
        assert find_run(client, run.run_id).info.run_id == run.run_id
        assert find_run(client, uuid.uuid4().hex) is None
        with pytest.raises(NotASqlStore):
            sql_store(uri, str(tmp_path))
        # artifacts to the run's own URI (mlflow-artifacts:/…, proxied by the server, which
        # the repository finds as the tracking URI: MLflow's global one where an earlier test
        # in this process set it, so set here too, and put back below)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
        mlflow.set_tracking_uri(uri)
        (tmp_path / "up").mkdir()
        (tmp_path / "up" / "a.txt").write_text("sent")
        log_artifacts_at(run.artifact_uri, str(tmp_path / "up"))
        assert [a.path for a in client.list_artifacts(run.run_id)] == ["a.txt"]
        # a lost race in the server's database arrives as words only: SQLAlchemy's code of the
        # class is what tells it (the server's database says "refused", nothing about unique)
        with sqlite3.connect(tmp_path / "server.db") as db:
            db.execute(REFUSE_DATASETS)
        with pytest.raises(RestException) as err:
            client.log_inputs(run.run_id, datasets=dataset())
        assert "UNIQUE" not in str(err.value) and is_write_conflict(err.value)
        # so log_datasets retries it, as it would a race it lost in process
        monkeypatch.setattr(provenance.time, "sleep", lambda s: None)
        raising = _Raising(err.value)
        with pytest.raises(RestException):
            provenance.log_datasets(raising, run.run_id, [_record()])
        assert raising.calls == provenance.DATASET_RETRIES
        with pytest.raises(RestException) as err:
            client.log_inputs(uuid.uuid4().hex, datasets=dataset())
        assert is_not_found(err.value) and not is_write_conflict(err.value)
    finally:
        mlflow.set_tracking_uri(before)
        stop_server(proc)


class _Raising:
    """A client whose ``log_inputs`` always raises ``error``, counting its calls."""

    def __init__(self, error):
        self.error, self.calls = error, 0

    def log_inputs(self, run_id, datasets):
        self.calls += 1
        raise self.error


def _record() -> dict:
    return {
        "name": "f.csv", "digest": "0" * 32, "source_type": "local", "source": "{}",
        "schema": None, "profile": None, "tags": {"mlflow.data.context": "training"},
    }  # fmt: skip


# --- PostgreSQL: a throw-away cluster (initdb, pg_ctl) and MLflow's psycopg2 driver -------------


def _postgres_missing() -> str | None:
    missing = [c for c in ("initdb", "pg_ctl") if shutil.which(c) is None]
    if missing:
        return f"{', '.join(missing)} not on PATH (Debian: apt-get install postgresql)"
    try:
        import psycopg2  # noqa: F401
    except ImportError:
        return "psycopg2 not installed (pip install psycopg2-binary): MLflow's PostgreSQL driver"
    return None


@pytest.fixture
def postgres_uri(tmp_path):
    """A PostgreSQL database on a Unix socket in a short tmp folder; its SQLAlchemy URI (the
    psycopg2 driver named: SQLAlchemy 2.1 takes psycopg 3 for a bare ``postgresql://``).

    initdb refuses to run as root: as root, the cluster belongs to the ``postgres`` user.
    """
    from test_serving import free_port

    reason = _postgres_missing()
    if reason:
        pytest.skip(reason)
    folder = Path(tempfile.mkdtemp(prefix="pg", dir="/tmp"))  # a socket path stays < 108 bytes
    as_user: list[str] = []
    if os.geteuid() == 0:
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(folder, "postgres")
    port = free_port()
    data = folder / "data"

    def pg(*args: str) -> None:
        subprocess.run([*as_user, *args], check=True, capture_output=True, timeout=120)

    pg("initdb", "-D", str(data), "-A", "trust", "-U", "tactilegcn", "--no-sync")
    options = f"-k {folder} -p {port} -c listen_addresses='' -c fsync=off"
    pg("pg_ctl", "-D", str(data), "-o", options, "-l", str(folder / "log"), "-w", "start")
    try:
        yield f"postgresql+psycopg2://tactilegcn@/postgres?host={folder}&port={port}"
    finally:
        pg("pg_ctl", "-D", str(data), "-m", "immediate", "stop")
        shutil.rmtree(folder, ignore_errors=True)


PG_REFUSE_FUNCTION = (
    "CREATE FUNCTION refuse() RETURNS trigger AS $$ BEGIN "
    "RAISE EXCEPTION 'refused' USING ERRCODE = 'unique_violation'; END $$ LANGUAGE plpgsql"
)
PG_REFUSE_DATASETS = (
    "CREATE TRIGGER refuse BEFORE INSERT ON datasets FOR EACH ROW EXECUTE FUNCTION refuse()"
)


@pytest.mark.slow
def test_internals_on_postgresql(postgres_uri, tmp_path, monkeypatch):
    from dataclasses import replace

    monkeypatch.chdir(tmp_path)  # the store's default artifact root, ./mlruns
    tracking = replace(sqlite_tracking(tmp_path), uri=postgres_uri)
    check_restore_and_delete(postgres_uri, tracking, archived_run())
    client = mlflow.MlflowClient(postgres_uri)
    experiment_id = client.get_experiment_by_name(tracking.experiment).experiment_id
    run_id = client.create_run(experiment_id).info.run_id
    # PostgreSQL's own unique-violation error (SQLSTATE 23505), worded "refused"
    engine = sqlalchemy.create_engine(postgres_uri)
    with engine.begin() as db:
        db.execute(sqlalchemy.text(PG_REFUSE_FUNCTION))
        db.execute(sqlalchemy.text(PG_REFUSE_DATASETS))
    engine.dispose()
    with pytest.raises(MlflowException) as err:
        client.log_inputs(run_id, datasets=dataset())
    assert "UNIQUE" not in str(err.value) and is_write_conflict(err.value)
    assert find_run(client, uuid.uuid4().hex) is None
