"""The generalization test: train on all training grasps, score the three test sets.

Two GCNs are trained, each as ``pipeline.generalization.seeds`` models (one per seed, in one
stack) for a fixed number of epochs, and scored alone and as their ensemble (mean slip
probability); nothing about the test sets influences training, the recipe or the epochs:

* the **reproduction** GCN: the profile's recipe (``train.scaling``, ``train.epochs``) on the
  paper's hand-made graph (``pipeline.generalization.k``), the paper's generalization experiment;
* the **champion**: the recipe (scaling x augmentation x graph x epochs) chosen among
  ``pipeline.generalization.candidates`` by leave-one-session-out validation on the training files
  (:mod:`tactilegcn.evaluation.champion`); it is the registered model
  ``models:/tactilegcn-stability@champion``. Where its scaling is per-session, the calibration
  study on held-out training files (:mod:`tactilegcn.evaluation.calibration`) sets its minimum
  calibration and whether it calibrates by mean/SD or median/MAD, before it is trained.

Then the domain-adaptation candidates (:mod:`tactilegcn.evaluation.adaptation`) are validated
leave-one-session-out and scored on each test file; they change nothing of the two models.

Each test orientation is scored with accuracy, precision, recall and F1 (slip, label 1, is the
positive class) and a confusion matrix: mean and std over the seeds, each seed, and the
ensemble with 95 % intervals from a bootstrap over the 10 physical test objects.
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
import pandas as pd

from tactilegcn.config.views import data_config, resolve
from tactilegcn.data.graphs import TactileGraphs, load_graphs
from tactilegcn.evaluation.adaptation import adaptation_study, check_spec, families_of
from tactilegcn.evaluation.calibration import calibration_study
from tactilegcn.evaluation.champion import (
    Candidate,
    calibration_curve,
    candidates_of,
    select_recipe,
)
from tactilegcn.evaluation.family_champion import recipe_config, test_winner, validate_families
from tactilegcn.evaluation.preregistration import preregistration
from tactilegcn.evaluation.scoring import METRICS, evaluate, test_scores
from tactilegcn.experiments.configuration import prepare
from tactilegcn.experiments.identity import run_params, run_tags
from tactilegcn.files import atomic_path, progress_enabled
from tactilegcn.tracking.archive import FILENAME, export_runs
from tactilegcn.tracking.headlines import rebuild
from tactilegcn.tracking.provenance import TEST_CONTEXTS, dataset_records, log_datasets
from tactilegcn.tracking.registry import describe_version
from tactilegcn.tracking.runs import log_metric_series
from tactilegcn.tracking.serving import log_and_register
from tactilegcn.tracking.store import setup_experiment, stage_tracking
from tactilegcn.tracking.summaries import write_json
from tactilegcn.training.cv import FittedMembers, fit_on_all
from tactilegcn.training.members import model_widths
from tactilegcn.training.runtime import resolve_device
from tactilegcn.training.scaling import needs_sessions

log = logging.getLogger(__name__)

PREDICTIONS = "test_predictions.csv"
CALIBRATION = "calibration_size.csv"
CALIBRATION_LOSO = "calibration_loso.csv"
CALIBRATION_LOSO_COLUMNS = (
    "study", "model", "session", "n", "slip_target", "slip_fraction", "draw", "acc",
)  # fmt: skip


def score_members(
    fitted: FittedMembers, test: TactileGraphs, n_boot: int, seed: int
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Every seed's metrics (mean, std, each) and the ensemble's, with object intervals.

    Returns the per-group results, the ensemble's slip probability and its predictions.
    """
    sessions = test.sessions
    proba = fitted.log_proba(test.readings, sessions).exp()  # [S, N, 2]
    results = evaluate(proba.argmax(-1), test)
    mean = proba.mean(0)
    ensemble = mean.argmax(-1).numpy()
    labels, orient = test.labels.numpy(), np.asarray(test.orientations)
    scored = test_scores(labels, ensemble, orient, np.asarray(test.objects), n_boot, seed)
    for group, entry in scored.items():
        results[group]["ensemble"] = {k: entry[k] for k in (*METRICS, "confusion", "ci95")}
        results[group]["acc_per_seed"] = [
            float(np.trace(np.asarray(c)) / np.sum(c))
            for c in results[group]["confusion_per_model"]
        ]
    return results, mean[:, 1].double().numpy(), ensemble


def _train(
    train_set: TactileGraphs, setup: Any, cand: Candidate, seeds: int, device
) -> FittedMembers:
    return fit_on_all(
        train_set,
        seeds,
        setup.model,
        replace(setup.train, scaling=cand.scaling, epochs=cand.epochs, augment=cand.augment),
        device,
        progress=progress_enabled(),
    )


def _log_run(client, experiment_id, name, kind, conf, setup, train_set, fitted, results, extra):
    with mlflow.start_run(
        experiment_id=experiment_id,
        run_name=name,
        tags=run_tags(
            conf,
            model_widths(setup.model),
            train_set.meta["sources"],
            kind,
            "pipeline/generalization.py",
        ),
    ) as run:
        mlflow.log_params(run_params(conf))
        log_datasets(client, run.info.run_id, dataset_records(data_config(conf), TEST_CONTEXTS))
        loss, acc = fitted.history.train_loss.numpy(), fitted.history.val_acc.numpy()

        def series():
            yield "model.depth", conf["model"]["depth"], 0
            yield "graph.k", conf["graph"]["k"], 0
            for group, entry in results.items():
                for key in METRICS:
                    yield f"test/{group}/{key}", entry[key], 0
                    yield f"test/{group}/{key}_std", entry[f"{key}_std"], 0
                    yield f"test/{group}/{key}_ensemble", entry["ensemble"][key], 0
                lo, hi = entry["ensemble"]["ci95"]["acc"]
                yield f"test/{group}/acc_ensemble_ci_low", lo, 0
                yield f"test/{group}/acc_ensemble_ci_high", hi, 0
            if extra.get("register") and extra.get("min_calibration") is not None:
                yield "calibration/min_grasps", extra["min_calibration"], 0  # the version's tag
            for c in extra.get("selection", {}).get("candidates", []):
                cand = Candidate(c["scaling"], c["k"], c["epochs"], c["augment"])
                yield f"selection/{cand.slug}/cv_session", c["cv_session"], 0
            for epoch in range(loss.shape[0]):
                yield "train/loss", loss[epoch].mean(), epoch + 1
                yield "train/acc", acc[epoch].mean(), epoch + 1

        log_metric_series(client, run.info.run_id, series())
        model = None
        if extra.get("register"):
            with tempfile.TemporaryDirectory() as tmp:
                model = log_and_register(
                    fitted, setup.model, tmp, min_calibration=extra.get("min_calibration")
                )
            logged = client.get_run(run.info.run_id).data  # the numbers the version states
            describe_version(
                client, model["registered_model"], model["version"], logged.metrics, logged.params
            )
            log.info(
                "%s: logged as %s, registered as %s version %s (%s)",
                name,
                model["model_uri"],
                model["registered_model"],
                model["version"],
                model["alias_uri"],
            )
        entry = {
            "run_id": run.info.run_id,
            "profile": setup.train.profile,
            "models": fitted.model.num_members,
            "seeds": fitted.model.num_members,
            "epochs": int(conf["train"]["epochs"]),
            "depth": int(conf["model"]["depth"]),
            "k": int(conf["graph"]["k"]),
            "scaling": fitted.scaling,
            "augment": str(conf["train"]["augment"]),
            "positive_class": "slip (1)",
            "model": model,
            "test": results,
            **{k: v for k, v in extra.items() if k != "register"},
        }
        with tempfile.TemporaryDirectory() as tmp:
            write_json(Path(tmp) / "test_metrics.json", entry)
            client.log_artifacts(run.info.run_id, tmp)
    return entry


def generalization_stage(cfg: Any) -> dict[str, Any]:
    """Select the champion and study its calibration, train it and the reproduction GCN, score
    them, log two MLflow runs; then the domain-adaptation study.

    Writes ``{results_dir}/generalization/``: ``metrics.json`` (both models; the champion's
    selection and calibration study; the adaptation candidates), ``test_predictions.csv`` (per
    test grasp, the adaptation candidates' predictions too), ``calibration_size.csv`` (on the test
    files) and ``calibration_loso.csv`` (on held-out training files).
    """

    conf = resolve(cfg)
    gen = conf["pipeline"]["generalization"]
    conf["model"] = {**conf["model"], "depth": int(gen["depth"])}
    seeds, n_boot = int(gen["seeds"]), int(gen["bootstrap"])
    check_spec(gen["adaptation"], conf)  # before any training
    candidates = candidates_of(gen["candidates"], int(conf["train"]["epochs"]))
    reproduction = Candidate(
        str(conf["train"]["scaling"]),
        int(gen["k"]),
        int(conf["train"]["epochs"]),
        str(conf["train"]["augment"]),
    )
    setup = prepare({**conf, "graph": {**conf["graph"], "k": reproduction.k}})
    device = resolve_device(setup.train.device)
    adapt_k = {int(gen["adaptation"]["k"])} if gen["adaptation"]["families"] else set()
    ks = sorted({c.k for c in candidates} | {reproduction.k} | adapt_k)
    train_sets = {k: load_graphs(k, "train", setup.graph.root) for k in ks}
    test_sets = {k: load_graphs(k, "test", setup.graph.root) for k in ks}
    kept: dict[str, FittedMembers] = {}
    selection, champion, calibration, calibration_rows = _choose(
        gen, setup, train_sets, candidates, device, kept
    )
    recipe_cfg = recipe_config(setup.train, champion.record())
    families, winner_rows, winner = validate_families(
        conf, train_sets[champion.k], recipe_cfg, device, kept
    )
    calibration_rows = calibration_rows + winner_rows
    families["preregistration"] = preregistration(gen)  # before any test file is read
    experiment_id = setup_experiment(stage_tracking(setup.tracking, "generalization"))
    client = mlflow.MlflowClient()
    out_dir = Path(conf["pipeline"]["results_dir"]) / "generalization"
    entries, fits, frames = _gcn_models(
        conf, setup, train_sets, test_sets, (reproduction, champion), selection, families,
        (client, experiment_id), device,
    )  # fmt: skip
    test = test_sets[champion.k]
    families |= test_winner(
        conf, winner, families, train_sets[champion.k], test, recipe_cfg, fits[champion],
        entries["champion"], (client, experiment_id, _run_conf(conf, champion)), device, frames,
    )  # fmt: skip
    _write_calibration(out_dir, gen, fits[champion], test, setup.train.seed, calibration_rows)
    adaptation = _adaptation(conf, setup, train_sets, test_sets, frames, n_boot)
    _write_predictions(out_dir / PREDICTIONS, test, frames)
    payload = {
        "profile": setup.train.profile,
        "seeds": seeds,
        "epochs": setup.train.epochs,
        "depth": int(gen["depth"]),
        "positive_class": "slip (1)",
        "selection": selection,
        "champion": entries["champion"],
        "reproduction": entries["reproduction"],
        "adaptation": adaptation,
        "calibration": calibration,
        "across_families": families,
    }
    write_json(out_dir / "metrics.json", payload)
    rebuild(out_dir, "generalization")  # headline.json, from metrics.json alone
    run_ids = list(dict.fromkeys([*(e["run_id"] for e in entries.values()), families["run_id"]]))
    export_runs(client, run_ids, out_dir / FILENAME)
    return payload


def _gcn_models(conf, setup, train_sets, test_sets, models, selection, families, run, device):
    """The reproduction GCN and the GCN champion (``models``) trained on all training grasps,
    scored, logged (``run``: client and experiment id); the GCN champion registered where it is
    the champion across families. Returns the entries, fitted stacks and test predictions."""
    gen = conf["pipeline"]["generalization"]
    seeds, n_boot = int(gen["seeds"]), int(gen["bootstrap"])
    client, experiment_id = run
    gcn_wins = families["winner_members"] == ["gcn"]
    reproduction, champion = models
    entries, fits, frames = {}, {}, {}
    for role, cand in (("reproduction", reproduction), ("champion", champion)):
        if cand not in fits:
            log.info("%s: %d seed(s) of %s on all training grasps", role, seeds, cand.name)
            fits[cand] = _train(train_sets[cand.k], setup, cand, seeds, device)
        fitted = fits[cand]
        results, p_slip, pred = score_members(fitted, test_sets[cand.k], n_boot, setup.train.seed)
        frames[role] = (p_slip, pred)
        extra: dict[str, Any] = {"role": role}
        if role == "champion":
            extra |= {"selection": selection, "register": gcn_wins and bool(gen["register_model"])}
            if families["minimum"] is not None:
                extra["min_calibration"] = families["minimum"]
        noise = "-noise" if cand.augment != "none" else ""
        name = f"{role}-depth{gen['depth']}-k{cand.k}-{cand.scaling}{noise}-{cand.epochs}ep"
        kind = "generalization" if role == "reproduction" else "champion"
        run_conf = _run_conf(conf, cand)
        entries[role] = _log_run(
            client, experiment_id, name, kind, run_conf, setup, train_sets[cand.k], fitted,
            results, extra,
        )  # fmt: skip
        _log_scores(role, results, seeds)
    return entries, fits, frames


def _write_calibration(out_dir, gen, fitted, test, seed, loso_rows) -> None:
    """The test files' calibration curve (descriptive: nothing is chosen by it) and the study's
    rows on held-out training files."""
    sizes, draws = list(gen["calibration_sizes"]), int(gen["calibration_draws"])
    rows = calibration_curve(fitted, test, sizes, draws, seed)
    _write_csv(out_dir / CALIBRATION, rows, ("n", "draw", "orientation", "acc"))
    _write_csv(out_dir / CALIBRATION_LOSO, loso_rows, CALIBRATION_LOSO_COLUMNS)


def _choose(gen, setup, train_sets, candidates, device, kept) -> tuple[Any, Candidate, Any, list]:
    """The champion's recipe by session CV, then (a per-session scaling) how it calibrates a new
    session, on the training files alone: the selection, the champion (its scaling's statistic
    as the study chose it), the study's summary and its rows (None and [] without one). ``kept``
    receives the study's fold-model of the chosen statistic as ``gcn``."""
    log.info("champion: session CV of %d candidate recipes", len(candidates))
    selection = select_recipe(
        train_sets, candidates, setup.model, setup.train, device, int(gen["selection_rounds"])
    )
    champion = Candidate(**selection["winner"])
    log.info("champion: %s (%s)", champion.name, selection["protocol"])
    if not needs_sessions(champion.scaling):
        return selection, champion, None, []
    stacks: dict[str, FittedMembers] = {}
    calibration, rows = calibration_study(
        train_sets[champion.k], champion.record(), gen["calibration_study"], setup.model,
        setup.train, device, stacks,
    )  # fmt: skip
    robust = calibration["statistic"] != "mean_sd"
    kept["gcn"] = stacks["champion_robust" if robust else "champion"]
    log.info(
        "champion: calibrated by %s, at least %d grasps (leave-one-session-out)",
        calibration["statistic"], calibration["minimum"],
    )  # fmt: skip
    return selection, replace(champion, scaling=calibration["scaling"]), calibration, rows


def _adaptation(conf, setup, train_sets, test_sets, frames, n_boot) -> dict[str, Any] | None:
    """:func:`~tactilegcn.evaluation.adaptation.adaptation_study` of
    ``pipeline.generalization.adaptation`` (None where it names no family); each candidate's
    test predictions go to ``frames`` (``pred:adapt/<scaling>/<family>/<method>`` columns of the
    predictions file), not to the metrics."""
    gen = conf["pipeline"]["generalization"]
    spec = gen["adaptation"]
    if not spec["families"]:  # no family to adapt: no study
        return None
    families = families_of(conf, [str(f) for f in spec["families"]], int(gen["depth"]))
    k = int(spec["k"])
    log.info(
        "adaptation: %s x %s x %s, leave-one-session-out and on each test file",
        list(spec["scalings"]), list(families), list(spec["methods"]),
    )  # fmt: skip
    study = adaptation_study(train_sets[k], test_sets[k], families, spec, setup.train, n_boot)
    for c in study["candidates"]:
        frames[f"adapt/{c['scaling']}/{c['family']}/{c['method']}"] = c.pop("test_pred")
    return study


def _run_conf(conf: Mapping[str, Any], cand: Candidate) -> dict[str, Any]:
    """The stage's config with a candidate's graph and recipe: what its run logs."""
    recipe = {"scaling": cand.scaling, "epochs": cand.epochs, "augment": cand.augment}
    return {
        **conf,
        "graph": {**conf["graph"], "k": cand.k},
        "train": {**conf["train"], **recipe},
    }


def _log_scores(role: str, results: Mapping[str, Any], seeds: int) -> None:
    for group in ("palm_down", "palm_45", "palm_side", "all"):
        e = results[group]["ensemble"]
        log.info(
            "%s %s: ensemble acc %.3f [%.3f, %.3f]; seeds %.3f +- %.3f (n = %d seeds)",
            role,
            group,
            e["acc"],
            *e["ci95"]["acc"],
            results[group]["acc"],
            results[group]["acc_std"],
            seeds,
        )


def _write_csv(path: Path, rows: Any, columns: tuple[str, ...]) -> None:
    with atomic_path(path) as tmp:
        pd.DataFrame(rows, columns=list(columns)).to_csv(tmp, index=False)


def _write_predictions(path: Path, test: TactileGraphs, frames: dict[str, Any]) -> None:
    """Per test grasp: truth, the champion's ensemble ``p_slip``/``pred``, the reproduction's."""
    columns = {
        "grasp": np.arange(len(test)),
        "orientation": np.asarray(test.orientations),
        "object": np.asarray(test.objects),
        "slipped": test.labels.numpy(),
        "p_slip": frames["champion"][0],
        "pred": frames["champion"][1],
        "p:reproduction": frames["reproduction"][0],
        "pred:reproduction": frames["reproduction"][1],
        "p:family": frames["family"][0],
        "pred:family": frames["family"][1],
        **{f"pred:{name}": pred for name, pred in frames.items() if name.startswith("adapt/")},
    }
    _write_csv(path, columns, tuple(columns))
