"""Section "Test-epoch selection (diagnostic)": how much of the paper's test table choosing the
epoch on the test set could explain.

A diagnostic that reads test labels at every epoch and chooses nothing: the paper_protocol
stage retrains the generalization stage's two models exactly as that stage does and scores the
test files after every epoch (:mod:`tactilegcn.evaluation.epoch_selection`). The last epoch is
what this project reports; each model's best test epoch is what the authors' code reports.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.config.views import ORIENTATIONS, TEST_GROUPS
from tactilegcn.evaluation.selection_stats import RECIPE, matches_generalization
from tactilegcn.report import paper
from tactilegcn.report.figures_common import FONT, pyplot, save_png
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Finding, Section, heading, pending
from tactilegcn.report.tables import to_markdown, write_table

TITLE = "Test-epoch selection (diagnostic)"
FIGURE = "test_epoch_selection.png"


def selection_table(selection: Mapping[str, Any]) -> pd.DataFrame:
    """Per model and test group: the fixed last epoch beside each seed's best test epoch."""
    rows = []
    for role, entry in selection["models"].items():
        for group in TEST_GROUPS:
            g = entry["groups"][group]
            ref = paper.GENERALIZATION[group].accuracy if group in paper.GENERALIZATION else None
            rows.append(
                {
                    "model": role,
                    "test": group,
                    "last_epoch": g["acc_final"],
                    "best_test_epoch": g["acc_best_epoch"],
                    "gain": g["gap"],
                    "mean_best_epoch": g["best_epoch_mean"],
                    "paper": ref,
                }
            )
    return pd.DataFrame(rows)


def is_current(entry: Mapping[str, Any], gen: Mapping[str, Any], role: str) -> bool:
    """Whether the diagnostic was made for the model the generalization stage reports now (same
    recipe, same last-epoch test accuracies; new run ids alone do not make it stale)."""
    current = gen.get(role)
    if current is None or any(k not in current or entry[k] != current[k] for k in RECIPE):
        return False
    return matches_generalization(entry["groups"], current)[0]


def plot_test_epochs(
    test_epochs: pd.DataFrame, selection: Mapping[str, Any], path: str | os.PathLike
) -> None:
    """Per model a panel (shared y axis): the seeds' mean test accuracy per epoch, a line per
    file; a dot at the mean of the seeds' own best epochs and accuracies (the table's
    ``best_test_epoch``); dashed: the paper's value for that file."""
    plt = pyplot()
    single = test_epochs[test_epochs["member"] != "ensemble"].copy()
    single["acc"] = single["acc"].astype(float)
    models = list(dict.fromkeys(single["model"]))
    colors = dict(zip(ORIENTATIONS, ("tab:blue", "tab:orange", "tab:green"), strict=True))
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            1,
            len(models),
            figsize=(6.0 * len(models), 4.0),
            sharey=True,
            squeeze=False,
            layout="constrained",
        )
        for ax, model in zip(axes[0], models, strict=True):
            part = single[single["model"] == model]
            groups = selection["models"][model]["groups"]
            for g in ORIENTATIONS:
                curve = part[part["group"] == g].groupby("epoch")["acc"].mean()
                ax.plot(curve.index, curve.to_numpy(), lw=1.2, color=colors[g], label=g)
                ax.plot(
                    groups[g]["best_epoch_mean"],
                    groups[g]["acc_best_epoch"],
                    "o",
                    color=colors[g],
                    ms=6,
                )
                ax.axhline(paper.GENERALIZATION[g].accuracy, color=colors[g], ls="--", lw=0.9)
            ax.set_title(f"{model}: seeds' mean test accuracy per epoch")
            ax.set_xlabel("epoch")
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel("test accuracy [fraction]")
        axes[0][-1].plot([], [], "o", color="0.3", label="mean of the seeds' best test epochs")
        axes[0][-1].plot([], [], "--", color="0.3", label="paper, same file")
        axes[0][-1].legend(loc="lower right", fontsize=8)
        save_png(fig, path)


def render(inp: ReportInputs) -> Section:
    lines = heading(TITLE)
    if inp.protocol is None:
        return Section(
            TITLE, lines + pending("the paper_protocol stage has not run", "it runs the diagnostic")
        )
    selection = inp.protocol.meta["test_selection"]
    frame = selection_table(selection)
    write_table(frame, inp.tables / "test_epoch_selection")
    plot_test_epochs(inp.protocol.test_epochs, selection, inp.figures / FIGURE)
    lines += [
        "**This reads test labels at every epoch and chooses nothing.** The generalization "
        f"stage's two models (profile `{selection['profile']}`) retrained as that stage trains "
        "them and scored after every epoch: `last_epoch` is what this project reports, "
        "`best_test_epoch` each seed's best test epoch (what the authors' code reports), both "
        "the mean over seeds; `paper` is the paper's table.",
        "",
        to_markdown(frame[frame["test"] != "all"]),
    ]
    findings = []
    for role, entry in selection["models"].items():
        groups = entry["groups"]
        gains = ", ".join(f"{g} {groups[g]['gap']:+.3f}" for g in ORIENTATIONS)
        fixed, chosen = (
            float(
                np.mean(
                    [abs(groups[g][key] - paper.GENERALIZATION[g].accuracy) for g in ORIENTATIONS]
                )
            )
            for key in ("acc_final", "acc_best_epoch")
        )
        stale = (
            ""
            if is_current(entry, inp.gen_metrics, role)
            else (
                f" **Stale**: made for run `{entry['generalization_run']}`, whose recipe or test "
                "numbers differ from the generalization stage's now (rerun `python -m "
                "pipeline.paper_protocol`)."
            )
        )
        lines.append(
            f"- {role}: the best test epoch adds {gains}; mean absolute deviation from the "
            f"paper's three values: last epoch {fixed:.3f}, best test epoch {chosen:.3f}.{stale}"
        )
        if role == "reproduction":
            findings.append(
                Finding(
                    "The paper's test table is consistent with choosing the epoch on the test "
                    "set: the reproduction GCN's best test epochs lie "
                    f"{chosen:.3f} from it on average "
                    f"(mean absolute deviation), its fixed last epoch {fixed:.3f}; choosing adds "
                    f"{gains}."
                    + (" **Stale**: made for an earlier generalization model." if stale else ""),
                    TITLE,
                )
            )
    lines += ["", f"![test epoch selection](figures/{FIGURE})", ""]
    return Section(TITLE, lines, findings=findings)
