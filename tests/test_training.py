"""End-to-end training of one configuration and its MLflow run."""

from __future__ import annotations

import mlflow
import pytest

from tactilegcn.config.compose import compose_config
from tactilegcn.experiments.configuration import train


@pytest.fixture
def ci_config(repo_root, graph_root, tmp_path):
    def make(*overrides: str) -> dict:
        return compose_config(
            repo_root / "conf",
            [
                "train=ci",
                f"graph.root={graph_root}",
                f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
                f"tracking.artifact_root={tmp_path}/mlruns",
                *overrides,
            ],
        )

    return make


@pytest.mark.slow
def test_ci_profile_learns_and_logs_run(ci_config, tmp_path, monkeypatch):
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    cfg = ci_config()
    assert cfg["model"]["depth"] == 5 and cfg["graph"]["k"] == 0
    summary = train(cfg)
    # measured 0.81-0.82 on this profile (chance is 0.50): proves the pipeline trains for real
    assert summary["val/acc_final"] >= 0.78
    assert summary["val/acc_best_epoch"] >= summary["val/acc_final"]
    assert summary["val/acc_final_std"] == 0.0  # one round

    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    runs = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")
    assert len(runs) == 1
    run = runs[0]
    m, p, t = run.data.metrics, run.data.params, run.data.tags
    assert m["model.depth"] == 5 and m["graph.k"] == 0
    assert m["val/acc_final"] == pytest.approx(summary["val/acc_final"])
    assert p["train.profile"] == "ci" and p["model.depth"] == "5" and p["train.epochs"] == "12"
    assert t["tactilegcn.profile"] == "ci" and t["model.widths"] == "8-8-16-16-32"
    assert len(t["data.sha256.bts3v2_palm_45.csv"]) == 64
    # MLflow's own provenance: the Source column and the Dataset column
    assert t["mlflow.source.name"] == "train.py" and len(t["mlflow.source.git.commit"]) == 40
    assert "git.commit" not in t
    client = mlflow.MlflowClient()
    inputs = client.get_run(run.info.run_id).inputs.dataset_inputs
    assert sorted((i.dataset.name, i.dataset.digest) for i in inputs) == [
        ("bts3v2_palm_45.csv", t["data.sha256.bts3v2_palm_45.csv"][:32]),
        ("bts3v2_palm_down.csv", t["data.sha256.bts3v2_palm_down.csv"][:32]),
        ("bts3v2_palm_side.csv", t["data.sha256.bts3v2_palm_side.csv"][:32]),
    ]
    assert {tag.value for i in inputs for tag in i.tags} == {"training"}
    assert len(client.get_metric_history(run.info.run_id, "val/acc")) == 12
    # per-fold curves are a table artifact, not 2 metric charts per fold-model
    assert not any(key.startswith("fold/") for key in m)
    assert m["val/collapsed"] == 0 and m["val/members"] == 5
    assert p["train.cv"] == "random" and p["train.init"] == "kaiming"
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert arts == {"config.yaml", "folds.csv", "fold_curves.csv", "learning_curve.png"}
    import pandas as pd

    curves = pd.read_csv(
        client.download_artifacts(run.info.run_id, "fold_curves.csv", str(tmp_path))
    )
    assert len(curves) == 5 * 12 and set(curves["fold"]) == set(range(5))
    means = curves.groupby("epoch")["val_acc"].mean().to_numpy()
    history = client.get_metric_history(run.info.run_id, "val/acc")
    assert means == pytest.approx([h.value for h in sorted(history, key=lambda h: h.step)])

    folds = pd.read_csv(client.download_artifacts(run.info.run_id, "folds.csv", str(tmp_path)))
    assert len(folds) == 5 and folds["n_val"].sum() == 4682
    assert folds["val_acc_final"].mean() == pytest.approx(summary["val/acc_final"], abs=1e-6)
    assert not folds["collapsed"].any()
    assert (folds["val_acc_final"] > folds["val_majority_rate"] + 0.02).all()
    assert folds["val_slip_predicted_final"].between(0.05, 0.95).all()


def test_same_params_same_numbers(ci_config, monkeypatch):
    monkeypatch.setenv("CI", "true")
    cfg = ci_config("train.epochs=2", "graph.k=3", "model.depth=2")
    first, second = train(cfg), train(cfg)
    first.pop("time/train_s"), second.pop("time/train_s")
    assert first == second


def test_grouped_cv_runs_and_is_logged(ci_config, tmp_path, monkeypatch, graph_root):
    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    summary = train(ci_config("train.cv=grouped", "train.epochs=2"))
    assert 0.5 < summary["val/acc_final"] <= 1.0
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/mlflow.db")
    run = mlflow.search_runs(experiment_names=["tactilegcn"], output_format="list")[0]
    assert run.data.params["train.cv"] == "grouped"
    import pandas as pd

    from tactilegcn.data.graphs import load_graphs

    objects = pd.Series(load_graphs(0, "train", graph_root).objects)
    client = mlflow.MlflowClient()
    folds = pd.read_csv(client.download_artifacts(run.info.run_id, "folds.csv", str(tmp_path)))
    assert folds["n_val"].sum() == len(objects) == 4682
    assert objects.nunique() == 41  # the paper's 41 training objects, in all three files


@pytest.mark.slow
def test_dead_network_is_counted_as_collapsed(ci_config, monkeypatch):
    # The failure this project had, made certain: a huge learning rate on raw readings
    # (thousands of counts) kills every ReLU network at once, and every one must be counted.
    monkeypatch.setenv("CI", "true")
    cfg = ci_config("train.scaling=none", "train.lr=1.0", "train.lr_schedule=constant",
                    "train.warmup_epochs=0", "train.epochs=2", "train.init=glorot")  # fmt: skip
    summary = train(cfg)
    assert summary["val/collapsed"] == 5
    assert summary["val/acc_final"] < 0.56
