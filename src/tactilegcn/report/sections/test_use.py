"""Section "How the test sets were used": every step that reads test inputs or test labels,
and every scoring of the test sets in the project's history (from git, so it cannot be lost).
"""

from __future__ import annotations

import pandas as pd

from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Section, heading
from tactilegcn.report.tables import to_markdown

TITLE = "How the test sets were used"
SHOWN = (
    "commit",
    "date",
    "model",
    "recipe",
    "candidates",
    "statistic",
    "test_all",
    "test_palm_down",
    "test_palm_45",
    "test_palm_side",
    "what changed",
    "pre-registered",
)


def champion_history(history: pd.DataFrame) -> pd.DataFrame:
    """The champions' scorings (the GCN champion's, the champion across families') where
    something changed (reruns with the same numbers out)."""
    if not len(history):
        return history
    part = history[
        history["model"].isin(["champion", "across families"])
        & (history["what changed"] != "rerun, same numbers")
    ]
    return part[[c for c in SHOWN if c in part]]


def render(inp: ReportInputs) -> Section:
    h = inp.history
    champ = champion_history(h)
    repro = h[h["model"] == "reproduction"] if len(h) else h
    gcn = champ[champ["model"] == "champion"] if len(champ) else champ
    widened = (
        gcn[gcn["what changed"].str.startswith("candidate space widened")] if len(gcn) else gcn
    )
    lines = [
        *heading(TITLE),
        "- **Test inputs, unlabeled** (transductive): the per-session scalings standardise each "
        "test file by all of its own readings (the champion, the baselines' methods and "
        "families with `per_session*`); the calibration-size study calibrates on subsets of "
        "them. Every number with these scalings assumes the new session's readings are at hand "
        "and hold the usual mix of stable and slip grasps. The domain-adaptation candidates "
        "train (CORAL, DANN) or adapt their batch norm (AdaBN, TENT) with each test file's "
        "readings as the unlabeled new session.",
        "- **Test labels**: the final scoring of every model; the test-epoch diagnostic "
        "(scored at every epoch, chooses nothing); the calibration-size study on the test "
        "files (scores each calibration; the minimum calibration and its statistic come from "
        "the held-out training files instead); the domain-adaptation candidates (scored, none "
        "chosen). No recipe, epoch, scaling or hyper-parameter is chosen on them: choices "
        "are made by cross-validation on the training files, with candidates and rules fixed in "
        "`conf/` before the test is scored.",
        "- **Sessions are orientations**: each training file is one orientation recorded in one "
        "session, so leave-one-session-out CV is also leave-one-orientation-out (3 folds).",
        "- **The paper** scales each test file by its own min and max when its flag is on "
        "(reads test inputs), and its code reports the best test epoch (reads test labels to "
        "choose).",
        "",
        f"**Every scoring of the test sets**, from the git history of "
        f"`results/generalization/metrics.json` ({len(h)} model scorings in "
        f"{h['commit'].nunique() if len(h) else 0} versions; the reproduction GCN "
        f"{len(repro)} times, test accuracy {repro['test_all'].min():.3f}–"
        f"{repro['test_all'].max():.3f} as the code and recipe changed). The GCN champion's "
        "and the champion across families' (with the commit that pre-registered its "
        "candidates): "
        f"{len(champ)} scorings where something changed, each in the appendix *Every scoring of "
        "the test sets*."
        if len(h)
        else "No git history of the test results here.",
        "",
    ]
    if len(widened):
        first = widened.iloc[0]
        before = gcn[gcn.index < first.name]
        prior = (
            f" after the champion before it had scored {before.iloc[-1]['test_all']:.3f} on "
            "the test, below a test-set target the report then printed (0.82)"
            if len(before)
            else ""
        )
        lines += [
            f"- **Disclosed:** at `{first['commit']}` the champion's candidate space was "
            f"widened ({first['what changed'].split(': ', 1)[1]}){prior}. The choice stayed by "
            "session CV, but widening a search after a test number is selection on the test: "
            "treat the champion's test numbers as optimistic by an unknown amount. The report "
            "prints no test-set target now; targets are set on validation.",
            "",
        ]
    appendix = (
        [
            "### Every scoring of the test sets",
            "",
            to_markdown(h[[c for c in (*SHOWN, "commit subject") if c in h]]),
        ]
        if len(h)
        else []
    )
    return Section(TITLE, lines, appendix=appendix)
