"""Section "The paper's protocol in full": the headline point (depth 5, k = 0) at the paper's
budget with our recipe, and the authors' own protocol at its full 512 epochs.

From the frozen ``paper_protocol`` stage's record (``results/paper_protocol/``). The headline
claim (0.927) is judged by the 95 % t-interval over the 10 rounds' means (a round is one
complete 5-fold partition; its fold-models overlap, the rounds do not share a partition).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from tactilegcn.evaluation.repeated import round_interval
from tactilegcn.report import paper
from tactilegcn.report.figures_curves import plot_learning_curves
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Section, heading, interval, pending
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "The paper's protocol in full (depth 5, k = 0)"
FIGURE = "paper_protocol_curves.png"
PROTOCOLS = {
    "ours": "our recipe at the paper's budget (`train=paper`)",
    "authors": "the authors' protocol (`train=authors`: batch 1, Glorot, constant lr)",
}


def describe(run: Mapping[str, Any]) -> str:
    return PROTOCOLS.get(str(run["run"]).split("-")[0], str(run["run"]))


def runs_table(runs: list[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per run, then the paper's (its best-epoch validation accuracy only)."""
    rows = [
        {
            "run": r["run"],
            "rounds x folds": f"{r['rounds']} x {r['folds']}",
            "epochs": r["epochs"],
            "batch": r["batch_size"],
            "lr": f"{float(r['lr']):g}",
            "scaling": r["scaling"],
            "best_epoch": r["acc_best_epoch"],
            "final": r["acc_final"],
            "best_minus_final": r["gap"],
            "mean_best_epoch": r["best_epoch_mean"],
            "collapsed": f"{r['collapsed']}/{r['members']}",
            "wall_min": r["wall_s"] / 60.0,
        }
        for r in runs
    ]
    rows.append(
        {
            "run": "paper",
            "rounds x folds": "10 x 5",
            "epochs": paper.EPOCHS,
            "batch": 1,
            "lr": "0.01",
            "scaling": "–",
            "best_epoch": paper.BEST_VALIDATION_ACC,
        }
    )
    return pd.DataFrame(rows)


def rounds_of(curves: pd.DataFrame, run: str, key: str) -> dict[str, Any]:
    """A run's best-epoch (``best``) or last-epoch (``final``) accuracy with its 95 % interval
    over rounds, from its fold curves."""
    part = curves[curves["run"] == run].sort_values("epoch")
    per = part.groupby(["round", "member"])["val_acc"]
    values = per.max() if key == "best" else per.last()
    return round_interval(values.to_numpy(), values.index.get_level_values("round"))


def position(value: float, ci: list[float] | None) -> str:
    if ci is None:
        return "not judged by"
    return "inside" if ci[0] <= value <= ci[1] else "above" if value > ci[1] else "below"


def headline_verdict(ci: list[float] | None, value: float, target: float, tol: float) -> str:
    if ci is not None and ci[0] <= target <= ci[1]:
        return "reproduced: the paper's value lies in our interval"
    gap = value - target
    if abs(gap) <= tol + 1e-9:  # a difference of exactly tol (in floating point) is within
        return f"not reproduced: {gap:+.3f}, within ±{tol:g} but outside our interval"
    return f"not reproduced: {gap:+.3f}"


def _budget_lines(
    ours: Mapping[str, Any],
    machine: Mapping[str, Any],
    table: pd.DataFrame,
    ci: list[float] | None,
    fci: list[float] | None,
    target: float,
    run: str = "",
) -> list[str]:
    """Our recipe at the paper's budget: what was run, the runs table, its numbers; ``run``:
    its run link note."""
    return [
        f"The headline point with the paper's whole budget, {ours['rounds']} rounds of "
        f"{ours['folds']}-fold random CV and {ours['epochs']} epochs ({ours['members']} "
        f"fold-models), measured once on a {machine['cpus']}-core CPU (torch "
        f"{machine['torch']}{run}; the frozen `paper_protocol` stage, which `dvc repro` never "
        "reruns). The paper's statistic is the best epoch: per fold-model the maximum of its "
        "validation accuracy over the 512 epochs, averaged, which selects on the validation "
        "folds; the final epoch selects nothing.",
        "",
        to_markdown(table),
        f"- **Our recipe, the paper's budget:** best epoch {ours['acc_best_epoch']:.3f}"
        f"{interval(*(ci or (None, None)))} (95 % interval over its {ours['rounds']} rounds), "
        f"final epoch {ours['acc_final']:.3f}{interval(*(fci or (None, None)))}; the paper's "
        f"{target:.3f} is {position(target, ci)} that interval. "
        f"Choosing the best epoch adds {ours['gap']:+.3f}; the best epochs average "
        f"{ours['best_epoch_mean']:.0f} of 512; {ours['collapsed']} of {ours['members']} "
        f"fold-models collapsed; {ours['wall_s'] / 60:.0f} min.",
    ]


def _authors_line(r: Mapping[str, Any], run: str = "") -> str:
    """One bullet for a run of the authors' protocol; ``run``: its run link note."""
    scaling = {
        "none": "raw readings",
        "minmax": "min-max scaled readings (the authors' flag, as the paper's lr 0.01 implies)",
    }.get(r["scaling"], r["scaling"])
    return (
        f"- **The authors' protocol, lr {float(r['lr']):g}** ({r['rounds']} x {r['folds']} "
        f"folds, batch 1, {scaling}{run}): best epoch {r['acc_best_epoch']:.3f}, final "
        f"{r['acc_final']:.3f}, {r['collapsed']} of {r['members']} fold-models collapsed "
        f"({r['wall_s'] / 60:.0f} min)."
    )


def _headline_claim(
    ours: Mapping[str, Any], ci: list[float] | None, target: float, tolerance: float
) -> Claim:
    """The paper's headline claim (0.927 at depth 5, k = 0) against our best epoch."""
    return Claim(
        claim="92.7 % validation accuracy at depth 5, k = 0",
        paper=f"{target:.3f} (best epoch)",
        ours=f"{ours['acc_best_epoch']:.3f}{interval(*(ci or (None, None)))} best epoch; "
        f"{ours['acc_final']:.3f} final",
        protocol=f"paper's budget ({ours['rounds']} x {ours['folds']} folds, {ours['epochs']} "
        "epochs), our recipe",
        verdict=headline_verdict(ci, ours["acc_best_epoch"], target, tolerance),
        test=f"95 % t-interval over the {ours['rounds']} rounds' means",
        section=TITLE,
    )


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    prot = inp.protocol
    if prot is None:
        return Section(
            TITLE,
            lines
            + pending(
                "the paper_protocol stage has not run",
                "`dvc unfreeze paper_protocol && dvc repro paper_protocol`",
            ),
        )
    runs = prot.meta["runs"]
    table = runs_table(runs)
    write_table(table, inp.tables / "paper_protocol")
    plot_learning_curves(
        {r["run"]: prot.curves[prot.curves["run"] == r["run"]] for r in runs},
        inp.figures / FIGURE,
        reference=paper.BEST_VALIDATION_ACC,
    )
    ours = next(r for r in runs if r["run"] == "ours")
    best = rounds_of(prot.curves, "ours", "best")
    final = rounds_of(prot.curves, "ours", "final")
    ci, fci = best["ci95"], final["ci95"]
    target = paper.BEST_VALIDATION_ACC
    authors = [r for r in runs if r["run"].startswith("authors")]
    run = inp.run_note(ours.get("run_id"))
    lines += _budget_lines(ours, prot.meta["machine"], table, ci, fci, target, run)
    for r in sorted(authors, key=lambda r: float(r["lr"])):
        lines.append(_authors_line(r, inp.run_note(r.get("run_id"))))
    lines += [
        "",
        f"Validation accuracy (left; dashed: the paper's {target:.3f}) and training loss "
        "(right, log scale) per epoch, a thin line per fold-model, thick their mean:",
        "",
        f"![paper protocol curves](figures/{FIGURE})",
        "",
    ]
    claim = _headline_claim(ours, ci, target, inp.settings.tolerance)
    pid = inp.authors.meta.get("parent_run_id") if inp.authors is not None else None
    authors_runs = f", its runs under sweep run {inp.link(pid)}" if pid else ""
    appendix = [
        "### The authors' protocol stopped at 128 epochs (superseded)",
        "",
        "The `authors_protocol` stage ran the authors' protocol for 128 of its 512 epochs "
        "(1 x 5 folds, raw readings, lr 0.01 and 1e-4); the 512-epoch runs above supersede it. "
        f"Its record stays in `results/authors_protocol/`{authors_runs}.",
        "",
    ]
    metrics = {
        "headline_best_epoch": ours["acc_best_epoch"],
        "headline_best_epoch_ci95": ci,
        "headline_final": ours["acc_final"],
        "paper": target,
    }
    return Section(TITLE, lines, claims=[claim], appendix=appendix, metrics=metrics)
