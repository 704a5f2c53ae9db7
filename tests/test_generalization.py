"""The generalization stage: test metrics, and test data never influencing training."""

from __future__ import annotations

import json

import mlflow
import numpy as np
import pytest
import torch

import tactilegcn.evaluation.generalization as generalization
from tactilegcn.config.compose import compose_config
from tactilegcn.evaluation.generalization import generalize
from tactilegcn.evaluation.scoring import score


def test_score_against_hand_counts():
    y_true = np.array([0, 0, 0, 1, 1, 1, 1])
    y_pred = np.array([0, 1, 0, 1, 1, 0, 1])
    s = score(y_true, y_pred)
    # slip (1) is positive: tp 3, fp 1, fn 1, tn 2
    assert s["confusion"] == [[2, 1], [1, 3]]
    assert s["acc"] == pytest.approx(5 / 7)
    assert s["precision"] == pytest.approx(3 / 4) and s["recall"] == pytest.approx(3 / 4)
    assert s["f1"] == pytest.approx(3 / 4)


@pytest.fixture
def gen_config(repo_root, graph_root, tmp_path):
    return compose_config(
        repo_root / "conf",
        [
            "train=ci",
            "train.epochs=2",
            "train.rounds=2",
            f"graph.root={graph_root}",
            f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
            f"tracking.artifact_root={tmp_path}/mlruns",
            f"pipeline.results_dir={tmp_path}/results",
        ],
    )


def loss_curve(run_id: str) -> list[float]:
    return [m.value for m in mlflow.MlflowClient().get_metric_history(run_id, "train/loss")]


def test_generalize_scores_each_test_set(gen_config, tmp_path, monkeypatch):
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    payload = generalize(gen_config)
    written = json.loads((tmp_path / "results" / "generalization" / "metrics.json").read_text())
    assert written["run_id"] == payload["run_id"] and written["models"] == 2
    sizes = {"palm_down": 316, "palm_side": 322, "palm_45": 511, "all": 1149}
    for group, n in sizes.items():
        entry = payload["test"][group]
        assert entry["n"] == n
        for cm in entry["confusion_per_model"]:
            cm = np.array(cm)
            assert cm.sum() == n
            assert (
                cm[1].sum()
                == {"palm_down": 163, "palm_side": 165, "palm_45": 261, "all": 589}[group]
            )  # true slips, from the paper's table
        accs = [np.trace(np.array(cm)) / n for cm in entry["confusion_per_model"]]
        assert entry["acc"] == pytest.approx(np.mean(accs))
    run = mlflow.MlflowClient().get_run(payload["run_id"])
    assert run.data.tags["tactilegcn.kind"] == "generalization"
    assert run.data.metrics["test/palm_45/f1"] == pytest.approx(payload["test"]["palm_45"]["f1"])
    assert len(loss_curve(payload["run_id"])) == 2


def test_test_data_does_not_influence_training(gen_config, monkeypatch):
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    first = generalize(gen_config)
    real_load = generalization.load_graphs

    def scrambled(k, split, root):
        ds = real_load(k, split, root)
        if split == "test":  # different test readings and labels
            gen = torch.Generator().manual_seed(5)
            ds._payload["x"] = ds.readings[torch.randperm(len(ds), generator=gen)]
        return ds

    monkeypatch.setattr(generalization, "load_graphs", scrambled)
    second = generalize(gen_config)
    assert loss_curve(first["run_id"]) == loss_curve(second["run_id"])
    assert (
        first["test"]["all"]["confusion_per_model"] != second["test"]["all"]["confusion_per_model"]
    )
