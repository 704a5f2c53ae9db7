"""Section "The session shift": the sensor's baseline moved between recording sessions, and what
calibrating each session on its own unlabeled readings does.

The per-session scalings standardise every electrode of a file by the mean and SD of that
file's own readings, the test files' included: **transductive** (they read the unlabeled test
inputs, and assume the file holds the usual mix of stable and slip grasps). Numbers with them
are not comparable with the paper's, whose test files are scaled by the training statistics
(or, with the authors' flag, each by its own min and max).
"""

from __future__ import annotations

import pandas as pd

from tactilegcn.evaluation.comparison import Comparison, from_bootstrap, holm
from tactilegcn.evaluation.stats import paired_object_bootstrap
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown

TITLE = "The session shift"
SCALINGS = ("zscore", "per_grasp", "per_session", "per_session_grasp")


def _calibration_steps(
    inp: ReportInputs, gen: pd.DataFrame, base: pd.DataFrame
) -> list[Comparison]:
    """The per-session GCN against the reproduction GCN, the champion against the per-session
    GCN (paired object bootstrap, Holm over the two); the two predictions' grasps must match."""
    if not (gen["slipped"].to_numpy() == base["slipped"].to_numpy()).all():
        raise ValueError("generalization and baselines predictions are not of the same grasps")
    y, objects = gen["slipped"].to_numpy(), gen["object"].to_numpy()
    s = inp.settings
    pairs = [
        (
            "the GCN with per-session scaling",
            "the reproduction GCN (z-score)",
            base["pred:gcn"],
            gen["pred:reproduction"],
        ),
        ("the champion", "the GCN with per-session scaling", gen["pred"], base["pred:gcn"]),
    ]
    return holm(
        [
            from_bootstrap(
                paired_object_bootstrap(
                    y, a.to_numpy(), c.to_numpy(), objects, s.n_boot, s.seed, margin=s.margin
                ),
                na,
                nc,
            )
            for na, nc, a, c in pairs
        ],
        family="the calibration steps",
    )


def _share_finding(gen: pd.DataFrame, by: dict[str, float], comps: list[Comparison]) -> Finding:
    """How much of the z-score GCN's gap to the champion per-session calibration closes."""
    champ = float((gen["pred"] == gen["slipped"]).mean())
    z, ps = by["zscore"], by["per_session"]
    share = (ps - z) / (champ - z) if champ != z else float("nan")
    return Finding(
        f"Calibrating each session on its own unlabeled readings (transductive) carries "
        f"{share:.0%} of the test gain from the z-score GCN ({z:.3f}) to the champion "
        f"({champ:.3f}): the per-session GCN reaches {ps:.3f}; champion vs per-session GCN: "
        f"{comps[1].numbers()}.",
        TITLE,
    )


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    b, gen, base = inp.baselines, inp.gen_predictions, inp.base_predictions
    if b is None or gen is None or base is None:
        return Section(
            TITLE,
            lines
            + pending("the baselines or generalization predictions are missing", "`dvc repro`"),
        )
    drift = ", ".join(f"{f} {v:.0f}" for f, v in inp.drift.items())
    gcn = b.metrics["gcn"]
    by = {
        s: gcn[f"scaling/{s}/test/all/acc"] for s in SCALINGS if f"scaling/{s}/test/all/acc" in gcn
    }
    cv = {s: gcn[f"scaling/{s}/cv_session"] for s in SCALINGS if f"scaling/{s}/cv_session" in gcn}
    comps = _calibration_steps(inp, gen, base)
    table = {
        "GCN scaling": list(by),
        "cv_session": [cv.get(k) for k in by],
        "test_all": [by[k] for k in by],
    }
    lines += [
        "The test files were recorded in other sessions than the training files, and the "
        "electrodes' baselines moved: a test file's mean reading differs from its training "
        f"file's by up to {drift} counts. Random and object-grouped "
        "folds keep every session on both sides and cannot see this; leaving a session out can.",
        "",
        "**Per-session calibration reads the test inputs.** `per_session` standardises each "
        "electrode of a file by that file's own mean and SD (all its readings, no labels); "
        "`per_session_grasp` then each grasp's fingers over their 24 electrodes. On the test "
        "files this is transductive: it needs the unlabeled readings of the whole file (or a "
        "calibration set of it) and assumes they hold the usual mix of stable and slip. No "
        "number with it compares with the paper's.",
        "",
        "The GCN of the baselines stage (depth 5, k = 0) under each scaling (ensemble of its "
        "seeds):",
        "",
        to_markdown(pd.DataFrame(table)),
        *[f"- {c.sentence()[:1].upper() + c.sentence()[1:]}." for c in comps],
        "",
    ]
    finding = _share_finding(gen, by, comps)
    lines += [
        "Established domain-adaptation methods beside these calibrations: "
        "[A new recording session](#a-new-recording-session).",
        "",
    ]
    return Section(TITLE, lines, findings=[finding])
