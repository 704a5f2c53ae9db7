"""MLflow tracking: store resolution, experiment set-up, sweep parent runs, batched logging.

The default store is an embedded SQLite database in the project (``sqlite:///mlflow.db``,
artifacts under ``mlruns/``), so nothing has to be started; ``MLFLOW_TRACKING_URI`` overrides it
(e.g. a shared ``mlflow server``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)

PARENT_RUN_ENV = "TACTILEGCN_MLFLOW_PARENT_RUN_ID"
PARENT_TAG = "mlflow.parentRunId"  # what MLflow's own nested runs set; the UI nests on it
_BATCH = 1000  # MLflow's per-request cap on metrics in log_batch
PIPELINE_OUTPUTS = ("dvc.lock", "results", "reports")  # rewritten by the pipeline itself
CHECKED = ("model", "graph", "train")  # config sections a sweep checks before its parent run
# Marks the experiment as model training for MLflow 3's UI. Its experiment page still opens on
# the GenAI overview in 3.18 (seen in Chromium), so README links to /#/experiments/<id>/runs.
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")


def tracking_uri(tracking: Mapping[str, Any]) -> str:
    """``$MLFLOW_TRACKING_URI`` if set, else ``tracking.uri`` from config."""
    return os.environ.get("MLFLOW_TRACKING_URI") or str(tracking["uri"])


# tracking.<key> -> MLflow's environment variable for its HTTP client (an mlflow server)
HTTP_ENV = {
    "http_retries": "MLFLOW_HTTP_REQUEST_MAX_RETRIES",
    "http_backoff_factor": "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR",
    "http_timeout_s": "MLFLOW_HTTP_REQUEST_TIMEOUT",
}


class TrackingUnavailable(RuntimeError):
    """The MLflow tracking server stopped answering (after the HTTP client's retries)."""


def is_server(uri: str) -> bool:
    return uri.startswith(("http://", "https://"))


def configure_http(tracking: Mapping[str, Any]) -> None:
    """Bound MLflow's HTTP retries by config (its defaults wait ~4 min per request on a dead
    server). A variable already set in the environment wins; joblib workers inherit them."""
    for key, env in HTTP_ENV.items():
        if tracking.get(key) is not None:
            os.environ.setdefault(env, str(int(tracking[key])))


def server_answers(uri: str, timeout: float = 5.0) -> bool:
    """Whether an MLflow server answers its ``/health`` endpoint."""
    import urllib.request

    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout) as response:
            return response.status == 200
    except OSError:
        return False


@contextlib.contextmanager
def server_errors_named(uri: str) -> Iterator[None]:
    """Turn any error raised while the tracking server is down into one named error.

    Against a server, an exception in the block (MLflow's, requests', whatever deep inside the
    client) is checked against the server's ``/health``: if it does not answer, the exception
    becomes :class:`TrackingUnavailable` naming the URI and what to do. Other stores, and errors
    while the server is up, pass through unchanged.
    """
    try:
        yield
    except Exception as exc:
        if not is_server(uri) or isinstance(exc, TrackingUnavailable) or server_answers(uri):
            raise
        retries = os.environ.get(HTTP_ENV["http_retries"], "7")
        raise TrackingUnavailable(
            f"tracking.uri={uri}: the MLflow tracking server does not answer (gave up after "
            f"{retries} retries: {type(exc).__name__}); the interrupted run is not FINISHED. "
            "Start the server again and rerun the same command (with sweep.reuse=true the "
            "finished configurations are copied, not retrained; the dead runs are marked FAILED)"
        ) from exc


def setup_experiment(tracking: Mapping[str, Any]) -> str:
    """Point MLflow at the configured store and create the experiment if needed; its id.

    Creating the experiment migrates a new SQLite database; a file lock makes concurrent
    callers (parallel sweeps, joblib workers) take turns, so none of them sees a half-made schema.
    """
    uri = tracking_uri(tracking)
    configure_http(tracking)
    with _store_setup_lock(uri):
        return _setup_experiment(tracking, uri)


@contextlib.contextmanager
def _store_setup_lock(uri: str) -> Iterator[None]:
    """One process at a time creates (migrates) a SQLite store and its experiment.

    Two sweeps starting together on a new ``mlflow.db`` otherwise both run MLflow's schema
    migration, and one dies ("table experiments already exists"). Other stores need no lock.
    """
    if not uri.startswith("sqlite:"):
        yield
        return
    import fcntl
    import hashlib
    import tempfile

    db = Path(uri.split(":///", 1)[-1]).resolve()
    name = f"tactilegcn-mlflow-{hashlib.sha256(str(db).encode()).hexdigest()[:16]}.lock"
    with open(Path(tempfile.gettempdir()) / name, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _setup_experiment(tracking: Mapping[str, Any], uri: str) -> str:
    import mlflow
    from mlflow.exceptions import MlflowException

    mlflow.set_tracking_uri(uri)
    name = str(tracking["experiment"])
    exp = mlflow.get_experiment_by_name(name)
    if exp is not None:
        if exp.tags.get(EXPERIMENT_KIND[0]) is None:
            mlflow.MlflowClient(uri).set_experiment_tag(exp.experiment_id, *EXPERIMENT_KIND)
        return exp.experiment_id
    artifact_root = tracking.get("artifact_root")
    location = None
    if artifact_root and uri.startswith("sqlite:"):
        # Only a local store gets a local artifact root; a server keeps its own.
        location = Path(str(artifact_root)).resolve().as_uri()
    try:
        return mlflow.create_experiment(
            name, artifact_location=location, tags=dict([EXPERIMENT_KIND])
        )
    except MlflowException:  # created meanwhile by another worker
        exp = mlflow.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


HOST_TAG, PID_TAG = "tactilegcn.host", "tactilegcn.pid"  # who runs it: found dead -> FAILED
FAILURE_TAG = "tactilegcn.failure"


def process_tags() -> dict[str, str]:
    """This process's host and pid, so that a later sweep can tell a dead run from a live one."""
    import socket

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
    import socket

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


_OPEN_SWEEPS: dict[str, str] = {}  # parent run id -> tracking URI, while its multirun runs


def end_open_sweeps(status: str) -> None:
    """End the parent run of a multirun that stops early (``KILLED`` or ``FAILED``)."""
    import mlflow

    for run_id, uri in list(_OPEN_SWEEPS.items()):
        _OPEN_SWEEPS.pop(run_id, None)
        try:
            mlflow.MlflowClient(uri).set_terminated(run_id, status)
        except Exception as exc:  # the store itself is what failed (a server gone away)
            log.warning("sweep parent run %s could not be ended %s: %s", run_id, status, exc)
            continue
        log.warning("sweep parent run %s ended %s", run_id, status)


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
    from mlflow.entities import Metric

    now = int(time.time() * 1000)
    batch: list[Metric] = []
    for key, value, step in series:
        batch.append(Metric(key, float(value), now, int(step)))
        if len(batch) == _BATCH:
            client.log_batch(run_id, metrics=batch)
            batch = []
    if batch:
        client.log_batch(run_id, metrics=batch)


def _fatal(step: Any, config: Any) -> None:
    """Run a callback step; any error ends the process (exit code 1) with one message.

    Hydra turns an exception raised in a callback into a warning and carries on, which left a
    sweep without its parent run (its runs orphaned, no summary) and exit code 0.
    """
    try:
        with server_errors_named(tracking_uri(config.tracking)):
            step(config)
    except TrackingUnavailable as exc:
        end_open_sweeps("FAILED")
        print(f"train.py: error: {exc}", file=sys.stderr)
        sys.exit(1)
    except Exception as exc:
        log.error("sweep callback failed: %s: %s", type(exc).__name__, exc)
        end_open_sweeps("FAILED")
        print(
            f"train.py: error: sweep bookkeeping failed: {type(exc).__name__}: {exc}",
            file=sys.stderr,
        )
        sys.exit(1)


class MlflowSweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun, children attach to it.

    The parent's id travels to the jobs (also joblib workers, which inherit the environment)
    in ``$TACTILEGCN_MLFLOW_PARENT_RUN_ID``.
    """

    def __init__(self) -> None:
        self._run_id: str | None = None

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        _fatal(self._start, config)

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        _fatal(self._end, config)

    def _start(self, config: Any) -> None:
        import mlflow
        from omegaconf import OmegaConf

        from tactilegcn.config.checks import check_sweep
        from tactilegcn.config.views import ConfigError

        tracking = config.tracking
        # the multirun's own overrides, sweep lists included (HydraConfig is not set up yet)
        overrides = [str(o) for o in OmegaConf.select(config, "hydra.overrides.task", default=[])]
        try:  # every configuration's values, before the parent run exists
            sections = {k: OmegaConf.to_container(config[k], resolve=True) for k in CHECKED}
            check_sweep(sections, overrides)
        except ConfigError as exc:
            print(f"train.py: error: {exc}", file=sys.stderr)
            sys.exit(2)
        experiment_id = setup_experiment(tracking)
        client = mlflow.MlflowClient(tracking_uri(tracking))
        reap_dead_runs(client, experiment_id)
        run = client.create_run(
            experiment_id,
            run_name=str(config.sweep.name or "sweep"),
            tags={
                **process_tags(),
                "tactilegcn.kind": "sweep",
                "tactilegcn.sweep": str(config.sweep.name or ""),
                "tactilegcn.profile": str(config.train.profile),
                "tactilegcn.overrides": " ".join(overrides),
                "git.commit": git_commit(),
            },
        )
        self._run_id = run.info.run_id
        _OPEN_SWEEPS[self._run_id] = tracking_uri(tracking)
        os.environ[PARENT_RUN_ENV] = self._run_id
        log.info("MLflow sweep parent run %s in %s", self._run_id, tracking_uri(tracking))

    def _end(self, config: Any) -> None:
        import mlflow

        from tactilegcn.tracking.summaries import write_sweep_summary
        from tactilegcn.tracking.trials import write_trials_summary

        if self._run_id is None:
            return
        run_id = self._run_id
        client = mlflow.MlflowClient(tracking_uri(config.tracking))
        fmt = str(config.sweep.get("summary_format") or "points")
        writers = {"points": write_sweep_summary, "trials": write_trials_summary}
        try:
            if config.sweep.summary:
                if fmt not in writers:
                    raise ValueError(f"sweep.summary_format: expected one of {sorted(writers)}")
                writers[fmt](
                    client,
                    run_id,
                    str(config.sweep.name or "sweep"),
                    str(config.train.profile),
                    config.sweep.summary,
                )
                log.info("sweep summary written to %s", config.sweep.summary)
        finally:
            client.set_terminated(run_id)
            _OPEN_SWEEPS.pop(run_id, None)
            os.environ.pop(PARENT_RUN_ENV, None)
            self._run_id = None
        if config.sweep.summary:
            from tactilegcn.tracking.archive import FILENAME, export_runs

            # the finished parent and its configuration runs, restorable into a fresh clone's store
            export_runs(client, [run_id], Path(str(config.sweep.summary)) / FILENAME)
