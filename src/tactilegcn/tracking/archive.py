"""A committed copy of the MLflow runs a stage logged, restorable into any SQL store by run id.

A fresh clone has ``results/`` and ``dvc.lock`` (so DVC retrains nothing) but an empty MLflow
store, while ``results/*/metrics.json`` and ``reports/README.md`` cite runs by id. Every stage that
logs runs therefore also writes ``runs.json.gz`` beside its ``metrics.json``: the cited runs and
their nested children, each with its info, params, tags, full metric histories and small
artifacts, and the bundle of any model registered from it. ``tactilegcn restore-runs`` (called by
``scripts/repro.sh`` before ``dvc repro``) recreates the runs that a store lacks **with the same
run ids**, re-renders their learning-curve figures, and re-registers their models under the same
name and aliases, so the report's links and ``models:/tactilegcn-stability@champion`` work.

Run ids can only be chosen in a SQL store (``sqlite:///…`` or another database URI): the run's
row is inserted with MLflow's own ORM model, a half-restored run is deleted for good, and the
artifacts go to the run's own artifact URI. Those three steps reach past the public client, all
through :mod:`tactilegcn.tracking.mlflow_internals` (which says why each is needed); everything
else goes through the public ``MlflowClient``. A run counts as present only if the store finds
it; any other store error stops the restore.

Each archive's runs go to its study's experiment (``conf/tracking/studies.yaml``, created in the
order listed); a nested run stays with its parent. What the archives cannot change is added at
restore and said on the run: a sweep parent archived before parents carried a name, params and
best metrics gets them derived from its children
(:func:`tactilegcn.experiments.sweep_parent.fill_parent`), and a run whose checkout had
uncommitted changes (``tactilegcn.git.dirty: true``) gets :data:`DIRTY_NOTE_TAG` saying what that
means for it.
"""

from __future__ import annotations

import base64
import gzip
import io
import json
import logging
import os
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import pandas as pd
from mlflow.entities import Metric, Param, RunTag

from tactilegcn.config.views import TrackingConfig
from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path
from tactilegcn.tracking.curves import draw_learning_curves, learning_curve_figure
from tactilegcn.tracking.mlflow_internals import (
    hard_delete_run,
    insert_run,
    is_sql_store,
    log_artifacts_at,
    sql_store,
)
from tactilegcn.tracking.provenance import DIRTY_TAG, GIT_COMMIT_TAG, datasets_of, log_datasets
from tactilegcn.tracking.quiet import known_mlflow_warnings_silenced
from tactilegcn.tracking.registry import describe_version
from tactilegcn.tracking.runs import PARENT_TAG, find_run
from tactilegcn.tracking.serving import BUNDLE, log_bundle
from tactilegcn.tracking.store import (
    Study,
    load_studies,
    setup_experiment,
    setup_studies,
    study_of_archive,
    tracking_uri,
)
from tactilegcn.tracking.summaries import MissingRunError

log = logging.getLogger(__name__)

FORMAT = "tactilegcn-mlflow-runs"
VERSION = 1
FILENAME = "runs.json.gz"
RENDERED = "learning_curve.png"  # re-drawn from the archived curves, never archived itself
MAX_ARTIFACT_BYTES = 2_000_000  # a larger artifact is a bug in what a run logs


class ArchiveError(ProjectError, ValueError):
    """An archive that cannot be read or restored (names the file and the reason)."""


def _descendants(client: Any, run: Any) -> list[Any]:
    """``run`` and every run nested under it (depth first), by ``mlflow.parentRunId``."""
    out = [run]
    children = client.search_runs(
        [run.info.experiment_id],
        filter_string=f"tags.`{PARENT_TAG}` = '{run.info.run_id}'",
        max_results=50_000,
    )
    for child in sorted(children, key=lambda r: (r.info.start_time, r.info.run_id)):
        out.extend(_descendants(client, child))
    return out


def _artifacts(client: Any, run_id: str) -> dict[str, str]:
    """Every artifact of a run but the rendered figure, as base64, by relative path."""
    out: dict[str, str] = {}
    if not client.list_artifacts(run_id):
        return out
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(client.download_artifacts(run_id, "", tmp))
        for path in sorted(p for p in root.rglob("*") if p.is_file()):
            rel = path.relative_to(root).as_posix()
            if rel == RENDERED:
                continue
            if path.stat().st_size > MAX_ARTIFACT_BYTES:
                raise ArchiveError(
                    f"run {run_id}: artifact {rel} is {path.stat().st_size} bytes "
                    f"(> {MAX_ARTIFACT_BYTES}); keep large files out of the runs"
                )
            out[rel] = base64.b64encode(path.read_bytes()).decode("ascii")
    return out


def _models(client: Any, run_id: str) -> list[dict[str, Any]]:
    """Registered versions made from this run: name, aliases and the model's bundle file."""

    out = []
    for found in client.search_model_versions(f"run_id = '{run_id}'"):
        # search results lack aliases and the model id; the version itself has them
        version = client.get_model_version(found.name, found.version)
        aliases = list(version.aliases or [])
        model_id = version.model_id or str(version.source).removeprefix("models:/")
        location = client.get_logged_model(model_id).artifact_location
        with tempfile.TemporaryDirectory() as tmp:
            local = mlflow.artifacts.download_artifacts(
                artifact_uri=f"{location}/artifacts/{BUNDLE}", dst_path=tmp
            )
            bundle = base64.b64encode(Path(local).read_bytes()).decode("ascii")
        out.append({"registered_model": version.name, "aliases": sorted(aliases), "bundle": bundle})
    return out


def _run_record(client: Any, run: Any) -> dict[str, Any]:
    info, data = run.info, run.data
    metrics = {}
    for key in sorted(data.metrics):
        history = client.get_metric_history(info.run_id, key)
        metrics[key] = [[m.step, m.timestamp, m.value] for m in sorted(history, key=_order)]
    return {
        "run_id": info.run_id,
        "run_name": info.run_name,
        "status": info.status,
        "start_time": info.start_time,
        "end_time": info.end_time,
        "user_id": info.user_id,
        "params": dict(sorted(data.params.items())),
        "tags": dict(sorted(data.tags.items())),
        "metrics": metrics,
        "inputs": datasets_of(run),  # absent from archives written before datasets were logged
        "artifacts": _artifacts(client, info.run_id),
        "models": _models(client, info.run_id),
    }


def _order(metric: Any) -> tuple[int, int, float]:
    return (metric.step, metric.timestamp, metric.value)


def export_runs(client: Any, run_ids: Sequence[str], path: str | Path) -> dict[str, Any]:
    """Write the runs ``run_ids`` and their descendants to ``path`` (gzip JSON, atomically).

    The bytes depend only on what the runs hold (sorted keys, gzip without a timestamp).
    """
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    runs: list[Any] = []
    experiment = None
    for run_id in run_ids:
        root = client.get_run(run_id)
        if experiment is None:
            experiment = client.get_experiment(root.info.experiment_id).name
        runs.extend(_descendants(client, root))
    unique = {run.info.run_id: run for run in runs}  # a cited child is also its parent's
    runs = list(unique.values())
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "experiment": experiment,
        "roots": list(run_ids),
        "runs": [_run_record(client, run) for run in runs],
    }
    raw = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    with (
        atomic_path(path) as tmp,
        open(tmp, "wb") as fh,
        gzip.GzipFile(filename="", fileobj=fh, mode="wb", mtime=0) as gz,
    ):
        gz.write(raw)
    log.info(
        "archived %d MLflow run(s) to %s (%d bytes)", len(runs), path, Path(path).stat().st_size
    )
    return payload


def read_archive(path: str | Path) -> dict[str, Any]:
    """Parse and check an archive; :class:`ArchiveError` naming the file if it is not one."""
    path = Path(path)
    try:
        with gzip.open(path, "rb") as fh:
            payload = json.loads(fh.read())
    except (OSError, EOFError, json.JSONDecodeError) as exc:
        raise ArchiveError(f"{path}: not a readable runs archive ({exc})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ArchiveError(f"{path}: not a {FORMAT} archive")
    if payload.get("version") != VERSION:
        raise ArchiveError(
            f"{path}: archive version {payload.get('version')!r}, expected {VERSION}"
        )
    for i, run in enumerate(payload.get("runs", [])):
        missing = {"run_id", "status", "params", "tags", "metrics", "artifacts"} - set(run)
        if missing:
            raise ArchiveError(f"{path}: run #{i} lacks {sorted(missing)}")
    return payload


def find_archives(results_dir: str | Path) -> list[Path]:
    """Every archive under ``results_dir``, in a stable order."""
    return sorted(Path(results_dir).rglob(FILENAME))


RUN_ID = re.compile(r"[0-9a-f]{32}")  # what MLflow's run ids are (uuid4 hex)


def cited_run_ids(results_dir: str | Path) -> dict[str, list[str]]:
    """Run ids that the results files cite, by file: every string of metrics.json / runs.json
    that is a whole MLflow run id (32 hex digits), under any key (``run_id``,
    ``generalization_run``, ``run_ids``, lists), in the order found."""
    out: dict[str, list[str]] = {}

    def walk(node: Any, found: list[str]) -> None:
        if isinstance(node, Mapping):
            for value in node.values():
                walk(value, found)
        elif isinstance(node, list):
            for value in node:
                walk(value, found)
        elif isinstance(node, str) and RUN_ID.fullmatch(node):
            found.append(node)

    for name in ("metrics.json", "runs.json"):
        for path in sorted(Path(results_dir).rglob(name)):
            found: list[str] = []
            walk(json.loads(path.read_text()), found)
            if found:
                out[path.as_posix()] = found
    return out


def _require_sql_store(uri: str) -> None:
    """Run ids can be chosen only in a SQL store; anything else is refused before any write."""
    if not is_sql_store(uri):
        raise ArchiveError(
            f"restoring runs by id needs a SQL tracking store (sqlite:///… or a database URI); "
            f"{uri!r} is not one. Restore into the local store, or rerun the stages "
            "(`dvc repro -f`) against this one"
        )


def _chunks(items: Sequence[Any], size: int) -> Iterable[Sequence[Any]]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


def _log_data(client: Any, run: Mapping) -> None:
    rid = run["run_id"]
    params = [Param(k, str(v)) for k, v in run["params"].items()]
    tags = [RunTag(k, str(v)) for k, v in run["tags"].items()]
    metrics = [
        Metric(key, float(value), int(ts), int(step))
        for key, points in run["metrics"].items()
        for step, ts, value in points
    ]
    for chunk in _chunks(params, 100):
        client.log_batch(rid, params=list(chunk))
    for chunk in _chunks(tags, 100):
        client.log_batch(rid, tags=list(chunk))
    for chunk in _chunks(metrics, 1000):
        client.log_batch(rid, metrics=list(chunk))
    log_datasets(client, rid, run.get("inputs", []))


def _curves(run: Mapping, files: Mapping[str, bytes]) -> tuple[Any, Any] | None:
    """(val acc, train loss) as [epochs, members] for the learning-curve figure, if any."""

    if "fold_curves.csv" in files:
        table = pd.read_csv(io.BytesIO(files["fold_curves.csv"]))
        acc = table.pivot(index="epoch", columns="member", values="val_acc").to_numpy()
        loss = table.pivot(index="epoch", columns="member", values="train_loss").to_numpy()
        return acc, loss
    acc, loss = run["metrics"].get("val/acc"), run["metrics"].get("train/loss")
    if not acc or not loss:
        return None
    return (
        np.array([v for _, _, v in acc], dtype=float)[:, None],
        np.array([v for _, _, v in loss], dtype=float)[:, None],
    )


def _log_artifacts(client: Any, run: Mapping, figure: Path | None = None) -> None:
    """The run's archived files and its learning-curve figure (``figure`` if drawn already)."""
    files = {rel: base64.b64decode(data) for rel, data in run["artifacts"].items()}
    curves = None if figure is not None else _configuration_curves(run, files)
    if not files and curves is None and figure is None:
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for rel, data in files.items():
            target = root / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        if figure is not None:
            (root / RENDERED).write_bytes(figure.read_bytes())
        elif curves is not None:
            learning_curve_figure(*curves, root / RENDERED)
        # to this store's run, whatever another store's run of the same id did in this process
        log_artifacts_at(client.get_run(run["run_id"]).info.artifact_uri, str(root))


def _configuration_curves(run: Mapping, files: Mapping[str, bytes] | None = None) -> Any:
    """A configuration run's (val acc, train loss) for its figure; None for other runs."""
    if run["tags"].get("tactilegcn.kind") != "configuration":
        return None
    if files is None:
        files = {rel: base64.b64decode(data) for rel, data in run["artifacts"].items()}
    return _curves(run, files)


def _register(client: Any, run: Mapping, model: Mapping) -> str:
    """Log the archived bundle as the run's pyfunc model again and register it, with its
    aliases, descriptions and tags (from the run: :mod:`tactilegcn.tracking.registry`); its
    version."""

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / BUNDLE
        path.write_bytes(base64.b64decode(model["bundle"]))
        with mlflow.start_run(run_id=run["run_id"]):
            info = log_bundle(path, model["registered_model"])
    version = str(info.registered_model_version)
    for alias in model.get("aliases", []):
        client.set_registered_model_alias(model["registered_model"], alias, version)
    latest = {key: points[-1][2] for key, points in run["metrics"].items() if points}
    describe_version(client, model["registered_model"], version, latest, run["params"])
    return version


def restore_archives(
    paths: Sequence[str | Path],
    tracking: TrackingConfig,
    results_dir: str | Path | None = None,
    studies: Sequence[Study] = (),
) -> dict[str, int]:
    """Recreate every archived run the store lacks, with its id; counts restored and present.

    With ``results_dir`` and ``studies``, an archive goes to the experiment of the first study
    whose ``archives`` match its folder under ``results_dir`` (every study's experiment is
    created first, in order); any other archive to ``tracking.experiment``. MLflow's known
    warnings about what a restore does on purpose are silenced meanwhile
    (:mod:`tactilegcn.tracking.quiet`), any other warning shown.
    """

    archives = [(Path(p), read_archive(p)) for p in paths]  # all readable before writing any
    with known_mlflow_warnings_silenced():
        return _restore(archives, tracking, results_dir, studies)


DIRTY_NOTE_TAG = "tactilegcn.git.dirty_note"  # what tactilegcn.git.dirty = true means for a run
CODE_KEY_TAG = "tactilegcn.config_key"  # hashes the bytes of the training code a run executed


def dirty_note(run: Mapping) -> str | None:
    """For a run whose checkout had uncommitted changes, what that means for it; else None.

    The tag itself is kept: it is what ``git status`` said when the run started. A configuration
    run's config key hashes the bytes of the training code it ran (not the commit), so it tells
    whether the changes touched that code: tests/test_provenance.py recomputes every committed
    dirty run's key from its commit's clean tree and finds it equal.
    """
    tags = run["tags"]
    if tags.get(DIRTY_TAG) != "true":
        return None
    commit = tags.get(GIT_COMMIT_TAG, "?")[:7]
    said = (
        f"the checkout at {commit} had uncommitted changes when this run started (git status, "
        "outside dvc.lock, results/ and reports/; which files is not recorded)"
    )
    if CODE_KEY_TAG in tags:
        return (
            f"{said}. They were outside the code this run executed: its {CODE_KEY_TAG}, which "
            f"hashes that code's bytes, equals the key of {commit}'s clean tree "
            "(checked by tests/test_provenance.py)"
        )
    if tags.get("tactilegcn.kind") == "sweep":
        return f"{said}. A sweep's parent run trains nothing; its configuration runs say theirs"
    return (
        f"{said}. This run records no digest of its code, so whether they touched it is unknown"
    )


def _with_restore_tags(run: Mapping) -> Mapping:
    note = dirty_note(run)
    if note is None or DIRTY_NOTE_TAG in run["tags"]:
        return run
    return {**run, "tags": {**run["tags"], DIRTY_NOTE_TAG: note}}


def _study_experiments(
    archives: Sequence[tuple[Path, Mapping]],
    tracking: TrackingConfig,
    results_dir: str | Path | None,
    studies: Sequence[Study],
) -> list[str]:
    """Each archive's experiment id: its study's (all studies created first, in order), else
    ``tracking.experiment``'s."""
    ids = setup_studies(tracking, studies) if studies else {}
    default: str | None = None
    out = []
    for path, _ in archives:
        study = None
        if results_dir is not None and studies:
            try:
                folder = path.parent.resolve().relative_to(Path(results_dir).resolve())
            except ValueError:
                folder = None
            study = study_of_archive(folder.as_posix(), studies) if folder else None
        if study is None:
            default = default or setup_experiment(tracking)
            out.append(default)
            log.info("%s: in no study; restored into %r", path, tracking.experiment)
        else:
            out.append(ids[study.experiment])
    return out


def _restore(
    archives: Sequence[tuple[Path, Mapping]],
    tracking: TrackingConfig,
    results_dir: str | Path | None = None,
    studies: Sequence[Study] = (),
) -> dict[str, int]:
    from tactilegcn.experiments.sweep_parent import fill_parent  # lazy: a layer above

    uri = tracking_uri(tracking)
    _require_sql_store(uri)  # before creating anything
    experiments = _study_experiments(archives, tracking, results_dir, studies)
    client = mlflow.MlflowClient(uri)
    locations = {e: client.get_experiment(e).artifact_location for e in set(experiments)}
    stores = {e: sql_store(uri, loc) for e, loc in locations.items()}
    # the runs the store lacks, then all their figures at once (in parallel), then each run
    seen: set[str] = set()  # a run in two archives is restored once, from the first

    def lacking(run: Mapping) -> bool:
        new = run["run_id"] not in seen and find_run(client, run["run_id"]) is None
        seen.add(run["run_id"])
        return new

    missing = [
        (path, payload, [r for r in payload["runs"] if lacking(r)]) for path, payload in archives
    ]
    curves = {
        run["run_id"]: c
        for _, _, runs in missing
        for run in runs
        if (c := _configuration_curves(run)) is not None
    }
    counts = {"restored": 0, "present": 0, "models": 0}
    filled = 0
    with tempfile.TemporaryDirectory() as figures:
        drawn = draw_learning_curves(curves, Path(figures))
        for (path, payload, runs), experiment_id in zip(missing, experiments, strict=True):
            store, location = stores[experiment_id], locations[experiment_id]
            for run in runs:
                run = _with_restore_tags(run)
                insert_run(store, experiment_id, location, run)
                try:
                    _log_data(client, run)
                    _log_artifacts(client, run, drawn.get(run["run_id"]))
                    for model in run.get("models", []):
                        _register(client, run, model)
                        counts["models"] += 1
                    if run["status"] != "RUNNING":
                        client.set_terminated(run["run_id"], run["status"], run.get("end_time"))
                except BaseException:
                    # never leave a half-restored run that a later restore would take as present
                    hard_delete_run(store, run["run_id"])
                    raise
            for run in runs:  # its children are in the store now
                if run["tags"].get("tactilegcn.kind") == "sweep":
                    try:
                        filled += bool(fill_parent(client, run["run_id"]))
                    except BaseException:
                        hard_delete_run(store, run["run_id"])
                        raise
            present = len(payload["runs"]) - len(runs)
            counts["restored"] += len(runs)
            counts["present"] += present
            log.info("%s: %d run(s) restored, %d already in the store", path, len(runs), present)
    if filled:
        log.info("%d archived sweep parent(s) given a name, params or best metrics", filled)
    return counts


def copy_run(client: Any, source: Any, experiment_id: str, tags: Mapping[str, str]) -> str:
    """A new FINISHED run with ``source``'s params, metric histories and artifacts; its id.

    Its tags are ``tags`` (the caller's: parent, process, provenance), not the source's.
    """
    record = _run_record(client, source)
    run = client.create_run(experiment_id, run_name=source.info.run_name, tags=dict(tags))
    record = {**record, "run_id": run.info.run_id, "tags": {}, "models": []}
    try:
        _log_data(client, record)
        _log_artifacts(client, {**record, "tags": dict(tags)})
    except BaseException:
        client.set_terminated(run.info.run_id, "FAILED")
        raise
    client.set_terminated(run.info.run_id, "FINISHED")
    return run.info.run_id


def restore_results(results_dir: str | Path, tracking: TrackingConfig) -> dict[str, int]:
    """Restore every archive under ``results_dir``, then check that the store holds every run
    that the results files cite (:class:`MissingRunError` listing those it lacks)."""
    archives = find_archives(results_dir)
    counts = restore_archives(archives, tracking, results_dir, load_studies())
    uri = tracking_uri(tracking)
    log.info(
        "restore-runs: %d archive(s), %d run(s) restored, %d already in %s, %d model version(s)",
        len(archives),
        counts["restored"],
        counts["present"],
        uri,
        counts["models"],
    )

    client = mlflow.MlflowClient(uri)
    missing = []
    for path, run_ids in cited_run_ids(results_dir).items():
        for run_id in run_ids:
            if find_run(client, run_id) is None:
                missing.append(f"{run_id} ({os.path.relpath(path)})")
    if missing:
        raise MissingRunError(
            "the store lacks run(s) that results/ cites and no archive holds: "
            + ", ".join(missing)
            + "; rerun the stage that logged them (`dvc repro -f <stage>`)"
        )
    return counts
