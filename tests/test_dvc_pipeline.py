"""`dvc repro graphs` in a fresh copy of the project, data from the local mirror."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def fresh_checkout(repo: Path, dest: Path) -> Path:
    """What a clone would hold: tracked and untracked-but-not-ignored files, as in the tree."""
    listed = (
        subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=repo,
            check=True,
            capture_output=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for rel in filter(None, listed):
        src = repo / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    return dest


def dvc(cwd: Path, env: dict, *args: str) -> str:
    proc = subprocess.run(
        [str(BIN / "dvc"), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, f"dvc {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout + proc.stderr


@pytest.mark.slow
def test_dvc_repro_graphs_fresh_clone(repo_root, mirror_dir, tmp_path):
    if not (repo_root / ".git").exists():
        pytest.skip("needs the project's git checkout")
    work = fresh_checkout(repo_root, tmp_path / "clone")
    assert not (work / "data").exists()
    env = {
        **os.environ,
        "TACTILEGCN_DATA_URL": str(mirror_dir),
        "CI": "true",
        "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}",
        "DVC_NO_ANALYTICS": "1",
    }
    dvc(work, env, "repro", "graphs")
    caches = sorted(
        p.relative_to(work / "data" / "graphs") for p in (work / "data" / "graphs").rglob("*.pt")
    )
    assert caches == sorted(Path(f"k{k}") / f"{s}.pt" for k in range(24) for s in ("train", "test"))
    assert len(list((work / "data" / "raw").glob("*.csv"))) == 6
    status = dvc(work, env, "status")
    assert "up to date" in status.lower()
    again = dvc(work, env, "repro", "graphs")
    assert "didn't change, skipping" in again and "Running stage" not in again
