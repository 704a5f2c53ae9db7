"""The GCN and its graph ablations as baselines: the same folds, scalings and statistics.

``gcn`` is the reproduction's GCN on the hand-made graph; ``gcn_no_edges`` (self loops only:
every node sees its own electrode) and ``gcn_complete`` (k = 23: every node averages all 24
electrodes) change the graph alone. Each keeps the profile's recipe and epochs, its scaling is
chosen on object-grouped folds, and its members are scored at their final epoch.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tactilegcn.config.views import TEST_GROUPS, ModelConfig, TrainConfig
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.baseline_data import Data, cross_splits, folds_of
from tactilegcn.evaluation.scoring import group_mask, test_scores
from tactilegcn.training.collapse import collapsed, majority_rate
from tactilegcn.training.cv import Arrays, fit_members

GCN_GRAPHS: Mapping[str, int | None] = {"gcn_no_edges": None, "gcn_complete": 23, "gcn": 0}


def gcn_edge_index(k: int | None, graph_root: str | Path) -> torch.Tensor:
    """The graph of a GCN variant: k's cache topology, or no edges (self loops only)."""
    if k is None:
        return torch.empty(2, 0, dtype=torch.long)
    return load_graphs(k, "train", graph_root).edge_index


def run_gcn(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    model: ModelConfig,
    graph_root: str | Path,
    device: torch.device,
) -> dict[str, Any]:
    """One GCN baseline (``b``: ``pipeline.baselines``): its selection, folds, test and cross."""
    seed, n_folds, rounds = tcfg.seed, tcfg.folds, int(b["rounds"])
    model_cfg = replace(model, depth=int(b["gcn_depth"]))
    k = GCN_GRAPHS[method]
    graph = Arrays(
        data.train_readings,
        torch.from_numpy(data.train_labels),
        gcn_edge_index(k, graph_root),
    )
    start = time.perf_counter()
    labels = data.train_labels

    def idx(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.asarray(a, dtype=np.int64))

    selection = folds_of(data, 1, n_folds, int(b["selection_seed"]), "grouped")
    scores = []
    for scaling in b["scalings"]:
        fitted = fit_members(
            graph,
            [idx(f.train_idx) for f in selection],
            [idx(f.val_idx) for f in selection],
            model_cfg,
            replace(tcfg, scaling=scaling),
            device,
        )
        final = fitted.history.val_acc[-1].double().numpy()
        scores.append({"scaling": scaling, "selection_acc": float(final.mean())})
    best = max(range(len(scores)), key=lambda i: (scores[i]["selection_acc"], -i))
    scaling = scores[best]["scaling"]
    # one stack: the reported folds, the test models (one per seed) and the cross-orientation
    # models, all with the chosen recipe
    reported = {
        "cv_random": folds_of(data, rounds, n_folds, seed, "random"),
        "cv_grouped": folds_of(data, rounds, n_folds, seed, "grouped"),
    }
    everything = np.arange(len(labels))
    n_test = tcfg.rounds
    cross = cross_splits(data) if method in b["cross_orientation"] else []
    train_idx = [f.train_idx for folds in reported.values() for f in folds]
    val_idx = [f.val_idx for folds in reported.values() for f in folds]
    train_idx += [everything] * n_test + [tr for _, tr, _ in cross for _ in range(n_test)]
    val_idx += [everything] * n_test + [tr for _, tr, _ in cross for _ in range(n_test)]
    fitted = fit_members(
        graph,
        [idx(a) for a in train_idx],
        [idx(a) for a in val_idx],
        model_cfg,
        replace(tcfg, scaling=scaling),
        device,
    )
    final_acc = fitted.history.val_acc[-1].double().numpy()
    pos_rate = fitted.history.val_pos_rate[-1].numpy()
    out: dict[str, Any] = {"scaling": scaling, "params": {}, "selection": scores}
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
    proba = fitted.log_proba(data.test_readings).exp().numpy()  # [S, N_test, 2]
    test_members = proba[m : m + n_test]
    seed_preds = test_members.argmax(-1)
    ensemble = test_members.mean(0).argmax(-1)
    n_boot = int(b["bootstrap"])
    out["test"] = test_scores(
        data.test_labels, ensemble, data.test_orientations, data.test_objects, n_boot, seed
    )
    out["test_per_model"] = {
        g: [
            float((p[mask] == data.test_labels[mask]).mean())
            for p in seed_preds
            for mask in [group_mask(data.test_orientations, g)]
        ]
        for g in TEST_GROUPS
    }
    out["cross_orientation"] = {}
    for j, (o, _, te) in enumerate(cross):
        members = proba[m + n_test * (1 + j) : m + n_test * (2 + j), te]
        out["cross_orientation"][o] = float(
            (members.mean(0).argmax(-1) == data.test_labels[te]).mean()
        )
    out["members"] = len(train_idx)
    out["epochs"] = tcfg.epochs
    out["k"] = "none" if k is None else k
    out["seconds"] = time.perf_counter() - start
    return out
