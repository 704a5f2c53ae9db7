"""A committed copy of the MLflow runs a stage logged, restorable into any SQL store by run id.

A fresh clone has ``results/`` and ``dvc.lock`` (so DVC retrains nothing) but an empty MLflow
store, while ``results/*/metrics.json`` and ``reports/README.md`` cite runs by id. Every stage that
logs runs therefore also writes ``runs.json.gz`` beside its ``metrics.json``: the cited runs and
their nested children, each with its info, params, tags, full metric histories and small
artifacts, and the bundle of any model registered from it. ``tactilegcn restore-runs`` (called by
``scripts/repro.sh`` before ``dvc repro``) recreates the runs that a store lacks **with the same
run ids**, re-renders their learning-curve figures, and re-registers their models under the same
name and aliases, so the report's links and ``models:/tactilegcn-stability@champion`` work.

This module is the archive: its format, writing one (:func:`export_runs`), reading and finding
them, and the run ids ``results/`` cites. :mod:`tactilegcn.tracking.restore` puts archived runs
back into a store.
"""

from __future__ import annotations

import base64
import gzip
import json
import logging
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mlflow

from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path
from tactilegcn.tracking.provenance import datasets_of
from tactilegcn.tracking.runs import PARENT_TAG, RUN_ID
from tactilegcn.tracking.serving import BUNDLE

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


def run_record(client: Any, run: Any) -> dict[str, Any]:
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
        "runs": [run_record(client, run) for run in runs],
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
