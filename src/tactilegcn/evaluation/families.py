"""The champion across families: graph networks, the tactile CNN, classical models and mean
ensembles of them, compared by leave-one-session-out validation on the training files.

The candidates are fixed in ``pipeline.generalization.champion`` before any test number is
computed (:func:`members_of`, :func:`candidates_of`): each *member* alone, and each listed
*ensemble* (the unweighted mean of its members' slip probabilities). A network member trains with
the recipe the GCN's session CV chose (:mod:`tactilegcn.evaluation.champion`: scaling,
augmentation, graph and epochs; its statistic as the calibration study chose it); a classical
member with the scaling and hyper-parameters its entry names. Every member is trained once per
leave-one-session-out fold (train on two training files, the third held out), on the same folds,
and predicts the whole held-out file calibrated by all its grasps (:func:`held_out_members`).

A candidate's score is its mean accuracy over the held-out files, with a 95 % interval from a
bootstrap over the 41 training objects (each drawn object's grasps in all three files; all
candidates on the same draws). The rule (:data:`RULE`, :func:`choose`) takes the highest score;
a candidate within ``tie_margin`` of it that is simpler (fewer members, then members listed
earlier) is preferred. An ensemble whose per-session members calibrate by different statistics
(mean/SD and median/MAD) cannot share one session's calibration and is not eligible.

The unsupervised domain-adaptation methods (:mod:`tactilegcn.evaluation.adaptation`) are not
candidates: CORAL and DANN train on the new session's readings and AdaBN and TENT change weights
on them, so none of them is one model that serves any new session. The test sets are never read.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
import torch

from tactilegcn.config.choices import SCALINGS
from tactilegcn.config.views import ConfigError, ModelConfig, TrainConfig, model_config
from tactilegcn.data.graphs import TactileGraphs
from tactilegcn.evaluation.calibration import HeldOutSession
from tactilegcn.evaluation.classical import CLASSICAL, make_estimator
from tactilegcn.evaluation.stats import session_mean_draws
from tactilegcn.training.cv import FittedMembers, fit_members
from tactilegcn.training.folds import Fold
from tactilegcn.training.scaling import Stats, scaling_method

log = logging.getLogger(__name__)

WHERE = "pipeline.generalization.champion"
RULE = (
    "the candidate (a member of `members` alone, or a listed mean ensemble) with the highest "
    "mean leave-one-session-out accuracy over the held-out training files (each calibrated by all "
    "its grasps); among the candidates within `tie_margin` of it, the simplest (fewest members, "
    "then members listed earlier); ensembles whose per-session members calibrate by different "
    "statistics are not eligible; the test sets are never used"
)

#: ``p_slip(readings [N, 24, 3] raw, calibration (location, scale) [24, 3]) -> [N]``
PSlip = Callable[[torch.Tensor, Stats], np.ndarray]


@dataclass(frozen=True)
class Member:
    """One model of the champion's candidates: a network family or a classical method."""

    name: str
    scaling: str
    family: str | None = None  # a network: gcn, or a models.<name> family
    method: str | None = None  # a classical model (evaluation.classical.CLASSICAL)
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def statistic(self) -> str | None:
        """The calibration statistic a per-session member needs (None: it needs none)."""
        method = scaling_method(self.scaling)
        return method.statistic if method.needs_sessions else None


def members_of(spec: Mapping[str, Any], network_scaling: str) -> list[Member]:
    """``{spec}.members`` in order (simplest first), each ``{name, family: F}`` (trained with the
    chosen recipe, scaling ``network_scaling``) or ``{name, classical: M, params: {...},
    scaling: S}``; a ConfigError names the entry that is neither or both, or a repeated name."""
    out: list[Member] = []
    for i, entry in enumerate(spec["members"] or []):
        entry = dict(entry or {})
        name = str(entry.get("name", ""))
        where = f"{WHERE}.members[{i}]"
        if not name or name in [m.name for m in out] or "+" in name:
            raise ConfigError(f"{where}.name: a new name without '+' for each member, got {name!r}")
        if ("family" in entry) == ("classical" in entry):
            raise ConfigError(f"{where} ({name}): give exactly one of family or classical")
        if "family" in entry:
            out.append(Member(name, network_scaling, family=str(entry["family"])))
            continue
        method = str(entry["classical"])
        if method not in CLASSICAL:
            raise ConfigError(f"{where}.classical: expected one of {CLASSICAL}, got {method!r}")
        if "scaling" not in entry:
            raise ConfigError(f"{where} ({name}): a classical member needs its scaling")
        scaling = SCALINGS.check(str(entry["scaling"]), f"{where}.scaling")
        out.append(Member(name, scaling, method=method, params=dict(entry.get("params") or {})))
    if not out:
        raise ConfigError(f"{WHERE}.members: at least one member")
    return out


def candidates_of(spec: Mapping[str, Any], members: Sequence[Member]) -> list[tuple[str, ...]]:
    """Every member alone, then each of ``{spec}.ensembles`` (lists of member names, at least
    two each), in that order, without repeats."""
    names = [m.name for m in members]
    out = [(n,) for n in names]
    for i, ens in enumerate(spec.get("ensembles") or []):
        ens = tuple(str(n) for n in ens)
        unknown = [n for n in ens if n not in names]
        if unknown or len(set(ens)) < 2 or len(set(ens)) != len(ens):
            raise ConfigError(
                f"{WHERE}.ensembles[{i}]: two or more distinct members of {names}, got {list(ens)}"
            )
        key = tuple(sorted(ens, key=names.index))
        if key not in out:
            out.append(key)
    return out


def network_config(conf: Mapping[str, Any], family: str, depth: int) -> ModelConfig:
    """``gcn``: the ``model`` section at the stage's ``depth``; another family its
    ``models.<name>`` section (a ConfigError where there is none)."""
    if family == "gcn":
        return replace(model_config(conf["model"]), depth=int(depth))
    if family not in conf.get("models", {}):
        raise ConfigError(
            f"{WHERE}.members: family {family!r} is neither gcn nor one of models "
            f"({', '.join(conf.get('models', {}))})"
        )
    return model_config(conf["models"][family], f"models.{family}")


def _network_p(fitted: FittedMembers, member: int, x: torch.Tensor, stats: Stats) -> np.ndarray:
    return fitted.log_proba(x, calibration=stats)[member].exp()[:, 1].double().numpy()


def _classical_p(estimator, scaler, scaling: str, x: torch.Tensor, stats: Stats) -> np.ndarray:
    features = scaling_method(scaling).features(x, calibration=stats)
    return np.asarray(estimator.predict_proba(scaler.flat(features))[:, 1], dtype=np.float64)


def probabilistic(method: str, params: Mapping[str, Any], seed: int, trees: int) -> Any:
    """:func:`~tactilegcn.evaluation.classical.make_estimator`, with slip probabilities where
    the estimator computes them only on request (the SVM's Platt scaling, seeded)."""
    estimator = make_estimator(method, params, seed, trees=trees)
    if "probability" in estimator.get_params():
        estimator.set_params(probability=True, random_state=seed)
    return estimator


def fit_classical(member: Member, train: TactileGraphs, idx: np.ndarray, seed: int, trees: int):
    """A classical member trained on the grasps ``idx`` of ``train`` (each session standardised
    by its own grasps): ``(estimator, scaler)``."""
    method = scaling_method(member.scaling)
    features = method.features(
        train.readings[torch.from_numpy(idx)], np.asarray(train.sessions)[idx]
    )
    scaler = method.fit(features)
    estimator = probabilistic(str(member.method), member.params, seed, trees)
    estimator.fit(scaler.flat(features), train.labels.numpy()[idx])
    return estimator, scaler


def held_out_members(
    train: TactileGraphs,
    folds: Sequence[Fold],
    members: Sequence[Member],
    configs: Mapping[str, ModelConfig],
    train_cfg: TrainConfig,
    device: torch.device,
    trees: int,
    fitted: Mapping[str, FittedMembers] | None = None,
) -> dict[str, list[tuple[str, PSlip]]]:
    """Per member, per fold: the held-out file's name and the slip probability of the model
    trained without it. ``configs``: each network member's model; ``train_cfg``: the chosen
    recipe (its scaling is the network members'); ``fitted``: fold-models already trained on
    ``folds`` in order (e.g. the calibration study's), by member name."""
    sessions = np.asarray(train.sessions)
    names = [str(np.unique(sessions[f.val_idx])[0]) for f in folds]
    idx = [torch.from_numpy(np.asarray(f.train_idx)) for f in folds]
    val = [torch.from_numpy(np.asarray(f.val_idx)) for f in folds]
    out = {}
    for m in members:
        if m.family is not None:
            stack = (fitted or {}).get(m.name)
            if stack is None:
                log.info("champion: %s, %d leave-one-session-out fold-models", m.name, len(folds))
                stack = fit_members(train, idx, val, configs[m.name], train_cfg, device)
            out[m.name] = [(n, partial(_network_p, stack, j)) for j, n in enumerate(names)]
            continue
        fits = [
            fit_classical(m, train, np.asarray(f.train_idx), train_cfg.seed, trees) for f in folds
        ]
        out[m.name] = [
            (n, partial(_classical_p, est, scaler, m.scaling))
            for n, (est, scaler) in zip(names, fits, strict=True)
        ]
    return out


def shared_statistic(members: Sequence[Member]) -> str | None | bool:
    """The one calibration statistic of the per-session members (None: none needs one); False
    where they disagree (no shared calibration)."""
    stats = {m.statistic for m in members} - {None}
    return False if len(stats) > 1 else next(iter(stats), None)


def _mean_p(parts: Sequence[PSlip], x: torch.Tensor, stats: Stats) -> np.ndarray:
    return np.mean([p(x, stats) for p in parts], axis=0)


def candidate_sessions(
    train: TactileGraphs, folds: Sequence[Fold], members: Sequence[Member], held: Mapping[str, list]
) -> list[HeldOutSession]:
    """A candidate's held-out files as :class:`HeldOutSession`\\ s (labels: mean slip
    probability above 0.5), for the calibration study's size and class-mix rows."""
    calibrating = [m for m in members if m.statistic is not None] or list(members)
    readings, labels = train.readings, train.labels.numpy()
    out = []
    for j, f in enumerate(folds):
        parts = [held[m.name][j][1] for m in members]
        out.append(
            HeldOutSession(
                held[members[0].name][j][0],
                readings[torch.from_numpy(np.asarray(f.val_idx))],
                labels[f.val_idx],
                lambda x, s, parts=parts: (_mean_p(parts, x, s) > 0.5).astype(np.int64),
                calibrating[0].scaling,
            )
        )
    return out


def choose(table: Sequence[Mapping[str, Any]], tie_margin: float, order: Sequence[str]) -> int:
    """The index of :data:`RULE`'s winner among the eligible rows of ``table`` (each with
    ``members`` and ``loso``); ``order``: the member names, simplest first."""
    eligible = [i for i, row in enumerate(table) if row["eligible"]]
    if not eligible:
        raise ValueError("no eligible candidate: every ensemble mixes calibration statistics")
    best = max(table[i]["loso"] for i in eligible)
    near = [i for i in eligible if table[i]["loso"] >= best - tie_margin]

    def simplicity(i: int) -> tuple:
        ranks = sorted((order.index(n) for n in table[i]["members"]), reverse=True)
        return (len(ranks), ranks, i)

    return min(near, key=simplicity)


def validate(
    train: TactileGraphs,
    folds: Sequence[Fold],
    members: Sequence[Member],
    held: Mapping[str, list[tuple[str, PSlip]]],
    candidates: Sequence[tuple[str, ...]],
    spec: Mapping[str, Any],
    seed: int,
) -> dict[str, Any]:
    """Every candidate's leave-one-session-out accuracy (each held-out file calibrated by all its
    grasps), its interval, :func:`choose`'s winner and the winner against ``gcn`` alone.

    Returns ``{"rule", "tie_margin", "members", "candidates": [{name, members, eligible, loso,
    loso_folds, sessions, ci95}], "winner", "winner_members", "loso", "ci95", "vs_gcn"}``.
    """
    by_name = {m.name: m for m in members}
    labels, objects = train.labels.numpy(), np.asarray(train.objects)
    val = [np.asarray(f.val_idx) for f in folds]
    p: dict[str, list[np.ndarray]] = {}
    for m in members:
        method = scaling_method(m.scaling)
        p[m.name] = []
        for (_, fn), idx in zip(held[m.name], val, strict=True):
            x = train.readings[torch.from_numpy(idx)]
            p[m.name].append(fn(x, method.calibration_stats(x, minimum=1)))
    sessions = np.concatenate([[held[members[0].name][j][0]] * len(v) for j, v in enumerate(val)])
    truth = np.concatenate([labels[v] for v in val])
    table, right = [], []
    for cand in candidates:
        mean = np.concatenate([np.mean([p[n][j] for n in cand], axis=0) for j in range(len(val))])
        hits = (mean > 0.5).astype(np.int64) == truth
        folds_acc = [float(hits[sessions == s].mean()) for s in dict.fromkeys(sessions)]
        eligible = shared_statistic([by_name[n] for n in cand]) is not False
        table.append(
            {
                "name": "+".join(cand),
                "members": list(cand),
                "eligible": eligible,
                "loso": float(np.mean(folds_acc)),
                "loso_folds": folds_acc,
                "sessions": list(dict.fromkeys(sessions.tolist())),
            }
        )
        right.append(hits)
    n_boot = int(spec["bootstrap"])
    draws = session_mean_draws(
        np.stack(right), sessions, np.concatenate([objects[v] for v in val]), n_boot, seed
    )
    for row, d in zip(table, draws, strict=True):
        row["ci95"] = [float(x) for x in np.percentile(d, [2.5, 97.5])]
    order = [m.name for m in members]
    best = choose(table, float(spec["tie_margin"]), order)
    record = {
        "rule": RULE,
        "tie_margin": float(spec["tie_margin"]),
        "bootstrap": n_boot,
        "members": [_member_record(m) for m in members],
        "candidates": table,
        "winner": table[best]["name"],
        "winner_members": table[best]["members"],
        "loso": table[best]["loso"],
        "ci95": table[best]["ci95"],
        "vs_gcn": None,
    }
    names = [row["name"] for row in table]
    if "gcn" in names and names[best] != "gcn":
        diff = draws[best] - draws[names.index("gcn")]
        record["vs_gcn"] = {
            "diff": table[best]["loso"] - table[names.index("gcn")]["loso"],
            "ci95": [float(x) for x in np.percentile(diff, [2.5, 97.5])],
        }
    return record


def _member_record(m: Member) -> dict[str, Any]:
    kind = {"family": m.family} if m.family is not None else {"classical": m.method}
    return {"name": m.name, **kind, "scaling": m.scaling, "params": dict(m.params)}
