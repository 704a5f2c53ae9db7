"""Section "What differs from the paper": every known difference of protocol, and what each
was measured to do where it was measured."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tactilegcn.report import paper
from tactilegcn.report.authors_gap import authors_bullet, authors_table, distances
from tactilegcn.report.frozen import SearchResults
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Section, heading
from tactilegcn.report.sweep_data import budget_sweep, laptop_sweep
from tactilegcn.report.tables import write_table

TITLE = "What differs from the paper"


def lr01_glorot_collapses(trials: list[dict[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per input scaling: (runs with a collapsed fold-model, runs) at lr 0.01 with Glorot."""
    sel = [t for t in trials if t["lr"] == 0.01 and t["init"] == "glorot"]
    return {
        sc: (sum(t["collapsed"] > 0 for t in runs), len(runs))
        for sc in sorted({t["scaling"] for t in sel})
        for runs in [[t for t in sel if t["scaling"] == sc]]
    }


def _search_text(search: SearchResults | None) -> str:
    if search is None:
        return ""
    counts = lr01_glorot_collapses(search.trials)
    parts = [f"{sc}: {dead} of {n}" for sc, (dead, n) in counts.items()]
    return (
        (
            " In the recipe search (object-grouped folds), runs with a collapsed fold-model at "
            "lr 0.01 with Glorot, per input scaling: " + "; ".join(parts) + "."
        )
        if parts
        else ""
    )


def _protocol_text(runs: list[Mapping[str, Any]]) -> str:
    lr01 = next(
        (r for r in runs if r["run"].startswith("authors") and float(r["lr"]) == 0.01), None
    )
    if lr01 is None:
        return ""
    return (
        f" The authors' protocol at lr 0.01 (batch 1, {lr01['scaling']}): {lr01['collapsed']}"
        f" of {lr01['members']} fold-models collapsed over 512 epochs."
    )


def _authors_line(inp: ReportInputs) -> list[str]:
    """The authors' protocol at the points furthest from the paper (``paper_budget`` stage)."""
    if inp.budget is None or not len(inp.budget.authors):
        return []
    depth_paper = {p.depth: p.acc for p in paper.DEPTH_WIDTH}
    found = {
        "depth": distances(
            laptop_sweep(inp.points("sweep_depth"), "depth", inp.train),
            budget_sweep(inp.budget, "depth"),
            depth_paper,
        ),
        "k": distances(
            laptop_sweep(inp.points("sweep_connectivity"), "k", inp.train),
            budget_sweep(inp.budget, "k"),
            paper.CONNECTIVITY,
        ),
    }
    table = authors_table(inp.budget.authors, found, inp.settings.tolerance)
    write_table(table, inp.tables / "authors_points")
    return [authors_bullet(table, found)]


def render(inp: ReportInputs) -> Section:
    t = inp.train
    runs = inp.protocol.meta["runs"] if inp.protocol is not None else []
    lines = [
        *heading(TITLE),
        f"- **Budget.** The pipeline's sweeps run the `{inp.profile}` profile ({t['rounds']} x "
        f"{t['folds']} folds, {t['epochs']} epochs); the paper 10 x 5 and 512. The headline "
        "point at the paper's budget is in *The paper's protocol in full*; the other points "
        "follow in the frozen `paper_budget` stage. The best-epoch statistic grows with the "
        "number of epochs (a maximum over more noisy estimates), the final epoch does not.",
        f"- **Batch size.** The authors' code: 1 (its flattening works for no other); ours "
        f"{t['batch_size']}, chosen by the recipe search.",
        f"- **Learning rate.** The paper's text: 0.01; the authors' code: 1e-4. Ours: "
        f"{t['lr']:g}, {t['lr_schedule']} schedule after a {t['warmup_epochs']}-epoch warm-up."
        + _protocol_text(runs)
        + _search_text(inp.search),
        f"- **Initialisation.** GCNConv's default (Glorot) in the authors' code; ours "
        f"{t['init']}, chosen by the search.",
        f"- **Input scaling.** The authors' code feeds raw readings, or with its flag min-max "
        f"per split (the test set scaled by its own statistics); ours `{t['scaling']}`, fitted "
        "on each fold's training part only.",
        "- **Test epoch.** The paper does not say which epoch its test table is from; the "
        "authors' code reports each test file's best epoch. Ours are fixed-epoch "
        "(*Test-epoch selection* measures the difference).",
        "- **Same as the paper.** The data (every count of the paper's dataset table), random "
        "5-fold CV stratified by label, the network (8-8-16-16-32, two linear layers), the "
        "hand-made graph (the authors' edge list, made symmetric: two of its edges are one-way), "
        "k-NN graphs in the sensor's X-Z plane.",
        *_authors_line(inp),
        "",
    ]
    return Section(TITLE, lines)
