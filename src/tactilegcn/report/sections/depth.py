"""Section "Depth and width": the paper's first figure, at the laptop budget and the paper's.

The paper claims a peak at depth 5 (8-8-16-16-32, 0.927) with shallower and deeper networks
worse. Every depth is trained on the same fold-models, so the verdict comes from a
repeated-measures test over them (Friedman), then each depth against depth 5 with the
overlap-corrected t-test and two one-sided tests at the equivalence margin, each Holm-corrected
over the nine (:mod:`tactilegcn.evaluation.
sweep_analysis`); the claims table uses the paper's budget once all ten depths are in.
"""

from __future__ import annotations

import numpy as np

from tactilegcn.evaluation.stats import ALPHA
from tactilegcn.evaluation.sweep_analysis import SweepAnalysis
from tactilegcn.report import paper
from tactilegcn.report.figures_results import plot_accuracy_vs_depth
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Section, heading
from tactilegcn.report.sweep_data import (
    Sweep,
    against_text,
    analyse,
    budget_sweep,
    done_values,
    laptop_sweep,
    omnibus_text,
    paper_agreement,
    points_table,
    ranks_text,
)
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "Depth and width (k = 0)"
REFERENCE = 5  # the paper's chosen depth
PAPER = {p.depth: p.acc for p in paper.DEPTH_WIDTH}


def omnibus_p(a: SweepAnalysis) -> str:
    test = a.friedman or a.rm_anova
    name = "Friedman" if a.friedman else "repeated-measures ANOVA"
    return f"{name} p = {test['p']:.2g}"


def peak_verdict(a: SweepAnalysis) -> str:
    """Reproduced only when every other depth is significantly below depth 5."""
    if not a.not_different() and not a.higher():
        return "reproduced: every other depth is lower"
    if a.higher():
        return f"not reproduced: depth {', '.join(map(str, a.higher()))} higher than 5"
    lower, same = a.lower(), a.equivalent()
    tail = f"; lower at {', '.join(map(str, lower))}" if lower else ""
    if same:
        tail += f"; depth {', '.join(map(str, same))} equivalent to it within ±{a.margin:g}"
    return "not reproduced: no peak at 5" + tail


def verdict_text(a: SweepAnalysis) -> str:
    """The omnibus tests, where the effect lies, each depth against 5 and the highest mean."""
    test = a.friedman or a.rm_anova
    matters = "depth matters" if test["p"] < ALPHA else "no significant effect of depth"
    best = a.xs[int(np.argmax(a.means))]
    return (
        f"{omnibus_text(a)}: {matters}, {ranks_text(a)}; {against_text(a)}. Highest mean: "
        f"depth {best} ({max(a.means):.3f}); depth 5: {a.means[a.xs.index(REFERENCE)]:.3f}"
    )


def budget_lines(budget: Sweep | None, analysis: SweepAnalysis | None, tolerance: float):
    if budget is None:
        return ["- **Paper's budget:** not run (`results/paper_budget/` is missing)."]
    done = list(budget.points["x"])
    if analysis is None:
        return [
            f"- **Paper's budget** ({budget.detail}): {len(done)} of "
            f"{len(done) + len(budget.pending)} depths done (best epoch: "
            f"{done_values(budget)}); *pending:* depth{'s' if len(budget.pending) > 1 else ''} "
            f"{', '.join(map(str, budget.pending))} (the frozen `paper_budget` stage, resumable "
            "point by point). The verdict above is the laptop budget's until all are in."
        ]
    agree = paper_agreement(done, budget.points["acc_best_epoch"], PAPER, tolerance)
    return [
        f"- **Paper's budget** ({budget.detail}; tests on the final epoch): "
        f"{verdict_text(analysis)}.",
        f"- **Against the paper's points** (best epoch, the paper's statistic): "
        f"{len(agree['within'])} of {agree['n']} within ±{tolerance:g} "
        f"(mean |difference| {agree['mean_abs_diff']:.3f}).",
    ]


def render(inp: ReportInputs) -> Section:
    widths = list(inp.params["model"]["width_schedule"])
    laptop = laptop_sweep(inp.points("sweep_depth"), "depth", inp.train)
    budget = budget_sweep(inp.budget, "depth")
    plot_accuracy_vs_depth(laptop, budget, inp.figures / "accuracy_vs_depth.png")
    table = points_table(laptop, budget, "depth", PAPER, widths)
    write_table(table, inp.tables / "depth_sweep")
    margin = inp.settings.margin
    lap = analyse(laptop, "depth", REFERENCE, margin=margin)
    full = analyse(budget, "depth", REFERENCE, margin=margin) if budget is not None else None
    primary, which = (full, budget) if full is not None else (lap, laptop)
    lines = [
        *heading(TITLE),
        "The paper trains ten networks, depth 1 to 10, each layer's width from the schedule "
        "8-8-16-16-32-32-48-48-64-64 (so depth and last width change together), on the "
        "hand-made graph. Every depth is trained on the same folds: fold-model i of one depth "
        "is fold-model i of every other, and the tests pair them.",
        "",
        "![accuracy vs depth](figures/accuracy_vs_depth.png)",
        "",
    ]
    claims = []
    if lap is not None:
        agree = paper_agreement(
            list(laptop.points["x"]), laptop.points["acc_best_epoch"], PAPER, inp.settings.tolerance
        )
        lines += [
            f"- **Laptop budget** ({laptop.detail}"
            f"{inp.run_note(inp.sweep_parent('sweep_depth'), 'sweep run')}; the tests use the "
            f"final epoch, free of selection): {verdict_text(lap)}.",
            f"- **Against the paper's points** (laptop, best epoch): {len(agree['within'])} of "
            f"{agree['n']} within ±{inp.settings.tolerance:g}.",
        ]
    lines += budget_lines(budget, full, inp.settings.tolerance)
    lines += [
        "- Per depth: [tables/depth_sweep.md](tables/depth_sweep.md) (and the appendix).",
        "",
    ]
    if primary is not None:
        ref_mean = primary.means[primary.xs.index(REFERENCE)]
        claims.append(
            Claim(
                claim="a depth optimum at 5 (8-8-16-16-32); shallower and deeper worse",
                paper="0.927 at 5; 0.844–0.899 elsewhere",
                ours=f"{ref_mean:.3f} at 5 (final epoch); range {min(primary.means):.3f}–"
                f"{max(primary.means):.3f}",
                protocol=which.label,
                verdict=peak_verdict(primary),
                test=f"{omnibus_p(primary)}; each depth vs 5: corrected resampled t and TOST "
                f"at ±{margin:g}, Holm",
                section=TITLE,
            )
        )
    appendix = [
        "### Depth sweep, every point",
        "",
        "`laptop_*`: the pipeline's sweep (SD over its fold-models); `budget_*`: the paper's "
        "budget (95 % interval over its rounds' means); `collapsed`: fold-models that ended "
        "no better than guessing.",
        "",
        to_markdown(table),
    ]
    metrics = {}
    if lap is not None and lap.friedman is not None:
        metrics["depth_friedman_p_laptop"] = lap.friedman["p"]
    if full is not None and full.friedman is not None:
        metrics["depth_friedman_p_paper_budget"] = full.friedman["p"]
    return Section(TITLE, lines, claims=claims, appendix=appendix, metrics=metrics)
