"""Section "The test table": the paper's generalization experiment with the reproduction GCN.

The reproduction GCN is the paper's network and graph (depth 5, k = 0) with our recipe (z-score
scaling fitted on the training grasps, a fixed number of epochs, nothing chosen on the test),
trained on all training grasps with several seeds. Its numbers are the ensemble's (the mean
slip probability of the seeds) with a 95 % interval from the bootstrap over the 10 physical
test objects; the seeds' mean and SD stand beside them, labelled.
"""

from __future__ import annotations

import pandas as pd

from tactilegcn.report import paper
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Section, heading
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "The test table (new objects, three orientations)"
ORIENTATIONS = tuple(paper.GENERALIZATION)  # the paper's order: palm_down, palm_45, palm_side


def test_frame(test: dict) -> pd.DataFrame:
    rows = []
    for g in (*ORIENTATIONS, "all"):
        t, e = test[g], test[g]["ensemble"]
        ref = paper.GENERALIZATION.get(g)
        lo, hi = e["ci95"]["acc"]
        rows.append(
            {
                "test set": g,
                "grasps": t["n"],
                "paper acc": None if ref is None else ref.accuracy,
                "ensemble acc [95 % CI]": f"{e['acc']:.3f} [{lo:.3f}, {hi:.3f}]",
                "seeds acc (mean ± SD)": f"{t['acc']:.3f} ± {t['acc_std']:.3f}",
                "paper precision": None if ref is None else ref.precision,
                "ensemble precision": e["precision"],
                "paper recall": None if ref is None else ref.recall,
                "ensemble recall": e["recall"],
                "paper F1": None if ref is None else ref.f1,
                "ensemble F1": e["f1"],
            }
        )
    return pd.DataFrame(rows)


def render(inp: ReportInputs) -> Section:
    rep = inp.gen_metrics["reproduction"]
    test = rep["test"]
    frame = test_frame(test)
    write_table(frame, inp.tables / "generalization")
    inside, below, above = [], [], []
    for g in ORIENTATIONS:
        lo, hi = test[g]["ensemble"]["ci95"]["acc"]
        ref = paper.GENERALIZATION[g].accuracy
        (inside if lo <= ref <= hi else below if hi < ref else above).append(g)
    n_train = int(inp.dataset.loc["total", ["train_stable", "train_slip"]].sum())
    lines = [
        *heading(TITLE),
        f"The reproduction GCN (depth {rep['depth']}, k = {rep['k']}, {rep['scaling']}, "
        f"{rep['epochs']} epochs, {rep['seeds']} seeds; run {inp.link(rep['run_id'])}) trained "
        f"on all {n_train} training grasps and scored on the three test files: 10 objects never "
        "seen in training, each grasped in all three orientations, recorded in other sessions. "
        "Positive class: slip.",
        "",
        to_markdown(frame),
        f"- The paper's accuracy lies inside our interval on {', '.join(inside) or 'no file'}; "
        f"above it on {', '.join(below) or 'no file'}"
        + (f"; below it on {', '.join(above)}" if above else "")
        + ". Intervals: bootstrap over the 10 physical objects "
        f"({inp.settings.n_boot} resamples), each drawn object with all its grasps.",
        "- The paper does not say which epoch its test numbers are from; the authors' code "
        "reports each test file's best epoch. *Test-epoch selection* below measures what that "
        "choice adds.",
        "",
    ]
    ours = " / ".join(f"{test[g]['ensemble']['acc']:.3f}" for g in ORIENTATIONS)
    claim = Claim(
        claim="test accuracy on new objects, palm down / 45 / side",
        paper=" / ".join(f"{paper.GENERALIZATION[g].accuracy:.3f}" for g in ORIENTATIONS),
        ours=f"{ours} (ensemble, fixed epoch)",
        protocol=f"reproduction GCN, {inp.profile} profile",
        verdict="consistent on "
        + (", ".join(inside) or "no file")
        + ("; lower on " + ", ".join(below) if below else "")
        + ("; higher on " + ", ".join(above) if above else ""),
        test="paper's value against our 95 % object-bootstrap interval",
        section=TITLE,
    )
    metrics = {
        f"reproduction_test_{g}_ensemble": test[g]["ensemble"]["acc"]
        for g in (*ORIENTATIONS, "all")
    }
    metrics.update(
        {f"reproduction_test_{g}_seed_mean": test[g]["acc"] for g in (*ORIENTATIONS, "all")}
    )
    return Section(TITLE, lines, claims=[claim], metrics=metrics)
