"""The report's README: its reproduction sections and the page that puts them together.

The sections compare this pipeline run's numbers with the paper's (:mod:`tactilegcn.report.paper`)
and describe the frozen recipe search and authors' protocol stages
(:mod:`tactilegcn.report.frozen`); each returns its Markdown lines. :func:`render_readme` puts
them, and the "beyond the paper" section (:mod:`tactilegcn.report.sections_beyond`), in order.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tactilegcn.report import paper
from tactilegcn.report.frozen import AuthorsResults, SearchResults, recipe_mismatches
from tactilegcn.report.tables import authors_table, factor_table, recipe_table, to_markdown
from tactilegcn.tracking.trials import RECIPE_BUDGET_S

# the authors' protocol's speed here: 16.1-21.1 s per epoch of the 50 stacked fold-models at
# batch size 1 (benchmarks/throughput.py, 4 runs on the 2-core CPU, 2026-12-15; README.md)
AUTHORS_EPOCH_S = (16.1, 21.1)
AUTHORS_EPOCHS = 512


def authors_hours() -> str:
    lo, hi = (s * AUTHORS_EPOCHS / 3600.0 for s in AUTHORS_EPOCH_S)
    return f"≈ {lo:.1f}–{hi:.1f} h"


def lr01_glorot_collapses(trials: list[dict[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per input scaling: (runs with a collapsed fold-model, runs) at lr 0.01 with Glorot."""
    sel = _trials_where(trials, lr=0.01, init="glorot")
    return {
        sc: (sum(t["collapsed"] > 0 for t in runs), len(runs))
        for sc in sorted({t["scaling"] for t in sel})
        for runs in [[t for t in sel if t["scaling"] == sc]]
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
        f"`python train.py train=authors` ({authors_hours()} per configuration on that CPU: "
        f"{AUTHORS_EPOCH_S[0]}–{AUTHORS_EPOCH_S[1]} s per epoch x {AUTHORS_EPOCHS} epochs, "
        "measured by benchmarks/throughput.py, see README.md).",
        "",
        "![authors' protocol](figures/authors_protocol.png)",
        "",
        to_markdown(authors_table(authors.trials)),
    ]
    return lines


def _lr_measured(trials: list[dict[str, Any]]) -> str:
    """What the search measured at lr 0.01 with Glorot, per input scaling."""
    counts = lr01_glorot_collapses(trials)
    if not counts:
        return ""
    parts = [f"{SCALING_WORDS.get(sc, sc)}: {dead} of {n}" for sc, (dead, n) in counts.items()]
    text = (
        "Measured in the search (runs with a collapsed fold-model, Adam at lr 0.01 with Glorot "
        f"initialisation, per input scaling): {'; '.join(parts)}. "
    )
    others = [dead for sc, (dead, _) in counts.items() if sc != "zscore"]
    if counts.get("zscore", (1, 0))[0] == 0 and counts["zscore"][1] and any(others):
        text += (
            "So lr 0.01 with Glorot trains with z-score inputs; the collapses came with the "
            "other input scalings. "
        )
    return text


SCALING_WORDS = {"zscore": "z-score inputs", "none": "raw inputs", "minmax": "min-max inputs",
                 "per_grasp": "per-grasp inputs"}  # fmt: skip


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
        "- **Learning rate.** The paper states 0.01, the authors' code defaults to 1e-4. "
        + (_lr_measured(search.trials) if search is not None else "")
        + f"Ours: {train['lr']:g} with a {train['lr_schedule']} schedule after a "
        f"{train['warmup_epochs']}-epoch warm-up.",
        f"- **Initialisation.** GCNConv's default is Glorot; ours is {train['init']}, chosen by "
        "the search (that Glorot shrinks the signal through a deep ReLU stack is a hypothesis, "
        "not measured here; the search's depth-10 counts are below).",
        f"- **Input scaling.** The authors' code feeds raw readings (its min-max flag is off "
        f"unless given, and then scales each split with its own statistics, the test set "
        f"included); ours is `{train['scaling']}`, fitted on each fold's training part only.",
        "- **Test-set use.** The paper does not say which epoch its test accuracies are from; "
        "the authors' code reports the maximum test accuracy over epochs, so the paper likely "
        "selects the epoch on the test set. Our generalization models train for a fixed number "
        "of epochs and the test sets influence nothing; \"The paper's protocol, run in full\" "
        "measures what choosing the test epoch would add to them (a diagnostic).",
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
        "(last epoch, selection-free). In the sweep tables and figures, ± (the `_std` columns, "
        f"the error bars) is the {sections['spread']}.",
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
        f"`_std`: {sections['spread']}.",
        "",
        *[f"- {line}" for line in sections["depth_verdict"]],
        "",
        "## Graph connectivity (depth 5, 8-8-16-16-32)",
        "",
        "![accuracy vs k](figures/accuracy_vs_k.png)",
        "",
        to_markdown(conn),
        f"`_std`: {sections['spread']}.",
        "",
        f"- {sections['k_verdict']}",
        "",
        f"## Generalization: the paper's reproduction GCN (depth {g['depth']}, k = {g['k']}, "
        f"{g['scaling']})",
        "",
        f"Trained on all training grasps for a fixed {g['epochs']} epochs ({g['models']} "
        "model(s), one per seed; nothing about the test sets influences training). Positive "
        "class: slip (1). This is the paper's experiment with our recipe; the model we register "
        "is the champion of the next section.",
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
    if g["models"] > 1:
        lines.append(f"- ± and the `_std` columns: SD over the n = {g['models']} models.")
    lines += ["", *sections["champion"], ""]
    lines += [*sections["differences"], *sections["baselines"], *sections["recipe"]]
    lines += sections["authors"]
    lines += sections["protocol"]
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
