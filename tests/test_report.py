"""The report stage over a small MLflow store made here: what it reads and how it fails."""

from __future__ import annotations

import copy
import json

import mlflow
import pytest

from tactilegcn.report import build_report
from tactilegcn.results import MissingRunError, write_json, write_sweep_summary

ACC = {1: 0.81, 2: 0.83, 5: 0.86}  # made-up accuracies for the store
COLLAPSED = {(2, 0): 1}  # made-up: one of depth 2's five fold-models collapsed


def log_configuration(client, exp, parent, depth, k, acc):
    run = client.create_run(
        exp,
        run_name=f"depth{depth}-k{k}",
        tags={
            "mlflow.parentRunId": parent,
            "tactilegcn.kind": "configuration",
            "tactilegcn.profile": "ci",
            "model.widths": "-".join(["8", "8", "16", "16", "32"][:depth]),
        },
    )
    for key, value in {
        "model.depth": depth,
        "graph.k": k,
        "val/acc_best_epoch": acc + 0.02,
        "val/acc_best_epoch_std": 0.01,
        "val/acc_final": acc,
        "val/acc_final_std": 0.015,
        "val/collapsed": COLLAPSED.get((depth, k), 0),
        "val/members": 5,
    }.items():
        client.log_metric(run.info.run_id, key, value)
    client.set_terminated(run.info.run_id)
    return run.info.run_id


@pytest.fixture
def store(tmp_path, raw_dir, project_params, monkeypatch):
    """A tmp MLflow store holding two sweeps and a generalization run, plus results files."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    client = mlflow.MlflowClient(uri)
    exp = client.create_experiment("tactilegcn", artifact_location=(tmp_path / "art").as_uri())
    results = tmp_path / "results"
    ids = {}
    for name, configs in (("depth", [(1, 0), (2, 0), (5, 0)]), ("connectivity", [(5, 0), (5, 1)])):
        parent = client.create_run(exp, tags={"tactilegcn.kind": "sweep"}).info.run_id
        ids[name] = [
            log_configuration(client, exp, parent, d, k, ACC[d] - 0.1 * k) for d, k in configs
        ]
        write_sweep_summary(client, parent, name, "ci", results / f"sweep_{name}")
    gen = client.create_run(
        exp, tags={"tactilegcn.kind": "generalization", "tactilegcn.profile": "ci"}
    ).info.run_id
    test = {}
    for i, (group, n) in enumerate(
        (("palm_down", 316), ("palm_side", 322), ("palm_45", 511), ("all", 1149))
    ):
        test[group] = {"n": n, "confusion": [[100.0, 50.0], [60.0, n - 210.0]]}
        for m in ("acc", "precision", "recall", "f1"):
            client.log_metric(gen, f"test/{group}/{m}", 0.7 + 0.01 * i)
            client.log_metric(gen, f"test/{group}/{m}_std", 0.0)
    art = tmp_path / "gen_art"
    payload = {
        "run_id": gen,
        "profile": "ci",
        "models": 1,
        "epochs": 12,
        "depth": 5,
        "k": 0,
        "test": test,
    }
    write_json(art / "test_metrics.json", payload)
    client.log_artifacts(gen, str(art))
    write_json(results / "generalization" / "metrics.json", payload)
    params = copy.deepcopy(project_params)
    params["data"]["raw_dir"] = str(raw_dir)
    params["tracking"]["uri"] = uri
    params["pipeline"].update(results_dir=str(results), report_dir=str(tmp_path / "reports"))
    return params, client, ids, tmp_path / "reports"


def test_report_renders_from_mlflow(store):
    params, _, _, out = store
    headline = build_report(params)
    for rel in (
        "README.md",
        "metrics.json",
        "tables/dataset.md",
        "tables/dataset.csv",
        "tables/taxel_coordinates.csv",
        "tables/depth_sweep.md",
        "tables/connectivity_sweep.csv",
        "tables/generalization.md",
        "figures/tactile_graph_3d.png",
        "figures/sample_graphs_stable.png",
        "figures/sample_graphs_slip.png",
        "figures/accuracy_vs_depth.png",
        "figures/accuracy_vs_k.png",
    ):
        assert (out / rel).stat().st_size > 0, rel
    assert headline["dataset_matches_paper"] is True and headline["profile"] == "ci"
    # read back from the store: depth 5 at k = 0 was logged with final 0.86, best 0.88
    assert headline["depth5_k0"]["val_acc_final"] == pytest.approx(0.86)
    assert headline["depth5_k0"]["val_acc_best_epoch"] == pytest.approx(0.88)
    assert headline["depth5_k0"]["paper"] == 0.927
    assert headline["test_accuracy"]["palm_45"] == {"paper": 0.774, "ours": pytest.approx(0.72)}
    readme = (out / "README.md").read_text()
    assert "profile: **ci**" in readme and "Warning:** profile `ci`" in readme
    assert "| 5 | 32 | 0.927 | 0.880 | 0.010 | 0.860 | 0.015 | 0 | 5 |" in readme
    assert "| 2 | 8 | 0.862 | 0.850 | 0.010 | 0.830 | 0.015 | 1 | 5 |" in readme
    assert "Identical to the paper's table." in readme
    assert json.loads((out / "metrics.json").read_text()) == headline


def test_report_fails_clearly_when_a_run_is_missing(store):
    params, client, ids, out = store
    client.delete_run(ids["connectivity"][1])
    with pytest.raises(MissingRunError, match=r"sweep_connectivity: MLflow holds 1 run"):
        build_report(params)
    assert not out.exists()  # nothing half-written


def test_report_fails_without_generalization_run(store, tmp_path):
    params, client, _, out = store
    gen_file = tmp_path / "results" / "generalization" / "metrics.json"
    payload = json.loads(gen_file.read_text())
    payload["run_id"] = "0" * 32
    gen_file.write_text(json.dumps(payload))
    with pytest.raises(MissingRunError, match=r"no generalization run 0{32}"):
        build_report(params)
    gen_file.unlink()
    with pytest.raises(MissingRunError, match=r"run `dvc repro generalization`"):
        build_report(params)
    assert not out.exists()
