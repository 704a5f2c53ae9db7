"""The frozen DVC stage ``paper_budget``: the paper's two figures at the paper's budget.

Every published point (depth 1-10 at k = 0, k = 1, 3, ..., 23 at depth 5) under ``train=paper``
(10 rounds x 5 folds, 512 epochs, 50 fold-models), one point per Hydra multirun
(``conf/experiment/paper_budget.yaml``), in the order ``pipeline.paper_budget.points`` lists
them. A point is a resumable unit: its runs are archived in ``results/paper_budget/<point>/``
(``trials.csv``, ``runs.json.gz``, restorable like every stage's) as soon as it finishes, so
it can be committed at once; a point killed half-way resumes from its checkpoints; a point whose
folder exists is never trained again. The headline point depth 5, k = 0 is the
``paper_protocol`` stage's run with the same recipe and budget (``results/paper_protocol/ours``),
never trained twice.

Beside them, the authors' protocol (``conf/experiment/paper_budget_authors.yaml``: batch 1, raw
readings, lr 1e-4, 512 epochs, 1 x 5 folds) at the points ``pipeline.paper_budget.authors``
lists (the points furthest from the paper), each in ``results/paper_budget/authors/<point>/``,
trained like a point; its depth 5, k = 0 run is the ``paper_protocol`` stage's (setting
``code``). They say whether a point's distance from the paper is the recipe or the data/code.

The stage then writes, from the points' MLflow runs (their ``folds.csv`` artifacts):

* ``points.csv``: per published point, done or pending, the best-epoch and final accuracy
  (mean over the fold-models, 95 % t-interval over the rounds' means), mean best epoch,
  collapsed fold-models, times and device: ``train_s``, the training time the run logged over
  every process that trained it (a point killed and resumed sums its segments; a process paused
  or sharing the CPU counts its waits), ``wall_s``, the last process's run alone (start to end),
  and ``resumed_after``, the epoch that process resumed after (empty: trained in one go);
* ``fold_models.csv``: every fold-model's best-epoch and final accuracy, best epoch and
  training/validation sizes, in (round, fold) order, so that the report's repeated-measures
  tests pair them across points;
* ``authors.csv``: per authors' point, done or pending, the best-epoch and final accuracy (mean
  and SD over its 5 fold-models), mean best epoch, collapsed fold-models, time and device.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import mlflow
import pandas as pd

from tactilegcn.config.compose import compose_config
from tactilegcn.config.views import tracking_config
from tactilegcn.evaluation.repeated import round_interval
from tactilegcn.experiments.trials import read_trials
from tactilegcn.files import atomic_path
from tactilegcn.tracking.store import tracking_uri
from tactilegcn.tracking.summaries import MissingRunError, write_json

log = logging.getLogger(__name__)

BUDGET_DIR = "paper_budget"  # results/<this>/<point>/ and its summary files
HEADLINE = ("depth5-k0", "paper_protocol/ours")  # the point the paper_protocol stage ran
AUTHORS_DIR = "authors"  # results/paper_budget/<this>/<point>/: the authors' protocol
AUTHORS_HEADLINE = ("paper_protocol/authors", "code")  # its depth 5, k = 0 run: that setting
AUTHORS_EXPERIMENT = "paper_budget_authors"  # conf/experiment/<this>.yaml
MACHINE = "machine.json"  # beside a point's trials: where it trained
RUN_COLUMNS = ("best_epoch_mean", "collapsed", "members", "rounds", "folds", "epochs")
POINT_COLUMNS = (
    "point",
    "figure",
    "depth",
    "k",
    "width",
    "status",
    "acc_best_epoch",
    "acc_best_epoch_lo",
    "acc_best_epoch_hi",
    "acc_final",
    "acc_final_lo",
    "acc_final_hi",
    *RUN_COLUMNS,
    "train_s",
    "wall_s",
    "resumed_after",
    "device",
    "run_id",
)


def point_name(depth: int, k: int) -> str:
    return f"depth{depth}-k{k}"


def published_points(params: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Every point of the paper's two figures, the headline first, then the stage's own in the
    order ``pipeline.paper_budget.points`` runs them; each with its figure and last width."""
    widths = list(params["model"]["width_schedule"])
    points = [{"point": HEADLINE[0], "depth": 5, "k": 0}]
    for name, p in params["pipeline"]["paper_budget"]["points"].items():
        depth, k = int(p["depth"]), int(p["k"])
        if name != point_name(depth, k):
            raise MissingRunError(
                f"pipeline.paper_budget.points: {name!r} names depth {depth}, k {k}; call it "
                f"{point_name(depth, k)!r}"
            )
        points.append({"point": name, "depth": depth, "k": k})
    return [
        {**p, "figure": "depth" if p["k"] == 0 else "k", "width": widths[p["depth"] - 1]}
        for p in points
    ]


def authors_points(params: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The points of ``pipeline.paper_budget.authors`` (each one of the published points), in
    order, each with ``protocol: authors``; the headline's run is the paper_protocol stage's."""
    published = {p["point"]: p for p in published_points(params)}
    out = []
    for name in params["pipeline"]["paper_budget"].get("authors") or []:
        if name not in published:
            raise MissingRunError(
                f"pipeline.paper_budget.authors: {name!r} is not a point of the paper's figures "
                f"(one of {', '.join(published)})"
            )
        out.append({**published[name], "protocol": "authors"})
    return out


def point_dir(results_dir: str | Path, point: str, protocol: str = "ours") -> Path:
    """Where a point's trials are: ours (the paper's budget, our recipe) or the authors'."""
    root = Path(results_dir)
    if protocol == "authors":
        if point == HEADLINE[0]:
            return root / AUTHORS_HEADLINE[0]
        return root / BUDGET_DIR / AUTHORS_DIR / point
    return root / HEADLINE[1] if point == HEADLINE[0] else root / BUDGET_DIR / point


def train_command(point: Mapping[str, Any], results_dir: str | Path) -> list[str]:
    """The multirun that trains one point (what the stage runs for a point not yet done)."""
    protocol = point.get("protocol", "ours")
    experiment = AUTHORS_EXPERIMENT if protocol == "authors" else "paper_budget"
    where = point_dir(results_dir, point["point"], protocol)
    return [
        sys.executable,
        "train.py",
        "-m",
        f"+experiment={experiment}",
        f"model.depth={point['depth']}",
        f"graph.k={point['k']}",
        f"sweep.summary={where.as_posix()}",
    ]


def machine_record() -> dict[str, Any]:
    """Where this process trains: device, its name, CPU count, torch version."""
    import torch  # lazy: the summary alone never needs torch

    cuda = torch.cuda.is_available()
    return {
        "device": "cuda" if cuda else "cpu",
        "device_name": torch.cuda.get_device_name(0) if cuda else "cpu",
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
    }


def device_label(machine: Mapping[str, Any]) -> str:
    """``NVIDIA H100 80GB HBM3`` or ``cpu (2 cores)``; ``unrecorded`` without a record."""
    if not machine:
        return "unrecorded"
    if machine.get("device") == "cuda":
        return str(machine["device_name"])
    return f"cpu ({machine['cpus']} cores)"


def point_machine(results_dir: str | Path, point: str, protocol: str = "ours") -> dict[str, Any]:
    """A point's machine record; the headline's is the paper_protocol stage's."""
    if point == HEADLINE[0]:
        path = Path(results_dir) / "paper_protocol" / "metrics.json"
        machine = json.loads(path.read_text()).get("machine", {}) if path.is_file() else {}
        if machine and "device" not in machine:  # that stage records cpus and torch only
            machine = {**machine, "device": "cuda" if "+cu" in machine["torch"] else "cpu"}
        return machine
    path = point_dir(results_dir, point, protocol) / MACHINE
    return json.loads(path.read_text()) if path.is_file() else {}


def train_missing(params: Mapping[str, Any]) -> list[str]:
    """Train every point without a summary folder, ``pipeline.jobs`` at a time, in order; each
    finished point's folder is complete (and committable) before the next summary is read.
    Returns the points trained."""
    results = params["pipeline"]["results_dir"]
    every = published_points(params) + authors_points(params)
    todo = [p for p in every if not done(results, p["point"], p.get("protocol", "ours"))]
    if not todo:
        return []
    machine = machine_record()
    names = [label(p) for p in todo]
    log.info("paper_budget: %d point(s) to train: %s", len(todo), names)

    def one(point: Mapping[str, Any]) -> str:
        log.info("paper_budget: training %s", label(point))
        subprocess.run(train_command(point, results), check=True)
        where = point_dir(results, point["point"], point.get("protocol", "ours"))
        with atomic_path(where / MACHINE) as tmp:
            tmp.write_text(json.dumps(machine, indent=2) + "\n")
        return label(point)

    with ThreadPoolExecutor(max_workers=max(1, int(params["pipeline"]["jobs"]))) as pool:
        return list(pool.map(one, todo))


def label(point: Mapping[str, Any]) -> str:
    """``depth3-k0``, or ``depth3-k0 (authors)`` for the authors' protocol there."""
    protocol = point.get("protocol", "ours")
    return point["point"] if protocol == "ours" else f"{point['point']} ({protocol})"


def done(results_dir: str | Path, point: str, protocol: str = "ours") -> bool:
    return (point_dir(results_dir, point, protocol) / "trials.csv").is_file()


def _artifact(client: Any, run_id: str, name: str) -> pd.DataFrame:
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = client.download_artifacts(run_id, name, tmp)
        except Exception as exc:  # MLflow raises its own error types for a missing artifact
            raise MissingRunError(f"run {run_id}: no {name} artifact: {exc}") from exc
        return pd.read_csv(path)


def fold_models(client: Any, run_id: str) -> pd.DataFrame:
    """One run's fold-models from its ``folds.csv`` artifact, in (round, fold) order: best-epoch
    and final accuracy, best epoch, and the training and validation sizes (the overlap
    correction of :func:`~tactilegcn.evaluation.repeated.corrected_t` reads them)."""
    folds = _artifact(client, run_id, "folds.csv").sort_values(["round", "fold"])
    out = folds.rename(columns={"val_acc_best": "acc_best_epoch", "val_acc_final": "acc_final"})
    return out[["round", "fold", "acc_best_epoch", "acc_final", "best_epoch", "n_train", "n_val"]]


def resumed_after(tags: Mapping[str, str]) -> int | None:
    """The epoch after which a run's last process resumed from a checkpoint (None: not resumed)."""
    from tactilegcn.experiments.identity import RESUMED_TAG  # lazy: it imports torch

    value = tags.get(RESUMED_TAG)
    return None if value is None else int(value)


def check_point(trial: Mapping[str, Any], point: Mapping[str, Any], where: Path) -> None:
    """Refuse a trial of another depth or k than the point whose folder holds it."""
    if (int(trial["depth"]), int(trial["k"])) != (point["depth"], point["k"]):
        raise MissingRunError(
            f"{where}/trials.csv: a run of depth {trial['depth']}, k {trial['k']}, not "
            f"{point['point']}"
        )


def summarise_point(client: Any, point: Mapping[str, Any], results_dir: str | Path):
    """A done point's row of ``points.csv`` and its fold-models."""
    where = point_dir(results_dir, point["point"])
    trials = read_trials([where])
    if len(trials) != 1:
        raise MissingRunError(f"{where}/trials.csv: expected one run, found {len(trials)}")
    trial = trials[0]
    check_point(trial, point, where)
    folds = fold_models(client, trial["run_id"])
    if abs(folds["acc_best_epoch"].mean() - float(trial["acc_best_epoch"])) > 1e-6:
        raise MissingRunError(
            f"run {trial['run_id']}: its folds.csv gives best-epoch accuracy "
            f"{folds['acc_best_epoch'].mean():.6f}, its trial {trial['acc_best_epoch']:.6f}"
        )
    run = client.get_run(trial["run_id"])
    info = run.info
    row = {**point, "status": "done", "run_id": trial["run_id"]}
    for key in ("acc_best_epoch", "acc_final"):
        res = round_interval(folds[key], folds["round"])
        lo, hi = res["ci95"] if res["ci95"] is not None else (None, None)
        row.update({key: res["mean"], f"{key}_lo": lo, f"{key}_hi": hi})
    row.update(
        best_epoch_mean=float(folds["best_epoch"].mean()),
        collapsed=int(trial["collapsed"]),
        members=int(trial["members"]),
        rounds=int(trial["rounds"]),
        folds=int(trial["folds"]),
        epochs=int(trial["epochs"]),
        train_s=float(trial["train_s"]),
        wall_s=(info.end_time - info.start_time) / 1000.0,
        resumed_after=resumed_after(run.data.tags),
        device=device_label(point_machine(results_dir, point["point"])),
    )
    return row, folds.assign(point=point["point"], depth=point["depth"], k=point["k"])


AUTHORS_CODE = ("batch_size", "lr", "scaling")  # the settings that set the authors' code apart


@functools.cache
def authors_code(config_dir: str = "conf") -> dict[str, Any]:
    """The authors' code's batch size, learning rate and scaling, as ``conf/`` composes them for
    ``+experiment=paper_budget_authors`` (``train=authors`` with ``authors_setting=code``)."""
    train = compose_config(config_dir, [f"+experiment={AUTHORS_EXPERIMENT}"])["train"]
    return {key: train[key] for key in AUTHORS_CODE}


AUTHORS_COLUMNS = (
    *POINT_COLUMNS[:6],
    "acc_best_epoch",
    "acc_best_epoch_sd",
    "acc_final",
    "acc_final_sd",
    *RUN_COLUMNS,
    *AUTHORS_CODE,
    "train_s",
    "device",
    "run_id",
)


def authors_trial(where: Path) -> dict[str, Any]:
    """The one run in ``where``'s trials with the authors' code's settings (:func:`authors_code`:
    batch 1, lr 1e-4, raw readings); the paper_protocol stage's folder holds the paper's setting
    beside it."""
    code = authors_code()
    found = [
        t
        for t in read_trials([where])
        if int(t["batch_size"]) == int(code["batch_size"])
        and abs(float(t["lr"]) - float(code["lr"])) < 1e-12
        and str(t["scaling"]) == str(code["scaling"])
    ]
    if len(found) != 1:
        wanted = ", ".join(f"{key} {value}" for key, value in code.items())
        raise MissingRunError(
            f"{where}/trials.csv: expected one run at {wanted} (the authors' code, "
            f"+experiment={AUTHORS_EXPERIMENT}), found {len(found)}"
        )
    return found[0]


def summarise_authors(client: Any, point: Mapping[str, Any], results_dir: str | Path):
    """A done authors' point's row of ``authors.csv``: mean and SD over its fold-models."""
    where = point_dir(results_dir, point["point"], "authors")
    trial = authors_trial(where)
    check_point(trial, point, where)
    folds = fold_models(client, trial["run_id"])
    machine = point_machine(results_dir, point["point"], "authors")
    row = {k: point[k] for k in POINT_COLUMNS[:5]}
    row.update(status="done", run_id=trial["run_id"], device=device_label(machine))
    for key in ("acc_best_epoch", "acc_final"):
        row.update({key: float(folds[key].mean()), f"{key}_sd": float(folds[key].std(ddof=1))})
    row.update({k: trial[k] for k in ("collapsed", "members", "rounds", "folds", "epochs")})
    row.update({k: trial[k] for k in AUTHORS_CODE}, train_s=float(trial["train_s"]))
    row["best_epoch_mean"] = float(folds["best_epoch"].mean())
    return row


def write_authors(client: Any, params: Mapping[str, Any]) -> list[str]:
    """Write ``authors.csv`` (done and pending authors' points); returns the pending ones."""
    results = params["pipeline"]["results_dir"]
    rows = []
    for point in authors_points(params):
        if not done(results, point["point"], "authors"):
            rows.append({**point, "status": "pending"})
            continue
        row = summarise_authors(client, point, results)
        log.info(
            "%s (authors' protocol): best epoch %.4f, final %.4f, %d collapsed",
            point["point"],
            row["acc_best_epoch"],
            row["acc_final"],
            row["collapsed"],
        )
        rows.append(row)
    frame = pd.DataFrame(rows).reindex(columns=list(AUTHORS_COLUMNS))
    for column in ("collapsed", "members", "rounds", "folds", "epochs", "batch_size"):
        frame[column] = frame[column].astype("Int64")
    with atomic_path(Path(results) / BUDGET_DIR / "authors.csv") as tmp:
        frame.to_csv(tmp, index=False)
    return [r["point"] for r in rows if r["status"] == "pending"]


def summarise(params: Mapping[str, Any]) -> dict[str, Any]:
    """Write ``points.csv``, ``fold_models.csv`` and ``metrics.json`` of the done points."""
    results = params["pipeline"]["results_dir"]
    client = mlflow.MlflowClient(tracking_uri(tracking_config(params["tracking"])))
    rows, tables = [], []
    for point in published_points(params):
        if not done(results, point["point"]):
            rows.append({**point, "status": "pending"})
            continue
        row, folds = summarise_point(client, point, results)
        rows.append(row)
        tables.append(folds)
        log.info(
            "%s: best epoch %.4f [%.4f, %.4f], final %.4f, %d collapsed, %.0f s of training on %s",
            point["point"],
            row["acc_best_epoch"],
            row["acc_best_epoch_lo"],
            row["acc_best_epoch_hi"],
            row["acc_final"],
            row["collapsed"],
            row["train_s"],
            row["device"],
        )
    root = Path(results) / BUDGET_DIR
    frame = pd.DataFrame(rows).reindex(columns=list(POINT_COLUMNS))
    integers = ("collapsed", "members", "rounds", "folds", "epochs", "resumed_after")
    for column in integers:  # pending rows and points never resumed: empty
        frame[column] = frame[column].astype("Int64")
    with atomic_path(root / "points.csv") as tmp:
        frame.to_csv(tmp, index=False)
    folds = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    with atomic_path(root / "fold_models.csv") as tmp:
        folds.to_csv(tmp, index=False)
    pending = [r["point"] for r in rows if r["status"] == "pending"]
    authors = [p["point"] for p in authors_points(params)]
    authors_pending = write_authors(client, params)
    payload = {
        "points": len(rows),
        "done": len(rows) - len(pending),
        "pending": pending,
        "headline_from": HEADLINE[1],
        "authors_points": authors,
        "authors_pending": authors_pending,
    }
    write_json(root / "metrics.json", payload)
    return payload


def paper_budget_stage(params: Mapping[str, Any]) -> dict[str, Any]:
    """Train the points not yet done (``pipeline.paper_budget.train``), then summarise all."""
    if params["pipeline"]["paper_budget"]["train"]:
        train_missing(params)
    return summarise(params)
