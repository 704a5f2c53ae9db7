"""The report stage over a small MLflow store made here: its structure, its numbers against the
store's, and how it fails."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import mlflow
import pytest
from test_paper_protocol import write_protocol_results

from tactilegcn.report import inputs as report_inputs
from tactilegcn.report.build import BODY_END, report_stage
from tactilegcn.report.provenance import Provenance
from tactilegcn.report.sections import BEYOND, REPRODUCTION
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
    rows = ["round,fold,val_acc_best,val_acc_final,n_train,n_val"] + [
        f"0,{f},{a + 0.02:.6f},{a:.6f},80,20" for f, a in enumerate(fold_accuracies(depth, k, acc))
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
        ensemble = {
            "acc": a + 0.01,
            "precision": a,
            "recall": a,
            "f1": a,
            "ci95": {"acc": [a - 0.05, a + 0.05]},
        }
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
        "augment": "none",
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


def make_store(root, raw_dir, project_params):
    """A tmp MLflow store under ``root`` holding two sweeps and a generalization run, plus
    results files; returns the params that point at them, the client, the run ids, reports/."""
    uri = f"sqlite:///{root}/mlflow.db"
    client = mlflow.MlflowClient(uri)
    exp = client.create_experiment("tactilegcn", artifact_location=(root / "art").as_uri())
    results = root / "results"
    ids = {}
    for name, configs in (("depth", [(1, 0), (2, 0), (5, 0)]), ("connectivity", [(5, 0), (5, 1)])):
        parent = client.create_run(exp, tags={"tactilegcn.kind": "sweep"}).info.run_id
        ids[name] = [
            log_configuration(client, exp, parent, d, k, ACC[d] - 0.1 * k, root) for d, k in configs
        ]
        write_sweep_summary(client, parent, name, "ci", results / f"sweep_{name}")
        client.set_terminated(parent)  # the report uses FINISHED runs only
    entries = {
        role: log_generalization(client, exp, role, root, 0.7 + 0.05 * j)
        for j, role in enumerate(("reproduction", "champion"))
    }
    write_json(results / "generalization" / "metrics.json", {"seeds": 2, **entries})
    write_frozen_results(results)
    write_protocol_results(results)
    params = copy.deepcopy(project_params)
    params["train"].update(RECIPE)
    params["data"]["raw_dir"] = str(raw_dir)
    params["tracking"]["uri"] = uri
    params["pipeline"].update(results_dir=str(results), report_dir=str(root / "reports"))
    return params, client, ids, root / "reports"


CLEAN = Provenance("c" * 40, False, "c" * 40, False)


@pytest.fixture
def store(tmp_path, raw_dir, project_params, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setattr(report_inputs, "provenance", lambda: CLEAN)
    return make_store(tmp_path, raw_dir, project_params)


@pytest.fixture(scope="module")
def built(tmp_path_factory, raw_dir, project_params):
    """The report built once from a store (its params, reports/, metrics and README)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("MLFLOW_TRACKING_URI", raising=False)
        mp.setattr(report_inputs, "provenance", lambda: CLEAN)
        params, _, _, out = make_store(tmp_path_factory.mktemp("built"), raw_dir, project_params)
        metrics = report_stage(params)
    return params, out, metrics, (out / "README.md").read_text()


def section_titles(readme):
    return [line[4:] for line in readme.splitlines() if line.startswith("### ")]


@pytest.mark.slow
def test_report_is_a_paper_summary_first_then_reproduction_beyond_appendix(built):
    _, out, metrics, readme = built
    parts = [line for line in readme.splitlines() if line.startswith(("# ", "## "))]
    assert parts == [
        "# TactileGCN: a reproduction, checked",
        "## Summary",
        "## Reproduction",
        "## Beyond the paper",
        BODY_END,
    ]
    body = readme.split(BODY_END)[0]
    titles = [m.TITLE for m in (*REPRODUCTION, *BEYOND)]
    assert section_titles(body) == titles  # every section, in the order of the lists
    assert body.count("\n") <= 250
    # the claims table is the summary's first table, one row per claim
    summary = body.split("## Reproduction")[0]
    table = [line for line in summary.splitlines() if line.startswith("|")]
    assert table[0].startswith("| the paper's claim | paper | ours | measured with | verdict |")
    assert len(table) - 2 == len(metrics["claims"]) >= 5
    for claim in metrics["claims"]:
        assert f"| {claim['claim']} | {claim['paper']} | {claim['ours']} |" in summary
    # wording: no "tie", no test-set target, no warning on a clean tree
    assert " tie" not in readme and "Target (" not in readme and "Warning" not in readme
    assert f"- code: commit `{'c' * 40}`" in readme
    for rel in (
        "README.md",
        "metrics.json",
        "headline.json",
        "tables/dataset.md",
        "tables/depth_sweep.md",
        "tables/connectivity_sweep.csv",
        "tables/generalization.md",
        "figures/tactile_graph_3d.png",
        "figures/sample_graphs_stable.png",
        "figures/accuracy_vs_depth.png",
        "figures/accuracy_vs_k.png",
        "tables/paper_protocol.md",
        "figures/paper_protocol_curves.png",
        "figures/test_epoch_selection.png",
    ):
        assert (out / rel).stat().st_size > 0, rel
    assert json.loads((out / "metrics.json").read_text()) == metrics


@pytest.mark.slow
def test_report_links_the_runs_it_cites_to_the_mlflow_ui(built):
    """The sweeps' parent runs, the paper protocol's runs and the authors' sweep are links to
    their pages at ``pipeline.statistics.mlflow_ui``, in its machine-learning view: a run the
    store holds by its experiment (MLflow's redirect from /#/runs/<id> drops the view)."""
    params, _, _, readme = built
    ui = params["pipeline"]["statistics"]["mlflow_ui"]
    assert ui == "http://127.0.0.1:5000"

    client = mlflow.MlflowClient(params["tracking"]["uri"])

    def link(run_id):  # a run the store holds: by its experiment (the ML view); else by id
        try:
            where = f"experiments/{client.get_run(run_id).info.experiment_id}/runs"
        except mlflow.exceptions.MlflowException:
            where = "runs"
        return f"[`{run_id[:8]}`]({ui}/#/{where}/{run_id}?workflowType=machine_learning)"

    results = Path(params["pipeline"]["results_dir"])
    for stage in ("sweep_depth", "sweep_connectivity"):
        parent = json.loads((results / stage / "metrics.json").read_text())["parent_run_id"]
        assert f"; sweep run {link(parent)}; " in readme, stage
    assert f"; run {link('ours' * 4)}; the frozen `paper_protocol` stage" in readme
    assert f"its runs under sweep run {link('q' * 32)}." in readme


@pytest.mark.slow
def test_report_numbers_come_from_the_store_and_the_right_tests(built):
    from scipy import stats as st

    params, out, metrics, readme = built
    claims = {c["claim"]: c for c in metrics["claims"]}
    # depth: Friedman over the made-up fold-models (5 per depth, shared), scipy's value
    folds = [fold_accuracies(d, 0, ACC[d]) for d in (1, 2, 5)]
    friedman = st.friedmanchisquare(*folds)
    depth = claims["a depth optimum at 5 (8-8-16-16-32); shallower and deeper worse"]
    assert depth["test"].startswith(f"Friedman p = {friedman.pvalue:.2g}")
    assert f"Friedman chi2 = {friedman.statistic:.1f} (df 2, n = 5 fold-models" in readme
    assert depth["ours"].startswith("0.860 at 5 (final epoch)")
    assert metrics["depth_friedman_p_laptop"] == pytest.approx(friedman.pvalue)
    # k = 1 against k = 0: the corrected resampled t (n_val / n_train = 20 / 80), by hand
    import numpy as np

    # as the folds.csv holds them: 6 decimals
    d = np.round(fold_accuracies(5, 1, 0.76), 6) - np.round(fold_accuracies(5, 0, 0.86), 6)
    t = d.mean() / np.sqrt(d.var(ddof=1) * (1 / 5 + 0.25))
    p = 2 * st.t.sf(abs(t), 4)
    assert metrics["k1_minus_k0_p_laptop"] == pytest.approx(p)
    assert metrics["k1_minus_k0_laptop"] == pytest.approx(-0.1)
    # the test table: the generalization results' ensemble numbers, the paper's beside them
    test = claims["test accuracy on new objects, palm down / 45 / side"]
    assert test["paper"] == "0.741 / 0.774 / 0.751"
    assert test["ours"].startswith("0.710 / 0.730 / 0.720")  # acc + 0.01 i + 0.01 per group
    assert "| palm_45 | 511 | 0.774 | 0.730 [0.670, 0.770] |" in readme
    # the full protocol's headline: the interval over the made-up rounds
    head = claims["92.7 % validation accuracy at depth 5, k = 0"]
    assert head["ours"].startswith("0.950")
    assert metrics["headline_best_epoch"] == pytest.approx(0.95)
    # DVC's metrics: the report's and a sweep's headline.json, under the shared short keys
    head = json.loads((out / "headline.json").read_text())
    # no `test`: the champion's section waits for the baselines stage (pending, below)
    assert set(head) == {"val", "val_best", "repro", "paper", "clean", "dataset_ok", "depth_p",
                         "k1_k0", "k1_k0_p"}  # fmt: skip
    assert (head["val_best"], head["paper"], head["clean"]) == (pytest.approx(0.95), 0.927, True)
    assert (head["depth_p"], head["k1_k0"], head["k1_k0_p"]) == pytest.approx(
        (friedman.pvalue, -0.1, p)
    )
    # the ensemble over all test grasps: made-up acc + 0.03 (the fourth group) + 0.01
    assert head["repro"] == pytest.approx(0.74)
    sweep = Path(params["pipeline"]["results_dir"]) / "sweep_depth" / "headline.json"
    assert json.loads(sweep.read_text()) == {
        **{"runs": 3, "collapsed": 1, "depth": 5, "k": 0},
        **{"val": 0.86, "val_best": pytest.approx(0.88)},  # ACC[5], + 0.02 at the best epoch
    }
    # sections that need the baselines stage say so
    assert readme.count("*Pending:* the baselines stage has not run") == 2
    assert "Not run" not in readme


def test_a_report_from_a_dirty_tree_says_so():
    from types import SimpleNamespace

    from tactilegcn.report.sections.summary import header

    dirty = Provenance("d" * 40, True, "e" * 40, True)
    text = "\n".join(header(SimpleNamespace(provenance=dirty, profile="ci")))
    assert "> **Warning: this report is no record of a commit:** the code had uncommitted" in text
    assert f"`results/` had uncommitted changes (on top of `{'e' * 40}`)" in text
    assert f"- code: commit `{'d' * 40}` (with uncommitted changes)" in text
    clean = "\n".join(header(SimpleNamespace(provenance=CLEAN, profile="ci")))
    assert "Warning" not in clean and f"- results: commit `{'c' * 40}`\n" in clean


def test_report_fails_clearly_when_a_run_is_missing(store):
    params, client, ids, out = store
    client.delete_run(ids["connectivity"][1])
    with pytest.raises(MissingRunError, match=r"sweep_connectivity: MLflow holds 1 run"):
        report_stage(params)
    assert not out.exists()  # nothing half-written


@pytest.mark.slow
def test_report_fails_without_generalization_run(store, tmp_path):
    params, client, _, out = store
    gen_file = tmp_path / "results" / "generalization" / "metrics.json"
    payload = json.loads(gen_file.read_text())
    payload["reproduction"]["run_id"] = "0" * 32
    gen_file.write_text(json.dumps(payload))
    with pytest.raises(MissingRunError, match=r"no generalization run 0{32}"):
        report_stage(params)
    gen_file.unlink()
    with pytest.raises(MissingRunError, match=r"run `dvc repro generalization`"):
        report_stage(params)
    assert not out.exists()


def test_readme_headline_from_a_claims_table():
    """The headline keeps four columns of the report's table and links each claim to its
    section; a report without the table is named."""
    from tactilegcn.errors import ProjectError
    from tactilegcn.report.readme import headline_table

    report = (
        "# r\n\n## Summary\n\ntext\n\n| the paper's claim | paper | ours | measured with | verdict"
        " | test | detail |\n|---|---|---|---|---|---|---|\n| depth 5 best | 0.927 | 0.903 | m |"
        " not reproduced | t | [Depth](#depth) |\n\n## Next\n| x |\n"
    )
    assert headline_table(report).splitlines() == [
        "| the paper's claim | paper | ours | verdict |",
        "|---|---|---|---|",
        "| [depth 5 best](reports/README.md#depth) | 0.927 | 0.903 | not reproduced |",
    ]
    with pytest.raises(ProjectError, match="no claims table"):
        headline_table("# r\n## Summary\nnone\n")
