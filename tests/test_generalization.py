"""The generalization stage: test metrics, and test data never influencing training."""

from __future__ import annotations

import json
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest
import torch

import tactilegcn.evaluation.generalization as generalization
from tactilegcn.config.compose import compose_config
from tactilegcn.evaluation.generalization import generalization_stage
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


def gen_config(repo_root, graph_root, root):
    return compose_config(
        repo_root / "conf",
        [
            "train=ci",
            "train.epochs=2",
            "train.rounds=2",
            "pipeline.generalization.seeds=2",
            "pipeline.generalization.candidates.k=[3]",
            "pipeline.generalization.calibration_sizes=[10,all]",
            "pipeline.generalization.calibration_draws=2",
            "pipeline.generalization.bootstrap=200",
            "pipeline.generalization.adaptation.k=3",  # a graph the test caches hold
            "pipeline.generalization.adaptation.families=[gin]",  # as the ci pipeline's
            "pipeline.generalization.adaptation.scalings=[per_session_grasp]",
            "pipeline.generalization.calibration_study.sizes=[5,all]",
            "pipeline.generalization.calibration_study.draws=2",
            "pipeline.generalization.calibration_study.mix_size=20",
            "pipeline.generalization.calibration_study.mix_fractions=[0.1,0.9]",
            "pipeline.generalization.calibration_study.tolerance=1.0",
            "pipeline.generalization.calibration_study.classical.trees=10",
            # across families: a classical model, the GCN and their ensemble (the tactile CNN
            # and the other classical models train as these do: test_families)
            "pipeline.generalization.champion.members=[{name:hist_gb,classical:hist_gb,"
            "params:{max_leaf_nodes:15},scaling:per_session_grasp},{name:gcn,family:gcn}]",
            "pipeline.generalization.champion.ensembles=[[hist_gb,gcn]]",
            "pipeline.generalization.champion.trees=10",
            f"graph.root={graph_root}",
            f"tracking.uri={store(root)}",
            f"tracking.artifact_root={root}/mlruns",
            f"pipeline.results_dir={root}/results",
        ],
    )


def store(root) -> str:
    return f"sqlite:///{root}/mlflow.db"


def run_stage(cfg, root):
    """The stage on ``cfg`` with CI set, its store as the tracking URI only while it runs."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CI", "true")
        mp.setenv("MLFLOW_TRACKING_URI", store(root))
        return generalization_stage(cfg)


@pytest.fixture(scope="module")
def first_run(repo_root, graph_root, tmp_path_factory):
    """One run of the stage, shared by the module's tests (~40 s each on this CPU): the root of
    its store and results, and its payload."""
    root = tmp_path_factory.mktemp("generalization")
    return root, run_stage(gen_config(repo_root, graph_root, root), root)


def loss_curve(root, run_id: str) -> list[float]:
    client = mlflow.MlflowClient(store(root))
    return [m.value for m in client.get_metric_history(run_id, "train/loss")]


def test_generalize_scores_each_test_set(first_run):
    root, payload = first_run
    out = root / "results" / "generalization"
    written = json.loads((out / "metrics.json").read_text())
    assert written["seeds"] == 2 and written["selection"]["protocol"] == "session"
    for role in ("reproduction", "champion"):
        entry = written[role]
        assert entry["run_id"] == payload[role]["run_id"] and entry["seeds"] == 2
        sizes = {"palm_down": 316, "palm_side": 322, "palm_45": 511, "all": 1149}
        for group, n in sizes.items():
            scores = entry["test"][group]
            assert scores["n"] == n
            for cm in scores["confusion_per_model"]:
                cm = np.array(cm)
                assert cm.sum() == n
                assert (
                    cm[1].sum()
                    == {"palm_down": 163, "palm_side": 165, "palm_45": 261, "all": 589}[group]
                )  # true slips, from the paper's table
            accs = [np.trace(np.array(cm)) / n for cm in scores["confusion_per_model"]]
            assert scores["acc"] == pytest.approx(np.mean(accs))
            assert scores["acc_per_seed"] == pytest.approx(accs)
            lo, hi = scores["ensemble"]["ci95"]["acc"]
            assert lo <= scores["ensemble"]["acc"] <= hi
        run = mlflow.MlflowClient(store(root)).get_run(entry["run_id"])
        assert run.data.tags["tactilegcn.kind"] == {"reproduction": "generalization"}.get(
            role, "champion"
        )
        assert run.data.metrics["test/palm_45/f1"] == pytest.approx(entry["test"]["palm_45"]["f1"])
        assert len(loss_curve(root, entry["run_id"])) == entry["epochs"]
    # the reproduction GCN: the profile's scaling on the hand-made graph, not registered
    assert (written["reproduction"]["scaling"], written["reproduction"]["k"]) == ("zscore", 0)
    assert written["reproduction"]["model"] is None
    # the champion: the candidate with the best session CV, registered
    table = written["selection"]["candidates"]
    scalings = ("zscore", "per_grasp", "per_session", "per_session_grasp")
    # epochs_share 0.25 and 1 of train.epochs=2: 0.5 rounds to 0, raised to 1 epoch
    assert [(c["scaling"], c["augment"], c["k"], c["epochs"]) for c in table] == [
        (s, a, 3, e) for s in scalings for a in ("none", "noise") for e in (1, 2)
    ]
    for c in table:
        assert c["sessions"] == ["palm_down", "palm_side", "palm_45"]  # one fold per file
        assert c["cv_session"] == pytest.approx(np.mean(c["cv_session_folds"]))
    best = max(table, key=lambda c: c["cv_session"])
    recipe = ("scaling", "augment", "k", "epochs")
    assert written["selection"]["winner"] == {k: best[k] for k in recipe}
    chosen = written["champion"]
    assert [chosen[k] for k in recipe] == [best[k] for k in recipe]
    assert written["reproduction"]["augment"] == "none"  # the profile's train.augment
    assert len(loss_curve(root, chosen["run_id"])) == chosen["epochs"]
    # the GCN champion's run is the registered model only where it wins across families
    gcn_won = written["across_families"]["winner_members"] == ["gcn"]
    assert (written["champion"]["model"] is not None) == gcn_won
    # per-grasp predictions: the ensemble's accuracy per orientation, as in metrics.json
    frame = pd.read_csv(out / "test_predictions.csv")
    assert len(frame) == 1149 and ((frame.p_slip > 0.5) == (frame.pred == 1)).all()
    for group in ("palm_down", "palm_side", "palm_45"):
        part = frame[frame.orientation == group]
        acc = (part.pred == part.slipped).mean()
        assert acc == pytest.approx(written["champion"]["test"][group]["ensemble"]["acc"])
    # DVC's metrics: the champion's recipe, its session CV and both models' test accuracy
    repro = (frame["pred:reproduction"] == frame.slipped).mean()
    assert json.loads((out / "headline.json").read_text()) == {
        "runs": 16,
        "depth": written["depth"],
        "k": best["k"],
        "val": best["cv_session"],
        "test": pytest.approx((frame.pred == frame.slipped).mean(), abs=1e-12),
        "repro": pytest.approx(repro, abs=1e-12),
    }
    curve = pd.read_csv(out / "calibration_size.csv", dtype={"n": str})
    if written["champion"]["scaling"].startswith("per_session"):
        assert len(curve) == 3 * (2 + 1)  # per file: 2 draws of 10 grasps, then all grasps
        whole = curve[curve.n == "all"].set_index("orientation").acc
        for group in ("palm_down", "palm_side", "palm_45"):  # the whole file is its own session
            assert whole[group] == pytest.approx(
                written["champion"]["test"][group]["ensemble"]["acc"]
            )
    else:
        assert curve.empty


def test_the_champion_across_families_is_chosen_by_its_rule_and_served(first_run, graph_root):
    root, _ = first_run
    out = root / "results" / "generalization"
    written = json.loads((out / "metrics.json").read_text())
    fam, cal = written["across_families"], written["calibration"]
    table = {c["name"]: c for c in fam["candidates"]}
    assert list(table) == ["hist_gb", "gcn", "hist_gb+gcn"]
    for c in table.values():
        assert c["sessions"] == ["palm_down", "palm_side", "palm_45"]
        assert c["loso"] == pytest.approx(np.mean(c["loso_folds"]))
        assert c["ci95"][0] <= c["loso"] <= c["ci95"][1]
    # the gcn member is the calibration study's fold-model of the chosen statistic: its whole-
    # file accuracy there is its leave-one-session-out accuracy here
    chosen = "champion_robust" if cal["statistic"] == "median_mad" else "champion"
    assert table["gcn"]["loso"] == pytest.approx(cal["by_model"][chosen]["full"])
    # the rule, recomputed: the best, unless a simpler one is within the margin (0.005)
    best = max(c["loso"] for c in table.values())
    near = [n for n, c in table.items() if c["loso"] >= best - fam["tie_margin"]]
    simplest = min(near, key=lambda n: (n.count("+"), ["hist_gb", "gcn", "hist_gb+gcn"].index(n)))
    assert fam["winner"] == simplest and fam["loso"] == table[simplest]["loso"]
    # its test predictions, and the registered model giving them for one grasp and a calibration
    frame = pd.read_csv(out / "test_predictions.csv")
    for group in ("palm_down", "palm_side", "palm_45", "all"):
        part = frame if group == "all" else frame[frame.orientation == group]
        acc = (part["pred:family"] == part.slipped).mean()
        assert acc == pytest.approx(fam["test"][group]["acc"])
    assert fam["model"]["alias_uri"] == "models:/tactilegcn-stability@champion"
    from tactilegcn.data.graphs import load_graphs
    from tactilegcn.tracking.readings import COLUMNS
    from tactilegcn.tracking.serving import calibration_params

    test = load_graphs(0, "test", graph_root)
    rows = np.flatnonzero(np.asarray(test.orientations) == "palm_down")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", store(root))
        model = mlflow.pyfunc.load_model(fam["model"]["alias_uri"])
    predictor = model.unwrap_python_model()._predictor
    session = test.readings[rows].numpy()
    params = calibration_params(session, scaling=predictor.scaling, minimum=5)
    one = pd.DataFrame(session[:1].transpose(0, 2, 1).reshape(1, -1), columns=list(COLUMNS))
    answer = model.predict(one, params=params)
    assert answer.p_slip[0] == pytest.approx(frame["p:family"][rows[0]], abs=1e-6)


def test_adaptation_candidates_are_scored_on_the_sessions_they_were_trained_for(first_run):
    root, payload = first_run
    out = root / "results" / "generalization"
    study = json.loads((out / "metrics.json").read_text())["adaptation"]
    # the ci profile: gin (it has batch norm, so every method runs) under per_session_grasp
    table = [(c["scaling"], c["family"], c["method"]) for c in study["candidates"]]
    methods = ("none", "coral", "dann", "adabn", "tent")
    assert table == [("per_session_grasp", "gin", m) for m in methods]
    assert study["k"] == 3 and study["epochs"] == 1 and study["not_applicable"] == {}
    frame = pd.read_csv(out / "test_predictions.csv")
    sizes = {"palm_down": 316, "palm_side": 322, "palm_45": 511}
    for c in study["candidates"]:
        assert c["sessions"] == ["palm_down", "palm_side", "palm_45"]
        assert c["cv_session"] == pytest.approx(np.mean(c["cv_session_folds"]))
        pred = frame[f"pred:adapt/per_session_grasp/gin/{c['method']}"]
        for group, n in sizes.items():  # each test file scored from its own predictions
            part = frame.orientation == group
            assert part.sum() == n
            want = (pred[part] == frame.slipped[part]).mean()
            assert c["test"][group]["acc"] == pytest.approx(want)
        if c["method"] != "none":
            diff = c["test"]["all"]["acc"] - study["candidates"][0]["test"]["all"]["acc"]
            assert c["vs_none"]["test"]["diff"] == pytest.approx(diff)
            assert 0 <= c["vs_none"]["test"]["p"] <= c["vs_none"]["test"]["p_holm"] <= 1
            folds = np.subtract(c["cv_session_folds"], study["candidates"][0]["cv_session_folds"])
            assert c["vs_none"]["cv_session_diff_folds"] == pytest.approx(folds)
    # adabn and tent adapt none's members at prediction: the same training, other predictions
    # on the new session only where the batch-norm statistics moved
    assert "test_pred" not in json.dumps(study)


def test_the_calibration_study_sets_the_registered_models_minimum(first_run):
    root, payload = first_run
    out = root / "results" / "generalization"
    written = json.loads((out / "metrics.json").read_text())
    cal, champion = written["calibration"], written["champion"]
    if cal is None:  # a champion without per-session scaling takes no calibration
        assert not champion["scaling"].startswith("per_session")
        pytest.skip("this champion's scaling is not per-session: no calibration to study")
    winner = written["selection"]["winner"]["scaling"]
    assert cal["scaling"] in (winner, f"{winner}_robust") and champion["scaling"] == cal["scaling"]
    models = ["champion", "champion_robust", "hist_gb"]
    rows = pd.read_csv(out / "calibration_loso.csv", dtype={"n": str})
    # the champion across families' rows (where it calibrates per session): as every model's
    winner = rows[rows.model == "winner"]
    assert len(winner) in (0, 3 * (2 + 1) + 3 * 2 * 2)
    rows = rows[rows.model != "winner"]
    assert list(cal["by_model"]) == models and cal["sessions"] == [
        "palm_down",
        "palm_side",
        "palm_45",
    ]
    size, mix = rows[rows.study == "size"], rows[rows.study == "mix"]
    assert len(size) == 3 * 3 * (2 + 1)  # models x held-out files x (2 draws of 5, all)
    assert len(mix) == 3 * 3 * 2 * 2  # models x files x 2 slip shares x 2 draws
    assert (mix.n == "20").all() and set(mix.slip_target) == {0.1, 0.9}
    for m in models:  # "full": the whole-file calibration's mean over the held-out files
        whole = size[(size.model == m) & (size.n == "all")].acc
        assert cal["by_model"][m]["full"] == pytest.approx(whole.mean())
        assert cal["mix_mean"][m] == pytest.approx(mix[mix.model == m].acc.mean())
    chosen = "champion_robust" if cal["statistic"] == "median_mad" else "champion"
    assert (cal["mix_mean"]["champion_robust"] > cal["mix_mean"]["champion"]) == (
        chosen == "champion_robust"
    )
    assert cal["minimum"] == cal["by_model"][chosen]["minimum"] == 5  # tolerance 1: the smallest
    # the registered model carries that minimum
    from tactilegcn.tracking.serving import Predictor

    client = mlflow.MlflowClient(store(root))
    fam = written["across_families"]  # the registered model: the winner across families
    local = client.download_artifacts(fam["run_id"], "model", str(root / "dl"))
    bundles = list(Path(local).rglob("*.pt"))
    assert fam["minimum"] == (5 if len(winner) else None)  # tolerance 1: the smallest size
    minimum = Predictor.load(bundles[0]).min_calibration
    assert len(bundles) == 1 and minimum == (fam["minimum"] or 10)


@pytest.mark.slow
def test_test_data_does_not_influence_training(
    first_run, repo_root, graph_root, tmp_path, monkeypatch
):
    root, first = first_run  # the same config again, into a store and results of its own
    real_load = generalization.load_graphs

    def scrambled(k, split, root):
        ds = real_load(k, split, root)
        if split == "test":  # different test readings and labels
            gen = torch.Generator().manual_seed(5)
            ds._payload["x"] = ds.readings[torch.randperm(len(ds), generator=gen)]
        return ds

    monkeypatch.setattr(generalization, "load_graphs", scrambled)
    second = run_stage(gen_config(repo_root, graph_root, tmp_path), tmp_path)
    assert first["selection"] == second["selection"]  # the choice never sees the test sets
    # adaptation: leave-one-session-out never sees a test file
    cv = [(c["method"], c["cv_session_folds"]) for c in first["adaptation"]["candidates"]]
    assert cv == [(c["method"], c["cv_session_folds"]) for c in second["adaptation"]["candidates"]]
    for role in ("reproduction", "champion"):
        again = loss_curve(tmp_path, second[role]["run_id"])
        assert loss_curve(root, first[role]["run_id"]) == again
        assert (
            first[role]["test"]["all"]["confusion_per_model"]
            != second[role]["test"]["all"]["confusion_per_model"]
        )
