"""The paper's two sweeps as the depth and connectivity sections read them, at both budgets.

A sweep at one budget is its points (mean accuracies per configuration) and its fold-model
table ``[fold-models, configurations]``, which :func:`~tactilegcn.evaluation.sweep_analysis.
analyse_sweep` tests: the laptop budget from this pipeline run's sweep stage (MLflow), the
paper's budget from the frozen ``paper_budget`` stage (``results/paper_budget/``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.evaluation.stats import format_p
from tactilegcn.evaluation.sweep_analysis import SweepAnalysis, analyse_sweep
from tactilegcn.report.frozen import BudgetResults


@dataclass(frozen=True)
class Sweep:
    """One budget's sweep: its label, per-point rows and (where complete) fold-model table."""

    label: str  # "laptop budget (2 x 5 folds, 64 epochs, ...)"
    detail: str  # what the label says in brackets
    points: pd.DataFrame  # x, acc_best_epoch, acc_final, spread lo/hi, collapsed, members
    table: np.ndarray | None  # [fold-models, points] final-epoch accuracies, None if unpaired
    test_share: float | None
    pending: list[int]  # swept values not run yet at this budget


def laptop_sweep(points: Sequence[Mapping[str, Any]], key: str, train: Mapping[str, Any]) -> Sweep:
    """A pipeline sweep (its points with fold-models, :func:`tactilegcn.report.collect.collect`)
    with SD bars over the fold-models."""
    rows = sorted(points, key=lambda p: p[key])
    detail = (
        f"{train['rounds']} x {train['folds']} folds, {train['epochs']} epochs, profile "
        f"`{train['profile']}`"
    )
    frame = pd.DataFrame(
        {
            "x": [int(p[key]) for p in rows],
            "acc_best_epoch": [float(p["acc_best_epoch"]) for p in rows],
            "acc_final": [float(p["acc_final"]) for p in rows],
            "sd_best": [
                float(np.std(p["fold_best"], ddof=1)) if p.get("fold_best") else None for p in rows
            ],
            "sd_final": [
                float(np.std(p["fold_final"], ddof=1)) if p.get("fold_final") else None
                for p in rows
            ],
            "collapsed": [int(p["collapsed"]) for p in rows],
            "members": [int(p["members"]) for p in rows],
        }
    )
    paired = (
        all(p.get("fold_final") for p in rows) and len({len(p["fold_final"]) for p in rows}) == 1
    )
    table = np.array([p["fold_final"] for p in rows]).T if paired else None
    shares = [p["test_share"] for p in rows if p.get("test_share")]
    share = float(np.mean(shares)) if shares else None
    return Sweep(f"laptop budget ({detail})", detail, frame, table, share, [])


def budget_sweep(budget: BudgetResults | None, figure: str) -> Sweep | None:
    """The paper-budget points of one figure (``depth``: k = 0; ``k``: depth 5), 95 % intervals
    over rounds; the fold-model table only once every point of the figure is done."""
    if budget is None:
        return None
    p = budget.points
    part = p[p["k"] == 0] if figure == "depth" else p[p["depth"] == 5]
    key = "depth" if figure == "depth" else "k"
    part = part.sort_values(key)
    done = part[part["status"] == "done"]
    frame = pd.DataFrame(
        {
            "x": done[key].astype(int).to_numpy(),
            "acc_best_epoch": done["acc_best_epoch"].to_numpy(float),
            "acc_final": done["acc_final"].to_numpy(float),
            "lo_best": done["acc_best_epoch_lo"].to_numpy(float),
            "hi_best": done["acc_best_epoch_hi"].to_numpy(float),
            "lo_final": done["acc_final_lo"].to_numpy(float),
            "hi_final": done["acc_final_hi"].to_numpy(float),
            "collapsed": done["collapsed"].astype(int).to_numpy(),
            "members": done["members"].astype(int).to_numpy(),
            "best_epoch_mean": done["best_epoch_mean"].to_numpy(float),
            "wall_s": done["wall_s"].to_numpy(float),
            "device": done["device"].astype(str).to_numpy(),
        }
    )
    pending = [int(x) for x in part[part["status"] != "done"][key]]
    table, share = None, None
    folds = budget.fold_models
    if not pending and len(folds):
        cols = []
        for x in frame["x"]:
            f = folds[
                (folds[key] == x)
                & ((folds["k"] == 0) if figure == "depth" else (folds["depth"] == 5))
            ]
            cols.append(f.sort_values(["round", "fold"])["acc_final"].to_numpy(float))
        if len({len(c) for c in cols}) == 1:
            table = np.column_stack(cols)
            share = float((folds["n_val"] / folds["n_train"]).mean())
    n = int(done["rounds"].max()) if len(done) else 10
    detail = f"{n} x 5 folds, 512 epochs, `train=paper`"
    return Sweep(f"paper's budget ({detail})", detail, frame, table, share, pending)


def points_table(
    laptop: Sweep,
    budget: Sweep | None,
    key: str,
    paper: Mapping[int, float],
    widths: Sequence[int] | None = None,
) -> pd.DataFrame:
    """Per swept value: (the last width,) the paper's value, ours at each budget (appendix)."""
    rows = []
    for r in laptop.points.itertuples(index=False):
        row: dict[str, Any] = {key: r.x}
        if widths is not None:
            row["width"] = widths[r.x - 1]
        row.update(
            paper=paper.get(r.x),
            laptop_best_epoch=r.acc_best_epoch,
            laptop_final=r.acc_final,
            laptop_final_sd=r.sd_final,
            laptop_collapsed=f"{r.collapsed}/{r.members}",
        )
        b = budget.points[budget.points["x"] == r.x] if budget is not None else []
        if len(b):
            b = b.iloc[0]
            row.update(
                budget_best_epoch=b.acc_best_epoch,
                budget_best_ci95=f"{b.lo_best:.3f}–{b.hi_best:.3f}",
                budget_final=b.acc_final,
                budget_final_ci95=f"{b.lo_final:.3f}–{b.hi_final:.3f}",
                budget_best_epoch_mean=b.best_epoch_mean,
                budget_collapsed=f"{b.collapsed}/{b.members}",
            )
        elif budget is not None:
            row.update(budget_best_epoch=None, budget_final=None)
        rows.append(row)
    return pd.DataFrame(rows)


def analyse(
    sweep: Sweep, factor: str, reference: int, trend: str | None = None, margin: float | None = None
) -> SweepAnalysis | None:
    """The sweep's tests (None while it is incomplete or unpaired)."""
    if sweep.table is None or sweep.test_share is None or sweep.pending:
        return None
    return analyse_sweep(
        sweep.table,
        list(sweep.points["x"]),
        factor,
        reference,
        sweep.test_share,
        trend=trend,
        margin=margin,
    )


def done_values(sweep: Sweep) -> str:
    """The done points' best-epoch accuracies, ``1: 0.906, 2: 0.907``."""
    p = sweep.points
    return ", ".join(f"{x}: {a:.3f}" for x, a in zip(p["x"], p["acc_best_epoch"], strict=True))


def _values(xs: Sequence[int]) -> str:
    return ", ".join(str(x) for x in xs) if xs else "none"


def format_tail_p(p: float) -> str:
    """A test's p as :func:`format_p` words it, but ``p < 1e-300`` where it underflowed to 0
    (a parametric tail below the smallest double; never a p of exactly 0)."""
    return "p < 1e-300" if p == 0 else format_p(p)


def omnibus_text(a: SweepAnalysis) -> str:
    """``Friedman chi2 = 26.8 (df 9, n = 10 fold-models ...), p = 0.0015; repeated-measures
    ANOVA F = 4.20 (df 9, 81), p = 0.0002`` (no Friedman for two configurations)."""
    f, r = a.friedman, a.rm_anova
    anova = f"repeated-measures ANOVA F = {r['F']:.2f} (df {r['df'][0]}, {r['df'][1]}), "
    anova += format_tail_p(r["p"])
    if f is None:
        return f"{anova} (n = {a.n} fold-models)"
    return (
        f"Friedman chi2 = {f['chi2']:.1f} (df {f['df']}, n = {f['n']} fold-models, each "
        f"trained at every {a.factor}), {format_tail_p(f['p'])}; {anova}"
    )


def ranks_text(a: SweepAnalysis, lowest: int = 3) -> str:
    """Where the omnibus effect lies: the points of lowest and highest mean Friedman rank."""
    if a.friedman is None:
        return "two configurations only"
    order = np.argsort(a.friedman["mean_ranks"])
    low = ", ".join(str(a.xs[i]) for i in sorted(order[:lowest]))
    high = ", ".join(str(a.xs[i]) for i in sorted(order[-lowest:]))
    return f"lowest mean ranks at {a.factor} {low}, highest at {high}"


def against_text(a: SweepAnalysis) -> str:
    """Which points lie below, above, within the equivalence margin of, or not significantly
    apart from the reference (``no significant difference`` split into equivalent and not
    shown equivalent where the analysis has a margin)."""
    ref, f = a.reference, a.factor
    tost = a.equivalence_holm is not None
    tests = "corrected resampled t" + (f" and TOST at ±{a.margin:g}" if tost else "")
    head = f"against {f} = {ref} ({tests}, Holm over {len(a.against)}): "
    lower, higher = a.lower(), a.higher()
    if lower or higher:
        head += f"lower at {f} {_values(lower)}; higher at {_values(higher)}"
    else:
        head += f"no {f} significantly lower or higher"
    if not tost:
        return head + (
            f"; no significant difference at {_values(a.not_different())}"
            if lower or higher
            else ""
        )
    same, unsure = a.equivalent(), a.not_shown_equivalent()
    parts = [
        f"equivalent to {f} = {ref} within ±{a.margin:g} at {f} {_values(same)}"
        if same
        else f"none equivalent to {f} = {ref} within ±{a.margin:g}"
    ]
    if unsure:
        parts.append(f"not shown equivalent at {f} {_values(unsure)}")
    return "; ".join([head, *parts])


def paper_agreement(
    xs: Sequence[int], ours: Sequence[float], paper: Mapping[int, float], tolerance: float
) -> dict[str, Any]:
    """Which points lie within ``tolerance`` of the paper's value, and the mean |difference|."""
    diffs = {
        int(x): float(o) - paper[int(x)] for x, o in zip(xs, ours, strict=True) if int(x) in paper
    }
    within = [x for x, d in diffs.items() if abs(d) <= tolerance]
    return {
        "n": len(diffs),
        "within": within,
        "mean_abs_diff": float(np.mean([abs(d) for d in diffs.values()])) if diffs else None,
        "diffs": diffs,
    }
