"""Scratch copies of the project as a fresh clone would hold it: its working tree as a git
repository of its own, the project's .venv linked in, and on demand the downloaded data and the
MLflow store a fresh clone's main command restores (tests/conftest.py's ``project_copy``)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv"
NEEDS = ("data", "store")  # what a copy can hold besides the tree


def copy_tree(dest: Path) -> Path:
    """The working tree (tracked and not-ignored files) as a git repository of its own, with the
    project's .venv linked in: what a clone of this checkout would hold, uncommitted edits too."""
    files = (
        subprocess.run(
            ["git", "ls-files", "-z", "-co", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, files):
        src = REPO / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    (dest / ".venv").symlink_to(VENV)
    git = ["git", "-c", "user.name=docs", "-c", "user.email=docs@localhost"]
    for cmd in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "docs test"]):
        subprocess.run([*git, *cmd], cwd=dest, check=True, capture_output=True)
    return dest


def project_env(project: Path, mirror: Path) -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k != "MLFLOW_TRACKING_URI" and not k.startswith("PYTEST_")
    }
    env.update(
        PATH=f"{VENV / 'bin'}:{env.get('PATH', '')}",
        VIRTUAL_ENV=str(VENV),
        PYTHONPATH=str(project / "src"),  # the copy's code, not the checkout's editable install
        TACTILEGCN_DATA_URL=str(mirror),
        CI="true",
    )
    return env


def prepare(dest: Path, needs: tuple[str, ...], mirror: Path) -> None:
    """A copy in ``dest`` with what ``needs`` names (:data:`NEEDS`); the commands a fresh
    clone's main command runs for them."""
    copy_tree(dest)
    if not needs:
        return
    env = project_env(dest, mirror)
    steps = [["dvc", "repro", "-q", "download", "graphs"]]
    if "store" in needs:
        steps.append(["tactilegcn", "restore-runs"])
    for step in steps:
        done = subprocess.run(step, cwd=dest, env=env, capture_output=True, text=True)
        assert done.returncode == 0, (
            f"{' '.join(step)}:\n{done.stdout[-3000:]}{done.stderr[-3000:]}"
        )
