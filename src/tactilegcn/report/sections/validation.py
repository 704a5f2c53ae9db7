"""Section "Which validation predicts the test": random, object-grouped and leave-one-session-out
folds against the test accuracy of the same 13 methods, and the held-out orientations.

"Session" CV leaves one training file out; each training file is one orientation recorded in
one session, so it is also leave-one-orientation-out (3 folds). The paper validates on random
folds over all grasps (every object and orientation on both sides).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from tactilegcn.evaluation.stats import format_p, spearman
from tactilegcn.report.frames import cross_orientation_frame
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "Which validation predicts the test"
PROTOCOLS = {
    "cv_random": "random folds (the paper's)",
    "cv_grouped": "object-grouped folds",
    "cv_session": "leave one session (= orientation) out",
}


def bias_table(metrics: dict[str, dict[str, float]]) -> pd.DataFrame:
    """Per protocol: the mean, min and max of (validation - test) over methods, and Spearman's
    rank agreement of the two."""
    rows = []
    for key, name in PROTOCOLS.items():
        pairs = [
            (m[key], m["test/all/acc"])
            for m in metrics.values()
            if m.get(key) is not None and np.isfinite(m[key])
        ]
        if len(pairs) < 3:
            continue
        d = np.array([a - b for a, b in pairs])
        rho = spearman([a for a, _ in pairs], [b for _, b in pairs])
        rows.append(
            {
                "protocol": name,
                "methods": len(pairs),
                "mean_minus_test": d.mean(),
                "min": d.min(),
                "max": d.max(),
                "spearman_rho": rho["rho"],
                "spearman_p": rho["p"],
            }
        )
    return pd.DataFrame(rows)


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    b = inp.baselines
    if b is None:
        return Section(
            TITLE, lines + pending("the baselines stage has not run", "`dvc repro baselines`")
        )
    table = bias_table(b.metrics)
    write_table(table, inp.tables / "validation_bias")
    lines += [
        f"Each of the {len(b.run_ids)} methods of the baselines stage (*Baselines and model "
        "families*) scored by three validation protocols and on the test (all 1149 grasps), "
        "each with its scaling chosen by session CV. Validation minus test, over the methods:",
        "",
        to_markdown(table),
    ]
    by = {r["protocol"]: r for r in table.to_dict("records")}
    findings = []
    session, random = by.get(PROTOCOLS["cv_session"]), by.get(PROTOCOLS["cv_random"])
    if session and random:
        findings.append(
            Finding(
                "Leave-one-session-out CV predicts the test: on average "
                f"{session['mean_minus_test']:+.3f} above it over {session['methods']} methods "
                f"(range {session['min']:+.3f} to "
                f"{session['max']:+.3f}), against {random['mean_minus_test']:+.3f} for the paper's "
                f"random folds; it ranks the methods as the test does (Spearman rho = "
                f"{session['spearman_rho']:.2f}, {format_p(session['spearman_p'])}).",
                TITLE,
            )
        )
        lines.append(
            f"- {findings[-1].text} Mean differences over methods are descriptive: "
            "the methods share their folds and test grasps."
        )
    cross = cross_orientation_frame(b)
    claims = []
    if len(cross):
        write_table(cross, inp.tables / "cross_orientation")
        held = [c for c in cross.columns if c.startswith("held_out_")]
        lines += [
            "",
            "**New orientations.** Trained on the training files of two orientations, scored on "
            "the test file of the third (new objects and a new orientation; the last column: "
            "trained on all three, all test grasps):",
            "",
            to_markdown(cross),
        ]
        gcn = cross[cross["method"] == "gcn"]
        if len(gcn):
            values = gcn.iloc[0][held].astype(float)
            lo, hi = float(values.min()), float(values.max())
            scaling = b.details["methods"]["gcn"]["scaling"]
            new = inp.gen_metrics["reproduction"]["test"]["all"]["ensemble"]["acc"]
            claims.append(
                Claim(
                    claim="robust to novel objects and orientations",
                    paper="0.927 validation (random folds over all orientations)",
                    ours=f"GCN on a held-out orientation: {lo:.3f}–{hi:.3f}; new objects "
                    f"(reproduction, all files): {new:.3f}",
                    protocol=f"leave one orientation out ({scaling} scaling); the test files",
                    verdict="not supported: the paper's folds never hold out an orientation "
                    "or an object",
                    test="none on the paper's protocol; ours descriptive (per-file accuracy)",
                    section=TITLE,
                )
            )
    lines.append("")
    return Section(TITLE, lines, claims=claims, findings=findings)
