"""The report stage: read this pipeline run's results back from MLflow and render ``reports/``.

Which runs belong to the pipeline run comes from the small results files the training stages
wrote (DVC-tracked): the sweeps' parent run ids and the generalization run id. Everything else
(points, test metrics, confusion matrices) is read from the MLflow store; a run that is not
there stops the report with a message naming it.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tactilegcn.config.views import data_config, graph_config
from tactilegcn.files import atomic_path
from tactilegcn.report import paper
from tactilegcn.report.frozen import (
    AuthorsResults,
    SearchResults,
    load_authors,
    load_search,
    recipe_mismatches,
)
from tactilegcn.report.tables import (
    authors_table,
    connectivity_table,
    dataset_mismatches,
    dataset_table,
    depth_table,
    factor_table,
    generalization_table,
    recipe_table,
    taxel_table,
    to_markdown,
    write_table,
)
from tactilegcn.tracking.summaries import (
    MissingRunError,
    child_runs,
    read_json,
    sweep_points,
    write_json,
)
from tactilegcn.tracking.trials import RECIPE_BUDGET_S

log = logging.getLogger(__name__)

SAMPLE_KS = (0, 2, 4, 8)
METRICS = ("acc", "precision", "recall", "f1")


def collect(params: Mapping[str, Any]) -> dict[str, Any]:
    """This pipeline run's results, read from MLflow."""
    import mlflow

    from tactilegcn.tracking.store import tracking_uri

    results = Path(params["pipeline"]["results_dir"])
    client = mlflow.MlflowClient(tracking_uri(params["tracking"]))
    sweeps = {}
    for stage in ("sweep_depth", "sweep_connectivity"):
        meta = read_json(results / stage / "metrics.json", stage)
        points = sweep_points(child_runs(client, meta["parent_run_id"], require_finished=True))
        if len(points) != meta["runs"]:
            raise MissingRunError(
                f"{stage}: MLflow holds {len(points)} run(s) under parent {meta['parent_run_id']}, "
                f"the stage logged {meta['runs']}"
            )
        sweeps[stage] = {
            "profile": meta["profile"],
            "points": points,
            "parent_run_id": meta["parent_run_id"],
        }
    gen_meta = read_json(results / "generalization" / "metrics.json", "generalization")
    try:
        run = client.get_run(gen_meta["run_id"])
    except Exception as exc:
        raise MissingRunError(
            f"MLflow store {client.tracking_uri!r} has no generalization run {gen_meta['run_id']}: "
            f"rerun `dvc repro -f generalization` or point MLFLOW_TRACKING_URI at its store"
        ) from exc
    if run.info.status != "FINISHED":
        raise MissingRunError(
            f"generalization run {run.info.run_id} is {run.info.status}, not FINISHED: rerun "
            "`dvc repro -f generalization`"
        )
    test: dict[str, dict[str, Any]] = {}
    for group in (*paper.GENERALIZATION, "all"):
        entry = {}
        for key in METRICS:
            for name in (key, f"{key}_std"):
                metric = f"test/{group}/{name}"
                if metric not in run.data.metrics:
                    raise MissingRunError(f"MLflow run {run.info.run_id} lacks metric {metric}")
                entry[name] = run.data.metrics[metric]
        test[group] = entry
    with tempfile.TemporaryDirectory() as tmp:
        art = json.loads(
            Path(client.download_artifacts(run.info.run_id, "test_metrics.json", tmp)).read_text()
        )
    for group, entry in test.items():
        entry["n"] = art["test"][group]["n"]
        entry["confusion"] = art["test"][group]["confusion"]
    profiles = {sweeps[s]["profile"] for s in sweeps} | {run.data.tags.get("tactilegcn.profile")}
    if len(profiles) != 1:
        raise MissingRunError(
            f"results come from different profiles {sorted(profiles)}: rerun "
            f"the pipeline with one profile"
        )
    return {
        "profile": profiles.pop(),
        "sweeps": sweeps,
        "generalization": {
            "run_id": run.info.run_id,
            "test": test,
            "epochs": art["epochs"],
            "models": art["models"],
            "depth": art["depth"],
            "k": art["k"],
        },
    }


def build_report(params: Mapping[str, Any]) -> dict[str, Any]:
    """Render every table and figure into ``pipeline.report_dir``; returns the headline metrics."""
    import mlflow

    from tactilegcn.data.graphs import edge_index_for
    from tactilegcn.data.schema import read_grasps
    from tactilegcn.data.sensor import taxel_coordinates_in
    from tactilegcn.evaluation.baselines import load_results as load_baselines
    from tactilegcn.report.figures import (
        plot_accuracy_vs_depth,
        plot_accuracy_vs_k,
        plot_sample_graphs,
        plot_tactile_graph_3d,
        plot_training_curves,
    )
    from tactilegcn.tracking.runs import git_commit
    from tactilegcn.tracking.store import tracking_uri

    found = collect(params)  # first: fail before writing anything
    results_dir = params["pipeline"]["results_dir"]
    baselines = load_baselines(mlflow.MlflowClient(tracking_uri(params["tracking"])), results_dir)
    search, authors = load_search(results_dir), load_authors(results_dir)
    data, graph = data_config(params), graph_config(params)
    out = Path(params["pipeline"]["report_dir"])
    tables, figures = out / "tables", out / "figures"

    dataset = dataset_table(data)
    mismatches = dataset_mismatches(dataset)
    write_table(dataset, tables / "dataset", index=True)
    write_table(taxel_table(), tables / "taxel_coordinates", digits=9)
    depth = depth_table(found["sweeps"]["sweep_depth"]["points"])
    conn = connectivity_table(found["sweeps"]["sweep_connectivity"]["points"])
    gen = generalization_table(found["generalization"]["test"])
    write_table(depth, tables / "depth_sweep")
    write_table(conn, tables / "connectivity_sweep")
    write_table(gen, tables / "generalization")

    coords = taxel_coordinates_in()
    edges = {k: edge_index_for(k, graph.manual_symmetric, graph.knn_axes) for k in SAMPLE_KS}
    plot_tactile_graph_3d(coords, edges[0], figures / "tactile_graph_3d.png")
    first = data.files_of("train")[0]
    grasps = read_grasps(data.raw_dir / first.name)
    for label, name in ((0, "stable"), (1, "slip")):
        n = int((grasps.labels == label).nonzero()[0][0])
        plot_sample_graphs(
            grasps.readings[n],
            coords,
            edges,
            figures / f"sample_graphs_{name}.png",
            title=f"{first.orientation}, row {n + 1}: {grasps.objects[n]} ({name})",
        )
    plot_accuracy_vs_depth(
        found["sweeps"]["sweep_depth"]["points"], figures / "accuracy_vs_depth.png"
    )
    plot_accuracy_vs_k(
        found["sweeps"]["sweep_connectivity"]["points"], figures / "accuracy_vs_k.png"
    )

    if search is not None:
        write_table(recipe_table(search.ranked), tables / "recipe_search")
        write_table(factor_table(search.trials), tables / "recipe_factors")
    if authors is not None:
        write_table(authors_table(authors.trials), tables / "authors_protocol")
        plot_training_curves(
            authors.curves,
            {t["run_id"]: f"lr {t['lr']:g}" for t in authors.trials},
            figures / "authors_protocol.png",
            title="Authors' protocol (partial): depth 5, k = 0, batch 1, raw readings",
            reference=paper.BEST_VALIDATION_ACC,
        )

    base_frame = None
    if baselines is not None:
        from tactilegcn.report.figures import plot_baselines

        base_frame = baselines_frame(baselines)
        write_table(base_frame, tables / "baselines")
        write_table(baselines_test_frame(baselines), tables / "baselines_test")
        cross = cross_orientation_frame(baselines)
        if len(cross):
            write_table(cross, tables / "cross_orientation")
        plot_rows = []
        for method in baselines.run_ids:
            m = baselines.metrics[method]
            plot_rows.append(
                {
                    "method": method,
                    "cv_random": m["cv_random"],
                    "cv_grouped": m["cv_grouped"],
                    "test_all": m["test/all/acc"],
                    "test_all_ci": (m["test/all/acc_ci_low"], m["test/all/acc_ci_high"]),
                }
            )
        paper_row = base_frame.iloc[-1]
        plot_baselines(
            plot_rows,
            figures / "baselines.png",
            paper_cv=paper.BEST_VALIDATION_ACC,
            paper_test=float(paper_row["test_all"]),
        )

    headline = headline_metrics(found, mismatches)
    headline.update(commit=git_commit(), date=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d"))
    headline["collapsed"] = {
        stage: sum(p["collapsed"] for p in found["sweeps"][stage]["points"])
        for stage in ("sweep_depth", "sweep_connectivity")
    }
    if search is not None:
        headline["recipe"] = {
            "search_winner": search.winner["recipe"],
            "profile_matches_winner": not recipe_mismatches(params["train"], search.winner),
        }
    if baselines is not None:
        headline["baselines_test_all"] = {
            method: baselines.metrics[method]["test/all/acc"] for method in baselines.run_ids
        }
    write_json(out / "metrics.json", headline)
    sections = {
        "baselines": baselines_section(
            baselines, base_frame, None if baselines is None else baseline_drift(data)
        ),
        "recipe": recipe_section(search, params["train"]),
        "authors": authors_section(authors),
        "differences": differences_section(found, search, authors, params["train"]),
    }
    text = render_readme(found, headline, dataset, mismatches, depth, conn, gen, sections)
    with atomic_path(out / "README.md") as tmp:
        tmp.write_text(text)
    log.info("report written to %s (profile %s)", out, found["profile"])
    return headline


def headline_metrics(found: Mapping[str, Any], mismatches: list[str]) -> dict[str, Any]:
    """The numbers a reader looks for first, ours beside the paper's."""
    depth_points = found["sweeps"]["sweep_depth"]["points"]
    conn_points = found["sweeps"]["sweep_connectivity"]["points"]
    ref = next((p for p in conn_points if p["depth"] == 5 and p["k"] == 0), None) or next(
        (p for p in depth_points if p["depth"] == 5 and p["k"] == 0), None
    )
    best = max(depth_points, key=lambda p: p["acc_final"])
    test = found["generalization"]["test"]
    return {
        "profile": found["profile"],
        "dataset_matches_paper": not mismatches,
        "depth5_k0": None
        if ref is None
        else {
            "paper": paper.BEST_VALIDATION_ACC,
            "val_acc_best_epoch": ref["acc_best_epoch"],
            "val_acc_final": ref["acc_final"],
        },
        "best_depth_by_final": {"depth": best["depth"], "val_acc_final": best["acc_final"]},
        "test_accuracy": {
            name: {"paper": paper.GENERALIZATION[name].accuracy, "ours": test[name]["acc"]}
            for name in paper.GENERALIZATION
        },
    }


def _pm(mean: float, std: float | None) -> str:
    return f"{mean:.3f}" if not std else f"{mean:.3f} ± {std:.3f}"


def _trials_where(trials: list[dict[str, Any]], **cond: Any) -> list[dict[str, Any]]:
    return [t for t in trials if all(t[k] == v for k, v in cond.items())]


def _collapse_share(trials: list[dict[str, Any]]) -> str:
    dead = sum(t["collapsed"] > 0 for t in trials)
    members = sum(t["members"] for t in trials)
    return (
        f"{dead} of {len(trials)} runs with collapsed fold-models "
        f"({sum(t['collapsed'] for t in trials)} of {members} fold-models)"
    )


def recipe_section(search: SearchResults | None, train: Mapping[str, Any]) -> list[str]:
    """ "How the training recipe was chosen": the search's protocol, ranking and factors."""
    lines = ["## How the training recipe was chosen", ""]
    if search is None:
        return lines + [
            "The recipe search has not run in this checkout (`results/recipe_search/` is "
            "missing): `dvc unfreeze recipe_search && dvc repro recipe_search`.",
            "",
        ]
    first = search.trials[0]
    best = search.winner
    mismatch = recipe_mismatches(train, best)
    per_depth = ", ".join(
        f"{k[len('acc_final_') :].replace('_', ' ')} {v:.3f}"
        for k, v in best.items()
        if k.startswith("acc_final_d")
    )
    stages = ", ".join(
        f"{name.upper()} ({meta['runs']} runs, parent run `{meta['parent_run_id']}`)"
        for name, meta in search.stages.items()
    )
    lines += [
        "The recipe (input scaling, learning rate and its schedule, batch size, weight decay, "
        "initialisation) was chosen by a Hydra multirun search (`recipe_search` stage, "
        "`conf/experiment/recipe_search_*.yaml`), never on the test sets and not on the folds "
        f"the sweeps above report: {first['rounds']} x {first['folds']}-fold "
        f"**{first['cv']}** cross-validation (objects never shared between training and "
        f"validation folds), seed {first['seed']}, {first['epochs']} epochs. Each recipe is "
        "trained at three probe configurations, the extremes of what the sweeps train: depth "
        "5 and depth 10 at k = 0 (the deep networks are the ones that died) and depth 5 at "
        "k = 23 (the complete graph, where every node averages all electrodes). A recipe's "
        "score is its mean final-epoch validation accuracy over its probes; the best recipe "
        "wins that has no collapsed fold-model at any probe and trained within "
        f"{RECIPE_BUDGET_S:.0f} s (its probes together, one thread each), because the default "
        "must also run the whole pipeline in 20 minutes on a 2-core CPU (a recipe over it is "
        "ranked, not chosen). Stage A is a grid over scaling x learning rate x initialisation "
        "x schedule (A23: its k = 23 probe); stage B varies batch size and weight decay around "
        "the winner of A and A23 (B23: their k = 23 probe), stage B1 (B1_23) tries batch size "
        "1 (the authors') around it.",
        "",
        f"Stages: {stages}; {search.runs} runs, {len(search.ranked)} recipes. Measured once "
        "(the stage is frozen); these tables are rendered from the summaries the search wrote "
        "from its MLflow runs (`results/recipe_search/*/`).",
        "",
        f"**Chosen: `{best['recipe']}`**, score {best['score']:.3f} ({per_depth}).",
        "",
        "The profile of this report uses exactly that recipe."
        if not mismatch
        else "**Warning:** this report's profile differs from the search's winner: "
        + "; ".join(mismatch),
        "",
        "Best ten recipes (all of them: [tables/recipe_search.md](tables/recipe_search.md)):",
        "",
        to_markdown(recipe_table(search.ranked, top=10)),
        "What each choice did over all runs of the search (a value's mean mixes the other "
        "factors it was paired with):",
        "",
        to_markdown(factor_table(search.trials)),
    ]
    return lines


def authors_section(authors: AuthorsResults | None) -> list[str]:
    """ "The authors' protocol (partial)": what of their protocol fits this machine."""
    lines = ["## The authors' protocol (partial)", ""]
    if authors is None:
        return lines + [
            "Not run in this checkout (`results/authors_protocol/` is missing): "
            "`dvc unfreeze authors_protocol && dvc repro authors_protocol`.",
            "",
        ]
    t = authors.trials[0]
    minutes = max(r["train_s"] for r in authors.trials) / 60.0
    lines += [
        "The `authors` profile runs the protocol of the authors' code: batch size 1 (all "
        "fold-models stacked, each advancing one grasp per step), raw readings, Adam with "
        "weight decay 5e-4 and a constant learning rate, Glorot initialisation, random folds; "
        "the paper's text gives lr 0.01, the code's default is 1e-4. Budget here: depth 5, "
        f"k = 0, {t['rounds']} x {t['folds']} folds and {t['epochs']} epochs (the paper: 10 x 5 "
        f"and 512), both learning rates side by side, {minutes:.0f} min of training each on "
        "a 2-core CPU (`authors_protocol` stage, parent run "
        f"`{authors.meta['parent_run_id']}`, measured once). The full protocol is "
        "`python train.py train=authors` (about 4 h per configuration on that CPU, see "
        "benchmarks/README.md).",
        "",
        "![authors' protocol](figures/authors_protocol.png)",
        "",
        to_markdown(authors_table(authors.trials)),
    ]
    return lines


def differences_section(
    found: Mapping[str, Any],
    search: SearchResults | None,
    authors: AuthorsResults | None,
    train: Mapping[str, Any],
) -> list[str]:
    """Where our numbers differ from the paper's, point by point, with the best explanation."""
    depth_points = {p["depth"]: p for p in found["sweeps"]["sweep_depth"]["points"]}
    p5 = depth_points.get(5)
    gaps = [p["acc_best_epoch"] - p["acc_final"] for p in depth_points.values()]
    lines = ["## Where we differ from the paper, and why", ""]
    if p5 is not None:
        lines += [
            f"- **Headline (depth 5, k = 0).** Paper {paper.BEST_VALIDATION_ACC:.3f}; ours "
            f"{p5['acc_best_epoch']:.3f} best epoch, {p5['acc_final']:.3f} final epoch, "
            f"{p5['collapsed']} of {p5['members']} fold-models collapsed.",
        ]
    lines += [
        f"- **Training budget.** {train['rounds']} x {train['folds']}-fold CV and "
        f"{train['epochs']} epochs here, the paper 10 x 5 and 512. Best-epoch accuracy takes a "
        "maximum over epochs of a noisy validation estimate, so it grows with the number of "
        "epochs even when the model does not; over our depth sweep it exceeds the final-epoch "
        f"accuracy by {min(gaps):.3f}-{max(gaps):.3f}.",
        f"- **Batch size.** The authors' code trains with batch size 1 (its flattening works "
        f"for no other); ours is {train['batch_size']}, chosen by the search. At batch size 1 "
        "an epoch is 3746 optimiser steps per fold-model.",
        f"- **Learning rate.** The paper states 0.01, the authors' code defaults to 1e-4. Adam "
        "at lr 0.01 on mini-batches kills Glorot-initialised ReLU networks (the search's "
        f"counts below). Ours: {train['lr']:g} with a {train['lr_schedule']} schedule after a "
        f"{train['warmup_epochs']}-epoch warm-up.",
        f"- **Initialisation.** GCNConv's Glorot initialisation shrinks the signal through a "
        f"ReLU stack; ours is {train['init']}.",
        f"- **Input scaling.** The authors' code feeds raw readings (its min-max flag is off "
        f"unless given, and then scales each split with its own statistics, the test set "
        f"included); ours is `{train['scaling']}`, fitted on each fold's training part only.",
        "- **Test-set use.** The authors' code reports the maximum test accuracy over epochs, "
        "i.e. it selects the epoch on the test set. Our generalization models train for a "
        "fixed number of epochs and the test sets influence nothing.",
    ]
    if search is not None:
        trials = search.trials
        lr01 = _trials_where(trials, lr=0.01)
        others = [t for t in trials if t["lr"] != 0.01]
        glorot10 = _trials_where(trials, init="glorot", depth=10)
        kaiming10 = _trials_where(trials, init="kaiming", depth=10)
        per_grasp = {k: _trials_where(trials, scaling="per_grasp", k=k) for k in (0, 23)}
        lines += [
            "- **What the search measured** (object-grouped folds, "
            f"{trials[0]['epochs']} epochs): lr 0.01: {_collapse_share(lr01)}; other learning "
            f"rates: {_collapse_share(others)}. Depth 10 with Glorot initialisation: "
            f"{_collapse_share(glorot10)}, mean final accuracy "
            f"{sum(t['acc_final'] for t in glorot10) / max(len(glorot10), 1):.3f}; with "
            f"Kaiming: {_collapse_share(kaiming10)}, "
            f"{sum(t['acc_final'] for t in kaiming10) / max(len(kaiming10), 1):.3f}.",
        ]
        if per_grasp[0] and per_grasp[23]:
            lines += [
                "- **Per-grasp standardisation and the complete graph.** Standardising each "
                "grasp's fingers over their 24 electrodes removes the sensor's baseline drift "
                "between recording sessions, but on the complete graph (k = 23) every node "
                "averages all electrodes, which that scaling makes 0: the network gets no input. "
                f"At k = 0: {_collapse_share(per_grasp[0])}; at k = 23: "
                f"{_collapse_share(per_grasp[23])}. So it is an option, not the default.",
            ]
    if authors is not None:
        parts = [
            f"lr {t['lr']:g}: best epoch {t['acc_best_epoch']:.3f}, final "
            f"{t['acc_final']:.3f}, {t['collapsed']}/{t['members']} collapsed"
            for t in sorted(authors.trials, key=lambda t: -t["lr"])
        ]
        lines += [
            f"- **The authors' protocol here** ({authors.trials[0]['epochs']} epochs, "
            f"1 round): {'; '.join(parts)}.",
        ]
    lines += [
        "- **Validation protocol.** Like the paper, the sweeps above use random folds, so "
        "grasps of one object are in training and validation folds; the recipe search used "
        "object-grouped folds, which score lower (new objects are harder).",
        "- **Dataset.** Identical counts (table above); the graph k = 0 is the authors' edge "
        "list made symmetric (two of its edges are one-way).",
        "",
    ]
    return lines


def baseline_drift(data: Any) -> dict[str, float]:
    """Per finger: the largest |mean reading of a training file - that of its test file| (counts).

    The sensor's baseline (its mean reading) shifts between recording sessions; this is how far
    each orientation's test session sits from its training session, per finger.
    """
    from tactilegcn.data.schema import read_grasps

    means = {}
    for f in (*data.files_of("train"), *data.files_of("test")):
        readings = read_grasps(data.raw_dir / f.name).readings  # [N, 24, 3]
        means[(f.split, f.orientation)] = readings.reshape(-1, 3).astype(float).mean(0)
    out = {}
    for i, finger in enumerate(("index", "middle", "thumb")):
        out[finger] = float(
            max(
                abs(means[("train", o)][i] - means[("test", o)][i])
                for (split, o) in means
                if split == "train" and ("test", o) in means
            )
        )
    return out


# test grasps per orientation, from the paper's dataset table (the size weights of its test_all)
PAPER_TEST_N = {
    o: paper.DATASET[o].test_stable + paper.DATASET[o].test_slip for o in paper.GENERALIZATION
}


def baselines_frame(b: Any):
    """Method x (random CV, grouped CV, test per orientation, test all) from the MLflow runs."""
    import pandas as pd

    from tactilegcn.evaluation.baselines import TEST_GROUPS

    rows = []
    for method in b.run_ids:
        m, r = b.metrics[method], b.details["methods"][method]
        row = {
            "method": method,
            "scaling": r["scaling"],
            "chosen": ", ".join(f"{k}={v}" for k, v in r["params"].items()) or "-",
            "cv_random": m["cv_random"],
            "cv_grouped": m["cv_grouped"],
        }
        for g in TEST_GROUPS:
            row[f"test_{g}"] = m[f"test/{g}/acc"]
        row["test_all_ci95"] = f"{m['test/all/acc_ci_low']:.3f}-{m['test/all/acc_ci_high']:.3f}"
        rows.append(row)
    paper_all = sum(paper.GENERALIZATION[g].accuracy * n for g, n in PAPER_TEST_N.items()) / sum(
        PAPER_TEST_N.values()
    )
    rows.append(
        {
            "method": "paper (GCN, best epoch; test epoch chosen on the test set)",
            "scaling": "-",
            "chosen": "-",
            "cv_random": paper.BEST_VALIDATION_ACC,
            "cv_grouped": float("nan"),
            **{f"test_{g}": paper.GENERALIZATION[g].accuracy for g in PAPER_TEST_N},
            "test_all": paper_all,
            "test_all_ci95": "-",
        }
    )
    return pd.DataFrame(rows)


def baselines_test_frame(b: Any):
    """Per method and test group: accuracy, precision, recall, F1 with 95 % bootstrap CIs, and
    the confusion matrix (tn, fp, fn, tp; slip is the positive class)."""
    import pandas as pd

    from tactilegcn.evaluation.baselines import TEST_GROUPS

    rows = []
    for method in b.run_ids:
        m = b.metrics[method]
        for g in TEST_GROUPS:
            row = {"method": method, "test": g}
            for key in ("acc", "precision", "recall", "f1"):
                row[key] = m[f"test/{g}/{key}"]
                row[f"{key}_ci95"] = (
                    f"{m[f'test/{g}/{key}_ci_low']:.3f}-{m[f'test/{g}/{key}_ci_high']:.3f}"
                )
            (tn, fp), (fn, tp) = b.details["methods"][method]["test"][g]["confusion"]
            row.update(n=tn + fp + fn + tp, tn=tn, fp=fp, fn=fn, tp=tp)
            rows.append(row)
    return pd.DataFrame(rows)


def cross_orientation_frame(b: Any):
    import pandas as pd

    rows = []
    for method in b.run_ids:
        cross = {k.split("/")[1]: v for k, v in b.metrics[method].items() if k.startswith("cross/")}
        if cross:
            rows.append(
                {
                    "method": method,
                    **{f"held_out_{o}": cross.get(o, float("nan")) for o in PAPER_TEST_N},
                    "trained_on_all_three_test_all": b.metrics[method]["test/all/acc"],
                }
            )
    return pd.DataFrame(rows)


def _spearman(a: list[float], b: list[float]) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


def baselines_section(b: Any, frame: Any, drift: Mapping[str, float] | None = None) -> list[str]:
    """ "Beyond the paper": does the graph help, and what generalizes to new objects."""
    lines = ["## Beyond the paper: baselines, object-grouped validation, honest test results", ""]
    if b is None:
        return lines + [
            "Not run in this checkout (`results/baselines/runs.json` is missing): "
            "`dvc repro baselines`.",
            "",
        ]
    cfg = b.details["config"]
    ours = frame[~frame["method"].str.startswith("paper")].set_index("method")
    lines += [
        "Every method sees the 72 readings of a grasp (index, middle, thumb: 24 electrodes each), "
        "the same folds and the same scaling options, fitted on training parts only "
        "(`baselines` stage, `tactilegcn.evaluation.baselines`; parent run "
        f"`{b.parent_run_id}`, one MLflow run per method, `tactilegcn.kind=baseline`). Each "
        "method's hyper-parameters and scaling (`zscore` or `per_grasp`) were chosen by "
        f"{cfg['train_folds']}-fold **object-grouped** CV on the training objects (seed "
        f"{cfg['selection_seed']}, folds no number below uses); the GCNs keep the profile's "
        "recipe and epochs and score their final epoch. Then, with that choice fixed: mean "
        f"accuracy over {cfg['rounds']} x {cfg['train_folds']} random folds (the sweeps' first "
        "round) and object-grouped folds, and one model trained on all training grasps scored "
        "on the test sets (10 objects never seen in training); a GCN's test model is the "
        "ensemble (mean probability) of the profile's round models, one per seed. The test "
        "sets influenced nothing. 95 % intervals: "
        f"percentile bootstrap over test grasps ({cfg['bootstrap']} resamples).",
        "",
        "![baselines](figures/baselines.png)",
        "",
        to_markdown(frame),
        "The paper's `test_all` is the mean of its three orientations weighted by their sizes; its "
        "test accuracies take the best epoch on the test set (the authors' code logs the "
        "maximum test accuracy over epochs). Per test set with precision, recall and F1: "
        "[tables/baselines_test.md](tables/baselines_test.md).",
        "",
    ]
    reading = []
    names = {
        "gcn": "the hand-made graph",
        "gcn_no_edges": "no edges (each node its own electrode)",
        "gcn_complete": "the complete graph (k = 23)",
    }
    ablations = [m for m in ("gcn_no_edges", "gcn_complete") if m in ours.index]
    if "gcn" in ours.index and ablations:
        shown = ["gcn", *ablations]
        g = ours.loc["gcn"]
        verdicts = []
        for m in ablations:
            a = ours.loc[m]
            diff = g["cv_grouped"] - a["cv_grouped"]
            verdicts.append(
                f"{names[m]} is {abs(diff):.3f} {'below' if diff > 0 else 'above'} the hand-made "
                f"graph on grouped CV and {abs(g['test_all'] - a['test_all']):.3f} "
                f"{'below' if g['test_all'] > a['test_all'] else 'above'} it on the test"
            )
        reading.append(
            "**Does the graph help?** The GCN on "
            + ", ".join(names[m] for m in shown)
            + ": grouped CV "
            + " / ".join(f"{ours.loc[m, 'cv_grouped']:.3f}" for m in shown)
            + ", test "
            + " / ".join(f"{ours.loc[m, 'test_all']:.3f}" for m in shown)
            + ". So "
            + "; ".join(verdicts)
            + "."
        )
    classical = [m for m in ours.index if not m.startswith("gcn")]
    if classical and "gcn" in ours.index:
        pick = max(classical, key=lambda m: ours.loc[m, "cv_grouped"])
        best_test = max(ours.index, key=lambda m: ours.loc[m, "test_all"])
        p, g, t = ours.loc[pick], ours.loc["gcn"], ours.loc[best_test]
        reading.append(
            "**GCN against classical models.** By grouped CV (the choice one can make without "
            f"the test) the best classical model is `{pick}` ({p['cv_grouped']:.3f}; test "
            f"{p['test_all']:.3f}); the GCN has {g['cv_grouped']:.3f} and test "
            f"{g['test_all']:.3f}. In hindsight the best test accuracy is `{best_test}`'s, "
            f"{t['test_all']:.3f} ({t['test_all_ci95']})."
        )
    gap_rg = (ours["cv_random"] - ours["cv_grouped"]).mean()
    gap_gt = (ours["cv_grouped"] - ours["test_all"]).mean()
    rho = (
        _spearman(list(ours["cv_grouped"]), list(ours["test_all"]))
        if len(ours) > 2
        else float("nan")
    )
    reading.append(
        "**What costs generalization.** Random folds put grasps of one object on both sides: "
        f"they score {gap_rg:.3f} higher than object-grouped folds on average over the methods. "
        f"The test sets cost another {gap_gt:.3f}: they are new objects, and they were "
        "recorded in other sessions, whose sensor baseline differs"
        + (
            " (the mean reading of a test file differs from its training file's by up to "
            + ", ".join(f"{v:.0f}" for v in drift.values())
            + " counts for the index, middle and thumb finger)"
            if drift
            else ""
        )
        + ", which no selection on the training objects sees. Across methods the rank "
        f"correlation of grouped CV with test accuracy is {rho:.2f} (Spearman), so grouped CV "
        f"is {'a poor' if not rho > 0.5 else 'a fair'} guide to the test; per-grasp "
        "standardisation, which removes each grasp's baseline, is the "
        "scaling the grouped CV chose for "
        + (
            ", ".join(f"`{m}`" for m in ours.index if ours.loc[m, "scaling"] == "per_grasp")
            or "no method"
        )
        + "."
    )
    gcn = b.details["methods"].get("gcn")
    if gcn is not None and gcn.get("test_per_model"):
        per = gcn["test_per_model"]["all"]
        reading.append(
            f"**Ensemble against single models.** The GCN's {len(per)} round models alone: test "
            + ", ".join(f"{a:.3f}" for a in per)
            + f"; their ensemble {gcn['test']['all']['acc']:.3f}."
        )
    lines += [f"- {r}" for r in reading] + [""]
    cross = cross_orientation_frame(b)
    if len(cross):
        lines += [
            "**Across orientations**: trained on the training grasps of the other two "
            "orientations, tested on the held-out orientation's test grasps (the last column: "
            "trained on all three, all test grasps).",
            "",
            to_markdown(cross),
        ]
    show = [m for m in ("gcn",) if m in b.details["methods"]]
    if classical:
        show.append(max(classical, key=lambda m: ours.loc[m, "cv_grouped"]))
    lines += [
        "Confusion matrices on all test grasps (rows: true stable, slip; columns: "
        "predicted stable, slip):",
        "",
    ]
    for method in show:
        cm = b.details["methods"][method]["test"]["all"]["confusion"]
        lines.append(f"- `{method}`: {cm}")
    lines.append("")
    return lines


def render_readme(found, headline, dataset, mismatches, depth, conn, gen, sections) -> str:
    profile = found["profile"]
    g = found["generalization"]
    lines = [
        "# TactileGCN reproduction report",
        "",
        "Generated by the `report` stage (`dvc repro`) from the runs in MLflow; do not edit.",
        "",
        f"- profile: **{profile}**",
        f"- commit: `{headline['commit']}`",
        f"- date: {headline['date']}",
        f"- sweeps: parent runs `{found['sweeps']['sweep_depth']['parent_run_id']}` (depth), "
        f"`{found['sweeps']['sweep_connectivity']['parent_run_id']}` (connectivity); "
        f"generalization run `{g['run_id']}`",
        "",
    ]
    if profile != "paper":
        lines += [
            f"> **Warning:** profile `{profile}` is not the paper's protocol (10 × 5-fold CV, "
            "512 epochs). Our numbers below are smaller-budget estimates; run "
            "`tactilegcn export-params train=paper && dvc repro` for the full protocol.",
            "",
        ]
    lines += [
        "Two protocols are shown for validation accuracy: **best epoch** (the paper's: per fold "
        "the maximum over epochs, which selects on the validation data) and **final** "
        "(last epoch, selection-free). ± is the standard deviation over CV rounds.",
        "",
        "## Dataset",
        "",
        "Counted from the downloaded CSVs. "
        + (
            "Identical to the paper's table."
            if not mismatches
            else "**Differs from the paper's table:** " + "; ".join(mismatches)
        ),
        "",
        to_markdown(dataset, index=True),
        "## Network depth and width (k = 0)",
        "",
        "`collapsed`: fold-models (of `members`) that ended no better than guessing: final "
        "validation accuracy at most the fold's majority-class rate + 0.02, or one class "
        "predicted for 95 % of its validation grasps. The figures ring such points in red.",
        "",
        "![accuracy vs depth](figures/accuracy_vs_depth.png)",
        "",
        to_markdown(depth),
        "## Graph connectivity (depth 5, 8-8-16-16-32)",
        "",
        "![accuracy vs k](figures/accuracy_vs_k.png)",
        "",
        to_markdown(conn),
        f"## Generalization (depth {g['depth']}, k = {g['k']})",
        "",
        f"Trained on all training grasps for a fixed {g['epochs']} epochs ({g['models']} "
        "model(s), one per seed; nothing about the test sets influences training). Positive "
        "class: slip (1).",
        "",
        to_markdown(gen),
        "Confusion matrices (rows: true stable, slip; columns: predicted stable, slip; mean over "
        "models):",
        "",
    ]
    for name, entry in g["test"].items():
        (a, b), (c, d) = entry["confusion"]
        lines.append(
            f"- {name}: [[{a:.1f}, {b:.1f}], [{c:.1f}, {d:.1f}]] (n = {entry['n']}), "
            f"accuracy {_pm(entry['acc'], entry['acc_std'])}"
        )
    lines += ["", *sections["differences"], *sections["baselines"], *sections["recipe"]]
    lines += sections["authors"]
    lines += [
        "## Tactile graphs",
        "",
        "![tactile graph](figures/tactile_graph_3d.png)",
        "",
        "Sample grasps as tactile graphs for k = 0, 2, 4, 8:",
        "",
        "![stable grasp](figures/sample_graphs_stable.png)",
        "",
        "![slipping grasp](figures/sample_graphs_slip.png)",
        "",
        "Taxel coordinates (inches): [tables/taxel_coordinates.md](tables/taxel_coordinates.md).",
        "",
    ]
    return "\n".join(lines)
