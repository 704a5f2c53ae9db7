"""The report stage over a small MLflow store made here: what it reads and how it fails."""

from __future__ import annotations

import copy
import json

import mlflow
import pytest
from test_paper_protocol import write_protocol_results

from tactilegcn.report.build import build_report
from tactilegcn.tracking.summaries import MissingRunError, write_json, write_sweep_summary

ACC = {1: 0.81, 2: 0.83, 5: 0.86}  # made-up accuracies for the store
COLLAPSED = {(2, 0): 1}  # made-up: one of depth 2's five fold-models collapsed


def log_configuration(client, exp, parent, depth, k, acc, folds_dir):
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
    rows = ["round,fold,val_acc_best,val_acc_final"] + [
        f"0,{f},{a + 0.02:.6f},{a:.6f}" for f, a in enumerate(fold_accuracies(depth, k, acc))
    ]
    folds = folds_dir / f"folds-{run.info.run_id}" / "folds.csv"
    folds.parent.mkdir(parents=True)
    folds.write_text("\n".join(rows) + "\n")
    client.log_artifact(run.info.run_id, str(folds))
    client.set_terminated(run.info.run_id)
    return run.info.run_id


def fold_accuracies(depth, k, acc):
    """Made-up final accuracies of 1 round x 5 fold-models: acc + offsets of SD 0.01 (-2..2 x
    0.01 / sqrt(2.5)), in an order that differs between configurations."""
    offsets = [o * 0.01 / 2.5**0.5 for o in (-2, -1, 0, 1, 2)]
    shift = (depth + k) % 5
    return [acc + o for o in offsets[shift:] + offsets[:shift]]


# the made-up search's winner, which the params of the made-up pipeline run use
RECIPE = {
    "scaling": "per_grasp",
    "lr": 0.003,
    "batch_size": 64,
    "lr_schedule": "cosine",
    "warmup_epochs": 2,
    "weight_decay": 0.0005,
    "init": "kaiming",
    "grad_clip": None,
}


SELECTION = {
    "protocol": "session",
    "rule": "the best mean session CV",
    "rounds": 1,
    "winner": {"scaling": "per_session", "augment": "none", "k": 1, "epochs": 12},
    "candidates": [
        {"scaling": s, "augment": "none", "k": k, "epochs": 12,
         "cv_session": 0.6 + 0.1 * i + 0.01 * k, "cv_session_folds": [0.6 + 0.1 * i] * 3,
         "sessions": ["palm_down", "palm_side", "palm_45"],
         "collapsed": 0}
        for i, s in enumerate(("zscore", "per_session")) for k in (0, 1)
    ],
}  # fmt: skip


def log_generalization(client, exp, role, tmp_path, acc):
    """A generalization run of ``role`` (reproduction, champion) as the stage logs it."""
    kind = "generalization" if role == "reproduction" else "champion"
    run = client.create_run(exp, tags={"tactilegcn.kind": kind, "tactilegcn.profile": "ci"})
    run_id = run.info.run_id
    test = {}
    for i, (group, n) in enumerate(
        (("palm_down", 316), ("palm_side", 322), ("palm_45", 511), ("all", 1149))
    ):
        a = acc + 0.01 * i
        ensemble = {"acc": a + 0.01, "ci95": {"acc": [a - 0.05, a + 0.05]}}
        test[group] = {
            "n": n,
            "confusion": [[100.0, 50.0], [60.0, n - 210.0]],
            "acc": a,
            "acc_std": 0.01,
            "acc_per_seed": [a - 0.01, a + 0.01],
            "ensemble": ensemble,
        }
        for m in ("acc", "precision", "recall", "f1"):
            client.log_metric(run_id, f"test/{group}/{m}", a)
            client.log_metric(run_id, f"test/{group}/{m}_std", 0.0)
    client.set_terminated(run_id)
    payload = {
        "run_id": run_id,
        "profile": "ci",
        "models": 2,
        "seeds": 2,
        "epochs": 12,
        "depth": 5,
        "k": 0 if role == "reproduction" else 1,
        "scaling": "zscore" if role == "reproduction" else "per_session",
        "test": test,
    }
    if role == "champion":
        payload["selection"] = SELECTION
    art = tmp_path / f"gen_art_{role}"
    write_json(art / "test_metrics.json", payload)
    client.log_artifacts(run_id, str(art))
    return payload


def write_frozen_results(results):
    """Hand-made summaries of the two frozen stages, as their sweeps write them."""
    import pandas as pd

    recipe = dict(RECIPE)
    protocol = {"cv": "grouped", "rounds": 1, "folds": 5, "epochs": 64, "seed": 1000}
    rows = []
    for i, (changes, accs, dead) in enumerate(
        (({}, (0.84, 0.83), 0), ({"lr": 0.01, "init": "glorot"}, (0.86, 0.50), 5))
    ):
        for depth, acc in zip((5, 10), accs, strict=True):
            rows.append({"run_id": f"run{i}{depth}", "depth": depth, "k": 0, **protocol,
                         **recipe, **changes, "acc_final": acc, "acc_best_epoch": acc + 0.01,
                         "collapsed": dead if depth == 10 else 0, "members": 5,
                         "train_s": 20.0})  # fmt: skip
    a = results / "recipe_search" / "a"
    a.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(a / "trials.csv", index=False)
    write_json(a / "metrics.json", {"sweep": "recipe_search_a", "parent_run_id": "p" * 32,
                                    "runs": 4})  # fmt: skip
    auth = results / "authors_protocol"
    auth.mkdir(parents=True)
    authors = {"scaling": "none", "batch_size": 1, "lr_schedule": "constant", "init": "glorot",
               "warmup_epochs": 0, "weight_decay": 0.0005, "grad_clip": None}  # fmt: skip
    trials = [
        {"run_id": f"lr{lr}", "depth": 5, "k": 0, "cv": "random", "rounds": 1, "folds": 5,
         "epochs": 3, "seed": 0, **authors, "lr": lr, "acc_final": acc, "acc_best_epoch": acc,
         "collapsed": dead, "members": 5, "train_s": 600.0}
        for lr, acc, dead in ((0.01, 0.503, 5), (0.0001, 0.871, 0))
    ]  # fmt: skip
    pd.DataFrame(trials).to_csv(auth / "trials.csv", index=False)
    curves = [{"run_id": t["run_id"], "epoch": e, "val_acc": t["acc_final"] - 0.1 / e,
               "train_loss": 1.0 / e} for t in trials for e in (1, 2, 3)]  # fmt: skip
    pd.DataFrame(curves).to_csv(auth / "curves.csv", index=False)
    write_json(auth / "metrics.json", {"sweep": "authors_partial", "parent_run_id": "q" * 32})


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
            log_configuration(client, exp, parent, d, k, ACC[d] - 0.1 * k, tmp_path)
            for d, k in configs
        ]
        write_sweep_summary(client, parent, name, "ci", results / f"sweep_{name}")
        client.set_terminated(parent)  # the report uses FINISHED runs only
    entries = {
        role: log_generalization(client, exp, role, tmp_path, 0.7 + 0.05 * j)
        for j, role in enumerate(("reproduction", "champion"))
    }
    write_json(results / "generalization" / "metrics.json", {"seeds": 2, **entries})
    write_frozen_results(results)
    write_protocol_results(results)
    params = copy.deepcopy(project_params)
    params["train"].update(RECIPE)
    params["data"]["raw_dir"] = str(raw_dir)
    params["tracking"]["uri"] = uri
    params["pipeline"].update(results_dir=str(results), report_dir=str(tmp_path / "reports"))
    return params, client, ids, tmp_path / "reports"


@pytest.mark.slow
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
    assert "| 5 | 32 | 0.927 | 0.880 | 0.010 | 0.860 | 0.010 | 0 | 5 |" in readme
    assert "| 2 | 8 | 0.862 | 0.850 | 0.010 | 0.830 | 0.010 | 1 | 5 |" in readme
    assert "Identical to the paper's table." in readme
    # the sweeps' verdicts, each with its test, n and p (expected: scipy on the made-up folds)
    from scipy import stats as st

    anova = st.f_oneway(*(fold_accuracies(d, 0, ACC[d]) for d in ACC))
    assert f"(n = 5 per depth): F = {anova.statistic:.2f}" in readme
    best = headline["best_depth_by_final"]
    assert best["p"] == pytest.approx(anova.pvalue, rel=1e-3) and best["n_per_depth"] == 5
    assert best["optimum"] == 5 and best["depths_within_noise_of_best"] == [5]
    assert readme.count("`_std`: SD over n = 5 fold-models (1 round(s) × 5 folds).") == 2
    t = st.ttest_rel(fold_accuracies(5, 1, 0.76), fold_accuracies(5, 0, 0.86))
    assert "k = 1 is higher on 0 of 5 folds (0 ties)" in readme
    assert (
        "k = 0 (hand-made) beats k = 1 by 0.100 (paired t-test over the same folds, n = 5, "
        f"p = {t.pvalue:.1e})." in readme
    )
    assert "≈ 2.3–3.0 h per configuration" in readme and "about 4 h" not in readme
    assert "per-grasp inputs: 1 of 2" in readme  # lr 0.01 + Glorot in the made-up search
    assert "so the paper likely selects the epoch on the test set" in readme
    assert json.loads((out / "metrics.json").read_text()) == headline
    assert headline["collapsed"] == {"sweep_depth": 1, "sweep_connectivity": 0}
    # the frozen stages' sections, from their committed summaries
    assert "## How the training recipe was chosen" in readme
    assert headline["recipe"]["profile_matches_winner"] is True
    assert "The profile of this report uses exactly that recipe." in readme
    assert (
        "| 2 | per_grasp lr=0.01 b64 cosine wu=2 wd=0.0005 glorot | 0.860 | 0.500 | 0.680 | 5/10 "
        "| 40.000 | no: collapsed |" in readme
    )
    assert "| train.lr | 0.01 | 2 | 1 | 5/10 |" in readme  # the factor table counts it
    assert "lr 0.01: 1 of 2 runs with collapsed fold-models (5 of 10 fold-models)" in readme
    assert "## The authors' protocol (partial)" in readme
    assert "| 0.01 | 1 | none | 3 | 1 x 5 | 0.927 | 0.503 | 0.503 | 5/5 | 10.000 |" in readme
    assert (out / "figures" / "authors_protocol.png").stat().st_size > 0
    assert (out / "tables" / "recipe_search.md").stat().st_size > 0
    assert "## Where we differ from the paper, and why" in readme
    assert "## The paper's protocol, run in full (depth 5, k = 0)" in readme
    assert "### How much of the paper's test accuracy is test-epoch selection" in readme
    # made for other generalization models than this store's: labelled stale
    assert "**Stale**: made for the champion run `champion-run`" in readme
    assert (out / "tables" / "paper_protocol.md").stat().st_size > 0
    assert (out / "figures" / "test_epoch_selection.png").stat().st_size > 0
    # the champion's section: its selection by session CV and its test beside the reproduction
    assert "chosen by **session** validation: the best mean session CV" in readme
    assert "| per_session | none | 1 | 12 | 0.710 | 0.700 | 0.700 | 0.700 | 0 |" in readme
    assert "**Champion: per_session, k = 1, 12 epochs**, 2 seeds" in readme
    assert "| palm_45 | 511 | 0.780 [0.720, 0.820] | 0.770 ± 0.010 | 0.760 0.780 |" in readme
    assert "all grasps 0.790 (not reached); below on palm_down (0.760)" in readme


@pytest.mark.slow
def test_report_says_when_frozen_stages_never_ran_or_the_recipe_differs(store):
    import shutil

    params, _, _, out = store
    results = params["pipeline"]["results_dir"]
    shutil.rmtree(f"{results}/authors_protocol")
    shutil.rmtree(f"{results}/paper_protocol")
    params = copy.deepcopy(params)
    params["train"]["lr"] = 0.001
    headline = build_report(params)
    readme = (out / "README.md").read_text()
    assert "`dvc unfreeze authors_protocol && dvc repro authors_protocol`" in readme
    assert "`dvc unfreeze paper_protocol && dvc repro paper_protocol`" in readme
    assert headline["recipe"]["profile_matches_winner"] is False
    assert "train.lr: profile 0.001, search winner 0.003" in readme


def test_report_fails_clearly_when_a_run_is_missing(store):
    params, client, ids, out = store
    client.delete_run(ids["connectivity"][1])
    with pytest.raises(MissingRunError, match=r"sweep_connectivity: MLflow holds 1 run"):
        build_report(params)
    assert not out.exists()  # nothing half-written


@pytest.mark.slow
def test_report_fails_without_generalization_run(store, tmp_path):
    params, client, _, out = store
    gen_file = tmp_path / "results" / "generalization" / "metrics.json"
    payload = json.loads(gen_file.read_text())
    payload["reproduction"]["run_id"] = "0" * 32
    gen_file.write_text(json.dumps(payload))
    with pytest.raises(MissingRunError, match=r"no generalization run 0{32}"):
        build_report(params)
    gen_file.unlink()
    with pytest.raises(MissingRunError, match=r"run `dvc repro generalization`"):
        build_report(params)
    assert not out.exists()


@pytest.mark.slow
def test_report_draws_learning_curves_and_test_diagnostics_when_their_files_exist(store):
    import pandas as pd

    params, client, ids, out = store
    build_report(params)
    assert not (out / "figures" / "learning_curves.png").exists()  # no fold_curves.csv logged
    assert "test_roc.png" not in (out / "README.md").read_text()
    art = out.parent / "curves_art"
    art.mkdir()
    pd.DataFrame(
        [
            {"member": m, "round": 0, "fold": m, "epoch": e, "val_acc": 0.8, "train_loss": 1.0 / e}
            for m in range(2)
            for e in (1, 2, 3)
        ]
    ).to_csv(art / "fold_curves.csv", index=False)
    client.log_artifacts(ids["connectivity"][0], str(art))  # depth 5, k = 0
    results = out.parent / "results"
    rows = [
        {
            "grasp": i,
            "orientation": o,
            "object": "o",
            "slipped": i % 2,
            "p_slip": 0.3 + 0.4 * (i % 2),
            "pred": i % 2,
        }
        for o in ("palm_down", "palm_45")
        for i in range(4)
    ]
    pd.DataFrame(rows).to_csv(results / "generalization" / "test_predictions.csv", index=False)
    pd.DataFrame(
        [
            {"n": n, "draw": d, "orientation": "palm_45", "acc": 0.7 + 0.01 * d}
            for n in (5, "all")
            for d in range(2)
        ]
    ).to_csv(results / "generalization" / "calibration_size.csv", index=False)
    build_report(params)
    readme = (out / "README.md").read_text()
    for name in ("learning_curves", "test_roc", "test_reliability", "calibration_size"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 0, name
        assert f"(figures/{name}.png)" in readme
