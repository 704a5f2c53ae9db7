"""What MLflow shows of a sweep and the experiment: a sweep parent's overrides as params, a name
made of them and its best configuration; the experiment's description."""

from __future__ import annotations

import copy
import dataclasses
import os

import mlflow
import pytest
from omegaconf import OmegaConf
from stores import sqlite_tracking

from tactilegcn.config.views import tracking_config
from tactilegcn.experiments.sweep import close_sweep, open_sweep
from tactilegcn.experiments.sweep_parent import sweep_params, sweep_run_name
from tactilegcn.tracking.runs import PARENT_RUN_ENV, PARENT_TAG
from tactilegcn.tracking.store import setup_experiment


def test_a_sweep_without_a_name_is_named_after_its_overrides():
    assert sweep_run_name(["model.depth=1,2,3,4,5", "graph.k=0"]) == "depth=1..5 k=0"
    # the sweep's own settings and what never changes a run's numbers are left out
    bookkeeping = ["sweep.summary=results/x", "train.threads=1", "tracking.uri=sqlite:///a.db"]
    assert sweep_run_name(["graph.k=0,1,3,5", *bookkeeping, "model=gin"]) == "k=0,1,3,5 model=gin"
    assert sweep_run_name(["+experiment=recipe_b", "train.lr=0.1,0.01"]) == (
        "experiment=recipe_b lr=0.1,0.01"
    )
    # only a run of three or more consecutive integers is a range
    assert sweep_run_name(["model.depth=3,4", "graph.k=5,4,3"]) == "depth=3,4 k=5,4,3"
    # two keys with the same last part keep their whole keys
    assert sweep_run_name(["model.depth=2", "models.gin.depth=3"]) == (
        "model.depth=2 models.gin.depth=3"
    )
    assert sweep_run_name(["train.threads=2"]) == "sweep"
    assert len(sweep_run_name([f"graph.k={','.join(['7'] * 200)}"])) == 250


def test_sweep_params_are_the_overrides_within_mlflows_limits():
    long = ",".join(str(i) for i in range(3000))  # 13 889 characters
    got = sweep_params(
        [
            "model.depth=1,2,3",
            "sweep.name=depth",
            "+experiment=recipe_b",
            "model@models.gin=gin",
            "~train.extra",
            f"train.lr={long}",
            "model.depth=4,5",
        ]
    )
    assert (
        got
        == {
            "experiment": "recipe_b",
            "model_models.gin": "gin",  # MLflow refuses "@" in a param name
            "train.lr": long[:5999] + "…",  # MLflow's 6000 characters
            "model.depth": "4,5",  # the last of a repeated key, as Hydra takes it
        }
    )


@pytest.fixture(scope="module")
def sweep_config(tmp_path_factory, project_params):
    """The project's config on one SQLite store (made once: a new store takes seconds) with a
    graph cache folder for k = 0, and the multirun's overrides as Hydra records them."""
    root = tmp_path_factory.mktemp("sweeps")
    params = copy.deepcopy(project_params)
    params["tracking"] = dataclasses.asdict(sqlite_tracking(root))
    params["graph"]["root"] = str(root / "graphs")
    (root / "graphs" / "k0").mkdir(parents=True)

    def make(overrides):
        return OmegaConf.create({**params, "hydra": {"overrides": {"task": overrides}}})

    return make


def test_the_parent_holds_the_overrides_and_ends_with_the_best_configuration(
    sweep_config, monkeypatch
):
    monkeypatch.delenv(PARENT_RUN_ENV, raising=False)
    config = sweep_config(["model.depth=1,2,3", "graph.k=0"])
    pid = open_sweep(config)
    client = mlflow.MlflowClient(config.tracking.uri)
    parent = client.get_run(pid)
    assert parent.info.run_name == "depth=1..3 k=0"
    assert parent.data.params == {"model.depth": "1,2,3", "graph.k": "0"}
    ids = {}
    # depth 2 and 3 tie at 0.8: the lower depth is best, as in the sweep summary; a KILLED
    # run's 0.9 is no result
    for depth, acc, status in ((1, 0.7, "FINISHED"), (2, 0.8, "FINISHED"), (3, 0.8, "FINISHED"),
                               (4, 0.9, "KILLED")):  # fmt: skip
        run = client.create_run(
            parent.info.experiment_id, run_name=f"depth{depth}-k0", tags={PARENT_TAG: pid}
        )
        ids[depth] = run.info.run_id
        client.log_param(run.info.run_id, "model.depth", str(depth))
        client.log_param(run.info.run_id, "graph.k", "0")
        for key, value in (("val/acc_final", acc), ("model.depth", depth), ("graph.k", 0)):
            client.log_metric(run.info.run_id, key, value)
        client.set_terminated(run.info.run_id, status)
    close_sweep(config, pid)
    parent = client.get_run(pid)
    assert parent.info.status == "FINISHED"
    assert parent.data.metrics == {
        "sweep/runs": 3.0,
        "best/acc_final": 0.8,
        "best/model.depth": 2.0,
        "best/graph.k": 0.0,
    }
    assert parent.data.params == {
        "model.depth": "1,2,3",
        "graph.k": "0",
        "best.model.depth": "2",
        "best.graph.k": "0",
    }
    assert parent.data.tags["tactilegcn.best_run_id"] == ids[2]
    assert parent.data.tags["tactilegcn.best_run_name"] == "depth2-k0"
    assert PARENT_RUN_ENV not in os.environ


def test_a_named_sweep_keeps_its_name_and_an_empty_one_logs_no_best(sweep_config, monkeypatch):
    monkeypatch.delenv(PARENT_RUN_ENV, raising=False)
    config = sweep_config(["model.depth=1,2", "sweep.name=depth"])
    config.sweep.name = "depth"
    pid = open_sweep(config)
    close_sweep(config, pid)
    parent = mlflow.MlflowClient(config.tracking.uri).get_run(pid)
    assert parent.info.run_name == "depth"
    assert parent.data.params == {"model.depth": "1,2"}
    assert parent.data.metrics == {"sweep/runs": 0.0}
    assert "tactilegcn.best_run_id" not in parent.data.tags


def test_the_experiment_has_a_description_that_an_edit_in_the_ui_keeps(sweep_config):
    tracking = tracking_config(OmegaConf.to_container(sweep_config([]).tracking))
    experiment_id = setup_experiment(tracking)
    client = mlflow.MlflowClient(tracking.uri)

    def note():
        return client.get_experiment(experiment_id).tags.get("mlflow.note.content")

    assert note().startswith("TactileGCN (IJCNN 2019) reproduced: whether a grasp is stable")
    assert "`tactilegcn-stability@champion`" in note()
    client.set_experiment_tag(experiment_id, "mlflow.note.content", "my own notes")
    assert setup_experiment(tracking) == experiment_id and note() == "my own notes"
    client.delete_experiment_tag(experiment_id, "mlflow.note.content")  # a store made before
    setup_experiment(tracking)
    assert note().startswith("TactileGCN (IJCNN 2019) reproduced")
