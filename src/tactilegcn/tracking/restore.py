"""Archived runs put back into a SQL store, with their run ids (``tactilegcn restore-runs``).

Run ids can only be chosen in a SQL store (``sqlite:///…`` or another database URI): the run's
row is inserted with MLflow's own ORM model, a half-restored run is deleted for good, and the
artifacts go to the run's own artifact URI. Those three steps reach past the public client, all
through :mod:`tactilegcn.tracking.mlflow_internals` (which says why each is needed); everything
else goes through the public ``MlflowClient``. A run counts as present only if the store finds
it; any other store error stops the restore.

Each archive's runs go to its study's experiment (``conf/tracking/studies.yaml``, created in the
order listed); a nested run stays with its parent. What the archives cannot change is added at
restore and said on the run: a sweep parent archived before parents carried a name, params and
best metrics gets them derived from its children by the caller's ``fill_parent`` (the CLI passes
:func:`tactilegcn.experiments.sweep_parent.fill_parent`, a floor above this one), and a run whose
checkout had uncommitted changes (``tactilegcn.git.dirty: true``) gets :data:`DIRTY_NOTE_TAG`
saying what that means for it.
"""

from __future__ import annotations

import base64
import io
import logging
import os
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import pandas as pd
from mlflow.entities import Metric, Param, RunTag

from tactilegcn.config.views import TrackingConfig
from tactilegcn.tracking.archive import (
    RENDERED,
    ArchiveError,
    cited_run_ids,
    find_archives,
    read_archive,
    run_record,
)
from tactilegcn.tracking.curves import draw_learning_curves, learning_curve_figure
from tactilegcn.tracking.mlflow_internals import (
    hard_delete_run,
    insert_run,
    is_sql_store,
    log_artifacts_at,
    sql_store,
)
from tactilegcn.tracking.provenance import DIRTY_TAG, GIT_COMMIT_TAG, log_datasets
from tactilegcn.tracking.quiet import known_mlflow_warnings_silenced
from tactilegcn.tracking.registry import describe_version
from tactilegcn.tracking.runs import find_run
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

# what gives a restored sweep parent what later parents carry: (client, run id) -> what it added
ParentFiller = Callable[[Any, str], list[str]]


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
    fill_parent: ParentFiller | None = None,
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
        return _restore(archives, tracking, results_dir, studies, fill_parent)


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
    return f"{said}. This run records no digest of its code, so whether they touched it is unknown"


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
    fill_parent: ParentFiller | None = None,
) -> dict[str, int]:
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
                if fill_parent is not None and run["tags"].get("tactilegcn.kind") == "sweep":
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
    record = run_record(client, source)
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


def restore_results(
    results_dir: str | Path, tracking: TrackingConfig, fill_parent: ParentFiller | None = None
) -> dict[str, int]:
    """Restore every archive under ``results_dir`` into its study's experiment, then check that
    the store holds every run that the results files cite (:class:`MissingRunError` listing
    those it lacks)."""
    archives = find_archives(results_dir)
    counts = restore_archives(archives, tracking, results_dir, load_studies(), fill_parent)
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
