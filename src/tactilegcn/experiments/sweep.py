"""Hydra's multirun as one MLflow parent run: checked before it starts, summarised when it ends.

``conf/config.yaml`` registers :class:`MlflowSweepCallback`; ``train.py`` calls
:func:`end_open_sweeps` when a sweep stops early.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from tactilegcn.config.checks import check_sweep
from tactilegcn.config.views import ConfigError, TrackingConfig, tracking_config
from tactilegcn.tracking.provenance import source_tags
from tactilegcn.tracking.runs import PARENT_RUN_ENV, process_tags, reap_dead_runs
from tactilegcn.tracking.store import (
    TrackingUnavailable,
    server_errors_named,
    setup_experiment,
    tracking_uri,
)

log = logging.getLogger(__name__)

CHECKED = ("model", "graph", "train")  # config sections a sweep checks before its parent run

_OPEN_SWEEPS: dict[str, str] = {}  # parent run id -> tracking URI, while its multirun runs


def end_open_sweeps(status: str) -> None:
    """End the parent run of a multirun that stops early (``KILLED`` or ``FAILED``)."""
    import mlflow  # lazy: mlflow only when a sweep is open

    for run_id, uri in list(_OPEN_SWEEPS.items()):
        _OPEN_SWEEPS.pop(run_id, None)
        try:
            mlflow.MlflowClient(uri).set_terminated(run_id, status)
        except Exception as exc:  # the store itself is what failed (a server gone away)
            log.warning("sweep parent run %s could not be ended %s: %s", run_id, status, exc)
            continue
        log.warning("sweep parent run %s ended %s", run_id, status)


def _tracking(config: Any) -> TrackingConfig:
    return tracking_config(OmegaConf.to_container(config.tracking, resolve=True))


def _fatal(step: Any, config: Any) -> None:
    """Run a callback step; any error ends the process (exit code 1) with one message.

    Hydra turns an exception raised in a callback into a warning and carries on, which left a
    sweep without its parent run (its runs orphaned, no summary) and exit code 0.
    """
    try:
        with server_errors_named(tracking_uri(_tracking(config))):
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


def _overrides(config: Any) -> list[str]:
    """The multirun's own overrides, sweep lists included (HydraConfig is not set up yet)."""
    return [str(o) for o in OmegaConf.select(config, "hydra.overrides.task", default=[])]


def open_sweep(config: Any) -> str:
    """Check every configuration of the multirun, then create its parent run; the run's id.

    A bad value in any sweep list exits with code 2 before the parent run exists. The run is
    named ``sweep.name``, else after its overrides, and holds them as params
    (:mod:`tactilegcn.experiments.sweep_parent`).
    """
    import mlflow  # lazy: mlflow only once the sweep starts (Hydra builds callbacks early)

    from tactilegcn.experiments.sweep_parent import log_sweep_params, sweep_run_name  # as mlflow

    overrides = _overrides(config)
    try:
        sections = {k: OmegaConf.to_container(config[k], resolve=True) for k in CHECKED}
        check_sweep(sections, overrides)
    except ConfigError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        sys.exit(2)
    tracking = _tracking(config)
    experiment_id = setup_experiment(tracking)
    client = mlflow.MlflowClient(tracking_uri(tracking))
    reap_dead_runs(client, experiment_id)
    run = client.create_run(
        experiment_id,
        run_name=str(config.sweep.name or sweep_run_name(overrides)),
        tags={
            **process_tags(),
            "tactilegcn.kind": "sweep",
            "tactilegcn.sweep": str(config.sweep.name or ""),
            "tactilegcn.profile": str(config.train.profile),
            "tactilegcn.overrides": " ".join(overrides),
            **source_tags("train.py"),
        },
    )
    run_id = run.info.run_id
    _OPEN_SWEEPS[run_id] = tracking_uri(tracking)
    log_sweep_params(client, run_id, overrides)
    os.environ[PARENT_RUN_ENV] = run_id
    log.info("MLflow sweep parent run %s in %s", run_id, tracking_uri(tracking))
    return run_id


def close_sweep(config: Any, run_id: str) -> None:
    """Log the best configuration on the parent run and end it; with ``sweep.summary``, write
    the summary and archive the runs."""
    import mlflow  # lazy: as in open_sweep

    # lazy: pandas and the archive only once a sweep ends (Hydra builds this callback early)
    from tactilegcn.experiments.sweep_parent import log_sweep_result
    from tactilegcn.experiments.trials import write_trials_summary
    from tactilegcn.tracking.archive import FILENAME, export_runs
    from tactilegcn.tracking.summaries import write_sweep_summary

    writers = {"points": write_sweep_summary, "trials": write_trials_summary}
    client = mlflow.MlflowClient(tracking_uri(_tracking(config)))
    summary, fmt = config.sweep.summary, str(config.sweep.summary_format)
    try:
        log_sweep_result(client, run_id, _overrides(config))
        log.info("%s", best_line(client.get_run(run_id)))
        if summary:
            if fmt not in writers:
                raise ValueError(f"sweep.summary_format: expected one of {sorted(writers)}")
            name, profile = str(config.sweep.name or "sweep"), str(config.train.profile)
            writers[fmt](client, run_id, name, profile, summary)
            log.info("sweep summary written to %s", summary)
    finally:
        client.set_terminated(run_id)
        _OPEN_SWEEPS.pop(run_id, None)
        os.environ.pop(PARENT_RUN_ENV, None)
    if summary:
        # the finished parent and its configuration runs, restorable into a fresh clone's store
        export_runs(client, [run_id], Path(str(summary)) / FILENAME)


def best_line(parent: Any) -> str:
    """The line a finished sweep ends with: its best configuration as its parent run holds it
    (``best/acc_final``, ``best/acc_final_std`` and the best run's tags, logged by
    :func:`~tactilegcn.experiments.sweep_parent.log_sweep_result`), e.g. ``sweep depth: best
    depth5-k0 acc_final 0.851 ± 0.012 (run 1a2b3c4d), of 10 finished configurations``."""
    from tactilegcn.experiments.sweep_parent import (  # lazy: as in close_sweep
        BEST_NAME_TAG,
        BEST_RUN_TAG,
        RUNS_METRIC,
    )

    metrics, tags = parent.data.metrics, parent.data.tags
    name = parent.info.run_name or parent.info.run_id[:8]
    finished = int(metrics.get(RUNS_METRIC, 0))
    plural = "" if finished == 1 else "s"
    if "best/acc_final" not in metrics or BEST_RUN_TAG not in tags:
        return f"sweep {name}: no best configuration ({finished} finished configuration{plural})"
    std = metrics.get("best/acc_final_std")
    spread = f" ± {std:.3f}" if std is not None else ""
    return (
        f"sweep {name}: best {tags.get(BEST_NAME_TAG) or tags[BEST_RUN_TAG][:8]} acc_final "
        f"{metrics['best/acc_final']:.3f}{spread} (run {tags[BEST_RUN_TAG][:8]}), of {finished} "
        f"finished configuration{plural}"
    )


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
        self._run_id = open_sweep(config)

    def _end(self, config: Any) -> None:
        if self._run_id is not None:
            run_id, self._run_id = self._run_id, None
            close_sweep(config, run_id)
