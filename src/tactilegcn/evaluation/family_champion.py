"""The generalization stage's champion across families, end to end: validated, calibrated,
trained on all training grasps, scored on the test files, logged and registered.

:func:`validate_families` runs :mod:`tactilegcn.evaluation.families` on the training files (and
where the winner calibrates per session, its calibration-size and class-mix rows with the
calibration study's sizes, draws and tolerance: its minimum calibration). Only then does
:func:`fit_and_score` train the winner's members on every training grasp (a ``gcn`` member is
the GCN champion the stage trained already), score their mean slip probability on each test
file (each calibrated by its own grasps, as every per-session model here is scored) and, unless
the winner is the GCN alone (the GCN champion's run is then the registered model), log it as
its own MLflow run and register it as ``tactilegcn-stability@champion`` (one pyfunc for any
family: :func:`~tactilegcn.tracking.serving.ensemble_payload`).
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import torch

from tactilegcn.config.views import TEST_GROUPS, ModelConfig, TrainConfig, data_config
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.calibration import minimum_calibration, mix_rows, size_rows
from tactilegcn.evaluation.families import (
    Member,
    candidate_sessions,
    candidates_of,
    fit_classical,
    held_out_members,
    members_of,
    network_config,
    validate,
)
from tactilegcn.evaluation.scoring import METRICS, test_scores
from tactilegcn.experiments.identity import run_params, run_tags
from tactilegcn.tracking.payloads import bundle_payload, classical_member, ensemble_payload
from tactilegcn.tracking.provenance import TEST_CONTEXTS, dataset_records, log_datasets
from tactilegcn.tracking.registry import describe_version
from tactilegcn.tracking.runs import log_metric_series
from tactilegcn.tracking.serving import log_and_register_payload
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.cv import FittedMembers, fit_on_all
from tactilegcn.training.folds import cv_folds
from tactilegcn.training.scaling import scaling_method

log = logging.getLogger(__name__)


def validate_families(
    conf: Mapping[str, Any],
    train: TactileGraphs,
    recipe_cfg: TrainConfig,
    device: torch.device,
    fitted: Mapping[str, FittedMembers],
) -> tuple[dict[str, Any], list[dict[str, Any]], list[Member]]:
    """The candidates of ``pipeline.generalization.champion`` validated leave-one-session-out
    with the chosen recipe ``recipe_cfg`` (its scaling: the network members'); ``fitted``: fold-
    models already trained on the same folds (the calibration study's GCN), by member name.

    Returns the record (:func:`~tactilegcn.evaluation.families.validate`'s, with ``minimum``:
    the winner's fewest calibration grasps, None where it needs none), the winner's calibration
    rows (model ``winner``) and the winner's members.
    """
    gen = conf["pipeline"]["generalization"]
    spec, study = gen["champion"], gen["calibration_study"]
    members = members_of(spec, recipe_cfg.scaling)
    configs = {
        m.name: network_config(conf, m.family, int(gen["depth"]))
        for m in members
        if m.family is not None
    }
    candidates = candidates_of(spec, members)
    labels, sessions = train.labels.numpy(), np.asarray(train.sessions)
    folds = cv_folds(labels, 1, recipe_cfg.folds, recipe_cfg.seed, "session", sessions=sessions)
    log.info(
        "champion across families: %d members, %d candidates, leave-one-session-out",
        len(members), len(candidates),
    )  # fmt: skip
    held = held_out_members(
        train, folds, members, configs, recipe_cfg, device, int(spec["trees"]), fitted
    )
    spec = {**spec, "bootstrap": gen["bootstrap"]}
    record = validate(train, folds, members, held, candidates, spec, recipe_cfg.seed)
    for row in record["candidates"]:
        log.info("champion: %s: leave-one-session-out %.4f", row["name"], row["loso"])
    winner = [m for m in members if m.name in record["winner_members"]]
    rows: list[dict[str, Any]] = []
    record["minimum"] = None
    if any(m.statistic is not None for m in winner):
        held_sessions = candidate_sessions(train, folds, winner, held)
        draws = int(study["draws"])
        size = size_rows("winner", held_sessions, list(study["sizes"]), draws, recipe_cfg.seed)
        mix = mix_rows(
            "winner", held_sessions, int(study["mix_size"]), list(study["mix_fractions"]),
            draws, recipe_cfg.seed,
        )  # fmt: skip
        rows = [{"study": "size", **r} for r in size] + [{"study": "mix", **r} for r in mix]
        record["minimum"] = minimum_calibration(size, float(study["tolerance"]))["minimum"]
    log.info(
        "champion: %s, leave-one-session-out %.4f [%.4f, %.4f]; calibration of at least %s grasps",
        record["winner"], record["loso"], *record["ci95"], record["minimum"],
    )  # fmt: skip
    return record, rows, winner


def _member_p(part: Any, member: Member, test: TactileGraphs) -> np.ndarray:
    """A trained member's slip probability on the test grasps, each file calibrated by its own."""
    if member.family is not None:  # FittedMembers: the mean over its seeds
        return part.log_proba(test.readings, test.sessions).exp().mean(0)[:, 1].double().numpy()
    estimator, scaler = part
    features = scaling_method(member.scaling).features(test.readings, test.sessions)
    return np.asarray(estimator.predict_proba(scaler.flat(features))[:, 1], dtype=np.float64)


def fit_winner(
    winner: list[Member],
    conf: Mapping[str, Any],
    train: TactileGraphs,
    recipe_cfg: TrainConfig,
    seeds: int,
    device: torch.device,
    gcn: FittedMembers,
) -> list[Any]:
    """The winner's members trained on every training grasp: a network member as ``seeds``
    models (``gcn``: the GCN champion, already trained), a classical one once."""
    gen = conf["pipeline"]["generalization"]
    parts = []
    for m in winner:
        if m.family == "gcn":
            parts.append(gcn)
        elif m.family is not None:
            log.info("champion: %s, %d seed(s) on all training grasps", m.name, seeds)
            cfg = network_config(conf, m.family, int(gen["depth"]))
            parts.append(fit_on_all(train, seeds, cfg, recipe_cfg, device))
        else:
            idx = np.arange(len(train))
            parts.append(
                fit_classical(m, train, idx, recipe_cfg.seed, int(gen["champion"]["trees"]))
            )
    return parts


def score_winner(
    winner: list[Member], parts: list[Any], test: TactileGraphs, n_boot: int, seed: int
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """The winner's test scores (its mean slip probability; each member's accuracy beside), its
    slip probability and predictions per test grasp."""
    p = np.stack([_member_p(part, m, test) for part, m in zip(parts, winner, strict=True)])
    mean = p.mean(0)
    pred = (mean > 0.5).astype(np.int64)
    labels, orient = test.labels.numpy(), np.asarray(test.orientations)
    scored = test_scores(labels, pred, orient, np.asarray(test.objects), n_boot, seed)
    for group, entry in scored.items():
        mask = np.ones(len(labels), bool) if group == "all" else orient == group
        entry["acc_per_member"] = {
            m.name: float(((p[i][mask] > 0.5) == labels[mask]).mean()) for i, m in enumerate(winner)
        }
    return scored, mean, pred


def payload_of(
    winner: list[Member], parts: list[Any], configs: Mapping[str, ModelConfig], minimum: int | None
) -> dict[str, Any]:
    """The registered model's payload: every member, the winner's minimum calibration."""
    members = [
        bundle_payload(part, configs[m.name]) if m.family is not None
        else classical_member(part[0], part[1], m.scaling)
        for m, part in zip(winner, parts, strict=True)
    ]  # fmt: skip
    return ensemble_payload(members, [m.name for m in winner], minimum)


def log_winner(
    client: Any,
    experiment_id: str,
    conf: Mapping[str, Any],
    train: TactileGraphs,
    record: Mapping[str, Any],
    scored: Mapping[str, Any],
    payload: Mapping[str, Any] | None,
) -> dict[str, Any]:
    """The winner's MLflow run (params: the stage's config with the recipe, ``champion.members``;
    metrics: its test scores, ``champion/loso``, ``calibration/min_grasps``), its payload
    registered when given; returns ``{run_id, model}``."""
    name = f"champion-{record['winner']}"
    tags = run_tags(conf, (), train.meta["sources"], "champion", "pipeline/generalization.py")
    with mlflow.start_run(experiment_id=experiment_id, run_name=name, tags=tags) as run:
        mlflow.log_params({**run_params(conf), "champion.members": record["winner"]})
        log_datasets(client, run.info.run_id, dataset_records(data_config(conf), TEST_CONTEXTS))

        def series():
            yield "champion/loso", record["loso"], 0
            if record["minimum"] is not None:
                yield "calibration/min_grasps", record["minimum"], 0
            for group in TEST_GROUPS:
                for key in METRICS:
                    yield f"test/{group}/{key}_ensemble", scored[group][key], 0
                lo, hi = scored[group]["ci95"]["acc"]
                yield f"test/{group}/acc_ensemble_ci_low", lo, 0
                yield f"test/{group}/acc_ensemble_ci_high", hi, 0

        log_metric_series(client, run.info.run_id, series())
        model = None
        if payload is not None:
            with tempfile.TemporaryDirectory() as tmp:
                model = log_and_register_payload(payload, tmp)
            logged = client.get_run(run.info.run_id).data
            describe_version(
                client, model["registered_model"], model["version"], logged.metrics, logged.params
            )
            log.info(
                "%s: registered as %s version %s", name, model["registered_model"], model["version"]
            )
        with tempfile.TemporaryDirectory() as tmp:
            write_json(Path(tmp) / "test_metrics.json", {"champion": dict(record), "test": scored})
            client.log_artifacts(run.info.run_id, tmp)
    return {"run_id": run.info.run_id, "model": model}


def test_winner(
    conf, winner, record, train, test, recipe_cfg, gcn, gcn_entry, run, device, frames
) -> dict[str, Any]:
    """The champion across families on the test files: where it is the GCN alone, the GCN
    champion's run (``gcn_entry``, registered by the stage); else the winner's members trained
    on all training grasps (:func:`fit_winner`), scored (:func:`score_winner`) and, with
    ``register_model``, registered in a run of their own (``run``: client, experiment id and the
    run's config). Its predictions go to ``frames["family"]``; returns ``{test, run_id, model}``."""
    gen = conf["pipeline"]["generalization"]
    if record["winner_members"] == ["gcn"]:
        frames["family"] = frames["champion"]
        scored = {
            g: {k: e["ensemble"][k] for k in (*METRICS, "ci95")}
            for g, e in gcn_entry["test"].items()
        }
        return {"test": scored, "run_id": gcn_entry["run_id"], "model": gcn_entry["model"]}
    parts = fit_winner(winner, conf, train, recipe_cfg, int(gen["seeds"]), device, gcn)
    n_boot, seed = int(gen["bootstrap"]), recipe_cfg.seed
    scored, p_slip, pred = score_winner(winner, parts, test, n_boot, seed)
    frames["family"] = (p_slip, pred)
    configs = {
        m.name: network_config(conf, m.family, int(gen["depth"])) for m in winner if m.family
    }
    payload = None
    if gen["register_model"]:
        payload = payload_of(winner, parts, configs, record["minimum"])
    client, experiment_id, run_conf = run
    logged = log_winner(client, experiment_id, run_conf, train, record, scored, payload)
    lo, hi = scored["all"]["ci95"]["acc"]
    log.info(
        "champion %s: test acc %.3f [%.3f, %.3f]", record["winner"], scored["all"]["acc"], lo, hi
    )
    return {"test": scored, **logged}


def recipe_config(train_cfg: TrainConfig, recipe: Mapping[str, Any]) -> TrainConfig:
    """The profile's training config with a chosen recipe's scaling, epochs and augmentation."""
    return replace(
        train_cfg,
        scaling=str(recipe["scaling"]),
        epochs=int(recipe["epochs"]),
        augment=str(recipe["augment"]),
    )
