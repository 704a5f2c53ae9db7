"""Run bookkeeping: finding a run, nesting under a parent, who runs it, dead runs, the commit,
batched metrics."""

from __future__ import annotations

import logging
import os
import re
import socket
import subprocess
import time
from collections.abc import Iterable, Mapping
from typing import Any

log = logging.getLogger(__name__)

RUN_ID = re.compile(r"[0-9a-f]{32}")  # what MLflow's run ids are (uuid4 hex)
PARENT_RUN_ENV = "TACTILEGCN_MLFLOW_PARENT_RUN_ID"
PARENT_TAG = "mlflow.parentRunId"  # what MLflow's own nested runs set; the UI nests on it
_BATCH = 1000  # MLflow's per-request cap on metrics in log_batch
PIPELINE_OUTPUTS = ("dvc.lock", "results", "reports")  # rewritten by the pipeline itself


NOT_FOUND = "RESOURCE_DOES_NOT_EXIST"  # MLflow's error code for a run the store does not hold


def is_not_found(exc: BaseException) -> bool:
    """Whether ``exc`` is MLflow saying the thing asked for does not exist (any store)."""
    return getattr(exc, "error_code", None) == NOT_FOUND


def find_run(client: Any, run_id: str) -> Any | None:
    """The run ``run_id``, or None if the store does not hold it.

    Only MLflow's "does not exist" means absent: any other error (a locked database, a server
    error, a broken schema) propagates, so no caller takes a failing store for an empty one.
    """
    from mlflow.exceptions import MlflowException  # lazy: mlflow only once a store is used

    try:
        return client.get_run(run_id)
    except MlflowException as exc:
        if is_not_found(exc):
            return None
        raise


HOST_TAG, PID_TAG = "tactilegcn.host", "tactilegcn.pid"  # who runs it: found dead -> FAILED
FAILURE_TAG = "tactilegcn.failure"


def process_tags() -> dict[str, str]:
    """This process's host and pid, so that a later sweep can tell a dead run from a live one."""
    return {HOST_TAG: socket.gethostname(), PID_TAG: str(os.getpid())}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def reap_dead_runs(client: Any, experiment_id: str) -> list[str]:
    """Mark FAILED every RUNNING run of this host whose process is gone (SIGKILL, power loss).

    A run of another host, or one without the process tags, is left as it is. Returns the ids.
    """
    host = socket.gethostname()
    reaped = []
    for run in client.search_runs(
        [experiment_id], filter_string="attributes.status = 'RUNNING'", max_results=10_000
    ):
        tags = run.data.tags
        pid = tags.get(PID_TAG, "")
        if tags.get(HOST_TAG) != host or not pid.isdigit() or _alive(int(pid)):
            continue
        client.set_tag(
            run.info.run_id, FAILURE_TAG, f"process {pid} on {host} ended without closing the run"
        )
        client.set_terminated(run.info.run_id, "FAILED")
        log.warning(
            "MLflow run %s (%s) was left RUNNING by a dead process: marked FAILED",
            run.info.run_id,
            run.info.run_name,
        )
        reaped.append(run.info.run_id)
    return reaped


def git_commit(cwd: str | os.PathLike | None = None) -> str:
    """The checkout's commit (with ``-dirty`` if it has local changes), or "unknown"."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        # files the pipeline itself rewrites while it runs do not make the code dirty
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                *(f":!{p}" for p in PIPELINE_OUTPUTS),
            ],
            cwd=cwd,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> {"a.b.c": "value"} with lists and scalars as strings."""
    out: dict[str, str] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = str(value)
    return out


def log_metric_series(client: Any, run_id: str, series: Iterable[tuple[str, float, int]]) -> None:
    """Log (key, value, step) triples with as few ``log_batch`` calls as MLflow allows."""
    from mlflow.entities import Metric  # lazy: mlflow only once a run logs

    now = int(time.time() * 1000)
    batch: list[Metric] = []
    for key, value, step in series:
        batch.append(Metric(key, float(value), now, int(step)))
        if len(batch) == _BATCH:
            client.log_batch(run_id, metrics=batch)
            batch = []
    if batch:
        client.log_batch(run_id, metrics=batch)
