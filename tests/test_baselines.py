"""The baselines stage: features as the CSVs have them, a second implementation, its runs."""

from __future__ import annotations

import copy
import json

import numpy as np
import pandas as pd
import pytest
import torch

from tactilegcn.config.views import ConfigError
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation import baseline_data, baselines, classical, gcn_baselines, scoring
from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.report.collect import load_results
from tactilegcn.report.frames import baselines_frame

FINGERS = ("ff", "mf", "th")
COLUMNS = [f"{f}_biotac_{i}" for f in FINGERS for i in range(1, 25)]
TRAIN_FILES = ("bts3v2_palm_down.csv", "bts3v2_palm_side.csv", "bts3v2_palm_45.csv")
TEST_FILES = tuple(f.replace(".csv", "_test.csv") for f in TRAIN_FILES)


def read_csvs(raw_dir, names):
    frames = [pd.read_csv(raw_dir / n).assign(file=n) for n in names]
    return pd.concat(frames, ignore_index=True)


def per_grasp_by_hand(x: np.ndarray, train: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-grasp per-finger standardisation, then per-finger z-score fitted on ``train``."""

    def grasp(a):
        blocks = []
        for f in range(3):
            b = a[:, 24 * f : 24 * (f + 1)].astype(float)
            sd = np.maximum(b.std(1, keepdims=True), 1.0)
            blocks.append((b - b.mean(1, keepdims=True)) / sd)
        return blocks

    tr, ev = grasp(train), grasp(x)
    out_tr, out_ev = [], []
    for f in range(3):
        mu, sd = tr[f].mean(), tr[f].std(ddof=1)
        out_tr.append((tr[f] - mu) / sd)
        out_ev.append((ev[f] - mu) / sd)
    return np.hstack(out_tr), np.hstack(out_ev)


def test_flat_features_are_the_csv_columns(raw_dir, graph_root):
    csv = read_csvs(raw_dir, TRAIN_FILES)
    data = baseline_data.load_data(graph_root)
    raw, _ = classical.flat_features(data.train_readings, data.test_readings, "none")
    assert raw.shape == (len(csv), 72)
    np.testing.assert_array_equal(raw, csv[COLUMNS].to_numpy(dtype=float))
    # z-score: one mean and std per finger over its 24 electrodes and all training grasps
    z, _ = classical.flat_features(data.train_readings, data.test_readings, "zscore")
    thumb = csv[COLUMNS[48:]].to_numpy(dtype=float)
    np.testing.assert_allclose(
        z[:, 48:], (thumb - thumb.mean()) / thumb.std(ddof=1), rtol=0, atol=1e-4
    )


def test_logreg_is_reproduced_by_plain_scikit_learn_on_the_csvs(raw_dir, graph_root):
    from sklearn.linear_model import LogisticRegression

    train, test = read_csvs(raw_dir, TRAIN_FILES), read_csvs(raw_dir, TEST_FILES)
    x_tr, x_te = per_grasp_by_hand(test[COLUMNS].to_numpy(), train[COLUMNS].to_numpy())
    hand = LogisticRegression(C=1.0, max_iter=5000).fit(x_tr, train["slipped"])
    hand_pred = hand.predict(x_te)

    data = baseline_data.load_data(graph_root)
    train_f, test_f = classical.split_features(data, "per_grasp")
    pred, proba = classical.fit_predict(
        "logreg", {"C": 1.0}, "per_grasp", 0, train_f, data.train_labels, test_f, trees=200
    )
    hand_proba = hand.predict_proba(x_te)[:, 1]
    # lbfgs stops at its tolerance (1e-4), so features equal to ~1e-6 (float32 graphs against
    # float64 CSVs) give probabilities equal to ~0.01 (0.009 seen); labels may differ only where
    # the probability is that close to the threshold (7 of 1149 grasps on one CPU, <= 3 on another)
    np.testing.assert_allclose(proba, hand_proba, atol=0.02)
    np.testing.assert_array_equal(data.test_labels, test["slipped"].to_numpy())
    flipped = pred != hand_pred
    assert (np.abs(hand_proba[flipped] - 0.5) < 0.02).all(), hand_proba[flipped]
    assert flipped.sum() <= 0.01 * len(pred), int(flipped.sum())
    assert 0.6 < (pred == data.test_labels).mean() < 0.95


def test_bootstrap_intervals_match_a_loop_over_resamples():
    from sklearn.metrics import f1_score, precision_score, recall_score

    rng = np.random.default_rng(3)
    y = rng.integers(0, 2, 80)
    pred = np.where(rng.random(80) < 0.75, y, 1 - y)
    ci = scoring.bootstrap_ci(y, pred, n_boot=300, seed=11)
    idx = np.random.default_rng(11).integers(0, 80, size=(300, 80))
    by_loop = {"acc": [], "precision": [], "recall": [], "f1": []}
    for row in idx:
        t, p = y[row], pred[row]
        by_loop["acc"].append((t == p).mean())
        by_loop["precision"].append(precision_score(t, p, zero_division=0))
        by_loop["recall"].append(recall_score(t, p, zero_division=0))
        by_loop["f1"].append(f1_score(t, p, zero_division=0))
    for key, values in by_loop.items():
        np.testing.assert_allclose(ci[key], np.percentile(values, [2.5, 97.5]), atol=1e-12)
    # a perfect predictor has a degenerate interval at 1
    assert scoring.bootstrap_ci(y, y, 50, 0)["acc"] == [1.0, 1.0]


def test_no_edges_ablation_propagates_nothing(graph_root):
    edges = gcn_baselines.gcn_edge_index(None, graph_root)
    assert edges.shape == (2, 0)
    torch.testing.assert_close(normalized_adjacency(edges, 24), torch.eye(24))
    assert torch.equal(
        gcn_baselines.gcn_edge_index(0, graph_root), load_graphs(0, "train", graph_root).edge_index
    )


def test_bad_config_names_the_field(project_params):
    b = copy.deepcopy(project_params["pipeline"]["baselines"])
    families = baselines.family_configs(project_params)
    assert set(families) == {"gin", "sage", "cheb", "resgcn", "tactile_cnn"}
    baselines.check_config(b, families)  # the committed config passes
    with pytest.raises(ConfigError, match="pipeline.baselines.methods"):
        baselines.check_config({**b, "methods": ["logreg", "xgboost"]}, families)
    with pytest.raises(ConfigError, match=r"unknown \['gin'\]"):  # a family needs its config
        baselines.check_config({**b, "methods": ["logreg", "gin"], "cross_orientation": []})
    with pytest.raises(ConfigError, match="pipeline.baselines.scalings"):
        baselines.check_config({**b, "scalings": ["zscore", "robust"]}, families)
    with pytest.raises(ConfigError, match="pipeline.baselines.family_scalings"):
        baselines.check_config({**b, "family_scalings": ["robust"]}, families)
    with pytest.raises(ConfigError, match="cross_orientation"):
        baselines.check_config({**b, "methods": ["logreg"], "cross_orientation": ["gcn"]})
    for trees in (0, 2.5, "200", True):
        with pytest.raises(ConfigError, match=r"pipeline.baselines.trees: .* got "):
            baselines.check_config({**b, "trees": trees}, families)
    params = copy.deepcopy(project_params)
    params["models"]["gin"]["epsilon"] = 0.1  # a misspelt option of a family: named
    with pytest.raises(ConfigError, match=r"takes no argument\(s\) \['epsilon'\]"):
        baselines.check_config(b, baselines.family_configs(params))


@pytest.mark.slow
def test_stage_logs_one_run_per_method_and_writes_six_keys(
    project_params, raw_dir, graph_root, tmp_path
):
    import mlflow

    params = copy.deepcopy(project_params)
    params["data"]["raw_dir"] = str(raw_dir)
    params["graph"]["root"] = str(graph_root)
    params["train"].update(epochs=2, rounds=2, profile="ci", threads=0)
    params["tracking"].update(
        uri=f"sqlite:///{tmp_path}/mlflow.db", artifact_root=str(tmp_path / "mlruns")
    )
    params["pipeline"]["results_dir"] = str(tmp_path / "results")
    params["pipeline"]["baselines"].update(
        methods=["logreg", "gcn_no_edges", "gcn", "sage"],
        cross_orientation=["logreg", "gcn"],
        bootstrap=100,
        scalings=["zscore", "per_session"],  # two of the four: a choice still to make, in half
        seeds=2,  # the time (the committed config's 5 seeds are counted the same way)
    )
    details = baselines.baselines_stage(params)

    metrics = json.loads((tmp_path / "results" / "baselines" / "metrics.json").read_text())
    assert list(metrics) == ["logreg", "gcn_no_edges", "gcn", "sage"]
    for method, entry in metrics.items():
        scalings = ["zscore", "per_session"]
        if method == "sage":  # a model family: its own scaling list
            scalings = params["pipeline"]["baselines"]["family_scalings"]
        assert set(entry) == {*baselines.METRIC_KEYS, "scaling", "by_scaling"}
        assert all(0.0 <= entry[k] <= 1.0 for k in baselines.METRIC_KEYS)
        # every scaling evaluated; the reported one has the best leave-one-session-out CV
        assert list(entry["by_scaling"]) == scalings
        best = max(scalings, key=lambda s: entry["by_scaling"][s]["cv_session"])
        assert entry["scaling"] == best
        assert entry["cv_session"] == entry["by_scaling"][best]["cv_session"]
        assert entry["test_all"] == entry["by_scaling"][best]["test_all"]
    gcn = details["methods"]["gcn"]
    # baselines.rounds (1) x 5 folds, random and grouped, and cross_seeds (2) models for each
    # of the three cross-orientation splits; per scaling 3 session folds and 2 test seeds
    assert gcn["members"] == 5 + 5 + 3 * 2 + 2 * (3 + 2)
    sage = details["methods"]["sage"]  # the family: no cross-orientation models, 2 scalings
    assert sage["members"] == 5 + 5 + 2 * (3 + 2) and sage["k"] == 0
    assert sage["model"]["target"] == "tactilegcn.models.sage.GraphSAGE"
    assert len(gcn["test_per_model"]["all"]) == 2  # one per seed
    assert len(gcn["cv_session_folds"]) == 3
    # the per-grasp predictions: each method's test accuracy per orientation
    frame = pd.read_csv(tmp_path / "results" / "baselines" / "test_predictions.csv")
    assert len(frame) == 1149 and "p:logreg" in frame and "pred:gcn" in frame
    for method, entry in metrics.items():
        for group in ("palm_down", "palm_side", "palm_45"):
            part = frame[frame.orientation == group]
            acc = (part[f"pred:{method}"] == part.slipped).mean()
            assert acc == pytest.approx(entry[f"test_{group}"])
    # grouped CV's out-of-fold predictions: per fold, the accuracy the stage reported
    oof = pd.read_csv(tmp_path / "results" / "baselines" / "cv_grouped_predictions.csv")
    data = baseline_data.load_data(params["graph"]["root"])
    assert len(oof) == len(data.train_labels) and (oof.slipped == data.train_labels).all()
    folds = baseline_data.folds_of(
        data, 1, params["train"]["folds"], params["train"]["seed"], "grouped"
    )
    for method in metrics:
        accs = [
            (oof[f"pred:{method}"].to_numpy()[f.val_idx] == data.train_labels[f.val_idx]).mean()
            for f in folds
        ]
        assert accs == pytest.approx(details["methods"][method]["cv_grouped_folds"])
    assert set(gcn["cross_orientation"]) == {"palm_down", "palm_side", "palm_45"}
    assert gcn["test"]["all"]["n"] == 1149
    assert sum(map(sum, gcn["test"]["all"]["confusion"])) == 1149

    client = mlflow.MlflowClient(params["tracking"]["uri"])
    loaded = load_results(client, tmp_path / "results")
    assert loaded is not None and set(loaded.run_ids) == set(metrics)
    for method, run_id in loaded.run_ids.items():
        run = client.get_run(run_id)
        assert run.data.tags["tactilegcn.kind"] == "baseline"
        assert run.data.tags["mlflow.parentRunId"] == loaded.parent_run_id
        assert run.data.params["method"] == method
        assert run.data.metrics["test/all/acc"] == pytest.approx(metrics[method]["test_all"])
        lo, hi = run.data.metrics["test/all/acc_ci_low"], run.data.metrics["test/all/acc_ci_high"]
        assert lo <= metrics[method]["test_all"] <= hi
    frame = baselines_frame(loaded)
    assert list(frame["method"])[:3] == ["logreg", "gcn_no_edges", "gcn"]


def test_report_names_a_missing_baselines_run(tmp_path, project_params):
    import mlflow

    from tactilegcn.tracking.summaries import MissingRunError, write_json

    write_json(tmp_path / "baselines" / "runs.json", {"parent_run_id": "0" * 32, "run_ids": {}})
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    with pytest.raises(MissingRunError, match="0" * 32):
        load_results(client, tmp_path)
    assert load_results(client, tmp_path / "nowhere") is None
