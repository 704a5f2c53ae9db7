"""The report's champion section: the model we register, chosen where the test shift is.

Everything here reads what the generalization and baselines stages logged (their MLflow runs,
read back by :mod:`tactilegcn.report.collect`) and their per-grasp test predictions; the paired
tests come from :mod:`tactilegcn.evaluation.stats`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from tactilegcn.evaluation.stats import (
    format_p,
    mcnemar_exact,
    paired_folds,
    paired_object_bootstrap,
    verdict,
)
from tactilegcn.report import paper
from tactilegcn.report.figures_test import calibration_size_summary
from tactilegcn.report.tables import to_markdown

TARGET_ALL, TARGET_EACH = 0.82, 0.78  # what the champion is asked to reach (issue's target)
ORIENTATIONS = tuple(paper.GENERALIZATION)  # the paper's order: palm_down, palm_45, palm_side
GROUPS = (*ORIENTATIONS, "all")


def _ci(entry: Mapping[str, Any]) -> str:
    lo, hi = entry["ci95"]["acc"]
    return f"{entry['acc']:.3f} [{lo:.3f}, {hi:.3f}]"


def selection_table(selection: Mapping[str, Any]) -> pd.DataFrame:
    rows = []
    for c in selection["candidates"]:
        row = {
            "scaling": c["scaling"],
            "augment": c["augment"],
            "k": c["k"],
            "epochs": c["epochs"],
        }
        row["cv_session"] = c["cv_session"]
        for name, acc in zip(c["sessions"], c["cv_session_folds"], strict=False):
            row[f"held_out_{name}"] = acc
        row["collapsed"] = c["collapsed"]
        rows.append(row)
    return pd.DataFrame(rows)


def augmentation_effect(selection: Mapping[str, Any]) -> dict[str, Any] | None:
    """The noise augmentation against none in session CV, over every pair of candidates that
    differ only in ``augment``: the pair's mean over its held-out sessions is one observation
    (``n`` = recipes; all of them are validated on the same 3 sessions), plus how many single
    folds the noise won. None without pairs."""
    by_recipe: dict[tuple, dict[str, list[float]]] = {}
    for c in selection["candidates"]:
        key = (c["scaling"], c["k"], c["epochs"])
        by_recipe.setdefault(key, {})[c["augment"]] = c["cv_session_folds"]
    pairs = [v for v in by_recipe.values() if {"none", "noise"} <= set(v)]
    if not pairs:
        return None
    recipes = paired_folds(
        [sum(v["noise"]) / len(v["noise"]) for v in pairs],
        [sum(v["none"]) / len(v["none"]) for v in pairs],
    )
    folds = paired_folds(
        [a for v in pairs for a in v["noise"]], [a for v in pairs for a in v["none"]]
    )
    return {**recipes, "folds": folds}


def augmentation_sentence(selection: Mapping[str, Any]) -> str | None:
    effect = augmentation_effect(selection)
    if effect is None:
        return None
    folds = effect["folds"]
    n = f"{effect['n']} recipes, each the mean of its held-out sessions"
    return (
        "**Does the authors' noise augmentation help?** Session CV of every recipe with and "
        "without it, paired recipe by recipe: "
        + verdict(effect["t_p"], effect["diff"], "noise", "no augmentation", "paired t-test", n)
        + f" Noise better on {effect['wins']} of the {effect['n']} recipes (sign test "
        f"{format_p(effect['sign_p'])}) and on {folds['wins']} of their {folds['n']} held-out "
        f"folds, worse on {folds['losses']}. The recipes share the same 3 sessions, so this is "
        "evidence about these training files, not a test on new sessions."
    )


def champion_test_table(champion: Mapping[str, Any], reproduction: Mapping[str, Any]):
    rows = []
    for g in GROUPS:
        c, r = champion["test"][g], reproduction["test"][g]
        rows.append(
            {
                "test set": g,
                "n": c["n"],
                "champion ensemble [95 % CI]": _ci(c["ensemble"]),
                "champion seeds (mean ± SD)": f"{c['acc']:.3f} ± {c['acc_std']:.3f}",
                "champion each seed": " ".join(f"{a:.3f}" for a in c["acc_per_seed"]),
                "reproduction ensemble [95 % CI]": _ci(r["ensemble"]),
                "reproduction seeds (mean ± SD)": f"{r['acc']:.3f} ± {r['acc_std']:.3f}",
            }
        )
    return pd.DataFrame(rows)


def paired_champion(frame: pd.DataFrame, n_boot: int, seed: int) -> dict[str, dict[str, Any]]:
    """Champion against the reproduction GCN on the same test grasps, per orientation and all."""
    out = {}
    for g in GROUPS:
        f = frame if g == "all" else frame[frame["orientation"] == g]
        y, a, b = f["slipped"].to_numpy(), f["pred"].to_numpy(), f["pred:reproduction"].to_numpy()
        objects, orient = f["object"].to_numpy(), f["orientation"].to_numpy()
        out[g] = {
            "bootstrap": paired_object_bootstrap(y, a, b, objects, orient, n_boot, seed),
            "mcnemar": mcnemar_exact(y, a, b),
        }
    return out


def against_baselines(
    champion: pd.DataFrame, baselines: pd.DataFrame, n_boot: int, seed: int
) -> pd.DataFrame:
    """The champion against every baseline method on the same 1149 test grasps (paired object
    bootstrap over all 30 test objects)."""
    if not (champion["slipped"].to_numpy() == baselines["slipped"].to_numpy()).all():
        raise ValueError("champion and baselines predictions are not of the same test grasps")
    y, objects = champion["slipped"].to_numpy(), champion["object"].to_numpy()
    orient, mine = champion["orientation"].to_numpy(), champion["pred"].to_numpy()
    rows = []
    for column in [c for c in baselines.columns if c.startswith("pred:")]:
        other = baselines[column].to_numpy()
        boot = paired_object_bootstrap(y, mine, other, objects, orient, n_boot, seed)
        lo, hi = boot["ci95"]
        better = "champion" if boot["diff"] > 0 else column.removeprefix("pred:")
        rows.append(
            {
                "method": column.removeprefix("pred:"),
                "test_all": float((other == y).mean()),
                "champion minus method [95 % CI]": f"{boot['diff']:+.3f} [{lo:+.3f}, {hi:+.3f}]",
                "p": format_p(boot["p"], floor=1 / n_boot).removeprefix("p = ").removeprefix("p "),
                "verdict": f"{better} better" if boot["p"] < 0.05 else "tie",
            }
        )
    return pd.DataFrame(rows)


def per_object_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per test object and orientation: grasps, slip share, champion and reproduction accuracy."""
    rows = []
    for (o, obj), f in frame.groupby(["orientation", "object"], sort=False):
        rows.append(
            {
                "orientation": o,
                "object": obj,
                "grasps": len(f),
                "slip share": float(f["slipped"].mean()),
                "champion": float((f["pred"] == f["slipped"]).mean()),
                "reproduction": float((f["pred:reproduction"] == f["slipped"]).mean()),
            }
        )
    out = pd.DataFrame(rows)
    out["orientation"] = pd.Categorical(out["orientation"], list(ORIENTATIONS))
    return out.sort_values(["orientation", "object"]).reset_index(drop=True)


def grouped_object_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per training object (all its orientations): grasps and each method's out-of-fold accuracy
    in object-grouped CV (the fold-model that never saw the object), sorted by the GCN's."""
    methods = [c.removeprefix("pred:") for c in frame.columns if c.startswith("pred:")]
    rows = []
    for obj, f in frame.groupby("object", sort=True):
        row: dict[str, Any] = {"object": obj, "grasps": len(f)}
        for m in methods:
            row[m] = float((f[f"pred:{m}"] == f["slipped"]).mean())
        rows.append(row)
    out = pd.DataFrame(rows)
    key = "gcn" if "gcn" in methods else methods[0]
    return out.sort_values([key, "object"]).reset_index(drop=True)


def grouped_object_lines(results_dir: str | Path) -> list[str]:
    path = Path(results_dir) / "baselines" / "cv_grouped_predictions.csv"
    if not path.is_file():
        return []
    table = grouped_object_table(pd.read_csv(path))
    key = "gcn" if "gcn" in table else table.columns[2]
    worst, best = table.iloc[0], table.iloc[-1]
    below = int((table[key] < 0.7).sum())
    return [
        f"**Per training object in object-grouped CV** (each grasp predicted by the fold-model "
        f"that never saw its object; round 0 of the baselines' grouped folds, n = {len(table)} "
        f"objects): `{key}` ranges from {worst[key]:.3f} ({worst['object']}) to "
        f"{best[key]:.3f} ({best['object']}); {below} of {len(table)} objects below 0.7.",
        "",
        to_markdown(table),
    ]


def scaling_table(baselines: Any, scalings: list[str]) -> pd.DataFrame:
    """Every baseline method under every scaling: session CV and test accuracy (all grasps)."""
    rows = []
    for method in baselines.run_ids:
        m = baselines.metrics[method]
        row: dict[str, Any] = {"method": method}
        for s in scalings:
            row[f"{s} cv_session"] = m.get(f"scaling/{s}/cv_session", math.nan)
            row[f"{s} test_all"] = m.get(f"scaling/{s}/test/all/acc", math.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def champion_section(
    gen: Mapping[str, Any],
    results_dir: str | Path,
    baselines: Any,
    scalings: list[str],
    diagnostics: Mapping[str, Any] | None,
    n_boot: int,
    seed: int,
) -> list[str]:
    """The markdown lines of the champion section (``gen``: the collected generalization)."""
    champion = gen["champion"]
    reproduction = {  # the collected run: MLflow's metrics plus its artifact's ensemble
        "test": {
            g: {
                **gen["test"][g],
                "ensemble": gen["ensemble"][g],
                "acc_per_seed": gen["acc_per_seed"][g],
            }
            for g in GROUPS
        }
    }
    selection = champion["selection"]
    results = Path(results_dir) / "generalization"
    lines = [
        "## The champion: each recording session calibrated on itself, chosen by "
        "leave-one-session-out validation",
        "",
        "The test files were recorded in other sessions than the training files, and the "
        "sensor's electrode baselines moved between sessions (see *What costs generalization* "
        "below). Random and object-grouped folds keep every session on both sides and cannot "
        "see that shift; leaving one training file (session) out can. The registered model "
        "`models:/tactilegcn-stability@champion` is therefore chosen by "
        f"**{selection['protocol']}** validation: {selection['rule']}. Per-session scalings "
        "standardise every electrode of a session by the mean and SD of that session's own "
        "unlabeled grasps (no labels, ever); a new session needs at least 10 of them "
        "(`tactilegcn predict --calibrate SESSION.csv INPUT.csv`).",
        "",
        f"Candidates (depth {gen['depth']}; final-epoch accuracy of each held-out session, "
        f"{selection['rounds']} round(s) of 3 folds):",
        "",
        to_markdown(selection_table(selection)),
        *([augment_text, ""] if (augment_text := augmentation_sentence(selection)) else []),
        f"**Champion: {champion['scaling']}"
        + (" with the noise augmentation" if champion.get("augment") == "noise" else "")
        + f", k = {champion['k']}, {champion['epochs']} epochs**, "
        f"{champion['seeds']} seeds "
        "trained on all training grasps, registered as their ensemble (mean slip probability). "
        f"The reproduction GCN (the paper's recipe as our profile runs it: {gen['scaling']}, "
        f"k = {gen['k']}, {gen['epochs']} epochs, {gen['seeds']} seeds) beside it:",
        "",
        to_markdown(champion_test_table(champion, reproduction)),
        "95 % intervals: bootstrap over the test objects within each orientation (n = 10 objects "
        "per orientation, 30 for all), 2000 resamples; ± : SD over the n = "
        f"{champion['seeds']} seeds.",
        "",
    ]
    ens = champion["test"]
    reached_all = ens["all"]["ensemble"]["acc"] >= TARGET_ALL
    low = [o for o in ORIENTATIONS if ens[o]["ensemble"]["acc"] < TARGET_EACH]
    lines += [
        f"**Target** (≥ {TARGET_ALL} on all 1149 test grasps, ≥ {TARGET_EACH} on each "
        f"orientation, nothing chosen on the test sets): all grasps "
        f"{ens['all']['ensemble']['acc']:.3f} ({'reached' if reached_all else 'not reached'}); "
        + (
            "every orientation reached."
            if not low
            else "below on "
            + ", ".join(f"{o} ({ens[o]['ensemble']['acc']:.3f})" for o in low)
            + "."
        ),
        "",
    ]
    pred_path = results / "test_predictions.csv"
    frame = pd.read_csv(pred_path) if pred_path.is_file() else None
    if frame is not None and "pred:reproduction" in frame:
        paired = paired_champion(frame, n_boot, seed)
        lines += [
            "**Champion against the reproduction GCN, paired on the same test grasps** (the "
            "verdict rests on the object bootstrap: objects are the independent units; McNemar "
            "treats every grasp as independent and is shown beside it):",
            "",
        ]
        for g, res in paired.items():
            boot, mc = res["bootstrap"], res["mcnemar"]
            n_text = f"{boot['n_objects']} objects, {boot['n']} grasps"
            lines.append(
                f"- {g}: "
                + verdict(boot["p"], boot["diff"], "the champion", "the reproduction GCN",
                          "paired object bootstrap", n_text, floor=1 / boot["n_boot"])
                + " McNemar: "
                + verdict(mc["p"], boot["diff"], "the champion", "the reproduction GCN",
                          f"exact McNemar, {mc['a_only']} : {mc['b_only']} discordant", mc["n"])
            )  # fmt: skip
        base_path = Path(results_dir) / "baselines" / "test_predictions.csv"
        if base_path.is_file():
            table = against_baselines(frame, pd.read_csv(base_path), n_boot, seed)
            lines += [
                "",
                "**The champion against every baseline** (all 1149 test grasps, paired object "
                f"bootstrap over the 30 test objects, {n_boot} resamples; `tie`: p ≥ 0.05):",
                "",
                to_markdown(table),
            ]
        lines += ["", "Per test object (accuracy over its grasps):", ""]
        lines += [to_markdown(per_object_table(frame))]
    if diagnostics:
        lines += _diagnostics_lines(diagnostics)
    size_path = results / "calibration_size.csv"
    if size_path.is_file():
        rows = pd.read_csv(size_path, dtype={"n": str})
        if len(rows):
            summary = calibration_size_summary(rows)
            lines += [
                "**How many unlabeled grasps a new session needs.** Each test file calibrated by "
                "n of its own grasps drawn at random (median, min and max over the draws), then "
                "the whole file scored:",
                "",
                to_markdown(summary.drop(columns=["order"])),
                "![accuracy vs calibration-set size](figures/calibration_size.png)",
                "",
            ]
    lines += grouped_object_lines(results_dir)
    if baselines is not None:
        lines += [
            "**Every method under every scaling** (baselines stage; session CV and test accuracy "
            "on all 1149 grasps; GCNs: the ensemble of their seeds):",
            "",
            to_markdown(scaling_table(baselines, scalings)),
        ]
    return lines


def _diagnostics_lines(scores: Mapping[str, Any]) -> list[str]:
    """AUC, ECE and accuracy per model and test file: is it the ranking or the threshold?"""
    rows = []
    for model, per in scores.items():
        for o in ORIENTATIONS:
            if o in per:
                rows.append({"model": model, "test set": o, **per[o]})
    if not rows:
        return []
    frame = pd.DataFrame(rows)
    lines = [
        "**Ranking or threshold?** ROC-AUC (ranking; 0.5 = chance), expected calibration error "
        "(ECE, 10 equal-width bins of p(slip)) and accuracy per test file:",
        "",
        to_markdown(frame),
    ]
    gap = frame.assign(gap=frame["auc"] - frame["acc"]).dropna(subset=["auc"])
    if len(gap):
        worst = gap.sort_values("gap").iloc[-1]
        kind = (
            "the threshold (its ranking is good, its calibration is off)"
            if (worst["auc"] >= 0.75 and worst["acc"] < 0.65)
            else "the ranking as much as the threshold"
        )
        lines += [
            f"The largest AUC-over-accuracy gap: {worst['model']} on {worst['test set']} "
            f"(AUC {worst['auc']:.3f}, accuracy {worst['acc']:.3f}, ECE {worst['ece']:.3f}): "
            f"there it is {kind}.",
            "",
        ]
    lines += [
        "![ROC](figures/test_roc.png)",
        "",
        "![reliability](figures/test_reliability.png)",
        "",
    ]
    return lines
