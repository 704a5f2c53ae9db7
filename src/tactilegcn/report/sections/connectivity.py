"""Section "Connectivity": the paper's second figure, at the laptop budget and the paper's.

Two claims of the paper: accuracy falls as the k-NN graph gets denser, and no k-NN graph beats
the hand-made one (k = 0, 0.927). The first is tested with Page's trend test over the k-NN
graphs (k = 1 ... 23, the same fold-models at every k), the second by each k against k = 0
with the overlap-corrected t-test, Holm-corrected over the twelve; Friedman is the omnibus test.
"""

from __future__ import annotations

from collections.abc import Sequence

from tactilegcn.evaluation.comparison import Comparison, from_corrected_t, holm
from tactilegcn.evaluation.repeated import corrected_t
from tactilegcn.evaluation.sweep_analysis import SweepAnalysis, analyse_sweep
from tactilegcn.report import paper
from tactilegcn.report.figures_results import plot_accuracy_vs_k
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Section, heading
from tactilegcn.report.sweep_data import (
    Sweep,
    against_text,
    analyse,
    budget_sweep,
    done_values,
    format_tail_p,
    laptop_sweep,
    omnibus_text,
    paper_agreement,
    points_table,
)
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "Connectivity (depth 5)"
REFERENCE = 0  # the hand-made graph


def rises(xs: list[int], ys: list[float]) -> list[int]:
    """The k where a curve goes up from the previous k (the paper's zig-zag)."""
    return [x for x, a, b in zip(xs[1:], ys, ys[1:], strict=False) if b > a]


def _rises_text(sweep: Sweep) -> str:
    found = rises(list(sweep.points["x"]), list(sweep.points["acc_best_epoch"]))
    return ", ".join(map(str, found)) or "no k"


def shape_line(
    paper_rises: list[int], laptop: Sweep, budget: Sweep | None, steps: Sequence[str] = ()
) -> str:
    """Where each curve rises again (described): the paper's, the laptop's and the paper's
    budget's over the k done so far; ``steps``: each complete sweep's :func:`steps_text`."""
    text = (
        f"- **Shape**. The paper's curve rises again at k = "
        f"{', '.join(map(str, paper_rises))} (a zig-zag); the laptop curve (best epoch) rises "
        f"at {_rises_text(laptop)}"
    )
    if budget is not None and len(budget.points) > 1:
        done = "" if not budget.pending else f" over the k done, {_done_list(budget)}"
        text += f"; the paper's budget (best epoch{done}) at {_rises_text(budget)}"
    if steps:
        text += (
            ". Our step into each of those k (final epoch, that k minus the one before it; "
            "corrected resampled t, Holm over the steps; 95 % intervals unadjusted): "
            + "; ".join(steps)
        )
    return text + "."


def rise_steps(sweep: Sweep, at: list[int], grid: list[int]) -> list[Comparison] | None:
    """Our step into each k where the paper's curve rises (``at``): that k minus the k before
    it on the paper's ``grid``, paired over the fold-models (final epoch, corrected resampled
    t), Holm over the steps. A step whose two k the sweep lacks is left out; None while the
    sweep is incomplete or unpaired, or has none of the steps."""
    if sweep.table is None or sweep.test_share is None or sweep.pending:
        return None
    xs = [int(x) for x in sweep.points["x"]]
    steps = []
    for k in at:
        prev = grid[grid.index(k) - 1]
        if k not in xs or prev not in xs:
            continue
        i, j = xs.index(k), xs.index(prev)
        res = corrected_t(sweep.table[:, i], sweep.table[:, j], sweep.test_share)
        steps.append(from_corrected_t(res, f"k = {k}", f"k = {prev}", "fold-models"))
    return holm(steps, family="the steps into the paper's rises") if steps else None


def steps_text(name: str, steps: list[Comparison], paper_curve: dict[int, float]) -> str:
    """``laptop 1→3 -0.018 [-0.037, +0.002] (paper +0.004), ...: none rises or falls
    significantly; the paper's step outside our interval at k = 3``."""
    parts, outside = [], []
    for c in steps:
        k, prev = int(c.a.split("= ")[1]), int(c.b.split("= ")[1])
        theirs = paper_curve[k] - paper_curve[prev]
        lo, hi = c.ci95 if c.ci95 is not None else (c.diff, c.diff)
        parts.append(f"{prev}→{k} {c.diff:+.3f} [{lo:+.3f}, {hi:+.3f}] (paper {theirs:+.3f})")
        if not lo <= theirs <= hi:
            outside.append(k)
    moved = [
        f"{word} at k = {', '.join(c.a.split('= ')[1] for c in steps if c.verdict == v)}"
        for v, word in (("higher", "rises"), ("lower", "falls"))
        if any(c.verdict == v for c in steps)
    ]
    where = f"k = {', '.join(map(str, outside))}" if outside else "no k"
    return (
        f"{name} {', '.join(parts)}: "
        + (" and ".join(moved) if moved else "none rises or falls significantly")
        + f"; the paper's step outside our interval at {where}"
    )


def _done_list(budget: Sweep) -> str:
    return ", ".join(str(int(x)) for x in budget.points["x"])


def trend(sweep: Sweep) -> dict | None:
    """Page's test for a fall along the k-NN graphs (k >= 1) of a complete, paired sweep."""
    if sweep.table is None or sweep.pending or sweep.test_share is None:
        return None
    xs = list(sweep.points["x"])
    knn = [i for i, x in enumerate(xs) if x >= 1]
    if len(knn) < 3:
        return None
    res = analyse_sweep(
        sweep.table[:, knn],
        [xs[i] for i in knn],
        "k",
        xs[knn[0]],
        sweep.test_share,
        trend="decreasing",
    )
    return res.trend


def _sweep_lines(
    name: str, sweep: Sweep, a: SweepAnalysis, fall: dict | None, tol: float, run: str = ""
):
    """The sweep's verdict and its agreement with the paper; ``run``: its run link note."""
    agree = paper_agreement(
        list(sweep.points["x"]), sweep.points["acc_best_epoch"], paper.CONNECTIVITY, tol
    )
    text = [f"- **{name}** ({sweep.detail}{run}; tests on the final epoch): {omnibus_text(a)}"]
    if fall is not None:
        text[0] += (
            f"; Page's trend test for a fall over k = 1–23: L = {fall['L']:.0f}, "
            f"{format_tail_p(fall['p'])}"
        )
    text[0] += f"; {against_text(a)}."
    text.append(
        f"- **Against the paper's points** ({name.lower()}, best epoch): {len(agree['within'])} of "
        f"{agree['n']} within ±{tol:g}; ours minus the paper at k ≥ 1: "
        + ", ".join(f"{d:+.2f}" for k, d in agree["diffs"].items() if k >= 1)
        + "."
    )
    return text


def _none_higher(a: SweepAnalysis) -> str:
    """``reproduced: none higher (equivalent within ±0.02: k = 3; not significantly
    different: k = 1)``: the k not below k = 0, split by the equivalence test."""
    parts = []
    if a.equivalent():
        parts.append(f"equivalent within ±{a.margin:g}: k = {', '.join(map(str, a.equivalent()))}")
    if a.not_shown_equivalent():
        same = ", ".join(map(str, a.not_shown_equivalent()))
        parts.append(f"not significantly different: k = {same}")
    return "reproduced: none higher" + (f" ({'; '.join(parts)})" if parts else "")


def _claims(primary: SweepAnalysis, which: Sweep, fall: dict | None) -> list[Claim]:
    """The paper's two connectivity claims, judged on the primary sweep ``which``."""
    knn = [x for x in primary.xs if x >= 1]
    means = dict(zip(primary.xs, primary.means, strict=True))
    k1 = next(c for c in primary.against if c.a == "k = 1")
    return [
        Claim(
            claim="accuracy falls as the k-NN graph gets denser",
            paper=f"{paper.CONNECTIVITY[1]:.3f} at k = 1 to {paper.CONNECTIVITY[23]:.3f} at 23",
            ours=f"{means[knn[0]]:.3f} to {means[knn[-1]]:.3f} (final epoch)",
            protocol=which.label,
            verdict="reproduced" if fall is not None and fall["p"] < 0.05 else "not reproduced",
            test="Page's trend test over k = 1–23"
            + (f", {format_tail_p(fall['p'])}" if fall else ""),
            section=TITLE,
        ),
        Claim(
            claim="no k-NN graph beats the hand-made one (k = 0)",
            paper=f"{paper.CONNECTIVITY[0]:.3f} at k = 0, {paper.CONNECTIVITY[1]:.3f} at k = 1",
            ours=f"k = 1 minus k = 0: {k1.diff:+.3f} [{k1.ci95[0]:+.3f}, {k1.ci95[1]:+.3f}]",
            protocol=which.label,
            verdict=_none_higher(primary)
            if not primary.higher()
            else f"not reproduced: k = {', '.join(map(str, primary.higher()))} higher",
            test="each k vs 0: corrected resampled t"
            + (f" and TOST at ±{primary.margin:g}" if primary.margin is not None else "")
            + f", Holm (k = 1: Holm p = {k1.p_holm:.2g})",
            section=TITLE,
        ),
    ]


def render(inp: ReportInputs) -> Section:
    laptop = laptop_sweep(inp.points("sweep_connectivity"), "k", inp.train)
    budget = budget_sweep(inp.budget, "k")
    plot_accuracy_vs_k(laptop, budget, inp.figures / "accuracy_vs_k.png")
    table = points_table(laptop, budget, "k", paper.CONNECTIVITY)
    write_table(table, inp.tables / "connectivity_sweep")
    margin = inp.settings.margin
    lap = analyse(laptop, "k", REFERENCE, margin=margin)
    full = analyse(budget, "k", REFERENCE, margin=margin) if budget else None
    lap_fall = trend(laptop)
    full_fall = trend(budget) if budget is not None else None
    ks = sorted(paper.CONNECTIVITY)
    paper_rises = rises(ks, [paper.CONNECTIVITY[k] for k in ks])
    lines = [
        *heading(TITLE),
        "The paper's best network on the hand-made graph (k = 0) and on k-nearest-neighbour "
        "graphs (k = 1, 3, ..., 23; each electrode linked to its k nearest in the sensor's "
        "X-Z plane; k = 23 links every pair). Same folds at every k.",
        "",
        "![accuracy vs k](figures/accuracy_vs_k.png)",
        "",
    ]
    if lap is not None:
        run = inp.run_note(inp.sweep_parent("sweep_connectivity"), "sweep run")
        lines += _sweep_lines("Laptop budget", laptop, lap, lap_fall, inp.settings.tolerance, run)
    if budget is None:
        lines.append("- **Paper's budget:** not run (`results/paper_budget/` is missing).")
    elif full is None:
        done = list(budget.points["x"])
        lines.append(
            f"- **Paper's budget** ({budget.detail}): {len(done)} of "
            f"{len(done) + len(budget.pending)} k done (best epoch: {done_values(budget)}); "
            f"*pending:* k = {', '.join(map(str, budget.pending))}. The verdicts above are the "
            "laptop budget's until all are in."
        )
    else:
        lines += _sweep_lines("Paper's budget", budget, full, full_fall, inp.settings.tolerance)
    if lap is not None:
        steps = [
            steps_text(name, found, paper.CONNECTIVITY)
            for name, sweep in (("laptop", laptop), ("paper's budget", budget))
            if sweep is not None and (found := rise_steps(sweep, paper_rises, ks)) is not None
        ]
        lines.append(shape_line(paper_rises, laptop, budget, steps))
    lines += ["- Per k: [tables/connectivity_sweep.md](tables/connectivity_sweep.md).", ""]
    primary, which, fall = (
        (full, budget, full_fall) if full is not None else (lap, laptop, lap_fall)
    )
    claims = _claims(primary, which, fall) if primary is not None else []
    appendix = ["### Connectivity sweep, every point", "", to_markdown(table)]
    metrics = {}
    if lap is not None:
        k1 = next(c for c in lap.against if c.a == "k = 1")
        metrics.update(k1_minus_k0_laptop=k1.diff, k1_minus_k0_p_laptop=k1.p)
    return Section(TITLE, lines, claims=claims, appendix=appendix, metrics=metrics)
