"""Domain adaptation to a new session, validated by leave-one-session-out and scored on the tests.

Every candidate — a scaling x a model family x an adaptation method of
:mod:`tactilegcn.training.adaptation`, all fixed in ``pipeline.generalization.adaptation`` — is
trained the same way twice:

* **leave-one-session-out** (its ``cv_session``): each training file in turn plays the new
  session; the member trains on the other two files (their labels) with the held-out file's
  readings as the unlabeled target, and is scored on the held-out file's labels;
* **test**: each test file is the new session; the member trains on all three training files
  with that test file's readings as the unlabeled target (what a user of a new session has
  before labelling anything: its readings), and is scored on its labels. The test files' labels
  are never read before scoring, and no choice depends on them.

``seeds`` members per candidate and split, their mean slip probability scored. Each method is
compared with ``none`` (the same scaling, family, graph and epochs: only the adaptation differs)
on the test grasps by a paired bootstrap over the 10 physical test objects, Holm-corrected over
the methods of one scaling and family; the leave-one-session-out differences per held-out file
are listed (3 files: too few for a test).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from tactilegcn.config.choices import ADAPTATIONS, SCALINGS
from tactilegcn.config.views import ConfigError, ModelConfig, TrainConfig, model_config
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.comparison import from_bootstrap, holm
from tactilegcn.evaluation.scoring import test_scores
from tactilegcn.evaluation.stats import mcnemar_exact, paired_object_bootstrap
from tactilegcn.training.adaptation import (
    AdaptRecipe,
    Domains,
    batch_norms,
    check_adaptable,
    fit_adapted,
    predict_adapted,
    training_method,
)
from tactilegcn.training.members import build_members, graph_operator
from tactilegcn.training.scaling import scaling_method

log = logging.getLogger(__name__)

RULE = (
    "each candidate's leave-one-session-out accuracy: train on two training files with the third "
    "file's readings unlabeled as the new session, score on the third file's labels; mean over "
    "the three held-out files"
)


@dataclass(frozen=True)
class Split:
    """One new session: the source grasps (indices into the training set), the target's
    indices into its own set (training or test), and the target's name."""

    name: str
    source: np.ndarray
    target: np.ndarray
    target_is_test: bool


def splits_of(train: TactileGraphs, test: TactileGraphs) -> tuple[list[Split], list[Split]]:
    """The leave-one-session-out splits (each training file held out) and the test splits
    (each test file the new session, all training grasps the source)."""
    train_s, test_s = np.asarray(train.sessions), np.asarray(test.sessions)
    loso = [
        Split(s, np.flatnonzero(train_s != s), np.flatnonzero(train_s == s), False)
        for s in dict.fromkeys(train_s.tolist())
    ]
    everything = np.arange(len(train_s))
    tests = [
        Split(s, everything, np.flatnonzero(test_s == s), True)
        for s in dict.fromkeys(test_s.tolist())
    ]
    return loso, tests


def _domains(
    split: Split, scaling: str, train: TactileGraphs, feats: Mapping[bool, torch.Tensor]
) -> Domains:
    """The split's inputs: the scaler fitted on the source's features alone."""
    method = scaling_method(scaling)
    scaler = method.fit(feats[False][split.source])
    names = np.asarray(train.sessions)[split.source]
    ids = {s: i for i, s in enumerate(dict.fromkeys(names.tolist()))}
    return Domains(
        scaler.transform(feats[False][split.source]),
        train.labels[split.source].long(),
        torch.tensor([ids[s] for s in names], dtype=torch.long),
        scaler.transform(feats[split.target_is_test][split.target]),
    )


def _recipes(spec: Mapping[str, Any], tcfg: TrainConfig) -> dict[str, AdaptRecipe]:
    epochs = max(1, round(float(spec["epochs_share"]) * tcfg.epochs))
    weights = {"coral": float(spec["coral_weight"]), "dann": float(spec["dann_weight"])}
    return {
        m: AdaptRecipe(
            method=m,
            epochs=epochs,
            batch_size=tcfg.batch_size,
            lr=tcfg.lr,
            weight_decay=tcfg.weight_decay,
            lr_schedule=tcfg.lr_schedule,
            warmup_epochs=tcfg.warmup_epochs,
            weight=weights.get(m, 1.0),
            tent_epochs=int(spec["tent_epochs"]),
            tent_lr=float(spec["tent_lr"]),
            seed=tcfg.seed,
        )
        for m in spec["methods"]
    }


WHERE = "pipeline.generalization.adaptation"
KEYS = (
    "families", "methods", "scalings", "k", "epochs_share", "seeds",
    "coral_weight", "dann_weight", "tent_epochs", "tent_lr",
)  # fmt: skip


def check_spec(spec: Mapping[str, Any], conf: Mapping[str, Any]) -> None:
    """A ConfigError naming the field for anything wrong in ``spec`` (before any training)."""
    missing = [key for key in KEYS if key not in spec]
    if missing:
        raise ConfigError(f"{WHERE}: missing {', '.join(missing)}")
    if not isinstance(spec["families"], list | tuple):
        raise ConfigError(f"{WHERE}.families: expected a list, got {spec['families']!r}")
    for key in ("methods", "scalings"):
        if not isinstance(spec[key], list | tuple) or not spec[key]:
            raise ConfigError(f"{WHERE}.{key}: expected a non-empty list, got {spec[key]!r}")
    for s in spec["scalings"]:
        SCALINGS.check(s, f"{WHERE}.scalings")
    share = spec["epochs_share"]
    if not isinstance(share, int | float) or not 0 < float(share) <= 1:
        raise ConfigError(f"{WHERE}.epochs_share: a share of train.epochs in (0, 1], got {share!r}")
    for key in ("seeds", "tent_epochs"):
        if not isinstance(spec[key], int) or isinstance(spec[key], bool) or spec[key] < 1:
            raise ConfigError(f"{WHERE}.{key}: expected a positive integer, got {spec[key]!r}")
    for key in ("coral_weight", "dann_weight", "tent_lr"):
        if not isinstance(spec[key], int | float) or float(spec[key]) < 0:
            raise ConfigError(f"{WHERE}.{key}: expected a number >= 0, got {spec[key]!r}")
    cached = [int(v) for v in conf.get("graph", {}).get("cache_ks", [])]
    if cached and int(spec["k"]) not in cached:
        raise ConfigError(f"{WHERE}.k={spec['k']}: not one of graph.cache_ks {cached}")
    applicable(families_of(conf, list(spec["families"]), 1), list(spec["methods"]))


def families_of(conf: Mapping[str, Any], names: list[str], depth: int) -> dict[str, ModelConfig]:
    """The adaptation's families by name: ``gcn`` is the ``model`` section at the stage's
    ``depth``, any other a ``models.<name>`` section (``conf/model/<name>.yaml``)."""
    out = {}
    for name in names:
        if name == "gcn":
            out[name] = replace(model_config(conf["model"]), depth=int(depth))
        elif name in conf.get("models", {}):
            out[name] = model_config(conf["models"][name], f"models.{name}")
        else:
            raise ConfigError(
                f"{WHERE}.families: {name!r} is neither gcn nor a "
                f"family of models ({', '.join(conf.get('models', {}))})"
            )
    return out


def applicable(families: Mapping[str, ModelConfig], methods: list[str]) -> dict[str, list[str]]:
    """Per family, the methods it can run (batch-norm methods only where it has batch norm);
    any other misfit (no embed/classify split, an unknown method) is a ConfigError."""
    where = f"{WHERE}.methods"
    for m in methods:
        ADAPTATIONS.check(m, where)
    if "none" not in methods:
        raise ConfigError(f"{where}: must include none, the reference of every comparison")
    out = {}
    for name, cfg in families.items():
        member = build_members(cfg, 1, 0, "kaiming", 3, 24)[0]
        has_bn = bool(batch_norms(member))
        out[name] = [m for m in methods if has_bn or not ADAPTATIONS.get(m).batch_norm]
        for m in out[name]:
            check_adaptable(member, m, name)
    return out


def _probabilities(
    cfg: ModelConfig,
    op: torch.Tensor,
    data: Domains,
    methods: list[str],
    recipes: Mapping[str, AdaptRecipe],
    seeds: int,
    init: str,
) -> dict[str, np.ndarray]:
    """Every method's mean slip probability over ``seeds`` members on the split's target; the
    methods that train alike (``none``, ``adabn``, ``tent``) share their trained members."""
    out: dict[str, list[np.ndarray]] = {m: [] for m in methods}
    for trains in dict.fromkeys(training_method(m) for m in methods):
        for s in range(seeds):
            seed = recipes[trains].seed + s
            member = build_members(cfg, 1, seed, init, 3, 24)[0]
            recipe = _seeded(recipes[trains], seed)
            fit_adapted(member, op, data, recipe)
            for m in methods:
                if training_method(m) == trains:
                    p = predict_adapted(member, op, data.target, _seeded(recipes[m], seed))
                    out[m].append(p.double().numpy())
    return {m: np.mean(ps, axis=0) for m, ps in out.items()}


def _seeded(recipe: AdaptRecipe, seed: int) -> AdaptRecipe:
    return replace(recipe, seed=seed)


def adaptation_study(
    train: TactileGraphs,
    test: TactileGraphs,
    families: Mapping[str, ModelConfig],
    spec: Mapping[str, Any],
    tcfg: TrainConfig,
    n_boot: int,
) -> dict[str, Any]:
    """Every candidate's leave-one-session-out and test accuracy, and each method against
    ``none``. ``spec``: ``pipeline.generalization.adaptation``; ``families``: name -> model
    section. Returns ``{"rule", "k", "epochs", "seeds", "candidates": [...], "not_applicable"}``;
    each candidate ``{scaling, family, method, cv_session, cv_session_folds, sessions, test,
    test_pred, vs_none, seconds}``.
    """
    methods = [str(m) for m in spec["methods"]]
    runs = applicable(families, methods)
    recipes = _recipes(spec, tcfg)
    seeds = int(spec["seeds"])
    loso, tests = splits_of(train, test)
    labels = {False: train.labels.numpy(), True: test.labels.numpy()}
    candidates = []
    for scaling in spec["scalings"]:
        method = scaling_method(str(scaling))
        feats = {
            False: method.features(train.readings, train.sessions),
            True: method.features(test.readings, test.sessions),
        }
        for family, cfg in families.items():
            op = graph_operator(cfg, train.edge_index, 24)
            start = time.perf_counter()
            probs: dict[str, dict[str, np.ndarray]] = {m: {} for m in runs[family]}
            for split in loso + tests:
                data = _domains(split, str(scaling), train, feats)
                got = _probabilities(cfg, op, data, runs[family], recipes, seeds, tcfg.init)
                for m, p in got.items():
                    probs[m][split.name + ("@test" if split.target_is_test else "")] = p
            seconds = time.perf_counter() - start
            rows = _score(probs, loso, tests, labels, test, n_boot, tcfg.seed)
            for m in runs[family]:
                row = {"scaling": str(scaling), "family": family, "method": m, **rows[m]}
                row["seconds"] = seconds / len(runs[family])
                log.info(
                    "adaptation %s %s %s: session CV %.4f, test %.4f",
                    scaling, family, m, row["cv_session"], row["test"]["all"]["acc"],
                )  # fmt: skip
                candidates.append(row)
    return {
        "rule": RULE,
        "k": int(spec["k"]),
        "epochs": next(iter(recipes.values())).epochs,
        "seeds": seeds,
        "candidates": candidates,
        "not_applicable": {
            f: [m for m in methods if m not in runs[f]] for f in families if runs[f] != methods
        },
    }


def _score(
    probs: Mapping[str, Mapping[str, np.ndarray]],
    loso: list[Split],
    tests: list[Split],
    labels: Mapping[bool, np.ndarray],
    test: TactileGraphs,
    n_boot: int,
    seed: int,
) -> dict[str, dict[str, Any]]:
    """Each method's session-CV and test scores, and its paired comparison with ``none``."""
    orient, objects = np.asarray(test.orientations), np.asarray(test.objects)
    preds, rows = {}, {}
    for m, by_split in probs.items():
        folds = [float(((by_split[s.name] > 0.5) == labels[False][s.target]).mean()) for s in loso]
        pred = np.zeros(len(orient), dtype=np.int64)
        for s in tests:
            pred[s.target] = by_split[s.name + "@test"] > 0.5
        preds[m] = pred
        scored = test_scores(labels[True], pred, orient, objects, n_boot, seed)
        rows[m] = {
            "cv_session": float(np.mean(folds)),
            "cv_session_folds": folds,
            "sessions": [s.name for s in loso],
            "test": {g: {"acc": e["acc"], "ci95": e["ci95"]["acc"]} for g, e in scored.items()},
            "test_pred": [int(v) for v in pred],
        }
    others = [m for m in probs if m != "none"]
    comparisons = []
    for m in others:
        boot = paired_object_bootstrap(labels[True], preds[m], preds["none"], objects, n_boot, seed)
        comparisons.append(from_bootstrap(boot, m, "none"))
        rows[m]["vs_none"] = {
            "cv_session_diff_folds": [
                a - b
                for a, b in zip(
                    rows[m]["cv_session_folds"], rows["none"]["cv_session_folds"], strict=True
                )
            ],
            "test": boot,
            "mcnemar": mcnemar_exact(labels[True], preds[m], preds["none"]),
        }
    for m, c in zip(others, holm(comparisons, "methods against none"), strict=True):
        rows[m]["vs_none"]["test"]["p_holm"] = c.p_holm
        rows[m]["vs_none"]["verdict"] = c.verdict
    return rows
