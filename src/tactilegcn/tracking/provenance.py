"""Where a run comes from, in MLflow's own terms: the source tags its UI shows in the Source
column and its users filter on (``mlflow.source.*``), and the data it saw as MLflow dataset
inputs (the Dataset column), each file's digest taken from its pinned sha256.

MLflow limits a dataset digest to 36 characters (``MAX_DATASET_DIGEST_SIZE``, the column width of
its SQL stores), so the digest is the first :data:`DIGEST_CHARS` hex digits of the file's sha256;
the whole sha256 is in the dataset's profile and in the run's ``data.sha256.<file>`` tags.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from typing import Any

from tactilegcn.config.views import DataConfig
from tactilegcn.tracking.mlflow_internals import is_write_conflict
from tactilegcn.tracking.runs import git_commit

SOURCE_NAME_TAG = "mlflow.source.name"
SOURCE_TYPE_TAG = "mlflow.source.type"
GIT_COMMIT_TAG = "mlflow.source.git.commit"
DIRTY_TAG = "tactilegcn.git.dirty"  # the commit alone does not say the checkout had changes
CONTEXT_TAG = "mlflow.data.context"  # what MLflow's log_input(context=...) sets
DIGEST_CHARS = 32
SOURCE_TYPE = "local"

# what each training run saw of the data, by split: CV runs train and validate on folds of the
# training files; runs trained on all training grasps are evaluated on the test files
CV_CONTEXTS = {"train": "training"}
TEST_CONTEXTS = {"train": "training", "test": "test"}


def source_tags(entry: str) -> dict[str, str]:
    """The run's entry point (a path relative to the checkout, e.g. ``train.py``) and commit.

    They replace what MLflow's fluent API would infer (an absolute path of the script that
    started the process), so runs name their code the same way on every machine. Without a git
    checkout the commit tags are left out, as MLflow does.
    """
    tags = {SOURCE_NAME_TAG: entry, SOURCE_TYPE_TAG: "LOCAL"}
    commit = git_commit()
    if commit != "unknown":
        tags[GIT_COMMIT_TAG] = commit.removesuffix("-dirty")
        tags[DIRTY_TAG] = "true" if commit.endswith("-dirty") else "false"
    return tags


def dataset_records(data: DataConfig, contexts: Mapping[str, str]) -> list[dict[str, Any]]:
    """One plain record per data file whose split is in ``contexts`` (split -> MLflow context):
    the form :func:`log_datasets` logs and the run archives keep."""
    out = []
    for f in sorted(data.files, key=lambda f: f.name):
        if f.split not in contexts:
            continue
        profile = {
            "sha256": f.sha256,
            "split": f.split,
            "orientation": f.orientation,
            "rows": f.rows,
            "stable": f.stable,
            "slip": f.slip,
            "objects": f.objects,
        }
        out.append(
            {
                "name": f.name,
                "digest": f.sha256[:DIGEST_CHARS],
                "source_type": SOURCE_TYPE,
                "source": json.dumps({"uri": (data.raw_dir / f.name).as_posix()}),
                "schema": None,
                "profile": json.dumps(profile, sort_keys=True),
                "tags": {CONTEXT_TAG: contexts[f.split]},
            }
        )
    return out


DATASET_RETRIES = 5  # tries of log_inputs when a parallel job inserted the same dataset first


def log_datasets(client: Any, run_id: str, records: Sequence[Mapping[str, Any]]) -> None:
    """Log dataset records (:func:`dataset_records`, or an archive's) as the run's inputs."""
    if not records:
        return
    from mlflow.entities import Dataset, DatasetInput, InputTag  # lazy: mlflow only when logging

    inputs = [
        DatasetInput(
            Dataset(
                r["name"], r["digest"], r["source_type"], r["source"], r["schema"], r["profile"]
            ),
            [InputTag(k, str(v)) for k, v in sorted(r["tags"].items())],
        )
        for r in records
    ]
    from mlflow.exceptions import MlflowException  # lazy: as above

    for attempt in range(DATASET_RETRIES):
        try:
            client.log_inputs(run_id, datasets=inputs)
            return
        except MlflowException as exc:
            # Parallel jobs (joblib, SLURM) log the same datasets at once: the store checks
            # for each dataset, then inserts it, and the slower insert fails on the unique
            # (experiment, name, digest) row the other job just wrote. Its transaction rolled
            # back; on the next try the dataset exists and is linked to this run. The loss is
            # told by the error's class (SQLite and PostgreSQL word it differently).
            if not is_write_conflict(exc) or attempt == DATASET_RETRIES - 1:
                raise
            time.sleep(0.2 * (attempt + 1))


def datasets_of(run: Any) -> list[dict[str, Any]]:
    """A run entity's dataset inputs as plain records (what :func:`log_datasets` takes back)."""
    inputs = run.inputs.dataset_inputs if run.inputs is not None else []
    out = []
    for item in inputs:
        d = item.dataset
        out.append(
            {
                "name": d.name,
                "digest": d.digest,
                "source_type": d.source_type,
                "source": d.source,
                "schema": d.schema,
                "profile": d.profile,
                "tags": {t.key: t.value for t in item.tags},
            }
        )
    return sorted(out, key=lambda r: r["name"])
