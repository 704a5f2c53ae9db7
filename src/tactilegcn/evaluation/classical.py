"""The classical baselines (scikit-learn on the 72 flattened, scaled readings of a grasp).

Each method's hyper-parameters and scaling are chosen on object-grouped folds of the training
objects (:data:`GRIDS` x ``baselines.scalings``); then, with that choice fixed, it is scored on
the reported folds, on the test sets and across orientations (:func:`run_classical`).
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
from tactilegcn.training.scaling import apply_scaler, check_method, fit_scaler, grasp_features

CLASSICAL = ("logreg", "svm_rbf", "random_forest", "hist_gb", "mlp")
# Small hyper-parameter grids (each point also crossed with every baselines.scalings entry).
GRIDS: Mapping[str, tuple[dict[str, Any], ...]] = {
    "logreg": tuple({"C": c} for c in (0.001, 0.01, 0.1, 1.0, 10.0)),
    "svm_rbf": tuple({"C": c} for c in (0.1, 1.0, 10.0)),
    "random_forest": tuple({"min_samples_leaf": m} for m in (1, 5)),
    "hist_gb": tuple({"max_leaf_nodes": n} for n in (15, 31)),
    "mlp": tuple({"alpha": a} for a in (1e-4, 1e-2)),
}


def make_estimator(method: str, params: Mapping[str, Any], seed: int) -> Any:
    """A fresh scikit-learn estimator of ``method`` with the grid point ``params``."""
    if method == "logreg":
        return LogisticRegression(C=float(params["C"]), max_iter=5000)
    if method == "svm_rbf":
        return SVC(C=float(params["C"]), kernel="rbf", gamma="scale")
    if method == "random_forest":
        return RandomForestClassifier(
            n_estimators=200,
            min_samples_leaf=int(params["min_samples_leaf"]),
            n_jobs=1,
            random_state=seed,
        )
    if method == "hist_gb":
        return HistGradientBoostingClassifier(
            max_leaf_nodes=int(params["max_leaf_nodes"]), max_iter=200, random_state=seed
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


def flat_features(
    train_readings: torch.Tensor, eval_readings: torch.Tensor, scaling: str
) -> tuple[np.ndarray, np.ndarray]:
    """Scale with statistics of ``train_readings`` only; both as [N, 72] (ff 1..24, mf, th)."""
    check_method(scaling)
    train_f = grasp_features(train_readings, scaling)
    scaler = fit_scaler(train_f, scaling)
    eval_f = grasp_features(eval_readings, scaling)

    def flat(x: torch.Tensor) -> np.ndarray:
        return apply_scaler(x, scaler).permute(0, 2, 1).reshape(len(x), -1).double().numpy()

    return flat(train_f), flat(eval_f)


def fit_predict(
    method: str,
    params: Mapping[str, Any],
    scaling: str,
    seed: int,
    train_readings: torch.Tensor,
    train_labels: np.ndarray,
    eval_readings: torch.Tensor,
) -> np.ndarray:
    """Train a classical model on the training part, predict the evaluation part."""
    x_train, x_eval = flat_features(train_readings, eval_readings, scaling)
    model = make_estimator(method, params, seed)
    model.fit(x_train, train_labels)
    return np.asarray(model.predict(x_eval), dtype=np.int64)


def run_classical(
    method: str, data: Data, b: Mapping[str, Any], tcfg: TrainConfig, jobs: int
) -> dict[str, Any]:
    """One classical method (``b``: ``pipeline.baselines``): selection, folds, test, cross."""
    seed, n_folds = tcfg.seed, tcfg.folds
    readings, labels = data.train_readings, data.train_labels
    start = time.perf_counter()
    selection = folds_of(data, 1, n_folds, int(b["selection_seed"]), "grouped")
    grid = [(s, p) for s in b["scalings"] for p in GRIDS[method]]
    tasks = [
        delayed(fit_predict)(
            method, p, s, seed, readings[f.train_idx], labels[f.train_idx], readings[f.val_idx]
        )
        for s, p in grid
        for f in selection
    ]
    preds = Parallel(n_jobs=jobs)(tasks)
    scores = []
    for i, (s, p) in enumerate(grid):
        accs = [
            float((preds[i * len(selection) + j] == labels[f.val_idx]).mean())
            for j, f in enumerate(selection)
        ]
        scores.append({"scaling": s, **p, "selection_acc": float(np.mean(accs))})
    best = max(range(len(grid)), key=lambda i: (scores[i]["selection_acc"], -i))
    scaling, params = grid[best]
    # the reported folds and the test fit, with the choice fixed
    rounds = int(b["rounds"])
    reported = {
        "cv_random": folds_of(data, rounds, n_folds, seed, "random"),
        "cv_grouped": folds_of(data, rounds, n_folds, seed, "grouped"),
    }
    cross = cross_splits(data) if method in b["cross_orientation"] else []
    tasks = [
        delayed(fit_predict)(
            method,
            params,
            scaling,
            seed,
            readings[f.train_idx],
            labels[f.train_idx],
            readings[f.val_idx],
        )
        for folds in reported.values()
        for f in folds
    ]
    tasks.append(
        delayed(fit_predict)(method, params, scaling, seed, readings, labels, data.test_readings)
    )
    tasks += [
        delayed(fit_predict)(
            method, params, scaling, seed, readings[tr], labels[tr], data.test_readings[te]
        )
        for _, tr, te in cross
    ]
    preds = Parallel(n_jobs=jobs)(tasks)
    out: dict[str, Any] = {"scaling": scaling, "params": dict(params), "selection": scores}
    i = 0
    for name, folds in reported.items():
        accs = [float((preds[i + j] == labels[f.val_idx]).mean()) for j, f in enumerate(folds)]
        out[name] = float(np.mean(accs))
        out[f"{name}_folds"] = accs
        i += len(folds)
    test_pred = preds[i]
    out["test"] = test_scores(
        data.test_labels,
        test_pred,
        data.test_orientations,
        data.test_objects,
        int(b["bootstrap"]),
        seed,
    )
    out["cross_orientation"] = {
        o: float((preds[i + 1 + j] == data.test_labels[te]).mean())
        for j, (o, _, te) in enumerate(cross)
    }
    out["seconds"] = time.perf_counter() - start
    return out
