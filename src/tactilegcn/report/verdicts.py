"""The report's claims as tested verdicts: each number beside its test, n and p.

Built on :mod:`tactilegcn.evaluation.stats`. The sweeps' fold-models come from the configuration
runs' ``folds.csv`` (:func:`tactilegcn.report.collect.fold_accuracies`): fold i is the same
split for every depth and every k, because :func:`tactilegcn.training.folds.cv_folds` draws the
folds from the labels and the seed only, so two configurations pair fold by fold.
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
    oneway_anova,
    paired_folds,
    paired_object_bootstrap,
    significant,
    spearman,
    verdict,
)

PREDICTIONS_FILE = "test_predictions.csv"  # results/baselines/: one row per test grasp
PROTOCOLS = ("cv_random", "cv_grouped", "cv_session")
CHANCE = 0.5  # the test sets are balanced to within a few grasps (dataset table)
NEAR_CHANCE = 0.1  # "near chance": within this of 0.5


def has_folds(points: Sequence[Mapping[str, Any]]) -> bool:
    return bool(points) and all(p.get("fold_final") for p in points)


def spread_label(points: Sequence[Mapping[str, Any]], rounds: int) -> str:
    """What the sweeps' ± is over, with its n (``rounds``: the profile's, where no folds are)."""
    if has_folds(points):
        n = len(points[0]["fold_final"])
        r = len(set(points[0]["fold_round"]))
        return f"SD over n = {n} fold-models ({r} round(s) × {n // r} folds)"
    return f"SD of n = {rounds} round means (per-fold results not in the runs)"


def fold_spread(points: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The points with ``acc_*_std`` the SD over their fold-models (ddof 1) where they have them.

    The training stage logs the SD of the round means (2 rounds in the laptop profile), which
    says little about one fold-model's spread; the report shows the fold-models' own.
    """
    out = []
    for p in points:
        q = dict(p)
        if p.get("fold_final"):
            q["acc_final_std"] = float(np.std(p["fold_final"], ddof=1))
            q["acc_best_epoch_std"] = float(np.std(p["fold_best"], ddof=1))
        out.append(q)
    return out


def depth_optimum(points: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Is there a depth optimum? One-way ANOVA over depths of the fold-models' final accuracies.

    ``optimum`` is the best depth only when the ANOVA is significant; ``within_noise`` lists the
    depths whose paired t-test (same folds) against the best depth is not significant.
    None without per-fold data.
    """
    if not has_folds(points) or len(points) < 2:
        return None
    groups = {int(p["depth"]): p["fold_final"] for p in sorted(points, key=lambda p: p["depth"])}
    anova = oneway_anova(groups)
    best = max(groups, key=lambda d: np.mean(groups[d]))
    within = [
        d
        for d in groups
        if d == best or not significant(paired_folds(groups[best], groups[d])["t_p"])
    ]
    return {
        "test": "one-way ANOVA",
        "F": anova["F"],
        "p": anova["p"],
        "n_per_depth": len(groups[best]),
        "depths": list(groups),
        "significant": significant(anova["p"]),
        "optimum": best if significant(anova["p"]) else None,
        "best_mean_depth": best,
        "best_mean": float(np.mean(groups[best])),
        "within_noise": within,
    }


def depth_sentences(result: Mapping[str, Any] | None) -> list[str]:
    if result is None:
        return ["**Is there a depth optimum?** Not testable: the runs hold no per-fold results."]
    head = (
        f"**Is there a depth optimum?** One-way ANOVA over depths {result['depths'][0]}–"
        f"{result['depths'][-1]} on the fold-models' final validation accuracies (n = "
        f"{result['n_per_depth']} per depth): F = {result['F']:.2f}, {format_p(result['p'])}. "
    )
    within = ", ".join(str(d) for d in result["within_noise"])
    if not result["significant"]:
        return [
            head + "Not significant: the curve is flat, there is no depth optimum (the highest "
            f"mean, depth {result['best_mean_depth']}, is noise-level; depths within noise of it "
            f"by a paired t-test over the same folds: {within})."
        ]
    return [
        head + f"Significant: depth {result['optimum']} has the highest mean "
        f"({result['best_mean']:.3f}); within noise of it by a paired t-test over the same "
        f"folds: {within}."
    ]


def k1_vs_k0(points: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """k = 1 against k = 0 (the hand-made graph), paired over the same folds at one depth."""
    by_k = {int(p["k"]): p for p in points if p.get("fold_final")}
    if 0 not in by_k or 1 not in by_k or by_k[0]["depth"] != by_k[1]["depth"]:
        return None
    res = paired_folds(by_k[1]["fold_final"], by_k[0]["fold_final"])
    return {**res, "depth": int(by_k[0]["depth"])}


def k1_sentence(res: Mapping[str, Any] | None) -> str:
    if res is None:
        return "**k = 1 against k = 0:** not testable (no per-fold results for both)."
    word = verdict(
        res["t_p"], res["diff"], "k = 1", "k = 0 (hand-made)", "paired t-test over the same "
        "folds", res["n"],
    )  # fmt: skip
    return (
        f"**k = 1 against k = 0** (depth {res['depth']}, final epoch): k = 1 is higher on "
        f"{res['wins']} of {res['n']} folds ({res['ties']} ties), mean difference "
        f"{res['diff']:+.3f} (SD {res['sd']:.3f}); sign test {format_p(res['sign_p'])}. {word}"
    )


def protocol_agreement(per_method: Mapping[str, Mapping[str, float]]) -> pd.DataFrame:
    """Spearman rho, p, n of each validation protocol's method ranking against ``test_all``."""
    rows = []
    for protocol in PROTOCOLS:
        pairs = [
            (m[protocol], m["test_all"])
            for m in per_method.values()
            if m.get(protocol) is not None and np.isfinite(m[protocol])
        ]
        if len(pairs) < 3:
            continue
        res = spearman([a for a, _ in pairs], [b for _, b in pairs])
        rows.append(
            {"protocol": protocol, "spearman_rho": res["rho"], "p": res["p"], "n": res["n"]}
        )
    return pd.DataFrame(rows, columns=["protocol", "spearman_rho", "p", "n"])


def protocol_sentence(frame: pd.DataFrame) -> str:
    if not len(frame):
        return "Too few methods to rank validation protocols against the test."
    parts = []
    for r in frame.itertuples(index=False):
        stats_text = f"Spearman rho = {r.spearman_rho:.2f}, n = {r.n} methods, {format_p(r.p)}"
        if significant(r.p) and r.spearman_rho > 0:
            parts.append(f"`{r.protocol}` ranks methods as the test does ({stats_text})")
        else:
            parts.append(f"`{r.protocol}` cannot rank methods for the test ({stats_text})")
    return (
        "**Which validation protocol predicts the test ranking?** "
        + "; ".join(parts)
        + ". With this few methods only a strong correlation is significant at 0.05."
    )


def load_predictions(results_dir: str | Path) -> pd.DataFrame | None:
    """``results/baselines/test_predictions.csv``, or None when the baselines stage wrote none."""
    path = Path(results_dir) / "baselines" / PREDICTIONS_FILE
    return pd.read_csv(path) if path.is_file() else None


def graph_comparisons(
    predictions: pd.DataFrame | None, n_boot: int, seed: int
) -> list[dict[str, Any]]:
    """The GCN against its graph ablations on the same test grasps: paired bootstrap, McNemar."""
    if predictions is None:
        return []
    y = predictions["slipped"].to_numpy()
    objects = predictions["object"].to_numpy()
    orient = predictions["orientation"].to_numpy()
    out = []
    for other in ("gcn_no_edges", "gcn_complete"):
        a, b = "pred:gcn", f"pred:{other}"
        if a not in predictions or b not in predictions:
            continue
        pa, pb = predictions[a].to_numpy(), predictions[b].to_numpy()
        out.append(
            {
                "a": "gcn",
                "b": other,
                "bootstrap": paired_object_bootstrap(y, pa, pb, objects, orient, n_boot, seed),
                "mcnemar": mcnemar_exact(y, pa, pb),
            }
        )
    return out


def sentence(*args: Any, **kwargs: Any) -> str:
    """:func:`~tactilegcn.evaluation.stats.verdict` as a sentence of its own (capitalised)."""
    text = verdict(*args, **kwargs)
    return text[:1].upper() + text[1:]


def graph_sentences(comparisons: list[dict[str, Any]], available: bool) -> list[str]:
    names = {"gcn": "the hand-made graph", "gcn_no_edges": "no edges",
             "gcn_complete": "the complete graph (k = 23)"}  # fmt: skip
    if not available:
        return [
            "**Does the graph help? (paired tests)** Not available (run the baselines stage): "
            f"`results/baselines/{PREDICTIONS_FILE}` is missing."
        ]
    lines = []
    for c in comparisons:
        boot, mc = c["bootstrap"], c["mcnemar"]
        a, b = names[c["a"]], names[c["b"]]
        n_text = f"{boot['n_objects']} objects, {boot['n']} grasps"
        mc_test = f"exact McNemar, {mc['a_only']} : {mc['b_only']} discordant grasps"
        lines.append(
            f"**Does the graph help? {a} against {b}:** test accuracy difference "
            f"{boot['diff']:+.3f} (95 % object-bootstrap interval {boot['ci95'][0]:+.3f} to "
            f"{boot['ci95'][1]:+.3f}). "
            + sentence(
                boot["p"],
                boot["diff"],
                a,
                b,
                "paired object bootstrap",
                n_text,
                floor=1 / boot["n_boot"],
            )  # fmt: skip
            + " "
            + sentence(mc["p"], boot["diff"], a, b, mc_test, mc["n"])
        )
    return lines


def cross_orientation_sentence(cross: pd.DataFrame, own: Mapping[str, Mapping[str, float]]) -> str:
    """Held-out-orientation accuracies against chance and against the own-orientation test.

    ``own``: per method, its test accuracy per orientation when trained on all three.
    """
    cells = [
        (r["method"], c[len("held_out_") :], float(r[c]))
        for _, r in cross.iterrows()
        for c in cross.columns
        if c.startswith("held_out_") and np.isfinite(r[c])
    ]
    if not cells:
        return ""
    near = sum(abs(v - CHANCE) <= NEAR_CHANCE for _, _, v in cells)
    below = sum(v < own[m][o] for m, o, v in cells if o in own.get(m, {}))
    compared = sum(o in own.get(m, {}) for m, o, _ in cells)
    text = (
        f"{near} of {len(cells)} held-out accuracies are within {NEAR_CHANCE:g} of chance "
        f"({CHANCE:g}); {below} of {compared} are below the same method's test accuracy on that "
        "orientation when it was trained on all three."
    )
    if compared and below == compared:
        return text + ' So the paper\'s "robust to novel orientations" is not supported here.'
    return text
