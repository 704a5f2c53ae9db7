"""The report stage: read this pipeline run's results back from MLflow and render ``reports/``.

:func:`build_report` is the orchestration: it reads the runs back (:mod:`tactilegcn.report.collect`)
and the frozen stages' summaries (:mod:`tactilegcn.report.frozen`), writes the tables
(:mod:`tactilegcn.report.tables`, :mod:`tactilegcn.report.frames`) and figures
(``tactilegcn.report.figures_*``), then the
headline metrics and the README (:mod:`tactilegcn.report.sections`,
:mod:`tactilegcn.report.sections_beyond`), whose claims carry their tests
(:mod:`tactilegcn.report.verdicts`). A run that is not in the store stops the report, before
anything is written, with a message naming it.
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.config.views import data_config, graph_config
from tactilegcn.data.drift import baseline_drift
from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.schema import read_grasps
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.files import atomic_path
from tactilegcn.report import paper
from tactilegcn.report.collect import collect, collect_baselines, collect_fold_curves
from tactilegcn.report.figures_baselines import baseline_rows, plot_baselines
from tactilegcn.report.figures_curves import plot_learning_curves, plot_training_curves
from tactilegcn.report.figures_graphs import (
    plot_sample_graphs,
    plot_tactile_graph_3d,
    shared_value_range,
)
from tactilegcn.report.figures_results import plot_accuracy_vs_depth, plot_accuracy_vs_k
from tactilegcn.report.figures_test import (
    plot_calibration_size,
    plot_reliability,
    plot_test_roc,
    read_test_predictions,
    scores_by_orientation,
)
from tactilegcn.report.frames import baselines_frame, baselines_test_frame, cross_orientation_frame
from tactilegcn.report.frozen import load_authors, load_search, recipe_mismatches
from tactilegcn.report.sections import (
    authors_section,
    differences_section,
    recipe_section,
    render_readme,
)
from tactilegcn.report.sections_beyond import baselines_section
from tactilegcn.report.sections_champion import champion_section
from tactilegcn.report.sections_models import families_section, oversmoothing_section
from tactilegcn.report.sections_protocol import (
    generalization_entries,
    load_protocol,
    protocol_section,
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
    write_table,
)
from tactilegcn.report.verdicts import (
    depth_optimum,
    depth_sentences,
    fold_spread,
    k1_sentence,
    k1_vs_k0,
    load_predictions,
    spread_label,
)
from tactilegcn.tracking.runs import git_commit
from tactilegcn.tracking.summaries import write_headline, write_json

log = logging.getLogger(__name__)

SAMPLE_KS = (0, 2, 4, 8)
SAMPLES = ((0, "stable"), (1, "slip"))
LEARNING_CURVE_KS = (0, 1, 23)  # the hand-made graph, the sparsest and the complete kNN graph


def build_report(params: Mapping[str, Any]) -> dict[str, Any]:
    """Render every table and figure into ``pipeline.report_dir``; returns the headline metrics."""
    found = collect(params)  # first: fail before writing anything
    results_dir = params["pipeline"]["results_dir"]
    baselines = collect_baselines(params)
    search, authors = load_search(results_dir), load_authors(results_dir)
    data, graph = data_config(params), graph_config(params)
    out = Path(params["pipeline"]["report_dir"])
    tables, figures = out / "tables", out / "figures"

    dataset = dataset_table(data)
    mismatches = dataset_mismatches(dataset)
    write_table(dataset, tables / "dataset", index=True)
    write_table(taxel_table(), tables / "taxel_coordinates", digits=9)
    # the sweeps' spread over their fold-models (the runs log the SD of the round means)
    depth_points = fold_spread(found["sweeps"]["sweep_depth"]["points"])
    conn_points = fold_spread(found["sweeps"]["sweep_connectivity"]["points"])
    depth = depth_table(depth_points)
    conn = connectivity_table(conn_points)
    gen = generalization_table(found["generalization"]["test"])
    write_table(depth, tables / "depth_sweep")
    write_table(conn, tables / "connectivity_sweep")
    write_table(gen, tables / "generalization")

    coords = taxel_coordinates_in()
    edges = {k: edge_index_for(k, graph.manual_symmetric, graph.knn_axes) for k in SAMPLE_KS}
    plot_tactile_graph_3d(coords, edges[0], figures / "tactile_graph_3d.png")
    first = data.files_of("train")[0]
    grasps = read_grasps(data.raw_dir / first.name)
    rows = {name: int((grasps.labels == label).nonzero()[0][0]) for label, name in SAMPLES}
    scale = shared_value_range(*(grasps.readings[n] for n in rows.values()))  # one colour scale
    for name, n in rows.items():
        plot_sample_graphs(
            grasps.readings[n],
            coords,
            edges,
            figures / f"sample_graphs_{name}.png",
            title=f"{first.orientation}, row {n + 1}: {grasps.objects[n]} ({name})",
            value_range=scale,
        )
    plot_accuracy_vs_depth(depth_points, figures / "accuracy_vs_depth.png")
    plot_accuracy_vs_k(conn_points, figures / "accuracy_vs_k.png")

    extra, scores = diagnostics_figures(params, found, figures)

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
            protocol_epochs=paper.EPOCHS,
        )

    base_frame = None
    if baselines is not None:
        base_frame = baselines_frame(baselines)
        write_table(base_frame, tables / "baselines")
        write_table(baselines_test_frame(baselines), tables / "baselines_test")
        cross = cross_orientation_frame(baselines)
        if len(cross):
            write_table(cross, tables / "cross_orientation")
        paper_row = base_frame.iloc[-1]
        plot_baselines(
            baseline_rows(baselines),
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
    write_headline(out, report_headline(headline))
    rounds = int(params["train"]["rounds"])
    sections = {
        "baselines": baselines_section(
            baselines,
            base_frame,
            None if baselines is None else baseline_drift(data),
            predictions=load_predictions(results_dir),
            seed=int(params["train"]["seed"]),
        ),
        "spread": spread_label(found["sweeps"]["sweep_depth"]["points"], rounds),
        "depth_verdict": depth_sentences(depth_optimum(found["sweeps"]["sweep_depth"]["points"])),
        "k_verdict": k1_sentence(k1_vs_k0(found["sweeps"]["sweep_connectivity"]["points"])),
        "champion": champion_section(
            found["generalization"],
            results_dir,
            baselines,
            list(params["pipeline"]["baselines"]["scalings"]),
            scores,
            int(params["pipeline"]["generalization"]["bootstrap"]),
            int(params["train"]["seed"]),
        ),
        "recipe": recipe_section(search, params["train"]),
        "authors": authors_section(authors),
        "protocol": protocol_section(
            load_protocol(results_dir), generalization_entries(results_dir), tables, figures
        ),
        "differences": differences_section(found, search, authors, params["train"]),
    }
    text = render_readme(found, headline, dataset, mismatches, depth, conn, gen, sections)
    text += "\n".join([*models_sections(params, found, baselines, tables, figures), *extra])
    with atomic_path(out / "README.md") as tmp:
        tmp.write_text(text)
    log.info("report written to %s (profile %s)", out, found["profile"])
    return headline


def models_sections(
    params: Mapping[str, Any], found: Mapping[str, Any], baselines: Any, tables: Path, figures: Path
) -> list[str]:
    """The model families against the GCN, and GIN's k sweep beside the GCN's (where they ran)."""
    lines = []
    b = params["pipeline"]["baselines"]
    families = [m for m in b["methods"] if m in params["models"]]
    if baselines is not None and families:
        section, frame = families_section(
            baselines.metrics,
            baselines.details["methods"],
            load_predictions(params["pipeline"]["results_dir"]),
            families,
            b,
            int(params["train"]["seed"]),
        )
        if frame is not None:
            write_table(frame, tables / "model_families")
        lines += section
    if "sweep_gin_connectivity" in found["sweeps"]:
        section, frame = oversmoothing_section(
            found["sweeps"]["sweep_connectivity"]["points"],
            found["sweeps"]["sweep_gin_connectivity"]["points"],
            figures,
        )
        if frame is not None:
            write_table(frame, tables / "gin_vs_gcn_k")
        lines += section
    return lines


def diagnostics_figures(
    params: Mapping[str, Any], found: Mapping[str, Any], figures: Path
) -> tuple[list[str], dict[str, Any] | None]:
    """Learning curves and, where their files exist, the test-set diagnostics (ROC,
    reliability, calibration size); returns the learning curves' README lines and the per-model,
    per-test-file AUC / ECE / accuracy (None without prediction files)."""
    results = Path(params["pipeline"]["results_dir"])
    points = found["sweeps"]["sweep_connectivity"]["points"]
    lines = []
    curves = collect_fold_curves(params, points, LEARNING_CURVE_KS)
    if curves:
        plot_learning_curves(curves, figures / "learning_curves.png")
        lines = [
            "## Learning curves",
            "",
            "Validation accuracy and training loss per epoch of the connectivity sweep's "
            "fold-models (thin: each fold-model, thick: their mean):",
            "",
            "![learning curves](figures/learning_curves.png)",
            "",
        ]
    else:
        log.info("no fold_curves.csv in the connectivity sweep's runs: no learning curves")
    gen_csv = results / "generalization" / "test_predictions.csv"
    base_csv = results / "baselines" / "test_predictions.csv"
    found_csv = [p if p.is_file() else None for p in (gen_csv, base_csv)]
    scores = None
    if any(found_csv):
        frames = read_test_predictions(*found_csv)
        plot_test_roc(frames, figures / "test_roc.png")
        plot_reliability(frames, figures / "test_reliability.png")
        scores = scores_by_orientation(frames)
    else:
        log.info("no %s or %s: no ROC or reliability figures", gen_csv, base_csv)
    size_csv = results / "generalization" / "calibration_size.csv"
    if size_csv.is_file() and len(pd.read_csv(size_csv)):
        plot_calibration_size(size_csv, figures / "calibration_size.png")
    else:
        log.info("no rows in %s: no calibration-size figure", size_csv)
    return lines, scores


def report_headline(details: Mapping[str, Any]) -> dict[str, Any]:
    """The report's DVC metrics (``headline.json``): the numbers of :func:`headline_metrics`
    without its strings (profile, commit, date, the tests' names) or lists."""
    out: dict[str, Any] = {"dataset_matches_paper": details["dataset_matches_paper"]}
    if details["depth5_k0"] is not None:
        out["depth5_k0"] = dict(details["depth5_k0"])
    if details["best_depth_by_final"] is not None:
        out["depth_anova_p"] = details["best_depth_by_final"]["p"]
    tests = details["test_accuracy"]
    out["test_paper"] = {name: v["paper"] for name, v in tests.items()}
    out["test_ours"] = {name: v["ours"] for name, v in tests.items()}
    out["collapsed"] = dict(details["collapsed"])
    return out


def headline_metrics(found: Mapping[str, Any], mismatches: list[str]) -> dict[str, Any]:
    """The numbers a reader looks for first, ours beside the paper's."""
    depth_points = found["sweeps"]["sweep_depth"]["points"]
    conn_points = found["sweeps"]["sweep_connectivity"]["points"]
    ref = next((p for p in conn_points if p["depth"] == 5 and p["k"] == 0), None) or next(
        (p for p in depth_points if p["depth"] == 5 and p["k"] == 0), None
    )
    optimum = depth_optimum(depth_points)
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
        # a depth is named only when the ANOVA over depths says the curve is not flat
        "best_depth_by_final": None
        if optimum is None
        else {
            "test": "one-way ANOVA over depths, fold-models' final validation accuracy",
            "F": optimum["F"],
            "p": optimum["p"],
            "n_per_depth": optimum["n_per_depth"],
            "optimum": optimum["optimum"],
            "depths_within_noise_of_best": optimum["within_noise"],
        },
        "test_accuracy": {
            name: {"paper": paper.GENERALIZATION[name].accuracy, "ours": test[name]["acc"]}
            for name in paper.GENERALIZATION
        },
    }
