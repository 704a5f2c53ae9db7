"""The classical baselines (scikit-learn on the 72 flattened, scaled readings of a grasp).

Under every scaling of ``baselines.scalings``, each method's hyper-parameters are chosen on
object-grouped folds of the training objects (:data:`GRIDS`), and it is scored by
leave-one-session-out CV and on the test sets; its scaling is the one with the best session CV.
With that choice fixed, it is scored on the reported random and grouped folds and across
orientations (:func:`run_classical`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from joblib import Parallel, delayed
from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.neural_network import MLPClassifier
from sklearn.svm import SVC

from tactilegcn.config.views import ConfigError, TrainConfig
from tactilegcn.evaluation.baseline_data import Data, cross_splits, folds_of
from tactilegcn.evaluation.scoring import test_scores
from tactilegcn.training.folds import Fold
from tactilegcn.training.scaling import Scaler, scaling_method

CLASSICAL = ("logreg", "svm_rbf", "random_forest", "hist_gb", "mlp")
# Small hyper-parameter grids (each point also crossed with every baselines.scalings entry).
GRIDS: Mapping[str, tuple[dict[str, Any], ...]] = {
    "logreg": tuple({"C": c} for c in (0.001, 0.01, 0.1, 1.0, 10.0)),
    "svm_rbf": tuple({"C": c} for c in (0.1, 1.0, 10.0)),
    "random_forest": tuple({"min_samples_leaf": m} for m in (1, 5)),
    "hist_gb": tuple({"max_leaf_nodes": n} for n in (15, 31)),
    "mlp": tuple({"alpha": a} for a in (1e-4, 1e-2)),
}


def make_estimator(method: str, params: Mapping[str, Any], seed: int, *, trees: int) -> Any:
    """A fresh scikit-learn estimator of ``method`` with the grid point ``params``; ``trees``
    (``pipeline.baselines.trees``) is the tree ensembles' size: random_forest's trees and
    hist_gb's boosting iterations."""
    if method == "logreg":
        return LogisticRegression(C=float(params["C"]), max_iter=5000)
    if method == "svm_rbf":
        return SVC(C=float(params["C"]), kernel="rbf", gamma="scale")
    if method == "random_forest":
        return RandomForestClassifier(
            n_estimators=trees,
            min_samples_leaf=int(params["min_samples_leaf"]),
            n_jobs=1,
            random_state=seed,
        )
    if method == "hist_gb":
        return HistGradientBoostingClassifier(
            max_leaf_nodes=int(params["max_leaf_nodes"]), max_iter=trees, random_state=seed
        )
    if method == "mlp":
        return MLPClassifier(
            hidden_layer_sizes=(128,),
            alpha=float(params["alpha"]),
            max_iter=300,
            early_stopping=True,  # its validation split is taken from the training part
            random_state=seed,
        )
    raise ConfigError(f"baselines: unknown classical method {method!r}; expected {CLASSICAL}")


def split_features(data: Data, scaling: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The scaling's fitting-free part (:meth:`~tactilegcn.training.scaling.ScalingMethod.features`)
    of the whole training and test splits, each session on its own grasps for the per-session
    scalings (label-free statistics of a whole recording file)."""
    method = scaling_method(scaling)
    return (
        method.features(data.train_readings, data.train_sessions),
        method.features(data.test_readings, data.test_sessions),
    )


def flat_features(
    train_features: torch.Tensor, eval_features: torch.Tensor, scaling: str
) -> tuple[np.ndarray, np.ndarray]:
    """Scale with statistics of ``train_features`` only; both as [N, 72] (ff 1..24, mf, th).

    The features are the scaling's fitting-free part of raw readings (the readings themselves for
    ``none``, ``zscore`` and ``minmax``).
    """
    scaler = scaling_method(scaling).fit(train_features)
    return flat_scaled(scaler, train_features), flat_scaled(scaler, eval_features)


def flat_scaled(scaler: Scaler, features: torch.Tensor) -> np.ndarray:
    """``features`` [N, 24, 3] scaled by a fitted ``scaler``, as [N, 72] (ff 1..24, mf, th)."""
    return scaler.flat(features)


def fit_predict(
    method: str,
    params: Mapping[str, Any],
    scaling: str,
    seed: int,
    train_features: torch.Tensor,
    train_labels: np.ndarray,
    eval_features: torch.Tensor,
    *,
    trees: int,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Train a classical model on the training part; its predictions on the evaluation part and
    their slip probabilities (None for a model without ``predict_proba``)."""
    x_train, x_eval = flat_features(train_features, eval_features, scaling)
    model = make_estimator(method, params, seed, trees=trees)
    model.fit(x_train, train_labels)
    pred = np.asarray(model.predict(x_eval), dtype=np.int64)
    proba = model.predict_proba(x_eval)[:, 1] if hasattr(model, "predict_proba") else None
    return pred, proba


def out_of_fold(folds: list[Fold], preds: list[np.ndarray], n: int) -> list[int]:
    """Every training grasp's prediction by the first round's fold-model that validated it."""
    out = np.full(n, -1, dtype=np.int64)
    for f, pred in zip(folds, preds, strict=True):
        if f.round == 0:
            out[f.val_idx] = pred
    if (out < 0).any():
        raise ValueError(f"{int((out < 0).sum())} grasp(s) in no validation fold of round 0")
    return out.tolist()


def _accuracy(pred: tuple[np.ndarray, Any], truth: np.ndarray) -> float:
    return float((pred[0] == truth).mean())


def run_classical(
    method: str, data: Data, b: Mapping[str, Any], tcfg: TrainConfig, jobs: int
) -> dict[str, Any]:
    """One classical method (``b``: ``pipeline.baselines``) under every scaling, then the chosen.

    Per scaling: the grid point with the best mean accuracy over object-grouped selection folds,
    then its leave-one-session-out CV (``cv_session``) and test scores (``by_scaling``). The
    chosen scaling (best ``cv_session``) is also scored on random and grouped folds and across
    orientations, and its test predictions are kept (``test_pred``, ``test_p``).
    """
    start = time.perf_counter()
    feats = {s: split_features(data, s) for s in b["scalings"]}
    scores, best_params = _grid_search(method, data, b, tcfg, feats, jobs)
    by_scaling, test_preds = _session_scores(method, data, b, tcfg, feats, best_params, jobs)
    scaling = max(b["scalings"], key=lambda s: by_scaling[s]["cv_session"])
    params = best_params[scaling]
    out: dict[str, Any] = {"scaling": scaling, "params": params, "selection": scores}
    reported, cross = _reported(method, data, b, tcfg, feats[scaling], scaling, params, jobs)
    out.update(reported)
    out["cv_session"] = by_scaling[scaling]["cv_session"]
    out["cv_session_folds"] = by_scaling[scaling]["cv_session_folds"]
    out["test"] = by_scaling[scaling]["test"]
    out["by_scaling"] = by_scaling
    out["cross_orientation"] = cross
    pred, proba = test_preds[scaling]
    out["test_pred"] = pred.tolist()
    out["test_p"] = None if proba is None else [float(v) for v in proba]
    out["seconds"] = time.perf_counter() - start
    return out


def _grid_search(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    feats: Mapping[str, tuple[torch.Tensor, torch.Tensor]],
    jobs: int,
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Every scaling's grid points scored on object-grouped selection folds; each scaling's
    best point (ties: the first listed)."""
    labels = data.train_labels
    selection = folds_of(data, 1, tcfg.folds, int(b["selection_seed"]), "grouped")
    grid = [(s, p) for s in b["scalings"] for p in GRIDS[method]]
    tasks = [
        delayed(fit_predict)(
            method, p, s, tcfg.seed, feats[s][0][f.train_idx], labels[f.train_idx],
            feats[s][0][f.val_idx], trees=int(b["trees"]),
        )
        for s, p in grid
        for f in selection
    ]  # fmt: skip
    preds = Parallel(n_jobs=jobs)(tasks)
    scores = []
    for i, (s, p) in enumerate(grid):
        accs = [
            _accuracy(preds[i * len(selection) + j], labels[f.val_idx])
            for j, f in enumerate(selection)
        ]
        scores.append({"scaling": s, **p, "selection_acc": float(np.mean(accs))})
    best_params = {}
    for s in b["scalings"]:
        best = max(
            (i for i, (gs, _) in enumerate(grid) if gs == s),
            key=lambda i: (scores[i]["selection_acc"], -i),
        )
        best_params[s] = dict(grid[best][1])
    return scores, best_params


def _session_scores(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    feats: Mapping[str, tuple[torch.Tensor, torch.Tensor]],
    best_params: Mapping[str, dict[str, Any]],
    jobs: int,
) -> tuple[dict[str, Any], dict[str, tuple[np.ndarray, Any]]]:
    """Every scaling with its grid point: leave-one-session-out CV and the test fit."""
    seed, labels = tcfg.seed, data.train_labels
    sessions = folds_of(data, 1, tcfg.folds, seed, "session")
    tasks = []
    for s in b["scalings"]:
        x = feats[s][0]
        tasks += [
            delayed(fit_predict)(
                method, best_params[s], s, seed, x[f.train_idx], labels[f.train_idx],
                x[f.val_idx], trees=int(b["trees"]),
            )
            for f in sessions
        ]  # fmt: skip
        tasks.append(
            delayed(fit_predict)(
                method, best_params[s], s, seed, x, labels, feats[s][1], trees=int(b["trees"])
            )
        )
    preds = Parallel(n_jobs=jobs)(tasks)
    n_boot = int(b["bootstrap"])
    by_scaling, test_preds = {}, {}
    for i, s in enumerate(b["scalings"]):
        block = preds[i * (len(sessions) + 1) : (i + 1) * (len(sessions) + 1)]
        folds = [_accuracy(block[j], labels[f.val_idx]) for j, f in enumerate(sessions)]
        test_preds[s] = block[-1]
        by_scaling[s] = {
            "params": best_params[s],
            "cv_session": float(np.mean(folds)),
            "cv_session_folds": folds,
            "test": test_scores(
                data.test_labels, block[-1][0], data.test_orientations, data.test_objects,
                n_boot, seed,
            ),
        }  # fmt: skip
    return by_scaling, test_preds


def _reported(
    method: str,
    data: Data,
    b: Mapping[str, Any],
    tcfg: TrainConfig,
    feats: tuple[torch.Tensor, torch.Tensor],
    scaling: str,
    params: Mapping[str, Any],
    jobs: int,
) -> tuple[dict[str, Any], dict[str, float]]:
    """The reported random/grouped folds and the cross-orientation fits, the choice fixed."""
    seed, labels, rounds = tcfg.seed, data.train_labels, int(b["rounds"])
    x, x_test = feats
    reported = {
        "cv_random": folds_of(data, rounds, tcfg.folds, seed, "random"),
        "cv_grouped": folds_of(data, rounds, tcfg.folds, seed, "grouped"),
    }
    cross = cross_splits(data) if method in b["cross_orientation"] else []
    tasks = [
        delayed(fit_predict)(
            method,
            params,
            scaling,
            seed,
            x[f.train_idx],
            labels[f.train_idx],
            x[f.val_idx],
            trees=int(b["trees"]),
        )
        for folds in reported.values()
        for f in folds
    ]
    tasks += [
        delayed(fit_predict)(
            method, params, scaling, seed, x[tr], labels[tr], x_test[te], trees=int(b["trees"])
        )
        for _, tr, te in cross
    ]
    preds = Parallel(n_jobs=jobs)(tasks)
    out: dict[str, Any] = {}
    i = 0
    for name, folds in reported.items():
        accs = [_accuracy(preds[i + j], labels[f.val_idx]) for j, f in enumerate(folds)]
        out[name] = float(np.mean(accs))
        out[f"{name}_folds"] = accs
        if name == "cv_grouped":
            out["cv_grouped_pred"] = out_of_fold(
                folds, [preds[i + j][0] for j in range(len(folds))], len(labels)
            )
        i += len(folds)
    across = {
        o: _accuracy(preds[i + j], data.test_labels[te]) for j, (o, _, te) in enumerate(cross)
    }
    return out, across
