"""The frozen paper_protocol stage: its experiments, its summary of the runs, the test-epoch
diagnostic (every epoch scored as a run stopped there would be, the last one equal to the
generalization stage's), and the report section it feeds."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import mlflow
import pandas as pd
import pytest
import torch
import yaml

from tactilegcn.config.compose import compose_config
from tactilegcn.config.views import TEST_GROUPS
from tactilegcn.data.graphs import load_graphs
from tactilegcn.evaluation.epoch_selection import EpochProbe, group_masks, probe_model
from tactilegcn.evaluation.paper_protocol import (
    FOLD_CURVES,
    TEST_EPOCHS,
    fold_statistics,
    protocol_runs,
    run_label,
)
from tactilegcn.evaluation.selection_stats import matches_generalization, selection_summary
from tactilegcn.experiments.configuration import prepare
from tactilegcn.training.cv import fit_members
from tests.overrides import SMALL_GENERALIZATION

REQUIRED = (
    "rounds",
    "folds",
    "epochs",
    "batch_size",
    "lr",
    "scaling",
    "acc_best_epoch",
    "acc_final",
    "best_epoch_mean",
    "collapsed",
    "wall_s",
)


# --- the experiments ------------------------------------------------------------------------


def _compose(repo_root, *overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(repo_root / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=True)


def test_authors_experiment_is_their_protocol_at_512_epochs_in_two_settings(repo_root):
    cfg = _compose(repo_root, "+experiment=paper_protocol_authors")
    assert dict(cfg.hydra.sweeper.params) == {"+authors_setting": "code,paper"}
    assert cfg.sweep.summary == "results/paper_protocol/authors"
    settings = {}
    for name in ("code", "paper"):
        t = _compose(repo_root, "+experiment=paper_protocol_authors", f"+authors_setting={name}")
        t = t.train
        assert (t.batch_size, t.epochs, t.folds, t.rounds) == (1, 512, 5, 1)
        assert (t.init, t.lr_schedule, t.weight_decay, t.cv) == (
            "glorot",
            "constant",
            5e-4,
            "random",
        )
        assert (_compose(repo_root, "+experiment=paper_protocol_authors").model.depth) == 5
        settings[name] = (t.lr, t.scaling)
    # ../shared/reference/README.md: the code's lr 1e-4 on raw readings; the paper's lr 0.01
    assert settings == {"code": (1e-4, "none"), "paper": (0.01, "minmax")}


def test_authors_budget_experiment_is_their_code_at_any_point(repo_root):
    # the paper_budget stage's authors' points: the same protocol as the `code` setting above,
    # at the point its command names (../shared/reference/README.md: batch 1, lr 1e-4, raw)
    over = ("+experiment=paper_budget_authors", "model.depth=2", "graph.k=19")
    cfg = _compose(repo_root, *over)
    code = _compose(repo_root, "+experiment=paper_protocol_authors", "+authors_setting=code")
    t, c = cfg.train, code.train
    assert (cfg.model.depth, cfg.graph.k) == (2, 19)
    assert (t.batch_size, t.lr, t.scaling, t.epochs, t.folds, t.rounds) == (
        1,
        1e-4,
        "none",
        512,
        5,
        1,
    )
    for key in ("init", "lr_schedule", "weight_decay", "cv", "seed", "augment", "grad_clip"):
        assert t[key] == c[key], key
    # the paper_budget stage picks the authors' runs by what conf/ composes, not by a copy of it
    from tactilegcn.evaluation.paper_budget import authors_code

    assert authors_code(str(repo_root / "conf")) == {"batch_size": 1, "lr": 1e-4, "scaling": "none"}


def test_ours_experiment_is_the_paper_budget_with_the_base_recipe(repo_root):
    cfg = _compose(repo_root, "+experiment=paper_protocol_ours")
    base = compose_config(repo_root / "conf", ["train=base"])["train"]
    t = cfg.train
    assert (t.rounds, t.folds, t.epochs, cfg.model.depth, cfg.graph.k) == (10, 5, 512, 5, 0)
    for key in ("scaling", "lr", "batch_size", "lr_schedule", "init", "weight_decay", "cv"):
        assert t[key] == base[key], key
    assert cfg.sweep.summary == "results/paper_protocol/ours"


def test_the_stage_is_frozen_and_the_report_reads_it(repo_root):
    stages = yaml.safe_load((repo_root / "dvc.yaml").read_text())["stages"]
    stage = stages["paper_protocol"]
    assert stage["frozen"] is True
    assert any("paper_protocol_authors" in c for c in stage["cmd"])
    assert any("paper_protocol_ours" in c for c in stage["cmd"])
    assert "${pipeline.results_dir}/paper_protocol" in stages["report"]["deps"]


def test_committed_summary_holds_every_run_with_the_keys_the_report_needs(repo_root):
    path = repo_root / "results" / "paper_protocol" / "metrics.json"
    if not path.is_file():
        pytest.skip("the paper_protocol stage has not run in this checkout")
    runs = json.loads(path.read_text())["runs"]
    for run in runs:
        assert all(key in run for key in REQUIRED), run["run"]
        assert run["epochs"] == 512
        assert 0 <= run["collapsed"] <= run["members"] == run["rounds"] * run["folds"]
    ours = [r for r in runs if r["run"] == "ours"]
    assert len(ours) == 1 and (ours[0]["rounds"], ours[0]["folds"]) == (10, 5)
    assert {(r["lr"], r["scaling"], r["batch_size"]) for r in runs if r["run"] != "ours"} == {
        (1e-4, "none", 1),
        (0.01, "minmax", 1),
    }


# --- the summary of the runs --------------------------------------------------------------


def _curves(values: list[list[float]]) -> pd.DataFrame:
    """Fold curves from values[member][epoch]."""
    return pd.DataFrame(
        [
            {"member": m, "round": 0, "fold": m, "epoch": e + 1, "val_acc": v, "train_loss": 1.0}
            for m, row in enumerate(values)
            for e, v in enumerate(row)
        ]
    )


def test_fold_statistics_by_hand():
    stats = fold_statistics(_curves([[0.5, 0.9, 0.7], [0.6, 0.6, 0.8]]))
    # member 0: best 0.9 at epoch 2, final 0.7; member 1: best 0.8 at epoch 3 (first maximum)
    assert stats["acc_best_epoch"] == pytest.approx(0.85)
    assert stats["acc_final"] == pytest.approx(0.75)
    assert stats["gap"] == pytest.approx(0.10)
    assert stats["best_epoch_mean"] == pytest.approx(2.5)
    assert (stats["best_epoch_min"], stats["best_epoch_max"], stats["members"]) == (2, 3, 2)
    # ties: the first epoch of the maximum
    assert fold_statistics(_curves([[0.7, 0.7]]))["best_epoch_mean"] == 1.0


def test_run_labels():
    assert run_label("ours", {"lr": 0.003, "scaling": "zscore"}) == "ours"
    assert run_label("authors", {"lr": 1e-4, "scaling": "none"}) == "authors-lr0.0001-none"
    assert run_label("authors", {"lr": 0.01, "scaling": "minmax"}) == "authors-lr0.01-minmax"


def _write_trials(root: Path, rows: list[dict]) -> None:
    root.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(root / "trials.csv", index=False)


def _trial(run_id, lr, scaling, batch, rounds, best, final, collapsed=0):
    return {
        "run_id": run_id,
        "depth": 5,
        "k": 0,
        "cv": "random",
        "rounds": rounds,
        "folds": 1,
        "epochs": 3,
        "seed": 0,
        "scaling": scaling,
        "lr": lr,
        "batch_size": batch,
        "lr_schedule": "constant",
        "warmup_epochs": 0,
        "weight_decay": 5e-4,
        "init": "glorot",
        "grad_clip": None,
        "acc_final": final,
        "acc_best_epoch": best,
        "collapsed": collapsed,
        "members": rounds,
        "train_s": 12.5,
    }


def test_protocol_runs_read_back_from_mlflow(tmp_path):
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    exp = client.create_experiment("pp", artifact_location=str(tmp_path / "art"))
    curves = {
        "ours": [[0.5, 0.9, 0.7], [0.6, 0.6, 0.8]],
        "a": [[0.5, 0.5, 0.5]],
        "b": [[0.4, 0.6, 0.55]],
    }
    ids = {}
    for name, values in curves.items():
        rid = client.create_run(exp).info.run_id
        table = tmp_path / name / "fold_curves.csv"
        table.parent.mkdir()
        _curves(values).to_csv(table, index=False)
        client.log_artifact(rid, str(table))
        client.set_terminated(rid, end_time=client.get_run(rid).info.start_time + 90_000)
        ids[name] = rid
    root = tmp_path / "paper_protocol"
    _write_trials(root / "ours", [_trial(ids["ours"], 0.003, "zscore", 64, 2, 0.85, 0.75)])
    _write_trials(
        root / "authors",
        [
            _trial(ids["a"], 1e-4, "none", 1, 1, 0.5, 0.5, collapsed=1),
            _trial(ids["b"], 0.01, "minmax", 1, 1, 0.6, 0.55),
        ],
    )
    runs, table = protocol_runs(client, root)
    assert [r["run"] for r in runs] == ["ours", "authors-lr0.0001-none", "authors-lr0.01-minmax"]
    ours = runs[0]
    assert ours["acc_best_epoch"] == pytest.approx(0.85) and ours["gap"] == pytest.approx(0.1)
    assert ours["wall_s"] == pytest.approx(90.0) and ours["train_s"] == 12.5
    assert all(key in ours for key in REQUIRED)
    assert runs[1]["collapsed"] == 1 and runs[2]["best_epoch_mean"] == 2.0
    assert len(table) == 6 + 3 + 3 and set(table["run"]) == {r["run"] for r in runs}
    # a summary whose metric disagrees with the run's own curves is refused, by run
    _write_trials(root / "ours", [_trial(ids["ours"], 0.003, "zscore", 64, 2, 0.80, 0.75)])
    with pytest.raises(Exception, match=ids["ours"]):
        protocol_runs(client, root)


def test_protocol_runs_name_the_missing_sweep(tmp_path):
    with pytest.raises(Exception, match="paper_protocol_ours"):
        protocol_runs(mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db"), tmp_path)


# --- the test-epoch diagnostic -------------------------------------------------------------


def _rows(accs: dict) -> list[dict]:
    """Rows for every test group from accs[member][epoch] (the same for every group)."""

    return [
        {"epoch": e + 1, "group": g, "member": m, "acc": v}
        for g in TEST_GROUPS
        for m, row in accs.items()
        for e, v in enumerate(row)
    ]


def test_selection_summary_by_hand():
    rows = _rows({0: [0.6, 0.8, 0.7], 1: [0.7, 0.65, 0.75], "ensemble": [0.7, 0.78, 0.74]})
    s = selection_summary(rows)["palm_down"]
    assert s["acc_final"] == pytest.approx(0.725)  # (0.7 + 0.75) / 2
    assert s["acc_best_epoch"] == pytest.approx(0.775)  # (0.8 + 0.75) / 2
    assert s["gap"] == pytest.approx(0.05)
    assert s["best_epoch_mean"] == pytest.approx(2.5)  # epochs 2 and 3
    assert (s["ensemble_final"], s["ensemble_best_epoch"], s["ensemble_best_at"]) == (
        0.74,
        0.78,
        2,
    )


def test_matches_generalization_compares_seeds_and_ensemble():

    summary = {g: {"acc_final": 0.7, "ensemble_final": 0.75} for g in TEST_GROUPS}
    entry = {
        "test": {g: {"acc_per_seed": [0.6, 0.8], "ensemble": {"acc": 0.75}} for g in TEST_GROUPS}
    }
    same, worst = matches_generalization(summary, entry)
    assert same and worst == pytest.approx(0.0)
    entry["test"]["all"]["ensemble"]["acc"] = 0.7
    same, worst = matches_generalization(summary, entry)
    assert not same and worst == pytest.approx(0.05)


@pytest.fixture(scope="module")
def small_setup(repo_root, graph_root):
    conf = compose_config(
        repo_root / "conf",
        [
            "train=ci",
            "train.lr_schedule=constant",  # epoch e's weights then do not depend on the total
            "train.warmup_epochs=0",
            "model.depth=2",
            f"graph.root={graph_root}",
        ],
    )
    return prepare(conf)


def test_probe_scores_each_epoch_as_a_run_stopped_there(small_setup, graph_root):
    train_set, test = load_graphs(0, "train", graph_root), load_graphs(0, "test", graph_root)
    recipe = {"scaling": "zscore", "k": 0, "epochs": 3, "augment": "none", "seeds": 2}
    rows, seconds = probe_model(train_set, test, small_setup, recipe, torch.device("cpu"))
    assert seconds > 0 and {r["epoch"] for r in rows} == {1, 2, 3}
    # an independent run of 2 epochs, scored by hand: the probe's epoch 2 must equal it
    from dataclasses import replace

    everything = torch.arange(len(train_set))
    fitted = fit_members(
        train_set,
        [everything] * 2,
        [everything] * 2,
        small_setup.model,
        replace(small_setup.train, scaling="zscore", epochs=2),
        torch.device("cpu"),
    )
    proba = fitted.log_proba(test.readings, test.sessions).exp().numpy()
    labels = test.labels.numpy()
    for group, mask in group_masks(test).items():
        probe = {r["member"]: r["acc"] for r in rows if r["epoch"] == 2 and r["group"] == group}
        hand = (proba.argmax(-1)[:, mask] == labels[mask]).mean(1)
        assert [probe[0], probe[1]] == pytest.approx(hand.tolist(), abs=0), group
        ens = (proba.mean(0).argmax(-1)[mask] == labels[mask]).mean()
        assert probe["ensemble"] == pytest.approx(float(ens), abs=0), group
    # the epochs differ: the probe did not score one model three times
    assert len({r["acc"] for r in rows if r["group"] == "all" and r["member"] == 0}) > 1


def test_probe_keeps_copies_of_every_epoch_but_the_last():
    model = torch.nn.Linear(2, 1)  # stands in for a stack: the probe reads its state_dict
    state = SimpleNamespace(model=model, epoch=1, epochs=3)
    probe = EpochProbe()
    probe(state)
    first = model.weight.detach().clone()
    with torch.no_grad():
        model.weight.add_(1.0)  # training goes on in place
    for state.epoch in (2, 3):
        probe(state)
    assert sorted(probe.weights) == [1, 2]  # the last epoch's weights are the fitted model
    assert torch.equal(probe.weights[1]["weight"], first)
    assert torch.equal(probe.weights[2]["weight"], first + 1)


@pytest.mark.slow
def test_last_epoch_equals_the_generalization_stage(repo_root, graph_root, tmp_path, monkeypatch):
    from tactilegcn.evaluation.generalization import generalization_stage
    from tactilegcn.evaluation.paper_protocol import test_selection

    monkeypatch.setenv("CI", "true")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    conf = compose_config(
        repo_root / "conf",
        [
            "train=ci",
            "train.epochs=3",
            "pipeline.generalization.seeds=2",
            # one recipe candidate: the choice is not what this test is about
            "pipeline.generalization.candidates.scaling=[per_session]",
            "pipeline.generalization.candidates.augment=[none]",
            "pipeline.generalization.candidates.k=[3]",
            "pipeline.generalization.candidates.epochs_share=[1.0]",
            "pipeline.generalization.calibration_sizes=[10]",
            "pipeline.generalization.calibration_draws=1",
            "pipeline.generalization.bootstrap=50",
            "pipeline.generalization.register_model=false",
            *SMALL_GENERALIZATION,
            f"graph.root={graph_root}",
            f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
            f"tracking.artifact_root={tmp_path}/mlruns",
            f"pipeline.results_dir={tmp_path}/results",
        ],
    )
    generalization_stage(conf)
    summary, rows = test_selection(conf)
    gen = json.loads((tmp_path / "results" / "generalization" / "metrics.json").read_text())
    for role, entry in summary["models"].items():
        assert entry["final_matches_generalization"], (role, entry["final_max_difference"])
        assert entry["generalization_run"] == gen[role]["run_id"]
        for g in entry["groups"].values():
            assert g["acc_best_epoch"] >= g["acc_final"] - 1e-12
    assert {r["model"] for r in rows} == {"reproduction", "champion"}


# --- the report section --------------------------------------------------------------------


def write_protocol_results(root: Path, ours_best=0.95, lr01_collapsed=5) -> None:
    """A hand-made ``results/paper_protocol/`` under ``root``, as the stage writes it."""

    out = root / "paper_protocol"
    out.mkdir(parents=True)

    def run(name, rounds, lr, scaling, batch, best, final, collapsed):
        return {
            "run": name,
            "run_id": name * 4,
            "depth": 5,
            "k": 0,
            "rounds": rounds,
            "folds": 5,
            "epochs": 512,
            "batch_size": batch,
            "lr": lr,
            "scaling": scaling,
            "lr_schedule": "constant",
            "init": "glorot",
            "members": rounds * 5,
            "acc_best_epoch": best,
            "acc_final": final,
            "gap": best - final,
            "best_epoch_mean": 300.0,
            "collapsed": collapsed,
            "wall_s": 1200.0,
            "train_s": 1100.0,
        }

    groups = {
        g: {
            "acc_final": 0.70,
            "acc_best_epoch": 0.76,
            "gap": 0.06,
            "best_epoch_mean": 20.0,
            "ensemble_final": 0.71,
            "ensemble_best_epoch": 0.77,
            "ensemble_best_at": 30,
        }
        for g in TEST_GROUPS
    }
    model = {"scaling": "zscore", "k": 0, "epochs": 64, "augment": "none", "seeds": 2}
    meta = {
        "machine": {"cpus": 2, "torch": "2.x"},
        "runs": [
            run("ours", 10, 0.003, "zscore", 64, ours_best, 0.90, 0),
            run("authors-lr0.0001-none", 1, 1e-4, "none", 1, 0.86, 0.84, 0),
            run("authors-lr0.01-minmax", 1, 0.01, "minmax", 1, 0.52, 0.50, lr01_collapsed),
        ],
        "test_selection": {
            "profile": "laptop",
            "models": {
                role: {
                    **model,
                    "generalization_run": f"{role}-run",
                    "train_s": 10.0,
                    "final_matches_generalization": True,
                    "final_max_difference": 0.0,
                    "groups": groups,
                }
                for role in ("reproduction", "champion")
            },
        },
    }
    (out / "metrics.json").write_text(json.dumps(meta))
    curves = pd.concat(
        [
            _curves([[0.5, 0.8, 0.9]] * 2).assign(run=r["run"])
            for r in meta["runs"]  # type: ignore[index]
        ]
    )
    curves.to_csv(out / FOLD_CURVES, index=False, compression="gzip")
    rows = [
        {"model": role, **r}
        for role in ("reproduction", "champion")
        for r in _rows({0: [0.6, 0.8, 0.7], 1: [0.7, 0.65, 0.75], "ensemble": [0.7, 0.7, 0.7]})
    ]
    pd.DataFrame(rows).to_csv(out / TEST_EPOCHS, index=False)
