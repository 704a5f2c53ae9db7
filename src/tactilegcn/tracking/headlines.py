"""The stages' headline numbers: one short, flat vocabulary for DVC's metrics views.

Each stage's DVC ``metrics:`` file is its ``headline.json``, beside its ``metrics.json`` (every
detail, run ids, strings; a plain output). ``dvc metrics show`` prints one row per file and one
column per distinct key of the six files, so the six share the few keys of :data:`KEYS`, flat,
numbers and booleans only; a key means the same thing in every file that has it:

- ``runs``: how many things the stage compared: a sweep's configurations, the generalization
  stage's recipe candidates, the baselines' methods.
- ``collapsed`` (sweeps): fold-models, over every configuration, that ended no better than
  guessing.
- ``depth``, ``k``: the stage's chosen configuration: a sweep's best (highest final-epoch
  validation accuracy), the generalization stage's champion.
- ``val``: that choice's validation accuracy, the number it was chosen by: a sweep's best
  configuration's final-epoch CV accuracy (mean over its fold-models); the champion's
  leave-one-session-out accuracy; for baselines, the best method by session CV, its session-CV
  accuracy; the report, the paper's headline point (depth 5, k = 0) under the paper's protocol in
  full (the frozen ``paper_protocol`` stage), final epoch.
- ``val_best``: the same at each fold-model's best epoch (sweeps, report), the paper's measure.
- ``test``: accuracy over all three test files of the stage's model: the champion's ensemble
  (generalization, report), the best method by session CV (baselines).
- ``repro``: the reproduction GCN's ensemble accuracy over all test files (generalization,
  report).
- ``paper`` (report): the paper's headline validation accuracy, 0.927.
- ``clean``, ``dataset_ok`` (report): built from a tree without uncommitted changes; the
  dataset's grasp counts equal the paper's.
- ``depth_p`` (report): the Friedman test's p over the pipeline's depth sweep.
- ``k1_k0``, ``k1_k0_p`` (report): k = 1 minus k = 0 in the pipeline's connectivity sweep (final
  accuracy) and its corrected resampled t-test p.

A headline is a pure function of the stage's ``metrics.json`` (:func:`headline`): the stages
write ``metrics.json``, then :func:`rebuild` derives ``headline.json`` from that file, and
``python -m tactilegcn.tracking.headlines results reports`` rebuilds the committed headlines
from the committed results without training (``--check`` only compares).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path

HEADLINE = "headline.json"
METRICS = "metrics.json"
KEYS = (  # every key a headline may have, in the order each file lists them
    "runs",
    "collapsed",
    "depth",
    "k",
    "val",
    "val_best",
    "test",
    "repro",
    "paper",
    "clean",
    "dataset_ok",
    "depth_p",
    "k1_k0",
    "k1_k0_p",
)
REPORT_FIELDS = {  # headline key -> the report's metrics.json key (those the report has)
    "val": "headline_final",
    "val_best": "headline_best_epoch",
    "test": "champion_test_all_ensemble",
    "repro": "reproduction_test_all_ensemble",
    "paper": "paper",
    "clean": "clean",
    "dataset_ok": "dataset_matches_paper",
    "depth_p": "depth_friedman_p_laptop",
    "k1_k0": "k1_minus_k0_laptop",
    "k1_k0_p": "k1_minus_k0_p_laptop",
}


class HeadlineError(ProjectError, ValueError):
    """A headline cannot be derived from a ``metrics.json``, or holds what is not a headline."""


def sweep_headline(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """A sweep's ``metrics.json`` (``runs``, ``best_final``, ``points``) -> its headline."""
    best = metrics["best_final"]
    return {
        "runs": int(metrics["runs"]),
        "collapsed": int(sum(p["collapsed"] for p in metrics["points"].values())),
        "depth": int(best["depth"]),
        "k": int(best["k"]),
        "val": best["acc_final"],
        "val_best": best["acc_best_epoch"],
    }


def generalization_headline(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The generalization stage's ``metrics.json`` -> the champion's configuration, its
    session-CV score, and the champion's and the reproduction's ensemble test accuracy."""
    selection, champion = metrics["selection"], metrics["champion"]
    winner = selection["winner"]
    chosen = [c for c in selection["candidates"] if all(c[k] == v for k, v in winner.items())]
    if len(chosen) != 1:
        raise HeadlineError(f"{len(chosen)} candidates match the winner {dict(winner)}, not 1")
    return {
        "runs": len(selection["candidates"]),
        "depth": int(champion["depth"]),
        "k": int(champion["k"]),
        "val": chosen[0]["cv_session"],
        "test": champion["test"]["all"]["ensemble"]["acc"],
        "repro": metrics["reproduction"]["test"]["all"]["ensemble"]["acc"],
    }


def baselines_headline(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The baselines' ``metrics.json`` (``{method: {cv_session, test_all, ...}}``) -> how many
    methods, and the best by session CV (ties to the earlier): its session CV and test."""
    if not metrics:
        raise HeadlineError("no methods")
    best = max(metrics.values(), key=lambda m: m["cv_session"])  # max keeps the first of ties
    return {"runs": len(metrics), "val": best["cv_session"], "test": best["test_all"]}


def report_headline(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The report's ``metrics.json`` -> the :data:`REPORT_FIELDS` it has (a report without the
    frozen stages' results, or without a sweep, lacks some)."""
    return {key: metrics[field] for key, field in REPORT_FIELDS.items() if field in metrics}


KINDS: dict[str, Callable[[Mapping[str, Any]], dict[str, Any]]] = {
    "sweep": sweep_headline,
    "generalization": generalization_headline,
    "baselines": baselines_headline,
    "report": report_headline,
}
STAGES = {  # results/<stage>/ -> its kind (the report's folder is the report's)
    "sweep_depth": "sweep",
    "sweep_connectivity": "sweep",
    "sweep_gin_connectivity": "sweep",
    "generalization": "generalization",
    "baselines": "baselines",
}


def headline(kind: str, metrics: Mapping[str, Any], source: str = METRICS) -> dict[str, Any]:
    """The headline of a ``kind`` of stage (:data:`KINDS`) from its ``metrics.json`` content,
    checked (:func:`check_headline`) and in :data:`KEYS` order."""
    if kind not in KINDS:
        raise HeadlineError(f"no headline for {kind!r}; one of {sorted(KINDS)}")
    try:
        values = KINDS[kind](metrics)
    except (KeyError, TypeError, AttributeError) as exc:
        raise HeadlineError(f"{source}: not a {kind} stage's metrics ({exc!r} missing)") from exc
    except HeadlineError as exc:
        raise HeadlineError(f"{source}: {exc}") from exc
    check_headline(values, source)
    return {key: values[key] for key in KEYS if key in values}


def check_headline(values: Mapping[str, Any], source: str = HEADLINE) -> None:
    """Refuse a key outside :data:`KEYS`, a nested value, a string or a non-finite number."""
    for key, value in values.items():
        if key not in KEYS:
            raise HeadlineError(f"{source}: key {key!r} is not a headline key {list(KEYS)}")
        number = isinstance(value, bool | int | float) and not (
            isinstance(value, float) and not math.isfinite(value)
        )
        if not number:
            raise HeadlineError(f"{source}: {key} = {value!r} is not a finite number")


def write_headline(out_dir: str | Path, values: Mapping[str, Any]) -> dict[str, Any]:
    """Write ``{out_dir}/headline.json`` (checked first: nothing is written if it fails)."""
    path = Path(out_dir) / HEADLINE
    check_headline(values, str(path))
    payload = dict(values)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=2) + "\n")
    return payload


def derive(out_dir: str | Path, kind: str) -> dict[str, Any]:
    """The headline of ``{out_dir}/metrics.json``, a ``kind`` stage's (nothing written)."""
    path = Path(out_dir) / METRICS
    if not path.is_file():
        raise HeadlineError(f"{path}: not found; the {kind} stage writes it")
    try:
        metrics = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise HeadlineError(f"{path}: not JSON ({exc})") from exc
    return headline(kind, metrics, str(path))


def rebuild(out_dir: str | Path, kind: str) -> dict[str, Any]:
    """Write ``{out_dir}/headline.json`` from ``{out_dir}/metrics.json`` (what a stage calls
    once its ``metrics.json`` is written)."""
    return write_headline(out_dir, derive(out_dir, kind))


def folders(results_dir: str | Path, report_dir: str | Path) -> dict[Path, str]:
    """The six folders holding a headline, each with its kind."""
    out = {Path(results_dir) / stage: kind for stage, kind in STAGES.items()}
    out[Path(report_dir)] = "report"
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tactilegcn.tracking.headlines RESULTS REPORTS [--check]``: rebuild (or only
    compare) every headline from its ``metrics.json``; prints one line per file."""
    parser = argparse.ArgumentParser(
        prog="python -m tactilegcn.tracking.headlines",
        description="Rebuild each stage's headline.json (DVC's metrics) from its metrics.json.",
    )
    parser.add_argument("results_dir", help="the stages' results folder (pipeline.results_dir)")
    parser.add_argument("report_dir", help="the report's folder (pipeline.report_dir)")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 if stale")
    args = parser.parse_args(argv)
    try:
        new = {d: derive(d, kind) for d, kind in folders(args.results_dir, args.report_dir).items()}
    except HeadlineError as exc:
        print(f"headlines: {exc}", file=sys.stderr)
        return 1
    stale = 0
    for folder, values in new.items():
        path = folder / HEADLINE
        same = _read(path) == values
        stale += not same
        if not (same or args.check):
            write_headline(folder, values)
        state = "up to date" if same else "stale" if args.check else "written"
        print(f"{path}: {state} ({len(values)} keys)")
    return 1 if args.check and stale else 0


def _read(path: Path) -> Any:
    """A headline file's content; None where it is missing or not JSON (stale either way)."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


if __name__ == "__main__":
    sys.exit(main())
