"""Pre-registration of the champion's candidates and rules: were they committed before the test
sets were scored?

The generalization stage chooses its models by the candidates and rules of
``pipeline.generalization`` (:data:`SPEC_KEYS`) and scores the test files once, after the choice.
:func:`preregistration` digests that spec as the stage ran it and finds, in the git history of
``params.yaml`` (which DVC reads, and ``tactilegcn export-params`` writes from ``conf/``), the
oldest commit since which the committed spec has been this one: the spec was registered there,
before this scoring. A spec that differs from the committed one (an uncommitted edit, or a
profile composed for CI) was never registered, and the record says so (``commit`` None); so
does a checkout without git history. The report's test history shows every scoring beside it.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

#: the parts of ``pipeline.generalization`` that choose a model: the GCN recipes, the calibration
#: study that sets the champion's statistic and minimum, the candidates across families and rule
SPEC_KEYS = ("candidates", "selection_rounds", "calibration_study", "champion")
PARAMS = "params.yaml"
DIGEST_CHARS = 16


def spec_of(gen: Mapping[str, Any]) -> dict[str, Any]:
    """The choosing part of a ``pipeline.generalization`` mapping (missing keys: None)."""
    return {k: gen.get(k) for k in SPEC_KEYS}


def spec_digest(spec: Mapping[str, Any]) -> str:
    """The first :data:`DIGEST_CHARS` hex digits of the sha256 of the spec as canonical JSON."""
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:DIGEST_CHARS]


def _git(args: list[str], cwd: str | Path | None) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, capture_output=True, text=True, check=True
    ).stdout


def _committed_digest(sha: str, cwd: str | Path | None) -> str | None:
    try:
        params = yaml.safe_load(_git(["show", f"{sha}:{PARAMS}"], cwd)) or {}
    except (subprocess.CalledProcessError, yaml.YAMLError):
        return None
    gen = ((params.get("pipeline") or {}).get("generalization")) or {}
    return spec_digest(spec_of(gen))


def preregistration(gen: Mapping[str, Any], cwd: str | Path | None = None) -> dict[str, Any]:
    """``{"digest", "keys", "commit", "date"}``: the spec's digest and the oldest commit (and its
    date) since which ``params.yaml`` has committed this spec, in the repository at ``cwd``;
    ``commit`` and ``date`` None where HEAD's spec differs or there is no git history."""
    digest = spec_digest(spec_of(gen))
    record: dict[str, Any] = {
        "digest": digest,
        "keys": list(SPEC_KEYS),
        "commit": None,
        "date": None,
    }
    try:
        log = _git(["log", "--format=%H%x09%ad", "--date=iso-strict", "--", PARAMS], cwd)
    except (OSError, subprocess.CalledProcessError):
        return record
    for line in log.splitlines():  # newest first
        sha, date = line.split("\t", 1)
        if _committed_digest(sha, cwd) != digest:
            break
        record["commit"], record["date"] = sha, date
    return record
