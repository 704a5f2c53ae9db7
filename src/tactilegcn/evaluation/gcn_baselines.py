"""The GCN, its graph ablations and the other model families as baselines: the same folds,
scalings and statistics.

``gcn`` is the reproduction's GCN on the hand-made graph; ``gcn_no_edges`` (self loops only:
every node sees its own electrode) and ``gcn_complete`` (k = 23: every node averages all 24
electrodes) change the graph alone. A model family of ``models`` (``conf/model/<name>.yaml``:
GIN, GraphSAGE, ChebConv, the residual GCN, the tactile-image CNN) trains on the hand-made graph
at its own config's depth. Each keeps the profile's recipe and epochs and is evaluated under
every scaling (leave-one-session-out CV, and the test ensemble of ``baselines.seeds`` models);
the scaling with the best session CV is chosen. Members are scored at their final epoch.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactilegcn.config.views import TEST_GROUPS, ModelConfig, TrainConfig
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.baseline_data import Data, cross_splits, folds_of
from tactilegcn.evaluation.classical import out_of_fold
from tactilegcn.evaluation.scoring import group_mask, test_scores
from tactilegcn.training.collapse import collapsed, majority_rate
from tactilegcn.training.cv import Arrays, FittedMembers, fit_members
from tactilegcn.training.folds import Fold

GCN_GRAPHS: Mapping[str, int | None] = {"gcn_no_edges": None, "gcn_complete": 23, "gcn": 0}


def gcn_edge_index(k: int | None, graph_root: str | Path) -> torch.Tensor:
    """The graph of a GCN variant: k's cache topology, or no edges (self loops only)."""
    if k is None:
        return torch.empty(2, 0, dtype=torch.long)
    return load_graphs(k, "train", graph_root).edge_index


def _idx(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(a, dtype=np.int64))


def run_gcn(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    model: ModelConfig,
    graph_root: str | Path,
    device: torch.device,
) -> dict[str, Any]:
    """One GCN baseline (``b``: ``pipeline.baselines``) at depth ``baselines.gcn_depth``:
    :func:`run_network` on its graph (:data:`GCN_GRAPHS`)."""
    model_cfg = replace(model, depth=int(b["gcn_depth"]))
    return run_network(method, data, b, tcfg, model_cfg, GCN_GRAPHS[method], graph_root, device)


def run_network(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    model_cfg: ModelConfig,
    k: int | None,
    graph_root: str | Path,
    device: torch.device,
) -> dict[str, Any]:
    """One network baseline on graph ``k`` (None: no edges) under every scaling, then the chosen.

    Per scaling, one stack: the leave-one-session-out fold-models (``cv_session``) and
    ``baselines.seeds`` test models (their ensemble scored, each seed too). The chosen scaling
    (best ``cv_session``) is also scored on random and grouped folds and across orientations.
    """
    graph = Arrays(
        data.train_readings,
        torch.from_numpy(data.train_labels),
        gcn_edge_index(k, graph_root),
        data.train_sessions,
    )
    start = time.perf_counter()
    fit = partial(fit_members, graph, model_cfg=model_cfg, device=device)
    sessions = folds_of(data, 1, tcfg.folds, tcfg.seed, "session")
    by_scaling, ensembles = {}, {}
    for scaling in b["scalings"]:
        by_scaling[scaling], ensembles[scaling] = _session_scores(
            fit, data, b, replace(tcfg, scaling=scaling), sessions
        )
    scaling = max(b["scalings"], key=lambda s: by_scaling[s]["cv_session"])
    out, cross, reported_members = _reported(fit, method, data, b, replace(tcfg, scaling=scaling))
    for key in ("cv_session", "cv_session_folds", "test", "test_per_model"):
        out[key] = by_scaling[scaling][key]
    out["by_scaling"] = by_scaling
    out["cross_orientation"] = cross
    ensemble, n_seeds = ensembles[scaling], int(b["seeds"])
    out["test_pred"] = [int(v) for v in ensemble.argmax(-1)]
    out["test_p"] = [float(v) for v in ensemble[:, 1]]
    out["seeds"] = n_seeds
    out["members"] = reported_members + len(b["scalings"]) * (len(sessions) + n_seeds)
    out["epochs"] = tcfg.epochs
    out["k"] = "none" if k is None else k
    out["seconds"] = time.perf_counter() - start
    return out


def _session_scores(
    fit: Callable[..., FittedMembers],
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    sessions: list[Fold],
) -> tuple[dict[str, Any], np.ndarray]:
    """One scaling's stack: the leave-one-session-out fold-models and the seeds' test models;
    its scores and the seeds' ensemble test probabilities [N, 2]."""
    n_seeds, everything = int(b["seeds"]), np.arange(len(data.train_labels))
    fitted = fit(
        [_idx(f.train_idx) for f in sessions] + [_idx(everything)] * n_seeds,
        [_idx(f.val_idx) for f in sessions] + [_idx(everything)] * n_seeds,
        train_cfg=tcfg,
    )
    final = fitted.history.val_acc[-1].double().numpy()[: len(sessions)]
    proba = fitted.log_proba(data.test_readings, data.test_sessions).exp().numpy()
    test_members = proba[len(sessions) :]
    ensemble = test_members.mean(0)
    test = test_scores(
        data.test_labels,
        ensemble.argmax(-1),
        data.test_orientations,
        data.test_objects,
        int(b["bootstrap"]),
        tcfg.seed,
    )
    scores = {
        "params": {},
        "cv_session": float(final.mean()),
        "cv_session_folds": [float(a) for a in final],
        "test": test,
        "test_per_model": _per_model(test_members.argmax(-1), data),
    }
    return scores, ensemble


def _reported(
    fit: Callable[..., FittedMembers],
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
) -> tuple[dict[str, Any], dict[str, float], int]:
    """One stack with the chosen scaling: the reported random and grouped folds (their
    accuracies, collapses, the grouped folds' out-of-fold predictions), the cross-orientation
    models' accuracies, and the stack's member count."""
    labels, rounds = data.train_labels, int(b["rounds"])
    reported = {
        "cv_random": folds_of(data, rounds, tcfg.folds, tcfg.seed, "random"),
        "cv_grouped": folds_of(data, rounds, tcfg.folds, tcfg.seed, "grouped"),
    }
    n_cross = int(b["cross_seeds"])
    cross = cross_splits(data) if method in b["cross_orientation"] else []
    train_idx = [f.train_idx for folds in reported.values() for f in folds]
    val_idx = [f.val_idx for folds in reported.values() for f in folds]
    train_idx += [tr for _, tr, _ in cross for _ in range(n_cross)]
    val_idx += [tr for _, tr, _ in cross for _ in range(n_cross)]
    fitted = fit([_idx(a) for a in train_idx], [_idx(a) for a in val_idx], train_cfg=tcfg)
    final_acc = fitted.history.val_acc[-1].double().numpy()
    pos_rate = fitted.history.val_pos_rate[-1].numpy()
    out: dict[str, Any] = {"scaling": tcfg.scaling, "params": {}, "selection": []}
    m = 0
    for name, folds in reported.items():
        n = len(folds)
        majority = np.array([majority_rate(labels[f.val_idx]) for f in folds])
        out[name] = float(final_acc[m : m + n].mean())
        out[f"{name}_folds"] = [float(a) for a in final_acc[m : m + n]]
        out[f"{name}_collapsed"] = int(
            collapsed(final_acc[m : m + n], pos_rate[m : m + n], majority).sum()
        )
        m += n
    # out-of-fold predictions of the grouped folds' fold-models (round 0) on their held-out grasps
    grouped = reported["cv_grouped"]
    start_grouped = len(reported["cv_random"])
    train_proba = fitted.log_proba(data.train_readings, data.train_sessions).numpy()
    out["cv_grouped_pred"] = out_of_fold(
        grouped,
        [train_proba[start_grouped + j, f.val_idx].argmax(-1) for j, f in enumerate(grouped)],
        len(labels),
    )
    across = {}
    if cross:
        proba = fitted.log_proba(data.test_readings, data.test_sessions).exp().numpy()
        for j, (o, _, te) in enumerate(cross):
            part = proba[m + n_cross * j : m + n_cross * (j + 1), te]
            across[o] = float((part.mean(0).argmax(-1) == data.test_labels[te]).mean())
    return out, across, len(train_idx)


def _per_model(seed_preds: np.ndarray, data: Data) -> dict[str, list[float]]:
    return {
        g: [
            float((p[mask] == data.test_labels[mask]).mean())
            for p in seed_preds
            for mask in [group_mask(data.test_orientations, g)]
        ]
        for g in TEST_GROUPS
    }
