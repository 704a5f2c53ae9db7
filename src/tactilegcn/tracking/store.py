"""The MLflow store: where it is, the experiment in it, and a server that stops answering.

The default store is an embedded SQLite database in the project (``sqlite:///mlflow.db``,
artifacts under ``mlruns/``), so nothing has to be started; ``MLFLOW_TRACKING_URI`` overrides it
(e.g. a shared ``mlflow server``).

Runs are grouped into one experiment per study (``conf/tracking/studies.yaml``: the laptop
sweeps, the paper's budget, the authors' protocol, the recipe search, baselines,
generalization), each with its description; :func:`setup_studies` creates them in the order
listed, so a fresh store numbers them the same every time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import logging
import os
import tempfile
import urllib.request
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

import yaml

from tactilegcn.config.views import TrackingConfig
from tactilegcn.errors import ProjectError

log = logging.getLogger(__name__)

# Marks the experiment as model training for MLflow 3's UI. Its experiment page still opens on
# the GenAI overview in 3.18 (seen in Chromium), so links go to /#/experiments/<id>/runs.
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
# The experiment's description (MLflow's note tag, shown on the experiment page): what its runs
# are and how they are tagged. Set once; a note written in the UI is never overwritten.
EXPERIMENT_NOTE = (
    "mlflow.note.content",
    "TactileGCN (IJCNN 2019) reproduced: whether a grasp is stable or will slip, from one "
    "reading of three BioTac SP sensors (24 electrodes each) as a graph of 24 nodes with 3 "
    "features (index, middle, thumb finger).\n\n"
    "- **Sweeps** (`tactilegcn.kind = sweep`): one parent run per multirun, its overrides as "
    "params, its best configuration as `best/...` metrics and `best.<key>` params; each "
    "configuration (`configuration`, named `depth{D}-k{K}`) is a nested run of "
    "cross-validation: `val/acc_final`, `val/acc_best_epoch`, curves `val/acc`, `train/loss`.\n"
    "- **Generalization** (`generalization`, `champion`): trained on all training grasps, scored "
    "on the three test files (`test/<file>/...`); the champion is the registered model "
    "`tactilegcn-stability@champion`.\n"
    "- **Baselines** (`baseline`): classical models and model families on the same folds.\n\n"
    "Runs restored by `tactilegcn restore-runs` keep the ids that `results/` and "
    "`reports/README.md` cite.",
)


def tracking_uri(tracking: TrackingConfig) -> str:
    """``$MLFLOW_TRACKING_URI`` if set, else ``tracking.uri`` from config."""
    return os.environ.get("MLFLOW_TRACKING_URI") or tracking.uri


# tracking.<key> -> MLflow's environment variable for its HTTP client (an mlflow server)
HTTP_ENV = {
    "http_retries": "MLFLOW_HTTP_REQUEST_MAX_RETRIES",
    "http_backoff_factor": "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR",
    "http_timeout_s": "MLFLOW_HTTP_REQUEST_TIMEOUT",
}


class TrackingUnavailable(ProjectError, RuntimeError):
    """The MLflow tracking server stopped answering (after the HTTP client's retries)."""


def is_server(uri: str) -> bool:
    return uri.startswith(("http://", "https://"))


def configure_http(tracking: TrackingConfig) -> None:
    """Bound MLflow's HTTP retries by config (its defaults wait ~4 min per request on a dead
    server). A variable already set in the environment wins; joblib workers inherit them."""
    for key, env in HTTP_ENV.items():
        os.environ.setdefault(env, str(int(getattr(tracking, key))))


def server_answers(uri: str, timeout: float = 5.0) -> bool:
    """Whether an MLflow server answers its ``/health`` endpoint."""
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


def setup_experiment(tracking: TrackingConfig) -> str:
    """Point MLflow at the configured store and create the experiment if needed; its id.

    Creating the experiment migrates a new SQLite database; a file lock makes concurrent
    callers (parallel sweeps, joblib workers) take turns, so none of them sees a half-made schema.
    """
    uri = tracking_uri(tracking)
    configure_http(tracking)
    study = next((s for s in load_studies() if s.experiment == tracking.experiment), None)
    with _store_setup_lock(uri):
        return _setup_experiment(tracking, uri, note=study.description if study else None)


def stage_tracking(tracking: TrackingConfig, stage: str) -> TrackingConfig:
    """``tracking`` pointed at the experiment of ``stage``'s study (:func:`study_of_stage`);
    :class:`ProjectError` if no study lists the stage."""
    study = study_of_stage(stage)
    if study is None:
        raise ProjectError(f"{studies_path()}: no study lists the stage {stage!r}")
    return dataclasses.replace(tracking, experiment=study.experiment)


@contextlib.contextmanager
def _store_setup_lock(uri: str) -> Iterator[None]:
    """One process at a time creates (migrates) a SQLite store and its experiment.

    Two sweeps starting together on a new ``mlflow.db`` otherwise both run MLflow's schema
    migration, and one dies ("table experiments already exists"). Other stores need no lock.
    """
    if not uri.startswith("sqlite:"):
        yield
        return
    db = Path(uri.split(":///", 1)[-1]).resolve()
    name = f"tactilegcn-mlflow-{hashlib.sha256(str(db).encode()).hexdigest()[:16]}.lock"
    with open(Path(tempfile.gettempdir()) / name, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _setup_experiment(
    tracking: TrackingConfig, uri: str, name: str | None = None, note: str | None = None
) -> str:
    """The experiment ``name`` (default ``tracking.experiment``) with its kind and description
    (``note``, default :data:`EXPERIMENT_NOTE`'s), created if missing; its id."""
    import mlflow  # lazy: mlflow only once a store is used
    from mlflow.exceptions import MlflowException

    mlflow.set_tracking_uri(uri)
    name = name or tracking.experiment
    tags = dict([EXPERIMENT_KIND, (EXPERIMENT_NOTE[0], note or EXPERIMENT_NOTE[1])])
    exp = mlflow.get_experiment_by_name(name)
    if exp is not None:
        for key, value in tags.items():
            if exp.tags.get(key) is None:
                mlflow.MlflowClient(uri).set_experiment_tag(exp.experiment_id, key, value)
        return exp.experiment_id
    artifact_root = tracking.artifact_root
    location = None
    if artifact_root and uri.startswith("sqlite:"):
        # Only a local store gets a local artifact root; a server keeps its own.
        location = Path(artifact_root).resolve().as_uri()
    try:
        return mlflow.create_experiment(name, artifact_location=location, tags=tags)
    except MlflowException:  # created meanwhile by another worker
        exp = mlflow.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


STUDIES_FILE = Path("conf") / "tracking" / "studies.yaml"  # under the checkout


@dataclass(frozen=True)
class Study:
    """One study's MLflow experiment: its name, the stages and archives whose runs it holds,
    its description (``conf/tracking/studies.yaml``)."""

    experiment: str
    stages: tuple[str, ...]
    archives: tuple[str, ...]  # fnmatch patterns of archive folders under pipeline.results_dir
    description: str

    def holds(self, folder: str) -> bool:
        """Whether the archive in ``folder`` (relative to the results dir) belongs here."""
        return any(fnmatchcase(folder, pattern) for pattern in self.archives)


def studies_path() -> Path:
    """``conf/tracking/studies.yaml`` of this checkout (else of the working directory)."""
    root = Path(__file__).resolve().parents[3]
    return root / STUDIES_FILE if (root / STUDIES_FILE).is_file() else STUDIES_FILE


def load_studies(path: str | Path | None = None) -> list[Study]:
    """The studies in their order; :class:`ProjectError` naming the file and the entry when one
    is malformed or two share an experiment name."""
    path = Path(path) if path is not None else studies_path()
    try:
        entries = (yaml.safe_load(path.read_text()) or {}).get("studies")
    except (OSError, yaml.YAMLError) as exc:
        raise ProjectError(f"{path}: cannot read the studies ({exc})") from None
    if not isinstance(entries, list):
        raise ProjectError(f"{path}: expected a list under `studies`")
    out: list[Study] = []
    for i, entry in enumerate(entries):
        keys = {"experiment", "stages", "archives", "description"}
        if not isinstance(entry, dict) or set(entry) != keys:
            raise ProjectError(f"{path}: studies[{i}]: expected exactly the keys {sorted(keys)}")
        study = Study(
            experiment=str(entry["experiment"]),
            stages=tuple(str(s) for s in entry["stages"]),
            archives=tuple(str(a) for a in entry["archives"]),
            description=str(entry["description"]).strip(),
        )
        if not study.description or any(s.experiment == study.experiment for s in out):
            raise ProjectError(
                f"{path}: studies[{i}] ({study.experiment}): empty description or a name twice"
            )
        out.append(study)
    return out


def study_of_stage(stage: str, studies: Sequence[Study] | None = None) -> Study | None:
    """The first study that lists the DVC stage ``stage``, or None."""
    return next((s for s in studies or load_studies() if stage in s.stages), None)


def study_of_archive(folder: str, studies: Sequence[Study]) -> Study | None:
    """The first study whose ``archives`` match ``folder`` (relative to the results dir)."""
    return next((s for s in studies if s.holds(folder)), None)


def setup_studies(tracking: TrackingConfig, studies: Sequence[Study]) -> dict[str, str]:
    """Create every study's experiment that the store lacks, in the order given (a fresh store
    numbers them alike every time), each with its description; {experiment name: id}."""
    uri = tracking_uri(tracking)
    configure_http(tracking)
    with _store_setup_lock(uri):
        return {
            s.experiment: _setup_experiment(tracking, uri, s.experiment, s.description)
            for s in studies
        }
