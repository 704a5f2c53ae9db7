"""Section "A new recording session": domain adaptation chosen by leave-one-session-out, and a
calibration measured on held-out training files.

Both parts treat a recording session the robot has not seen: its readings are at hand before any
grasp is labeled. The adaptation candidates (results ``adaptation``; their test predictions in
the ``pred:adapt/...`` columns) are each compared with training without adaptation (``none``) by
a paired bootstrap over the 10 test objects, Holm-corrected over one scaling and family's
methods; the calibration study (results ``calibration`` and ``calibration_loso.csv``) reads no
test file at all.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from tactilegcn.evaluation.comparison import Comparison, from_bootstrap, holm
from tactilegcn.evaluation.stats import paired_object_bootstrap
from tactilegcn.report.figures_calibration import mix_summary_frame, plot_calibration_study
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown

TITLE = "A new recording session"
FIGURE = "calibration_loso.png"


def _column(c: Mapping[str, Any]) -> str:
    return f"pred:adapt/{c['scaling']}/{c['family']}/{c['method']}"


def comparisons(inp: ReportInputs, candidates: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Every method against ``none`` of its scaling and family on the test grasps (paired object
    bootstrap with the report's margin), Holm over each scaling and family's methods; keyed by
    the method's prediction column."""
    gen, s = inp.gen_predictions, inp.settings
    y, objects = gen["slipped"].to_numpy(), gen["object"].to_numpy()
    out: dict[str, Comparison] = {}
    groups = dict.fromkeys((c["scaling"], c["family"]) for c in candidates)
    for scaling, family in groups:
        mine = [c for c in candidates if (c["scaling"], c["family"]) == (scaling, family)]
        ref = _column({"scaling": scaling, "family": family, "method": "none"})
        comps = [
            from_bootstrap(
                paired_object_bootstrap(
                    y,
                    gen[_column(c)].to_numpy(),
                    gen[ref].to_numpy(),
                    objects,
                    s.n_boot,
                    s.seed,
                    margin=s.margin,
                ),  # fmt: skip
                f"`{family}` + `{c['method']}` (`{scaling}`)",
                f"`{family}` without adaptation",
            )
            for c in mine
            if c["method"] != "none"
        ]
        family_name = f"adaptation methods of {family} under {scaling}"
        for c, comp in zip(
            [c for c in mine if c["method"] != "none"], holm(comps, family_name), strict=True
        ):
            out[_column(c)] = comp
    return out


def adaptation_table(candidates: Sequence[Mapping[str, Any]], comps: Mapping[str, Any]) -> Any:
    rows = []
    for c in candidates:
        comp = comps.get(_column(c))
        lo, hi = c["test"]["all"]["ci95"]
        rows.append(
            {
                "scaling": c["scaling"],
                "family": c["family"],
                "method": c["method"],
                "LOSO per file": " / ".join(f"{a:.3f}" for a in c["cv_session_folds"]),
                "LOSO": c["cv_session"],
                "test all [95 % CI]": f"{c['test']['all']['acc']:.3f} [{lo:.3f}, {hi:.3f}]",
                "test Δ vs none": "–" if comp is None else f"{comp.diff:+.3f}",
                "Holm p": "–" if comp is None else f"{comp.p_holm:.3f}",
                "TOST Holm p": "–"
                if comp is None or comp.p_equivalence_holm is None
                else f"{comp.p_equivalence_holm:.3f}",
                "verdict": "reference" if comp is None else comp.verdict,
            }
        )
    return pd.DataFrame(rows)


def _adaptation_lines(
    inp: ReportInputs, study: Mapping[str, Any]
) -> tuple[list[str], list[str], Finding]:
    cands = study["candidates"]
    comps = comparisons(inp, cands)
    best = max(cands, key=lambda c: c["cv_session"])
    better = [c for c in comps.values() if c.verdict == "higher"]
    worse = [c for c in comps.values() if c.verdict == "lower"]
    same = [c for c in comps.values() if c.verdict == "equivalent"]
    skipped = "; ".join(f"{f}: {', '.join(m)}" for f, m in study["not_applicable"].items())
    lines = [
        "Deep CORAL, DANN, AdaBN and TENT (`tactilegcn.training.adaptation`, each as its paper "
        "defines it), for every scaling x family x method fixed in `conf/` "
        f"({len(cands)} candidates, {study['epochs']} epochs at k = {study['k']}, "
        f"{study['seeds']} member(s) per new session). **Validation**: each training file in "
        "turn is the new session, its readings the unlabeled target, its labels scoring the "
        "member trained on the other two (LOSO). **Test**: each test file is the new session, "
        "its readings the unlabeled target, read transductively as a user of a new session "
        "would have them. Every candidate: appendix *Every adaptation candidate*.",
        "",
        f"The best leave-one-session-out candidate is `{best['family']}` + `{best['method']}` "
        f"(`{best['scaling']}`): {best['cv_session']:.3f} (test "
        f"{best['test']['all']['acc']:.3f}). Against training without adaptation on the test, "
        f"after Holm's correction: {len(better)} of {len(comps)} significantly higher, "
        f"{len(worse)} lower, {len(same)} equivalent within ±{inp.settings.margin:g} (TOST), "
        "the rest without a significant difference"
        + "".join(f"; {c.sentence()}" for c in (*better, *worse))
        + f". With {study['seeds']} member(s) per candidate, these differences include the "
        "members' initialisation, which the bootstrap over test objects does not see (one "
        "member's LOSO accuracy for one recipe moved by more than 0.1 between trainings: "
        "README, *A new recording session*). No adaptation candidate is a candidate of the "
        "champion: a CORAL or DANN member is trained for one session's readings, which the "
        "registered model does not take."
        + (f" Not applicable (no batch norm): {skipped}." if skipped else ""),
        "",
    ]
    appendix = [
        "### Every adaptation candidate",
        "",
        "Leave-one-session-out accuracy per held-out training file and their mean; test "
        "accuracy (95 % interval over the 10 test objects) and the paired comparison with the "
        "same scaling and family without adaptation (Holm over that family's methods, for the "
        "difference and for the two one-sided tests at the equivalence margin):",
        "",
        to_markdown(adaptation_table(cands, comps)),
        "",
    ]
    finding = Finding(
        f"Domain adaptation to a new session (Deep CORAL, DANN, AdaBN, TENT; chosen by "
        f"leave-one-session-out): {len(better)} of {len(comps)} method-family-scaling "
        f"combinations beat training without adaptation on the test after Holm, {len(worse)} "
        f"fall below it; the best LOSO candidate (`{best['family']}` + `{best['method']}`, "
        f"{best['scaling']}) scores {best['cv_session']:.3f} LOSO and "
        f"{best['test']['all']['acc']:.3f} on the test.",
        TITLE,
    )
    return lines, appendix, finding


def _size_table(cal: Mapping[str, Any]) -> pd.DataFrame:
    by = cal["by_model"]
    sizes = list(next(iter(by.values()))["by_n"])
    rows = [
        {
            "model": m,
            "scaling": cal["models"][m]["scaling"],
            **{f"n = {n}": v["by_n"][n] for n in sizes},
            "all": v["full"],
            "minimum": v["minimum"],
        }
        for m, v in by.items()
    ]
    return pd.DataFrame(rows)


def _mix_table(rows: pd.DataFrame) -> pd.DataFrame:
    mix = mix_summary_frame(rows)
    wide = mix.pivot(index="model", columns="slip_target", values="acc")
    wide.columns = [f"{t:.0%} slip" for t in wide.columns]
    order = list(dict.fromkeys(rows["model"]))
    return wide.loc[order].reset_index()


def calibration_finding(cal: Mapping[str, Any]) -> Finding:
    """The minimum calibration and what a lopsided class mix costs the champion."""
    mix = {r["slip_target"]: r["acc"] for r in cal["mix"] if r["model"] == "champion"}
    best = max(mix, key=mix.get)
    worst = min(mix, key=mix.get)
    return Finding(
        f"A new session needs {cal['minimum']} unlabeled grasps to calibrate the GCN champion "
        f"(the smallest size within {cal['tolerance']:g} of a whole-file calibration on held-out "
        f"training files); calibrating with {worst:.0%} "
        f"slips instead of {best:.0%} costs {mix[best] - mix[worst]:.3f} "
        f"({mix[worst]:.3f} against {mix[best]:.3f}).",
        TITLE,
    )


def _calibration_lines(
    inp: ReportInputs, cal: Mapping[str, Any] | None
) -> tuple[list[str], list[str]]:
    rows = inp.calibration_loso
    if cal is None or rows is None or not len(rows):
        return pending("the calibration study on held-out training files", "`dvc repro`"), []
    plot_calibration_study(rows, inp.figures / FIGURE)
    mix_n = rows.loc[rows["study"] == "mix", "n"].iloc[0]
    statistic = {"mean_sd": "mean and SD", "median_mad": "median and MAD"}[cal["statistic"]]
    body = [
        "**How a new session's calibration holds up.** How many unlabeled grasps must "
        "calibrate a new session, and what if they are mostly "
        "stable or mostly slips? Each training file in turn is the new session, calibrated by "
        f"grasps drawn from it ({', '.join(list(cal['by_model']['champion']['by_n']))} or all; "
        f"{mix_n} with 10-90 % slips) and scored whole, for the champion's recipe, its "
        "median/MAD twin and a classical model; no test file is read (tables: appendix "
        "*The calibration study*). "
        f"**Minimum calibration: {cal['minimum']} grasps**, the GCN champion's: the smallest "
        f"size from which on its mean accuracy stays within {cal['tolerance']:g} of the "
        "whole-file calibration's ("
        + ", ".join(f"{m} {v['minimum']}" for m, v in cal["by_model"].items())
        + "); the registered model, the champion across families, has its own by the same rule "
        "and refuses fewer (`tactilegcn calibrate --model`, `tactilegcn predict`, `mlflow "
        f"models serve`). **Statistic: {statistic}** (mean over the mix "
        "draws: "
        + ", ".join(f"{m} {v:.3f}" for m, v in cal["mix_mean"].items())
        + f"); the champion is trained with `{cal['scaling']}`.",
        "",
        f"![accuracy against calibration size and class mix](figures/{FIGURE})",
        "",
    ]
    appendix = [
        "### The calibration study",
        "",
        "Mean accuracy on the held-out training file over the held-out files and the draws, by "
        "calibration size, and each model's minimum:",
        "",
        to_markdown(_size_table(cal)),
        "",
        f"By the share of slips among {mix_n} calibration grasps:",
        "",
        to_markdown(_mix_table(rows)),
        "",
        f"Rules: {cal['rule']}; {cal['statistic_rule']}.",
        "",
    ]
    return body, appendix


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    study = (inp.gen_metrics or {}).get("adaptation")
    gen = inp.gen_predictions
    if study is None or gen is None or not any(c.startswith("pred:adapt/") for c in gen):
        return Section(
            TITLE, lines + pending("the domain-adaptation study", "`dvc repro generalization`")
        )
    body, appendix, finding = _adaptation_lines(inp, study)
    cal = (inp.gen_metrics or {}).get("calibration")
    cal_body, cal_appendix = _calibration_lines(inp, cal)
    findings = [finding] + ([calibration_finding(cal)] if cal is not None else [])
    return Section(
        TITLE, lines + body + cal_body, findings=findings, appendix=appendix + cal_appendix
    )
