"""Where a report comes from: the commit of its code, the commit of its results, links to runs.

A report is only a record when both are named and clean: the code at a commit with no local
change, and ``results/`` exactly as that commit has them. The report stage builds from whatever
tree it runs in; a dirty tree gets a warning box at the top of the report, and
``tests/test_report.py`` fails on a committed report that has one.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

from tactilegcn.tracking.runs import PIPELINE_OUTPUTS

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


def run_link(run_id: str, ui: str) -> str:
    """A Markdown link to a run's page in the MLflow UI at ``ui`` (its machine-learning view),
    by run id alone (the UI finds the experiment), so it works in any store the runs were
    restored into."""
    return f"[`{run_id[:8]}`]({ui.rstrip('/')}/#/runs/{run_id}?workflowType=machine_learning)"
