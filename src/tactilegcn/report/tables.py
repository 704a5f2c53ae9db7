"""The report's tables, as DataFrames, with a small Markdown renderer.

Each builder takes plain inputs (paths, points read back from MLflow, the paper's constants) so
it can be tested on fixed values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.config.views import ORIENTATIONS, DataConfig
from tactilegcn.data.schema import read_grasps
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.files import atomic_path
from tactilegcn.report import paper

COUNT_COLUMNS = ("train_stable", "train_slip", "test_stable", "test_slip")


def dataset_table(data: DataConfig) -> pd.DataFrame:
    """Stable/slip counts per orientation and split, counted from the downloaded CSVs."""
    counts = {o: dict.fromkeys(COUNT_COLUMNS, 0) for o in ORIENTATIONS}
    for spec in data.files:
        labels = read_grasps(data.raw_dir / spec.name).labels  # counted, not taken from config
        counts[spec.orientation][f"{spec.split}_stable"] += int((labels == 0).sum())
        counts[spec.orientation][f"{spec.split}_slip"] += int((labels == 1).sum())
    frame = pd.DataFrame.from_dict(counts, orient="index", columns=list(COUNT_COLUMNS))
    frame.loc["total"] = frame.sum()
    frame.index.name = "configuration"
    return frame


def dataset_mismatches(frame: pd.DataFrame) -> list[str]:
    """Cells where the counted dataset differs from the paper's table (empty: identical)."""
    out = []
    for row, counts in paper.DATASET.items():
        for col, want in zip(COUNT_COLUMNS, counts, strict=True):
            got = int(frame.loc[row, col]) if row in frame.index else None
            if got != want:
                out.append(f"{row}/{col}: paper {want}, data {got}")
    return out


def taxel_table() -> pd.DataFrame:
    coords = taxel_coordinates_in()
    frame = pd.DataFrame(coords, columns=["x_in", "y_in", "z_in"])
    frame.insert(0, "taxel", range(1, len(coords) + 1))
    return frame


def _ours(point: Mapping[str, Any]) -> dict[str, Any]:
    """Our two protocols' columns of a sweep point, and its collapsed / trained fold-models."""
    out: dict[str, Any] = {
        f"ours_{name}": point[f"acc_{name}"]
        for name in ("best_epoch", "best_epoch_std", "final", "final_std")
    }
    out["collapsed"] = point.get("collapsed")
    out["members"] = point.get("members")
    return out


def depth_table(points: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """Depth sweep: the paper's accuracy beside ours under both protocols."""
    paper_acc = {p.depth: p.acc for p in paper.DEPTH_WIDTH}
    rows = [
        {
            "depth": p["depth"],
            "width": p["width"],
            "paper": paper_acc.get(p["depth"]),
            **_ours(p),
        }
        for p in sorted(points, key=lambda p: p["depth"])
    ]
    return pd.DataFrame(rows)


def connectivity_table(points: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """Connectivity sweep: the paper's accuracy (odd k and 0 only) beside ours."""
    rows = [
        {
            "k": p["k"],
            "paper": paper.CONNECTIVITY.get(p["k"]),
            **_ours(p),
        }
        for p in sorted(points, key=lambda p: p["k"])
    ]
    return pd.DataFrame(rows)


def generalization_table(test: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """Generalization: per test set, the paper's four metrics beside ours (mean and std)."""
    rows = []
    for name, ref in paper.GENERALIZATION.items():
        if name not in test:
            raise KeyError(f"generalization results lack test set {name!r}")
        ours = test[name]
        row: dict[str, Any] = {"test_set": name, "n": ours.get("n")}
        for key, ref_value in zip(("acc", "precision", "recall", "f1"), ref, strict=True):
            row[f"paper_{key}"] = ref_value
            row[f"ours_{key}"] = ours[key]
            row[f"ours_{key}_std"] = ours.get(f"{key}_std")
        rows.append(row)
    return pd.DataFrame(rows)


SEARCH_FACTORS = ("scaling", "lr", "init", "lr_schedule", "batch_size", "weight_decay")


def recipe_table(ranked: Sequence[Mapping[str, Any]], top: int | None = None) -> pd.DataFrame:
    """Recipes of the search, best first: accuracy per depth, score, collapsed fold-models."""
    rows = []
    for r in ranked[:top] if top else ranked:
        depth_cols = {k: v for k, v in r.items() if k.startswith("acc_final_d")}
        rows.append(
            {
                "rank": r["rank"],
                "recipe": r["recipe"],
                **depth_cols,
                "score": r["score"],
                "collapsed": f"{r['collapsed']}/{r['members']}",
                "train_s": r["train_s"],
                "eligible": "yes"
                if r["eligible"]
                else ("no: collapsed" if not r["trained"] else "no: over budget"),
            }
        )
    return pd.DataFrame(rows)


def factor_table(trials: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """Per search factor and value: trials, how many had a collapsed fold-model, mean accuracy.

    Counts over every trial of the search, so a value that was tried more often (stage A's
    factors) weighs in with more trials; a value's mean mixes the other factors it was paired
    with. It shows which choices kill training, not a controlled effect size.
    """
    rows = []
    for factor in SEARCH_FACTORS:
        values = sorted({t[factor] for t in trials}, key=lambda v: (str(type(v)), v))
        if len(values) < 2:
            continue
        for value in values:
            sel = [t for t in trials if t[factor] == value]
            rows.append(
                {
                    "factor": f"train.{factor}",
                    "value": f"{value:g}" if isinstance(value, float) else str(value),
                    "trials": len(sel),
                    "trials_with_collapse": sum(t["collapsed"] > 0 for t in sel),
                    "collapsed_fold_models": f"{sum(t['collapsed'] for t in sel)}/"
                    f"{sum(t['members'] for t in sel)}",
                    "mean_acc_final": sum(t["acc_final"] for t in sel) / len(sel),
                }
            )
    return pd.DataFrame(rows)


def authors_table(trials: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """The authors'-protocol runs: one row per learning rate."""
    rows = [
        {
            "lr": f"{t['lr']:g}",
            "batch_size": t["batch_size"],
            "scaling": t["scaling"],
            "epochs": t["epochs"],
            "folds": f"{t['rounds']} x {t['folds']}",
            "paper": paper.BEST_VALIDATION_ACC,
            "ours_best_epoch": t["acc_best_epoch"],
            "ours_final": t["acc_final"],
            "collapsed": f"{t['collapsed']}/{t['members']}",
            "train_min": t["train_s"] / 60.0,
        }
        for t in sorted(trials, key=lambda t: -t["lr"])
    ]
    return pd.DataFrame(rows)


def _cell(value: Any, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def to_markdown(frame: pd.DataFrame, digits: int = 3, index: bool = False) -> str:
    """A GitHub-flavoured Markdown table (no extra dependency)."""
    frame = frame.reset_index() if index else frame
    header = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v, digits) for v in row) + " |")
    return "\n".join(lines) + "\n"


def write_table(frame: pd.DataFrame, stem: Path, index: bool = False, digits: int = 3) -> None:
    """Write ``stem.csv`` and ``stem.md`` atomically."""
    with atomic_path(stem.with_suffix(".csv")) as tmp:
        frame.to_csv(tmp, index=index)
    with atomic_path(stem.with_suffix(".md")) as tmp:
        tmp.write_text(to_markdown(frame, digits=digits, index=index))
