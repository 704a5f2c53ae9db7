"""Recipe-search summaries: ranking by hand, summaries written from a real MLflow store, the
winner as Hydra overrides (also through the CLI)."""

from __future__ import annotations

import json
import subprocess
import sys

import mlflow
import pytest

from tactilegcn.experiments.trials import (
    RECIPE_KEYS,
    rank_recipes,
    read_trials,
    winner,
    winner_overrides,
    write_trials_summary,
)
from tactilegcn.tracking.summaries import MissingRunError

BASE = {
    "scaling": "zscore",
    "lr": 0.003,
    "batch_size": 64,
    "lr_schedule": "cosine",
    "warmup_epochs": 2,
    "weight_decay": 0.0005,
    "init": "kaiming",
    "grad_clip": None,
}


def row(depth, acc, collapsed=0, train_s=50.0, **recipe):
    return {"depth": depth, "k": 0, "acc_final": acc, "collapsed": collapsed, "members": 5,
            "train_s": train_s, **BASE, **recipe}  # fmt: skip


def test_rank_recipes_by_hand():
    rows = [
        row(5, 0.90, lr=0.01), row(10, 0.50, collapsed=5, lr=0.01),  # best depth 5, dead at 10
        row(5, 0.86), row(10, 0.84),  # mean 0.85
        row(5, 0.88, init="glorot"), row(10, 0.80, init="glorot"),  # mean 0.84
        row(5, 0.83, scaling="none"), row(10, 0.87, scaling="none"),  # mean 0.85, worse worst
    ]  # fmt: skip
    ranked = rank_recipes(rows)
    assert [r["rank"] for r in ranked] == [1, 2, 3, 4]
    order = [(r["scaling"], r["lr"], r["init"]) for r in ranked]
    assert order == [
        ("zscore", 0.003, "kaiming"),  # 0.85, worst 0.84
        ("none", 0.003, "kaiming"),  # 0.85, worst 0.83
        ("zscore", 0.003, "glorot"),  # 0.84
        ("zscore", 0.01, "kaiming"),  # collapsed: last despite 0.70 > nothing
    ]
    assert ranked[0]["score"] == pytest.approx(0.85) and ranked[0]["eligible"]
    assert ranked[0]["train_s"] == 100.0
    assert ranked[0]["acc_final_d5_k0"] == 0.86 and ranked[0]["acc_final_d10_k0"] == 0.84
    assert ranked[0]["probes"] == "d5/k0 d10/k0" and ranked[0]["runs"] == 2
    assert ranked[-1]["collapsed"] == 5 and not ranked[-1]["eligible"]
    assert not ranked[-1]["trained"] and ranked[-1]["within_budget"]
    assert ranked[0]["recipe"] == "zscore lr=0.003 b64 cosine wu=2 wd=0.0005 kaiming"


@pytest.fixture
def search_store(tmp_path, monkeypatch):
    """A tmp MLflow store with a parent sweep run and four child runs (two recipes x 2 depths)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    exp = client.create_experiment("tactilegcn", artifact_location=(tmp_path / "art").as_uri())
    parent = client.create_run(exp, tags={"tactilegcn.kind": "sweep"}).info.run_id
    accs = {
        ("zscore", 5): 0.80,
        ("zscore", 10): 0.78,
        ("per_grasp", 5): 0.83,
        ("per_grasp", 10): 0.81,
    }
    for (scaling, depth), acc in accs.items():
        run = client.create_run(exp, tags={"mlflow.parentRunId": parent}).info.run_id
        params = {f"train.{k}": str(v) for k, v in {**BASE, "scaling": scaling}.items()}
        params |= {"train.cv": "grouped", "train.rounds": "1", "train.folds": "5",
                   "train.epochs": "3", "train.seed": "1000"}  # fmt: skip
        for key, value in params.items():
            client.log_param(run, key, value)
        for key, value in {"model.depth": depth, "graph.k": 0, "val/acc_final": acc,
                           "val/acc_best_epoch": acc + 0.01, "val/collapsed": 0,
                           "val/members": 5, "time/train_s": 1.5}.items():  # fmt: skip
            client.log_metric(run, key, value)
        for epoch in (1, 2, 3):
            client.log_metric(run, "val/acc", acc - 0.1 / epoch, step=epoch)
            client.log_metric(run, "train/loss", 0.5 / epoch, step=epoch)
        client.set_terminated(run)  # summaries take FINISHED runs only
    return client, parent


def test_summary_from_mlflow_and_winner(search_store, tmp_path):
    client, parent = search_store
    out = tmp_path / "a"
    payload = write_trials_summary(client, parent, "recipe_search_a", "recipe_search", out)
    assert payload["runs"] == 4 and payload["recipes"] == 2
    assert payload["best"]["scaling"] == "per_grasp"
    assert payload["best"]["score"] == pytest.approx(0.82)
    assert json.loads((out / "metrics.json").read_text()) == payload
    trials = read_trials([out])
    assert len(trials) == 4
    assert {t["grad_clip"] for t in trials} == {None}  # "None" in MLflow, null again here
    assert {t["lr"] for t in trials} == {0.003} and {t["cv"] for t in trials} == {"grouped"}
    assert winner([out])["scaling"] == "per_grasp"
    assert winner_overrides([out], ["scaling", "lr", "grad_clip"]) == [
        "train.scaling=per_grasp",
        "train.lr=0.003",
        "train.grad_clip=null",
    ]
    import pandas as pd

    curves = pd.read_csv(out / "curves.csv")
    assert len(curves) == 12 and set(curves["epoch"]) == {1, 2, 3}
    # the CLI prints the same overrides (what the recipe_search stage splices into stage B)
    cli = subprocess.run(
        [sys.executable, "-m", "tactilegcn.cli", "recipe-winner", str(out), "--keys", "scaling",
         "init"], capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert cli.stdout.split() == ["train.scaling=per_grasp", "train.init=kaiming"]
    bad = subprocess.run(
        [sys.executable, "-m", "tactilegcn.cli", "recipe-winner", str(out), "--keys", "depth"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 1 and "not recipe keys" in bad.stderr


def test_probes_are_depth_and_k_and_repeats_count_once():
    rows = [row(5, 0.80), row(10, 0.78), dict(row(5, 0.60), k=23), row(5, 0.80)]  # d5/k0 twice
    (r,) = rank_recipes(rows)
    assert r["probes"] == "d5/k0 d10/k0 d5/k23" and r["runs"] == 4
    assert r["score"] == pytest.approx((0.80 + 0.78 + 0.60) / 3)
    assert r["train_s"] == 150.0 and r["members"] == 15  # once per probe
    dead = rank_recipes([row(5, 0.80), dict(row(5, 0.50, collapsed=5), k=23)])[0]
    assert not dead["trained"] and not dead["eligible"]


def test_a_recipe_over_the_time_budget_ranks_but_does_not_win(tmp_path):
    import pandas as pd

    rows = [
        row(5, 0.90, train_s=400.0, batch_size=1), row(10, 0.88, train_s=900.0, batch_size=1),
        row(5, 0.86), row(10, 0.84),
    ]  # fmt: skip
    ranked = rank_recipes(rows)
    assert ranked[0]["batch_size"] == 1 and ranked[0]["trained"]
    assert not ranked[0]["within_budget"] and not ranked[0]["eligible"]
    pd.DataFrame(rows).to_csv(tmp_path / "trials.csv", index=False)
    assert winner([tmp_path])["batch_size"] == 64


def test_winner_refuses_when_every_recipe_collapsed(tmp_path):
    import pandas as pd

    pd.DataFrame([row(5, 0.5, collapsed=5), row(10, 0.5, collapsed=4)]).to_csv(
        tmp_path / "trials.csv", index=False
    )
    with pytest.raises(MissingRunError, match="without collapse"):
        winner([tmp_path])
    with pytest.raises(MissingRunError, match="trials not found"):
        read_trials([tmp_path / "nowhere"])
    assert set(RECIPE_KEYS) == set(BASE)
