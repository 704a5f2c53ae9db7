"""The report's model-family sections: every family against the paper's GCN on the same grasps,
and GIN's connectivity sweep beside the GCN's (is the drop with k GCN's over-smoothing?).

The families' numbers come from the baselines stage (same folds, seeds, recipe and statistics as
the GCN's row there); GIN's k sweep pairs with the connectivity sweep fold by fold, since
:func:`tactilegcn.training.folds.cv_folds` draws the folds from the labels and the seed only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.evaluation.stats import (
    format_p,
    mcnemar_exact,
    paired_folds,
    paired_object_bootstrap,
    significant,
    verdict,
)
from tactilegcn.report.figures_common import pyplot, save_png
from tactilegcn.report.tables import to_markdown

REFERENCE = "gcn"  # the paper's GCN on the hand-made graph (the baselines stage's row)
GROUPS = ("palm_down", "palm_45", "palm_side", "all")


def family_comparisons(
    predictions: pd.DataFrame, families: Sequence[str], n_boot: int, seed: int
) -> dict[str, dict[str, Any]]:
    """Each family against the GCN on the same test grasps: paired object bootstrap, McNemar."""
    y = predictions["slipped"].to_numpy()
    objects, orient = predictions["object"].to_numpy(), predictions["orientation"].to_numpy()
    ref = predictions[f"pred:{REFERENCE}"].to_numpy()
    out = {}
    for name in families:
        pred = predictions[f"pred:{name}"].to_numpy()
        out[name] = {
            "bootstrap": paired_object_bootstrap(y, pred, ref, objects, orient, n_boot, seed),
            "mcnemar": mcnemar_exact(y, pred, ref),
        }
    return out


def families_frame(
    metrics: Mapping[str, Mapping[str, float]],
    details: Mapping[str, Mapping[str, Any]],
    comparisons: Mapping[str, Mapping[str, Any]],
) -> pd.DataFrame:
    """One row per network (the GCN first): validation protocols, test accuracy with its object
    interval, and the paired difference from the GCN on the same test grasps."""
    rows = []
    for name in (REFERENCE, *comparisons):
        m, d = metrics[name], details[name]
        row = {
            "model": name,
            "class": d["model"]["target"].rsplit(".", 1)[-1] if "model" in d else "DenseGCN",
            "scaling": d["scaling"],
            "cv_random": m["cv_random"],
            "cv_grouped": m["cv_grouped"],
            "cv_session": m["cv_session"],
        }
        for g in GROUPS:
            row[f"test_{g}"] = m[f"test/{g}/acc"]
        row["test_all_ci95"] = f"{m['test/all/acc_ci_low']:.3f}–{m['test/all/acc_ci_high']:.3f}"
        if name in comparisons:
            boot, mc = comparisons[name]["bootstrap"], comparisons[name]["mcnemar"]
            row["minus_gcn"] = boot["diff"]
            row["minus_gcn_ci95"] = f"{boot['ci95'][0]:+.3f} to {boot['ci95'][1]:+.3f}"
            row["p_bootstrap"] = boot["p"]
            row["p_mcnemar"] = mc["p"]
        rows.append(row)
    return pd.DataFrame(rows)


def families_section(
    metrics: Mapping[str, Mapping[str, float]],
    details: Mapping[str, Mapping[str, Any]],
    predictions: pd.DataFrame | None,
    families: Sequence[str],
    config: Mapping[str, Any],
    seed: int,
) -> tuple[list[str], pd.DataFrame | None]:
    """The "Model families" section and its table (None when the families did not run)."""
    shown = [f for f in families if f in metrics]
    if not shown or REFERENCE not in metrics or predictions is None:
        return [], None
    n_boot = int(config["bootstrap"])
    comparisons = family_comparisons(predictions, shown, n_boot, seed)
    frame = families_frame(metrics, details, comparisons)
    lines = [
        "## Model families on the same folds",
        "",
        "Each family is one file, `conf/model/<name>.yaml` (README, *Adding a model*), trained "
        "by the baselines stage exactly as the GCN's row: the profile's recipe and epochs, the "
        "same random, object-grouped and leave-one-session-out folds, the test ensemble of "
        f"{config['seeds']} seeds, the hand-made graph (k = 0), the final epoch. The graph "
        "families (GIN, GraphSAGE, ChebConv, the residual GCN) keep the GCN's depth, widths and "
        "head, so only the graph layer differs; the tactile-image CNN reads each finger's 24 "
        "electrodes as a 12 × 11 image. A family chooses its scaling among "
        + ", ".join(f"`{s}`" for s in config["family_scalings"])
        + " by session CV (never the test sets). `minus_gcn`: test accuracy minus the GCN's on "
        f"the same grasps, 95 % paired bootstrap over test objects ({n_boot} resamples, 10 "
        "objects per orientation); `p_mcnemar`: exact McNemar on the discordant grasps.",
        "",
        to_markdown(frame),
        "",
    ]
    for name in shown:
        boot, mc = comparisons[name]["bootstrap"], comparisons[name]["mcnemar"]
        n_text = f"{boot['n_objects']} objects, {boot['n']} grasps"
        lines.append(
            f"- **`{name}` against the GCN:** "
            + verdict(
                boot["p"],
                boot["diff"],
                f"`{name}`",
                "the GCN",
                "paired object bootstrap",
                n_text,
                floor=1 / boot["n_boot"],
            )  # fmt: skip
            + f" McNemar: {mc['a_only']} : {mc['b_only']} discordant grasps, {format_p(mc['p'])}."
        )
    beats = [n for n in shown if significant(comparisons[n]["bootstrap"]["p"])]
    lines += [
        "",
        (
            "No family differs from the GCN on the test beyond noise: on these sessions the "
            "choice of network is not what limits generalization."
            if not beats
            else "Beyond noise: "
            + ", ".join(f"`{n}` ({comparisons[n]['bootstrap']['diff']:+.3f})" for n in beats)
            + "; every other family ties with the GCN."
        ),
        "",
    ]
    return lines, frame


def _by_k(points: Sequence[Mapping[str, Any]]) -> dict[int, Mapping[str, Any]]:
    return {int(p["k"]): p for p in points if p.get("fold_final")}


def oversmoothing(
    gcn_points: Sequence[Mapping[str, Any]], gin_points: Sequence[Mapping[str, Any]]
) -> dict[str, Any] | None:
    """GIN against the GCN at every k both swept (paired over the same fold-models), and the
    drop from the sparsest to the densest common k of each, compared paired fold by fold
    (difference in differences). None without per-fold results at two common ks."""
    gcn, gin = _by_k(gcn_points), _by_k(gin_points)
    ks = sorted(set(gcn) & set(gin))
    if len(ks) < 2 or any(len(gcn[k]["fold_final"]) != len(gin[k]["fold_final"]) for k in ks):
        return None
    rows = []
    for k in ks:
        res = paired_folds(gin[k]["fold_final"], gcn[k]["fold_final"])
        rows.append(
            {
                "k": k,
                "gcn": float(np.mean(gcn[k]["fold_final"])),
                "gcn_sd": float(np.std(gcn[k]["fold_final"], ddof=1)),
                "gin": float(np.mean(gin[k]["fold_final"])),
                "gin_sd": float(np.std(gin[k]["fold_final"], ddof=1)),
                "gin_minus_gcn": res["diff"],
                "wins": res["wins"],
                "n": res["n"],
                "t_p": res["t_p"],
            }
        )
    lo, hi = ks[0], ks[-1]

    def drop(p: Mapping[int, Mapping[str, Any]]) -> np.ndarray:
        return np.asarray(p[hi]["fold_final"]) - np.asarray(p[lo]["fold_final"])

    return {
        "table": pd.DataFrame(rows),
        "low": lo,
        "high": hi,
        "gcn_drop": paired_folds(gcn[hi]["fold_final"], gcn[lo]["fold_final"]),
        "gin_drop": paired_folds(gin[hi]["fold_final"], gin[lo]["fold_final"]),
        "did": paired_folds(drop(gin), drop(gcn)),
        "depths": sorted({int(gcn[k]["depth"]) for k in ks} | {int(gin[k]["depth"]) for k in ks}),
    }


def oversmoothing_sentences(res: Mapping[str, Any]) -> list[str]:
    """The verdict: is the k trend GCN's neighbour averaging, or the tactile graphs'?"""
    lo, hi, n = res["low"], res["high"], res["did"]["n"]
    g, i, did = res["gcn_drop"], res["gin_drop"], res["did"]
    test = "paired t-test over the same folds"
    lines = [
        f"**k = {hi} against k = {lo}:** the GCN changes by {g['diff']:+.3f} "
        f"({format_p(g['t_p'])}), GIN by {i['diff']:+.3f} ({format_p(i['t_p'])}; {test}, "
        f"n = {n} fold-models).",
        "**GIN's change against the GCN's** (difference in differences, fold by fold): "
        + verdict(did["t_p"], did["diff"], "GIN's", "the GCN's", test, n),
    ]
    gcn_falls = significant(g["t_p"]) and g["diff"] < 0
    gin_falls = significant(i["t_p"]) and i["diff"] < 0
    less = significant(did["t_p"]) and did["diff"] > 0
    if gcn_falls and less and not gin_falls:
        answer = (
            "GIN, which sums its neighbours and weighs its own node apart (a learnt eps), "
            "keeps its accuracy where the GCN loses it: the drop with k is over-smoothing, "
            "GCN's averaging, not a property of the tactile graphs."
        )
    elif gcn_falls and less:
        answer = (
            "Both fall with k, GIN significantly less: part of the GCN's drop is its "
            "averaging (over-smoothing), part is in the denser graphs themselves."
        )
    elif gcn_falls and gin_falls:
        answer = (
            "GIN falls as the GCN does (no significant difference in their drops): the drop "
            "with k is a property of the dense tactile graphs (every electrode mixed with "
            "distant ones), not of GCN's averaging."
        )
    elif gcn_falls:
        answer = (
            "The GCN falls; GIN's change is within noise, and so is the difference of the two "
            "drops: GIN suggests over-smoothing but the test cannot tell them apart."
        )
    else:
        answer = "The GCN does not fall significantly with k here: there is nothing to explain."
    table = res["table"]
    apart = [r for r in table.itertuples(index=False) if significant(r.t_p)]
    if apart:
        lines.append(
            "**At single k** (paired t-test over the same folds, p < 0.05), GIN and the GCN "
            "differ at "
            + ", ".join(f"k = {r.k} ({r.gin_minus_gcn:+.3f}, {format_p(r.t_p)})" for r in apart)
            + (
                f"; they tie at k = {', '.join(str(k) for k in tied)}."
                if (tied := [r.k for r in table.itertuples(index=False) if r not in apart])
                else "."
            )
        )
    return [*lines, f"**Verdict:** {answer}"]


def plot_gin_vs_gcn(res: Mapping[str, Any], path: str | Path) -> None:
    plt = pyplot()
    table = res["table"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, color in (("gcn", "tab:blue"), ("gin", "tab:orange")):
        ax.errorbar(
            table["k"], table[name], yerr=table[f"{name}_sd"], marker="o", capsize=3,
            color=color, label=name.upper(),
        )  # fmt: skip
    ax.set_xlabel("Connectivity [k]")
    ax.set_ylabel("Validation accuracy, final epoch")
    ax.set_title("GIN against the GCN over k (mean ± SD over fold-models)")
    ax.set_xticks(list(table["k"]))
    ax.grid(alpha=0.3)
    ax.legend()
    save_png(fig, path)


def oversmoothing_section(
    gcn_points: Sequence[Mapping[str, Any]],
    gin_points: Sequence[Mapping[str, Any]],
    figures: Path,
) -> tuple[list[str], pd.DataFrame | None]:
    """The "Over-smoothing" section, its table and figure (none without both sweeps' folds)."""
    res = oversmoothing(gcn_points, gin_points)
    if res is None:
        return [], None
    plot_gin_vs_gcn(res, figures / "gin_vs_gcn_k.png")
    depth = "/".join(str(d) for d in res["depths"])
    return [
        "## Over-smoothing? GIN against the GCN over k",
        "",
        "At k = 23 the GCN's first layer gives every node the mean of all 24 electrodes (its "
        "normalised adjacency is 1/24 everywhere). GIN (`conf/model/gin.yaml`: sum of the "
        "neighbours plus (1 + eps) times the node, eps learnt, then an MLP) does not average, "
        "so if the connectivity sweep's fall with k is over-smoothing, GIN should not fall. "
        "(On the complete graph GIN's neighbour sum is the same at every node too; only the "
        "learnt eps keeps a node's own reading apart, so GIN tests whether a network that can "
        "keep it does.) "
        f"Both at depth {depth}, the same profile, recipe and folds (`sweep_gin_connectivity` "
        "beside `sweep_connectivity`); fold-model i of one is fold-model i of the other.",
        "",
        "![GIN against GCN over k](figures/gin_vs_gcn_k.png)",
        "",
        to_markdown(res["table"]),
        "",
        *[f"- {line}" for line in oversmoothing_sentences(res)],
        "",
    ], res["table"]
