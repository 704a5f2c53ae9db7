"""Every time the test sets were scored, from the git history of the generalization results.

Each commit that changed ``results/generalization/metrics.json`` is one scoring of the test sets
(the stage scores them whenever it runs). Read back from git, the record cannot be forgotten or
tidied: what was tested, the candidate space its model was chosen from, the test accuracies,
and the commit's own words. The working copy is the last row when it differs from HEAD's.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

METRICS = "generalization/metrics.json"  # under pipeline.results_dir
GROUPS = ("all", "palm_down", "palm_45", "palm_side")
FACTORS = ("scaling", "augment", "k", "epochs")
SUBJECT_CHARS = 90


def _git(args: list[str], cwd: str | Path | None) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, capture_output=True, text=True, check=True
    ).stdout


def _acc(test: Mapping[str, Any], group: str) -> float | None:
    """The ensemble's accuracy where the results have one, else the per-model mean."""
    entry = test.get(group) or {}
    ensemble = entry.get("ensemble") or {}
    value = ensemble.get("acc", entry.get("acc"))
    return None if value is None else float(value)


def _legacy(entry: Mapping[str, Any], key: str, before: Any) -> Any:
    """``entry[key]``, or what results written before the key existed meant by its absence."""
    return entry.get(key, before)


def _statistic(test: Mapping[str, Any]) -> str:
    return "ensemble" if (test.get("all") or {}).get("ensemble") else "per-model mean"


def _space(selection: Mapping[str, Any]) -> dict[str, list[Any]]:
    """The values each factor takes over a selection's candidates."""
    cands = selection.get("candidates") or []
    missing = {"augment": "none"}  # candidates from before the factor existed had none
    return {f: sorted({c.get(f, missing.get(f)) for c in cands}, key=str) for f in FACTORS if cands}


def entries(metrics: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The tested models of one version of the results: the GCN champion (when there is one),
    the champion across families (since it exists; with the commit that pre-registered its
    candidates and rules) and the reproduction GCN (``reproduction``, or the older top-level
    ``test``)."""
    out = []
    champion = metrics.get("champion")
    if champion:
        sel = champion.get("selection") or {}
        out.append(
            {
                "model": "champion",
                "recipe": f"{champion['scaling']}, augment "
                f"{_legacy(champion, 'augment', None) or 'none'}, k = {champion['k']}, "
                f"{champion['epochs']} epochs",
                "candidates": len(sel.get("candidates") or []),
                "space": _space(sel),
                "statistic": _statistic(champion["test"]),
                **{g: _acc(champion["test"], g) for g in GROUPS},
            }
        )
    fam = metrics.get("across_families")
    if fam:
        pre = fam.get("preregistration") or {}
        out.append(
            {
                "model": "across families",
                "recipe": f"{fam['winner']} (LOSO {fam['loso']:.3f})",
                "candidates": len(fam["candidates"]),
                "space": {"candidates": sorted(c["name"] for c in fam["candidates"])},
                "statistic": "ensemble",
                "preregistered": (pre.get("commit") or "no")[:10],
                **{g: float(fam["test"][g]["acc"]) for g in GROUPS},
            }
        )
    repro = metrics.get("reproduction") or (metrics if "test" in metrics else None)
    if repro:
        out.append(
            {
                "model": "reproduction",
                "recipe": f"{_legacy(repro, 'scaling', 'zscore')}, k = {_legacy(repro, 'k', 0)}, "
                f"{repro['epochs']} epochs",
                "candidates": 0,
                "space": {},
                "statistic": _statistic(repro["test"]),
                **{g: _acc(repro["test"], g) for g in GROUPS},
            }
        )
    return out


def what_changed(before: Mapping[str, Any] | None, now: Mapping[str, Any]) -> str:
    """The candidate space or recipe change from the previous scoring of the same model."""
    if before is None:
        return "first scoring"
    parts = []
    for f in dict.fromkeys([*FACTORS, *before["space"], *now["space"]]):
        old, new = before["space"].get(f, []), now["space"].get(f, [])
        if old != new:
            parts.append(f"{f} {', '.join(map(str, old))} → {', '.join(map(str, new))}")
    if parts:
        return "candidate space widened: " + "; ".join(parts)
    if before["recipe"] != now["recipe"]:
        return f"recipe {before['recipe']} → {now['recipe']}"
    if all(before[g] == now[g] for g in GROUPS):
        return "rerun, same numbers"
    return "rerun, numbers changed"


def scoring_history(results_dir: str | Path, cwd: str | Path | None = None) -> pd.DataFrame:
    """One row per model per scoring, oldest first: commit, date, model, recipe, candidates,
    test accuracies (``all`` and per file), what changed and the commit's subject."""
    rel = (Path(results_dir) / METRICS).as_posix()
    try:
        log = _git(["log", "--reverse", "--format=%H%x09%ad%x09%s", "--date=short", "--", rel], cwd)
    except (OSError, subprocess.CalledProcessError):
        log = ""
    versions: list[tuple[str, str, str, dict[str, Any]]] = []
    for line in log.splitlines():
        sha, date, subject = line.split("\t", 2)
        text = _git(["show", f"{sha}:{rel}"], cwd)
        versions.append((sha[:10], date, subject, json.loads(text)))
    path = Path(cwd or ".") / rel
    if path.is_file():
        current = json.loads(path.read_text())
        if not versions or current != versions[-1][3]:
            versions.append(("working copy", "uncommitted", "this build's results", current))
    rows, last = [], {}
    for sha, date, subject, metrics in versions:
        for entry in entries(metrics):
            change = what_changed(last.get(entry["model"]), entry)
            last[entry["model"]] = entry
            short = subject if len(subject) <= SUBJECT_CHARS else subject[:SUBJECT_CHARS] + "…"
            rows.append(
                {
                    "commit": sha,
                    "date": date,
                    "model": entry["model"],
                    "recipe": entry["recipe"],
                    "candidates": str(entry["candidates"]) if entry["candidates"] else "–",
                    "statistic": entry["statistic"],
                    **{f"test_{g}": entry[g] for g in GROUPS},
                    "what changed": change,
                    "pre-registered": entry.get("preregistered", "–"),
                    "commit subject": short,
                }
            )
    return pd.DataFrame(rows)
