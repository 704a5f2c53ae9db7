"""Per-session calibration and leave-one-session-out validation, against plain numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactilegcn.data.graphs import load_graphs
from tactilegcn.training.folds import cv_folds
from tactilegcn.training.scaling import (
    MIN_SESSION_GRASPS,
    fit_scaler,
    grasp_features,
    needs_sessions,
    session_stats,
)


def by_hand(x: np.ndarray, sessions: np.ndarray) -> np.ndarray:
    """Each session minus its per-electrode mean, over its population SD (floored at 1)."""
    out = np.empty_like(x, dtype=float)
    for name in np.unique(sessions):
        rows = sessions == name
        mean, sd = x[rows].mean(0), np.maximum(x[rows].std(0), 1.0)
        out[rows] = (x[rows] - mean) / sd
    return out


def test_per_session_standardises_each_file_by_its_own_grasps(graph_root):
    train = load_graphs(0, "train", graph_root)
    x = train.readings.numpy().astype(float)
    sessions = np.asarray(train.sessions)
    assert sorted(set(sessions)) == ["palm_45", "palm_down", "palm_side"]
    assert (sessions == "palm_down").sum() == 1276  # one session per training file
    got = grasp_features(train.readings, "per_session", train.sessions).numpy()
    np.testing.assert_allclose(got, by_hand(x, sessions), rtol=0, atol=1e-4)
    for name in np.unique(sessions):  # every electrode of every session: mean 0, SD 1
        part = got[sessions == name]
        np.testing.assert_allclose(part.mean(0), 0, atol=1e-4)
        np.testing.assert_allclose(part.std(0), 1, atol=1e-3)
    # per_session_grasp: then every grasp's finger standardised over its 24 electrodes
    both = grasp_features(train.readings, "per_session_grasp", train.sessions).numpy()
    s = by_hand(x, sessions)
    hand = (s - s.mean(1, keepdims=True)) / np.maximum(s.std(1, keepdims=True), 1e-3)
    np.testing.assert_allclose(both, hand, rtol=0, atol=1e-4)
    # and the scaler then z-scores the features per finger
    shift, factor = fit_scaler(torch.from_numpy(got).float(), "per_session")
    np.testing.assert_allclose(shift, got.reshape(-1, 3).mean(0), atol=1e-5)


def test_a_session_is_the_same_with_its_statistics_given():
    rng = np.random.default_rng(0)
    readings = torch.from_numpy(rng.integers(1000, 3000, (30, 24, 3))).float()
    own = grasp_features(readings, "per_session", ["s"] * 30)
    given = grasp_features(readings, "per_session", calibration=session_stats(readings[:30]))
    torch.testing.assert_close(own, given)
    # statistics from another session's grasps give other features
    other = session_stats(readings[:10] + 500)
    assert not torch.allclose(grasp_features(readings, "per_session", calibration=other), own)


def test_session_scalings_refuse_what_they_cannot_calibrate():
    readings = torch.zeros(20, 24, 3)
    assert needs_sessions("per_session") and not needs_sessions("per_grasp")
    with pytest.raises(ValueError, match="recording session"):
        grasp_features(readings, "per_session_grasp")
    with pytest.raises(ValueError, match="at least 10 grasps, got 9"):
        grasp_features(readings, "per_session", ["a"] * 11 + ["b"] * 9)
    with pytest.raises(ValueError, match="at least 10 grasps, got 9"):
        session_stats(readings[:9])
    assert MIN_SESSION_GRASPS == 10
    # the other scalings take no sessions and ignore them
    torch.testing.assert_close(grasp_features(readings, "zscore", ["a"] * 20), readings)


def test_session_folds_leave_one_training_file_out(graph_root):
    train = load_graphs(0, "train", graph_root)
    sessions = np.asarray(train.sessions)
    labels = train.labels.numpy()
    folds = cv_folds(labels, 2, 5, 0, method="session", sessions=sessions)
    # one fold per file whatever train.folds says, the same splits in every round
    assert [(f.round, f.fold) for f in folds] == [(r, f) for r in range(2) for f in range(3)]
    for f in folds:
        held = set(sessions[f.val_idx])
        assert len(held) == 1 and held.isdisjoint(sessions[f.train_idx])
        assert len(f.val_idx) + len(f.train_idx) == len(labels)
    sizes = [len(f.val_idx) for f in folds[:3]]
    assert sizes == [1276, 1273, 2133]  # palm_down, palm_side, palm_45 (the files' rows)
    for a, b in zip(folds[:3], folds[3:], strict=True):
        np.testing.assert_array_equal(a.val_idx, b.val_idx)
    with pytest.raises(ValueError, match="recording session per sample"):
        cv_folds(labels, 1, 5, 0, method="session")


def test_session_cv_sizes_a_stack_by_the_training_files(project_params):
    from tactilegcn.experiments.stack_groups import members_of

    conf = {**project_params, "train": {**project_params["train"], "rounds": 2}}
    assert members_of(conf) == 2 * project_params["train"]["folds"]
    conf["train"]["cv"] = "session"
    assert members_of(conf) == 2 * 3


def test_a_per_session_model_needs_the_sessions_it_scores(graph_root):
    from dataclasses import replace
    from pathlib import Path

    import yaml

    from tactilegcn.config.views import run_config
    from tactilegcn.training.cv import fit_members

    params = yaml.safe_load((Path(__file__).parents[1] / "params.yaml").read_text())
    setup = run_config(params)
    train = load_graphs(0, "train", graph_root)
    test = load_graphs(0, "test", graph_root)
    idx = torch.arange(0, len(train), 7)
    fitted = fit_members(
        train, [idx], [idx], setup.model, replace(setup.train, scaling="per_session", epochs=1),
        torch.device("cpu"),
    )  # fmt: skip
    with pytest.raises(ValueError, match="recording session"):
        fitted.log_proba(test.readings)
    by_session = fitted.log_proba(test.readings, test.sessions)
    side = np.asarray(test.sessions) == "palm_side"
    alone = fitted.log_proba(test.readings[side], calibration=session_stats(test.readings[side]))
    torch.testing.assert_close(by_session[:, torch.from_numpy(side)], alone)
