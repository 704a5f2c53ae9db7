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

from . import paper
from .config import data_config, graph_config
from .files import atomic_path
from .results import MissingRunError, child_runs, read_json, sweep_points, write_json
from .tables import (
    connectivity_table,
    dataset_mismatches,
    dataset_table,
    depth_table,
    generalization_table,
    taxel_table,
    to_markdown,
    write_table,
)

log = logging.getLogger(__name__)

SAMPLE_KS = (0, 2, 4, 8)
METRICS = ("acc", "precision", "recall", "f1")


def collect(params: Mapping[str, Any]) -> dict[str, Any]:
    """This pipeline run's results, read from MLflow."""
    import mlflow

    from .tracking import tracking_uri

    results = Path(params["pipeline"]["results_dir"])
    client = mlflow.MlflowClient(tracking_uri(params["tracking"]))
    sweeps = {}
    for stage in ("sweep_depth", "sweep_connectivity"):
        meta = read_json(results / stage / "metrics.json", stage)
        points = sweep_points(child_runs(client, meta["parent_run_id"]))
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
    from .figures import (
        plot_accuracy_vs_depth,
        plot_accuracy_vs_k,
        plot_sample_graphs,
        plot_tactile_graph_3d,
    )
    from .graphs import edge_index_for
    from .schema import read_grasps
    from .sensor import taxel_coordinates_in
    from .tracking import git_commit

    found = collect(params)  # first: fail before writing anything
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

    headline = headline_metrics(found, mismatches)
    headline.update(commit=git_commit(), date=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d"))
    write_json(out / "metrics.json", headline)
    text = render_readme(found, headline, dataset, mismatches, depth, conn, gen)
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


def render_readme(found, headline, dataset, mismatches, depth, conn, gen) -> str:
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
    lines += [
        "",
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
