"""Sweeps summarised run by run ("trials"): the recipe search and the authors'-protocol runs.

The depth and connectivity sweeps have one run per (depth, k) and are summarised as points
(:mod:`tactilegcn.tracking.summaries`). A recipe search has many runs per (depth, k), one per
training recipe, so its summary keeps every run as a row of ``trials.csv`` with the recipe it used
(read back from the run's MLflow params), and ranks the recipes: a recipe's score is its mean
``val/acc_final`` over the (depth, k) probes it was tried at, and a recipe with a collapsed fold-
model at any probe is never chosen. ``curves.csv`` holds every run's per-epoch mean validation
accuracy and training loss, for figures."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from tactilegcn.files import atomic_path
from tactilegcn.tracking.summaries import MissingRunError, child_runs, is_nan, write_json

#: The train.* keys that make up a training recipe (everything but the budget and the seed).
RECIPE_KEYS = (
    "scaling",
    "lr",
    "batch_size",
    "lr_schedule",
    "warmup_epochs",
    "weight_decay",
    "init",
    "grad_clip",
)
#: The train.* keys of the protocol a trial ran under, recorded beside the recipe.
PROTOCOL_KEYS = ("cv", "rounds", "folds", "epochs", "seed")
#: A recipe can become the default only if its search trials (the probes depth 5 and depth 10 at
#: k = 0 and depth 5 at k = 23, 1 x 5 folds, 64 epochs, one thread each) train in at most this many
#: seconds in all, because the default must run the whole laptop pipeline within 20 minutes on a
#: 2-core CPU. A batch-64 recipe takes about 130 s here and the pipeline about 12 min; the limit
#: leaves room for these machines' timing noise (up to 2x). Batch size 1 takes about 1,100 s for
#: its two k = 0 probes alone. Recipes over the budget are still ranked and reported.
RECIPE_BUDGET_S = 400.0
METRICS = {
    "val/acc_final": "acc_final",
    "val/acc_best_epoch": "acc_best_epoch",
    "val/collapsed": "collapsed",
    "val/members": "members",
    "time/train_s": "train_s",
}


def _value(text: str | None) -> Any:
    # MLflow params are str() of the config values; YAML gives back the number / name they were
    # (and "None", Python's spelling of a YAML null, is None again).
    if text is None or text == "None":
        return None
    return yaml.safe_load(text)


def trial_rows(runs: Sequence[Any]) -> list[dict[str, Any]]:
    """One row per run: run id, depth, k, protocol, recipe and summary metrics."""
    rows = []
    for run in runs:
        p, m = run.data.params, run.data.metrics
        missing = [key for key in ("model.depth", "graph.k", *METRICS) if key not in m]
        missing += [f"train.{key}" for key in RECIPE_KEYS if f"train.{key}" not in p]
        if missing:
            raise MissingRunError(f"MLflow run {run.info.run_id} lacks {missing}")
        row: dict[str, Any] = {
            "run_id": run.info.run_id,
            "depth": int(m["model.depth"]),
            "k": int(m["graph.k"]),
        }
        row.update({key: _value(p.get(f"train.{key}")) for key in PROTOCOL_KEYS})
        row.update({key: _value(p[f"train.{key}"]) for key in RECIPE_KEYS})
        for key, col in METRICS.items():
            row[col] = int(m[key]) if col in ("collapsed", "members") else float(m[key])
        rows.append(row)
    return sorted(rows, key=lambda r: (*(str(r[k]) for k in RECIPE_KEYS), r["depth"], r["k"]))


def recipe_label(row: dict[str, Any]) -> str:
    """A short human-readable name of a row's recipe, e.g. ``per_grasp lr=0.003 b64 ...``."""
    clip = "" if row.get("grad_clip") is None else f" clip={row['grad_clip']}"
    return (
        f"{row['scaling']} lr={row['lr']:g} b{row['batch_size']} {row['lr_schedule']}"
        f" wu={row['warmup_epochs']:g} wd={row['weight_decay']:g} {row['init']}{clip}"
    )


def probe_name(depth: int, k: int) -> str:
    """The column name of one probe configuration, e.g. ``acc_final_d5_k0``."""
    return f"acc_final_d{depth}_k{k}"


def rank_recipes(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """The recipes of ``rows`` best first, with their accuracy per probe and their score.

    A probe is one (depth, k) configuration a recipe was trained at; a recipe's ``score`` is its
    mean ``acc_final`` over its probes. ``trained`` is false when any of its trials has a
    collapsed fold-model; ``within_budget`` is false when its trials (once per probe) took more
    than :data:`RECIPE_BUDGET_S` seconds of training in all; ``eligible`` (to become the
    default) needs both. Recipes that trained rank first, then by score, then by their worst
    probe; ties keep a fixed (label) order. The winner is the best eligible one
    (:func:`winner`).
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(str(row[k]) for k in RECIPE_KEYS), []).append(row)
    ranked = []
    for trials in groups.values():
        # A recipe tried twice at one probe (stage B repeats stage A's winner) counts once per
        # probe: its repeats are averaged (they agree: same params, same numbers).
        by_probe: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for t in trials:
            by_probe.setdefault((int(t["depth"]), int(t["k"])), []).append(t)
        probes = sorted(by_probe, key=lambda p: (p[1], p[0]))

        def mean(key: str, probe: tuple[int, int], by_probe=by_probe) -> float:
            return sum(t[key] for t in by_probe[probe]) / len(by_probe[probe])

        finals = {p: mean("acc_final", p) for p in probes}
        first = trials[0]
        ranked.append(
            {
                "recipe": recipe_label(first),
                **{k: first[k] for k in RECIPE_KEYS},
                "probes": " ".join(f"d{d}/k{k}" for d, k in probes),
                "runs": len(trials),
                **{probe_name(*p): finals[p] for p in probes},
                "score": sum(finals.values()) / len(finals),
                "worst": min(finals.values()),
                "collapsed": sum(max(t["collapsed"] for t in by_probe[p]) for p in probes),
                "members": sum(max(t["members"] for t in by_probe[p]) for p in probes),
                "train_s": sum(mean("train_s", p) for p in probes),
                "trained": all(t["collapsed"] == 0 for t in trials),
            }
        )
        r = ranked[-1]
        r["within_budget"] = r["train_s"] <= RECIPE_BUDGET_S
        r["eligible"] = r["trained"] and r["within_budget"]
    ranked.sort(key=lambda r: (not r["trained"], -r["score"], -r["worst"], r["recipe"]))
    for i, r in enumerate(ranked):
        r["rank"] = i + 1
    return ranked


def curve_rows(client: Any, runs: Sequence[Any]) -> list[dict[str, Any]]:
    """Per run and epoch: mean validation accuracy and training loss over its fold-models."""
    rows = []
    for run in runs:
        run_id = run.info.run_id
        acc = {h.step: h.value for h in client.get_metric_history(run_id, "val/acc")}
        loss = {h.step: h.value for h in client.get_metric_history(run_id, "train/loss")}
        rows += [
            {"run_id": run_id, "epoch": e, "val_acc": acc[e], "train_loss": loss.get(e)}
            for e in sorted(acc)
        ]
    return rows


def write_trials_summary(
    client: Any, parent_run_id: str, name: str, profile: str, out_dir: str | Path
) -> dict[str, Any]:
    """Write ``metrics.json``, ``trials.csv``, ``recipes.csv`` and ``curves.csv`` of a sweep."""

    runs = child_runs(client, parent_run_id)
    rows = trial_rows(runs)
    if not rows:
        raise MissingRunError(f"sweep {name!r} (parent run {parent_run_id}) logged no runs")
    ranked = rank_recipes(rows)
    out_dir = Path(out_dir)
    best = best_eligible(ranked) or ranked[0]
    payload = {
        "sweep": name,
        "profile": profile,
        "parent_run_id": parent_run_id,
        "runs": len(rows),
        "recipes": len(ranked),
        "best": {
            "recipe": best["recipe"],
            "eligible": best["eligible"],
            "score": best["score"],
            **{k: best[k] for k in RECIPE_KEYS},
        },
    }
    for frame, stem in (
        (pd.DataFrame(rows), "trials"),
        (pd.DataFrame(ranked), "recipes"),
        (pd.DataFrame(curve_rows(client, runs)), "curves"),
    ):
        with atomic_path(out_dir / f"{stem}.csv") as tmp:
            frame.to_csv(tmp, index=False)
    write_json(out_dir / "metrics.json", payload)
    return payload


def read_trials(dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The trial rows of one or more summaries (``trials.csv``), in order."""

    rows = []
    for d in dirs:
        path = Path(d) / "trials.csv"
        if not path.is_file():
            raise MissingRunError(f"{path}: trials not found; run the sweep that writes them")
        frame = pd.read_csv(path, keep_default_na=False, na_values=[""])
        for rec in frame.to_dict("records"):
            rows.append({k: (None if is_nan(v) or v == "None" else v) for k, v in rec.items()})
    return rows


def best_eligible(ranked: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The first recipe of a ranking that trained without collapse within the budget."""
    return next((r for r in ranked if r["eligible"]), None)


def winner(dirs: Sequence[str | Path]) -> dict[str, Any]:
    """The best eligible recipe over the trials of all ``dirs`` (:func:`rank_recipes`)."""
    best = best_eligible(rank_recipes(read_trials(dirs)))
    if best is None:
        raise MissingRunError(
            f"no recipe in {list(map(str, dirs))} trained without collapse within "
            f"{RECIPE_BUDGET_S:.0f} s"
        )
    return best


def winner_overrides(dirs: Sequence[str | Path], keys: Sequence[str] = RECIPE_KEYS) -> list[str]:
    """Hydra overrides (``train.lr=0.003`` ...) that set ``keys`` to the winner's values."""
    best = winner(dirs)
    return [f"train.{k}={'null' if best[k] is None else best[k]}" for k in keys]
