"""MLflow's own provenance on every run: the source tags and the data as dataset inputs."""

from __future__ import annotations

import json
import subprocess

import mlflow
import pytest
from stores import sqlite_tracking

from tactilegcn.config.views import data_config
from tactilegcn.tracking.provenance import (
    CV_CONTEXTS,
    DIGEST_CHARS,
    TEST_CONTEXTS,
    dataset_records,
    datasets_of,
    log_datasets,
    source_tags,
)
from tactilegcn.tracking.store import setup_experiment


def pinned(mirror_dir) -> dict[str, str]:
    """The dataset's own SHA256SUMS file: name -> sha256 (independent of params.yaml)."""
    out = {}
    for line in (mirror_dir / "SHA256SUMS").read_text().splitlines():
        sha, name = line.split()
        out[name] = sha
    return out


def test_source_tags_name_the_entry_and_the_checkout_commit(repo_root):
    tags = source_tags("train.py")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=repo_root, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert tags["mlflow.source.name"] == "train.py"
    assert tags["mlflow.source.type"] == "LOCAL"
    assert tags["mlflow.source.git.commit"] == head  # the bare sha, as MLflow's UI links it
    assert tags["tactilegcn.git.dirty"] in {"true", "false"}


def test_source_tags_outside_a_checkout_leave_the_commit_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    tags = source_tags("pipeline/baselines.py")
    assert tags == {"mlflow.source.name": "pipeline/baselines.py", "mlflow.source.type": "LOCAL"}


def test_dataset_records_are_the_pinned_files_by_context(project_params, mirror_dir):
    sums = pinned(mirror_dir)
    cv = dataset_records(data_config(project_params), CV_CONTEXTS)
    assert [r["name"] for r in cv] == [
        "bts3v2_palm_45.csv",
        "bts3v2_palm_down.csv",
        "bts3v2_palm_side.csv",
    ]
    assert {r["tags"]["mlflow.data.context"] for r in cv} == {"training"}
    full = dataset_records(data_config(project_params), TEST_CONTEXTS)
    assert len(full) == 6 and {r["name"] for r in full} == set(sums)
    for r in full:
        profile = json.loads(r["profile"])
        assert profile["sha256"] == sums[r["name"]]
        # MLflow caps a digest at 36 characters: the sha256's first 32 hex digits
        assert r["digest"] == sums[r["name"]][:DIGEST_CHARS] and len(r["digest"]) <= 36
        assert json.loads(r["source"]) == {"uri": f"data/raw/{r['name']}"}
        want = "test" if r["name"].endswith("_test.csv") else "training"
        assert r["tags"]["mlflow.data.context"] == want
    # the paper's counts travel with each file: 4682 training and 1149 test grasps
    for context, n in (("training", 4682), ("test", 1149)):
        got = sum(
            json.loads(r["profile"])["rows"]
            for r in full
            if r["tags"]["mlflow.data.context"] == context
        )
        assert got == n


def test_datasets_logged_to_a_store_read_back_as_logged(tmp_path, project_params, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    conf = sqlite_tracking(tmp_path)
    exp = setup_experiment(conf)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    client = mlflow.MlflowClient(conf.uri)
    run_id = client.create_run(exp, run_name="r").info.run_id
    records = dataset_records(data_config(project_params), TEST_CONTEXTS)
    log_datasets(client, run_id, records)
    assert datasets_of(client.get_run(run_id)) == records
    # nothing to log is no call at all (MLflow refuses an empty log_inputs on some stores)
    log_datasets(client, run_id, [])
    assert len(datasets_of(client.get_run(run_id))) == 6


def test_a_dataset_another_job_inserted_first_is_linked_on_a_retry(monkeypatch):
    """Parallel jobs log the same datasets: the store's insert races (a unique row of
    experiment, name and digest); the loser retries and links the row the winner wrote. The
    loss is told by its class, SQLAlchemy's IntegrityError, which MLflow raises its error from
    (SQLite and PostgreSQL word it differently), never by the words."""
    import sqlalchemy.exc
    from mlflow.exceptions import MlflowException

    from tactilegcn.tracking import provenance
    from tactilegcn.tracking.provenance import log_datasets

    monkeypatch.setattr(provenance.time, "sleep", lambda s: None)
    record = {
        "name": "f.csv", "digest": "0" * 32, "source_type": "local", "source": "{}",
        "schema": None, "profile": None, "tags": {"mlflow.data.context": "training"},
    }  # fmt: skip

    def lost_race() -> MlflowException:
        # as MLflow's session maker raises it: BAD_REQUEST, from the driver's error
        orig = Exception("duplicate key value violates unique constraint")
        cause = sqlalchemy.exc.IntegrityError("INSERT", {}, orig)
        try:
            raise MlflowException("any words") from cause
        except MlflowException as exc:
            return exc

    class Store:
        def __init__(self, errors):
            self.errors, self.calls = list(errors), 0

        def log_inputs(self, run_id, datasets):
            self.calls += 1
            if self.errors:
                raise self.errors.pop(0)

    store = Store([lost_race(), lost_race()])
    log_datasets(store, "run", [record])
    assert store.calls == 3  # two lost races, then linked
    for error in (
        MlflowException("RESOURCE_DOES_NOT_EXIST: run 'run' not found"),
        MlflowException("(sqlite3.IntegrityError) UNIQUE constraint failed"),  # words, no class
    ):
        other = Store([error])
        with pytest.raises(MlflowException) as raised:
            log_datasets(other, "run", [record])
        assert raised.value is error
        assert other.calls == 1  # any other error is not retried
    always = Store([lost_race() for _ in range(10)])
    with pytest.raises(MlflowException, match="any words"):
        log_datasets(always, "run", [record])
    assert always.calls == provenance.DATASET_RETRIES


@pytest.mark.slow
def test_every_archived_dirty_configuration_run_ran_its_commits_clean_training_code(tmp_path):
    """``tactilegcn.git.dirty: true`` says the checkout had uncommitted changes; the run's config
    key hashes the bytes of the training code it ran, so recomputing it from its commit's clean
    tree (its params and data as logged) tells whether the changes touched that code. The
    restore's note (restore.dirty_note) says they did not: this holds it to that."""
    import hashlib
    import json
    import subprocess
    import sys
    from pathlib import Path

    from tactilegcn.tracking.archive import find_archives, read_archive
    from tactilegcn.tracking.restore import CODE_KEY_TAG

    repo = Path(__file__).resolve().parents[1]
    dirty = [
        run
        for path in find_archives(repo / "results")
        for run in read_archive(path)["runs"]
        if run["tags"].get("tactilegcn.git.dirty") == "true" and CODE_KEY_TAG in run["tags"]
    ]
    assert dirty
    probe = (
        "import json, tactilegcn.{m}.identity as i; "
        "print(json.dumps([i.training_code_digest(), list(i.NOT_IN_KEY)]))"
    )
    digests = {}
    for commit in sorted({r["tags"]["mlflow.source.git.commit"] for r in dirty}):
        tree = tmp_path / commit[:7]
        subprocess.run(
            ["git", "worktree", "add", "-q", "--detach", str(tree), commit], cwd=repo, check=True
        )
        try:
            moved = (tree / "src/tactilegcn/experiments/identity.py").is_file()
            module = "experiments" if moved else "tracking"
            out = subprocess.run(
                [sys.executable, "-c", probe.format(m=module)],
                cwd=tree,
                env={"PYTHONPATH": str(tree / "src"), "PATH": "/usr/bin:/bin"},
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            digests[commit] = json.loads(out)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=repo)
    for run in dirty:
        tags = run["tags"]
        code, not_in_key = digests[tags["mlflow.source.git.commit"]]
        payload = {
            "params": {k: v for k, v in run["params"].items() if k not in not_in_key},
            "code": code,
            "data": {
                k.removeprefix("data.sha256."): v
                for k, v in sorted(tags.items())
                if k.startswith("data.sha256.")
            },
        }
        key = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()
        assert key == tags[CODE_KEY_TAG], (run["run_id"], run["run_name"])
