"""Where a report comes from: the commit of its code, the commit of its results, links to runs.

A report is only a record when both are named and clean: the code at a commit with no local
change, and ``results/`` exactly as that commit has them. The report stage builds from whatever
tree it runs in; a dirty tree gets a warning box at the top of the report, and
``tests/test_report.py`` fails on a committed report that has one.
"""

from __future__ import annotations

import functools
import subprocess
from dataclasses import dataclass
from pathlib import Path

from tactilegcn.tracking.runs import PIPELINE_OUTPUTS, RUN_ID, find_run

RESULTS = "results"


@dataclass(frozen=True)
class Provenance:
    """The commits a report was built from (``unknown`` outside a git checkout)."""

    code_commit: str
    code_dirty: bool
    results_commit: str
    results_dirty: bool

    @property
    def clean(self) -> bool:
        return not (self.code_dirty or self.results_dirty) and self.code_commit != "unknown"

    def warnings(self) -> list[str]:
        """What makes the report no record of a commit, one sentence each."""
        out = []
        if self.code_commit == "unknown":
            out.append("it was not built in a git checkout")
        if self.code_dirty:
            out.append(f"the code had uncommitted changes (on top of `{self.code_commit}`)")
        if self.results_dirty:
            out.append(f"`{RESULTS}/` had uncommitted changes (on top of `{self.results_commit}`)")
        return out


def _git(args: list[str], cwd: str | Path | None) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, capture_output=True, text=True, check=True
    ).stdout.strip()


def provenance(cwd: str | Path | None = None) -> Provenance:
    """The code commit (HEAD; dirty with changes outside the pipeline's own outputs) and the
    results commit (the last one that changed ``results/``; dirty with changes there)."""
    try:
        head = _git(["rev-parse", "HEAD"], cwd)
        outside = [f":!{p}" for p in PIPELINE_OUTPUTS]
        code_dirty = bool(
            _git(["status", "--porcelain", "--untracked-files=no", "--", ".", *outside], cwd)
        )
        results_commit = _git(["log", "-1", "--format=%H", "--", RESULTS], cwd) or head
        results_dirty = bool(_git(["status", "--porcelain", "--", RESULTS], cwd))
    except (OSError, subprocess.CalledProcessError):
        return Provenance("unknown", False, "unknown", False)
    return Provenance(head, code_dirty, results_commit, results_dirty)


def run_link(run_id: str, ui: str, experiment_id: str | None = None) -> str:
    """A Markdown link to a run's page in the MLflow UI at ``ui``, in its machine-learning view.

    MLflow 3.18 redirects ``/#/runs/<id>`` to ``/#/experiments/<experiment>/runs/<id>`` and drops
    the query, so that form opens in the GenAI view (seen in Chromium); with the run's
    ``experiment_id`` the link names the experiment itself and keeps ``workflowType``. Without
    it (a run the store does not hold) the link falls back to the run id alone.
    """
    base = ui.rstrip("/")
    if experiment_id is None:
        return f"[`{run_id[:8]}`]({base}/#/runs/{run_id}?workflowType=machine_learning)"
    return (
        f"[`{run_id[:8]}`]({base}/#/experiments/{experiment_id}/runs/{run_id}"
        "?workflowType=machine_learning)"
    )


@functools.cache
def run_experiment(uri: str, run_id: str) -> str | None:
    """The experiment id of run ``run_id`` in the store at ``uri``, or None if it lacks it.

    A fresh clone's store numbers the study experiments alike every time (``tactilegcn
    restore-runs``), so the ids in a committed report hold there too.
    """
    import mlflow  # lazy: the store only when a report links a run

    if not RUN_ID.fullmatch(run_id):  # not an MLflow run id: no store holds it
        return None
    run = find_run(mlflow.MlflowClient(uri), run_id)
    return None if run is None else str(run.info.experiment_id)
