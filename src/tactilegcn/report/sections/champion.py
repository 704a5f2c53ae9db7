"""Section "The GCN champion": the GCN recipe chosen by leave-one-session-out validation among
candidates fixed in ``conf/`` (``pipeline.generalization.candidates``); it is the registered
model where it also wins across families (:mod:`tactilegcn.report.sections.families`).

Its test numbers are the ensemble's (mean slip probability of the seeds) with intervals from the
bootstrap over the 10 physical objects; against the reproduction GCN on the same grasps per file
(Holm over the three files) with the paired object bootstrap, McNemar beside it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from tactilegcn.evaluation.comparison import Comparison, from_bootstrap, holm
from tactilegcn.evaluation.stats import format_p, mcnemar_exact, paired_object_bootstrap
from tactilegcn.report import paper
from tactilegcn.report.figures_test import (
    calibration_size_summary,
    plot_calibration_size,
    plot_reliability,
    plot_test_roc,
    read_test_predictions,
    scores_by_orientation,
)
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Section, heading, pending
from tactilegcn.report.tables import to_markdown

TITLE = "The GCN champion"
ORIENTATIONS = tuple(paper.GENERALIZATION)


def candidates_table(selection: Mapping[str, Any]) -> pd.DataFrame:
    rows = []
    for c in selection["candidates"]:
        row = {k: c[k] for k in ("scaling", "augment", "k", "epochs")}
        row["cv_session"] = c["cv_session"]
        for name, acc in zip(c["sessions"], c["cv_session_folds"], strict=False):
            row[f"held_out_{name}"] = acc
        row["collapsed"] = c["collapsed"]
        rows.append(row)
    return pd.DataFrame(rows)


def test_frame(champion: Mapping[str, Any], reproduction: Mapping[str, Any]) -> pd.DataFrame:
    rows = []
    for g in (*ORIENTATIONS, "all"):
        c, r = champion["test"][g], reproduction["test"][g]
        ce, re_ = c["ensemble"], r["ensemble"]
        (clo, chi), (rlo, rhi) = ce["ci95"]["acc"], re_["ci95"]["acc"]
        rows.append(
            {
                "test set": g,
                "grasps": c["n"],
                "champion ensemble [95 % CI]": f"{ce['acc']:.3f} [{clo:.3f}, {chi:.3f}]",
                "champion seeds (mean ± SD)": f"{c['acc']:.3f} ± {c['acc_std']:.3f}",
                "reproduction ensemble [95 % CI]": f"{re_['acc']:.3f} [{rlo:.3f}, {rhi:.3f}]",
            }
        )
    return pd.DataFrame(rows)


def diagnostics(inp: ReportInputs) -> list[str]:
    """ROC and reliability figures and the AUC / ECE table (appendix)."""
    results = inp.results
    gen_csv = results / "generalization" / "test_predictions.csv"
    base_csv = results / "baselines" / "test_predictions.csv"
    found = [p if p.is_file() else None for p in (gen_csv, base_csv)]
    if not any(found):
        return []
    frames = read_test_predictions(*found)
    plot_test_roc(frames, inp.figures / "test_roc.png")
    plot_reliability(frames, inp.figures / "test_reliability.png")
    scores = scores_by_orientation(frames)
    rows = [
        {"model": m, "test set": o, **per[o]}
        for m, per in scores.items()
        for o in ORIENTATIONS
        if o in per
    ]
    return [
        "### Ranking and calibration on the test",
        "",
        "ROC-AUC (ranking; 0.5 is chance), expected calibration error (ECE, 10 equal-width bins "
        "of p(slip)) and accuracy per test file. The figures show the champion, the "
        "reproduction GCN and the best models of each kind.",
        "",
        to_markdown(pd.DataFrame(rows)),
        "![ROC](figures/test_roc.png)",
        "",
        "![reliability](figures/test_reliability.png)",
        "",
    ]


def calibration_lines(inp: ReportInputs) -> list[str]:
    rows = inp.calibration_size
    if rows is None or not len(rows):
        return []
    results = inp.results
    plot_calibration_size(
        results / "generalization" / "calibration_size.csv", inp.figures / "calibration_size.png"
    )
    return [
        "### How many unlabeled grasps a new session needs",
        "",
        "Each test file calibrated by n of its own grasps drawn at random (median, min and max "
        "over the draws; reads test inputs), then the whole file scored (reads test labels):",
        "",
        to_markdown(calibration_size_summary(rows).drop(columns=["order"])),
        "![accuracy vs calibration-set size](figures/calibration_size.png)",
        "",
    ]


def _against_reproduction(f: pd.DataFrame, inp: ReportInputs, label: str) -> Comparison:
    """The champion against the reproduction GCN on the grasps of ``f`` (paired object
    bootstrap)."""
    s = inp.settings
    return from_bootstrap(
        paired_object_bootstrap(
            f["slipped"].to_numpy(),
            f["pred"].to_numpy(),
            f["pred:reproduction"].to_numpy(),
            f["object"].to_numpy(),
            s.n_boot,
            s.seed,
        ),
        label,
        "the reproduction GCN",
    )


def _choice_lines(inp: ReportInputs, champion: Mapping[str, Any]) -> list[str]:
    """How the champion was chosen among the candidates, and what was chosen."""
    selection = champion["selection"]
    space = inp.params["pipeline"]["generalization"]["candidates"]
    return [
        f"The GCN recipe (run {inp.link(champion['run_id'])}; every candidate's session CV in "
        "the appendix): the candidate with the best leave-one-session-out "
        f"accuracy among {len(selection['candidates'])} fixed in `conf/pipeline/paper.yaml` "
        "(scaling "
        + ", ".join(space["scaling"])
        + "; augment "
        + ", ".join(space["augment"])
        + "; k "
        + ", ".join(map(str, space["k"]))
        + "; epochs "
        + ", ".join(f"{e:g} x" for e in space["epochs_share"])
        + " the profile's), "
        f"{selection['rounds']} round of 3 folds; ties to the earlier candidate. The test sets "
        "chose nothing; the candidate space was once widened after a test score (*How the test "
        "sets were used*).",
        "",
        f"**Chosen: {champion['scaling']}, augment {champion['augment']}, k = "
        f"{champion['k']}, {champion['epochs']} epochs** (session CV "
        f"{max(c['cv_session'] for c in selection['candidates']):.3f}), {champion['seeds']} "
        "seeds trained on all training grasps, their ensemble the `gcn` member of *The champion "
        "across families*. Beside it the reproduction GCN:",
        "",
    ]


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    gen, pred = inp.gen_metrics, inp.gen_predictions
    if pred is None or "champion" not in gen:
        return Section(
            TITLE,
            lines
            + pending("the generalization stage has no champion", "`dvc repro generalization`"),
        )
    champion, rep = gen["champion"], gen["reproduction"]
    selection = champion["selection"]
    comps = holm(
        [
            _against_reproduction(f, inp, f"the champion on {g}")
            for g in ORIENTATIONS
            for f in [pred[pred["orientation"] == g]]
        ],
        family="the three test files",
    )
    allc = _against_reproduction(pred, inp, "the champion on all files")
    mc = mcnemar_exact(
        pred["slipped"].to_numpy(), pred["pred"].to_numpy(), pred["pred:reproduction"].to_numpy()
    )
    lines += [
        *_choice_lines(inp, champion),
        to_markdown(test_frame(champion, rep)),
        *[f"- {c.sentence()[:1].upper() + c.sentence()[1:]}." for c in comps],
        f"- All files: {allc.sentence()}; exact McNemar on the grasps {mc['a_only']} : "
        f"{mc['b_only']} discordant, {format_p(mc['p'])} (treats grasps as independent).",
        "",
    ]
    appendix = [
        "### The champion's candidates",
        "",
        "Final-epoch accuracy on each held-out session (training file):",
        "",
        to_markdown(candidates_table(selection)),
        *calibration_lines(inp),
        *diagnostics(inp),
    ]
    metrics = {
        f"champion_test_{g}_ensemble": champion["test"][g]["ensemble"]["acc"]
        for g in (*ORIENTATIONS, "all")
    }
    return Section(TITLE, lines, appendix=appendix, metrics=metrics)
