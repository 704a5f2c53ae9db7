"""Section "The champion across families": graph networks, the tactile CNN, classical models and
mean ensembles of them, compared by leave-one-session-out validation on the same folds, and the
winner (the registered model) on the test files.

Everything here is results ``across_families`` (:mod:`tactilegcn.evaluation.families`): the
candidates and the rule come from ``conf/`` and are fixed before the test is scored; the test
accuracy is scored once, for the winner.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown

TITLE = "The champion across families"


def candidate_table(fam: Mapping[str, Any]) -> pd.DataFrame:
    """Every candidate: its members, LOSO accuracy per held-out file, mean and interval."""
    rows = []
    for c in sorted(fam["candidates"], key=lambda c: -c["loso"]):
        lo, hi = c["ci95"]
        rows.append(
            {
                "candidate": f"`{c['name']}`" + (" (winner)" if c["name"] == fam["winner"] else ""),
                "members": len(c["members"]),
                "LOSO per file": " / ".join(f"{a:.3f}" for a in c["loso_folds"]),
                "LOSO [95 % CI]": f"{c['loso']:.3f} [{lo:.3f}, {hi:.3f}]",
                "eligible": "yes" if c["eligible"] else "no (mixed statistics)",
            }
        )
    return pd.DataFrame(rows)


def _members(fam: Mapping[str, Any]) -> str:
    parts = []
    for m in fam["members"]:
        kind = m.get("family") or m.get("classical")
        params = ", ".join(f"{k} {v}" for k, v in m["params"].items())
        parts.append(f"`{m['name']}` ({kind}, `{m['scaling']}`{', ' + params if params else ''})")
    return ", ".join(parts)


def _registered(pre: Mapping[str, Any] | None) -> str:
    """Where the candidates and rules were committed before the test was scored."""
    if pre is None:
        return "(Results from before pre-registration was recorded.)"
    if pre["commit"] is None:
        return (
            f"**Not pre-registered**: the spec scored (digest `{pre['digest']}`) is not the one "
            "committed in `params.yaml`."
        )
    return (
        f"**Pre-registered**: these candidates and rules (`pipeline.generalization`: "
        f"{', '.join(pre['keys'])}; digest `{pre['digest']}`) are committed in `params.yaml` "
        f"since {pre['commit'][:10]} ({pre['date'][:10]}), before this scoring."
    )


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    fam = (inp.gen_metrics or {}).get("across_families")
    if fam is None:
        return Section(
            TITLE, lines + pending("the champion across families", "`dvc repro generalization`")
        )
    table = {c["name"]: c for c in fam["candidates"]}
    ranked = sorted(table, key=lambda n: -table[n]["loso"])
    test = fam["test"]["all"]
    lo, hi = fam["ci95"]
    tlo, thi = test["ci95"]["acc"]
    gcn = table.get("gcn")
    where_gcn = (
        f" The GCN alone ranks {ranked.index('gcn') + 1} of {len(ranked)} at {gcn['loso']:.3f}"
        if gcn is not None
        else ""
    )
    vs = fam.get("vs_gcn")
    if vs is not None:
        where_gcn += (
            f"; the winner is {vs['diff']:+.3f} above it (95 % CI {vs['ci95'][0]:+.3f} to "
            f"{vs['ci95'][1]:+.3f}, the same draws of training objects)."
        )
    elif gcn is not None:
        where_gcn += "."
    body = [
        "Which model is best for a new session, whatever its family? The members "
        f"({_members(fam)}) alone and {len(table) - len(fam['members'])} mean ensembles of "
        "them, all fixed in `conf/pipeline/paper.yaml` before the test was scored, are each "
        "validated leave-one-session-out on the same three folds; network members train with "
        "the GCN champion's recipe (*The GCN champion*). **Rule**: " + fam["rule"] + f" "
        f"(tie margin {fam['tie_margin']:g}). Intervals: a bootstrap over the 41 training "
        "objects (every candidate on the same draws). Every candidate: appendix *Every "
        "candidate across families*. " + _registered(fam.get("preregistration")) + " "
        f"**Champion: `{fam['winner']}`**, LOSO {fam['loso']:.3f} [{lo:.3f}, {hi:.3f}] (the "
        f"goal was 0.85{', met' if fam['loso'] >= 0.85 else ', not met'}); on the test "
        f"{test['acc']:.3f} [{tlo:.3f}, {thi:.3f}] over all three files ("
        + ", ".join(
            f"{g} {fam['test'][g]['acc']:.3f}" for g in ("palm_down", "palm_45", "palm_side")
        )
        + "), scored once, after the choice. It is the registered model "
        "`models:/tactilegcn-stability@champion`"
        + (
            f", calibrated by at least {fam['minimum']} grasps of a new session (its own "
            "calibration-size rows, model `winner` in the calibration study)."
            if fam["minimum"] is not None
            else "."
        )
        + where_gcn,
        "",
    ]
    appendix = [
        "### Every candidate across families",
        "",
        "Leave-one-session-out accuracy per held-out training file (palm_down / palm_side / "
        "palm_45) and their mean with a 95 % interval over the training objects:",
        "",
        to_markdown(candidate_table(fam)),
        "",
    ]
    finding = Finding(
        f"The champion across families (graph networks, the tactile CNN, classical models and "
        f"mean ensembles, chosen by leave-one-session-out with a rule fixed in `conf/`) is "
        f"`{fam['winner']}`: LOSO {fam['loso']:.3f} [{lo:.3f}, {hi:.3f}], test {test['acc']:.3f}"
        + (f"; the GCN alone reaches {gcn['loso']:.3f} LOSO." if gcn is not None else "."),
        TITLE,
    )
    return Section(TITLE, lines + body, findings=[finding], appendix=appendix)
