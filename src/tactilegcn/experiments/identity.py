"""What makes two configuration runs the same, and the runs a sweep can reuse instead of training.

A run's identity is its config key: the sha256 of its resolved config (less what never changes
what a CPU run computes), of the code that trains and logs it (the import closure of
``train.py``, :mod:`tactilegcn.closure`) and of its data (the CSVs' sha256). With
``sweep.reuse`` a configuration whose key already has a FINISHED run is copied, not retrained;
its checkpoint file is named by the key, so only the same problem resumes from it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tactilegcn
from tactilegcn.closure import import_closure
from tactilegcn.config.views import TrainConfig
from tactilegcn.tracking.provenance import source_tags
from tactilegcn.tracking.restore import copy_run
from tactilegcn.tracking.runs import PARENT_RUN_ENV, PARENT_TAG, flatten, process_tags
from tactilegcn.tracking.summaries import SUMMARY
from tactilegcn.training.checkpoints import Checkpoint

log = logging.getLogger(__name__)

CONFIG_KEY_TAG = "tactilegcn.config_key"  # sha256 of resolved config, code and data
REUSED_TAG = "tactilegcn.reused_from"  # a copy of this FINISHED run (sweep.reuse)
RESUMED_TAG = "tactilegcn.resumed_from_epoch"  # continued from a checkpoint after this epoch
STACK_TAG = "tactilegcn.stacked_with"  # trained in one stack with other configurations
# Parameters that never change what a CPU run computes: left out of the config key.
NOT_IN_KEY = (
    "train.device",
    "train.threads",
    "train.checkpoint_every",
    "train.checkpoint_dir",
    "tracking.uri",
    "tracking.artifact_root",
    "tracking.http_retries",
    "tracking.http_backoff_factor",
    "tracking.http_timeout_s",
)
TRAINING_ENTRY = "train.py"  # the script whose import closure is "the training code"


def code_digest(root: str | Path, entries: tuple[str, ...] = (TRAINING_ENTRY,)) -> str:
    """sha256 over the import closure of ``entries`` under the project ``root``: each file's
    path relative to ``root`` and its bytes."""
    digest = hashlib.sha256()
    for rel in import_closure(entries, root):
        digest.update(rel.as_posix().encode() + b"\0" + (Path(root) / rel).read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def training_code_digest() -> str:
    """:func:`code_digest` of this checkout's training code, computed once per process.

    The project root is the folder holding ``src/tactilegcn``; a package installed without its
    checkout (no ``train.py`` beside ``src/``) hashes the closure of the module ``train.py``
    calls instead.
    """
    package = Path(tactilegcn.__file__).resolve().parent
    root = package.parents[1]
    if (root / TRAINING_ENTRY).is_file() and (root / "src" / "tactilegcn").is_dir():
        return code_digest(root)
    return code_digest(package.parent, ("tactilegcn.experiments.configuration",))


def run_params(conf: Mapping[str, Any]) -> dict[str, str]:
    """The resolved config, flattened, as MLflow params."""
    # data.files is identity (tagged as checksums); pipeline/sweep describe the caller, and
    # models the families the pipeline compares, not the run
    skipped = ("data", "pipeline", "sweep", "models")
    params = flatten({k: v for k, v in conf.items() if k not in skipped})
    params["data.raw_dir"] = str(conf["data"]["raw_dir"])
    return params


def config_key(conf: Mapping[str, Any], data_sha256: Mapping[str, str]) -> str:
    """What makes two configuration runs the same: resolved config, code and data (sha256).

    The code is the bytes of the training code (:func:`training_code_digest`; not the git
    commit, which a dirty tree leaves ambiguous); device, thread count, checkpointing and the
    store are left out (:data:`NOT_IN_KEY`), as they do not change what a CPU run computes (the
    sweeps' joblib workers and a run by hand give the same numbers; a resumed run equals an
    uninterrupted one).
    """
    params = run_params(conf)
    for key in NOT_IN_KEY:
        params.pop(key, None)
    payload = {
        "params": params,
        "code": training_code_digest(),
        "data": dict(sorted(data_sha256.items())),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def run_tags(
    conf: Mapping[str, Any],
    widths: tuple[int, ...],
    sources: Mapping[str, str],
    kind: str,
    entry: str,
) -> dict[str, str]:
    """Tags of a training run: what it is, the profile, the code (``entry``, the script that runs
    it, and the commit: :func:`~tactilegcn.tracking.provenance.source_tags`) and the data."""
    tags = {
        **process_tags(),
        "tactilegcn.kind": kind,
        "tactilegcn.profile": str(conf["train"]["profile"]),
        "tactilegcn.cv": str(conf["train"]["cv"]),
        **source_tags(entry),
        "model.widths": "-".join(map(str, widths)),
        **{f"data.sha256.{k}": v for k, v in sources.items()},
    }
    if os.environ.get(PARENT_RUN_ENV):
        tags[PARENT_TAG] = os.environ[PARENT_RUN_ENV]
    tags[CONFIG_KEY_TAG] = config_key(conf, sources)
    return tags


def finished_run(client: Any, experiment_id: str, key: str) -> Any | None:
    """The latest FINISHED run with config key ``key`` in the experiment, or None."""
    found = client.search_runs(
        [experiment_id],
        filter_string=f"tags.`{CONFIG_KEY_TAG}` = '{key}' and attributes.status = 'FINISHED'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    return found[0] if found else None


def reuse_finished_run(
    client: Any, experiment_id: str, name: str, tags: Mapping[str, str]
) -> dict[str, float] | None:
    """A FINISHED run with the same config key, copied under this sweep; its summary, or None.

    The copy is a new run (nested under the current parent, tagged ``tactilegcn.reused_from``)
    with the original's params, metric histories and artifacts, so the sweep's summary lists it
    like a trained one and nothing is trained again.
    """
    source = finished_run(client, experiment_id, tags[CONFIG_KEY_TAG])
    if source is None:
        return None
    origin = source.data.tags.get(REUSED_TAG, source.info.run_id)
    new_id = copy_run(client, source, experiment_id, {**tags, REUSED_TAG: origin})
    log.info("%s: reused FINISHED run %s (same config, code and data) as %s", name, origin, new_id)
    metrics = client.get_run(new_id).data.metrics
    return {k: metrics[k] for k in SUMMARY if k in metrics}


def run_checkpoint(train: TrainConfig, key: str) -> Checkpoint | None:
    """The configuration's checkpoint (``<train.checkpoint_dir>/<config key>.pt``), or None.

    ``train.checkpoint_every: 0`` turns checkpoints off. The file is named by the config key, so
    a rerun of the same configuration, code and data (and only that) resumes from it.
    """
    if train.checkpoint_every <= 0:
        return None
    return Checkpoint(Path(train.checkpoint_dir) / f"{key}.pt", train.checkpoint_every, key)
