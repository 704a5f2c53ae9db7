"""The report's "The paper's protocol, run in full": the frozen ``paper_protocol`` stage.

Its committed summary (``results/paper_protocol/``, written by
:mod:`tactilegcn.evaluation.paper_protocol`) holds three runs at depth 5, k = 0 (our recipe with
the paper's budget, the authors' protocol at two learning rates) and the test-epoch diagnostic
of the generalization models. The section sets them beside the paper's numbers, each labelled
with its protocol; the diagnostic is labelled as what it is (the test set picks the epoch) and
nothing reads it to choose anything.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.config.views import ORIENTATIONS, TEST_GROUPS
from tactilegcn.evaluation.selection_stats import RECIPE, matches_generalization
from tactilegcn.report import paper
from tactilegcn.report.figures_common import FONT, pyplot, save_png
from tactilegcn.report.figures_curves import plot_learning_curves
from tactilegcn.report.tables import to_markdown, write_table
from tactilegcn.tracking.summaries import MissingRunError, read_json

PROTOCOL_DIR = "paper_protocol"
FIGURE = "paper_protocol_curves.png"
TEST_FIGURE = "test_epoch_selection.png"
#: the configurations of the paper's two sweeps (10 depths, 13 k; depth 5, k 0 in both)
PAPER_CONFIGURATIONS = 22
#: how each run is described in the report, by its ``run`` label's prefix
PROTOCOLS = {
    "ours": "our recipe, the paper's budget (`train=paper`)",
    "authors": "the authors' protocol (`train=authors`)",
}


@dataclass
class ProtocolResults:
    """The stage's summary (``metrics.json``), fold curves and per-epoch test accuracies."""

    meta: dict[str, Any]
    curves: pd.DataFrame
    test_epochs: pd.DataFrame


def load_protocol(results_dir: str | os.PathLike) -> ProtocolResults | None:
    """The paper_protocol stage's committed summary, or None when it never ran."""
    root = Path(results_dir) / PROTOCOL_DIR
    if not (root / "metrics.json").is_file():
        return None
    meta = read_json(root / "metrics.json", "paper_protocol")
    found = {}
    for name in ("fold_curves.csv.gz", "test_epochs.csv"):
        if not (root / name).is_file():
            raise MissingRunError(f"{root / name}: missing beside {root / 'metrics.json'}")
        found[name] = pd.read_csv(root / name)
    return ProtocolResults(meta, found["fold_curves.csv.gz"], found["test_epochs.csv"])


def generalization_entries(results_dir: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """The generalization stage's current models by role (empty when it has no results)."""
    path = Path(results_dir) / "generalization" / "metrics.json"
    if not path.is_file():
        return {}
    gen = read_json(path, "generalization")
    return {role: gen[role] for role in ("reproduction", "champion") if role in gen}


def is_current(entry: Mapping[str, Any], gen_entries: Mapping[str, Any], role: str) -> bool:
    """Whether a diagnostic entry was made for the generalization model the stage reports now:
    the same recipe and, at the last epoch, the same test accuracies (a rerun that changed
    nothing keeps it current; new run ids alone do not make it stale)."""
    if role not in gen_entries:
        return False
    current = gen_entries[role]
    if any(k not in current or entry[k] != current[k] for k in RECIPE):
        return False
    return matches_generalization(entry["groups"], current)[0]


def describe(run: Mapping[str, Any]) -> str:
    prefix = str(run["run"]).split("-")[0]
    return PROTOCOLS[prefix] if prefix in PROTOCOLS else str(run["run"])


def runs_table(runs: list[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per run, then the paper's row (its best-epoch validation accuracy only)."""
    rows = [
        {
            "run": r["run"],
            "rounds x folds": f"{r['rounds']} x {r['folds']}",
            "epochs": r["epochs"],
            "batch": r["batch_size"],
            "lr": f"{float(r['lr']):g}",
            "scaling": r["scaling"],
            "val_acc_best_epoch": r["acc_best_epoch"],
            "val_acc_final": r["acc_final"],
            "best_minus_final": r["gap"],
            "best_epoch_mean": r["best_epoch_mean"],
            "collapsed": f"{r['collapsed']}/{r['members']}",
            "wall_min": r["wall_s"] / 60.0,
        }
        for r in runs
    ]
    rows.append(
        {
            "run": "paper",
            "rounds x folds": "10 x 5",
            "epochs": paper.EPOCHS,
            "batch": "",
            "lr": "0.01",
            "scaling": "",
            "val_acc_best_epoch": paper.BEST_VALIDATION_ACC,
            "val_acc_final": None,
            "best_minus_final": None,
            "best_epoch_mean": None,
            "collapsed": "",
            "wall_min": None,
        }
    )
    return pd.DataFrame(rows)


def selection_table(selection: Mapping[str, Any]) -> pd.DataFrame:
    """Per model and test group: the fixed last epoch (reported) beside the test-chosen one."""
    rows = []
    for role, entry in selection["models"].items():
        for group in TEST_GROUPS:
            g = entry["groups"][group]
            ref = paper.GENERALIZATION[group].accuracy if group in paper.GENERALIZATION else None
            rows.append(
                {
                    "model": role,
                    "test": group,
                    "acc_fixed_epoch": g["acc_final"],
                    "acc_best_test_epoch": g["acc_best_epoch"],
                    "selection_gain": g["gap"],
                    "best_test_epoch_mean": g["best_epoch_mean"],
                    "ensemble_fixed": g["ensemble_final"],
                    "ensemble_best_test_epoch": g["ensemble_best_epoch"],
                    "paper": ref,
                }
            )
    return pd.DataFrame(rows)


def plot_test_epochs(test_epochs: pd.DataFrame, path: str | os.PathLike) -> None:
    """Mean single-model test accuracy per epoch, one panel per model, a line per orientation."""
    plt = pyplot()
    single = test_epochs[test_epochs["member"] != "ensemble"].copy()
    single["acc"] = single["acc"].astype(float)
    models = list(dict.fromkeys(single["model"]))
    with plt.rc_context(FONT):
        fig, axes = plt.subplots(
            1, len(models), figsize=(6.0 * len(models), 4.0), squeeze=False, layout="constrained"
        )
        for ax, model in zip(axes[0], models, strict=True):
            part = single[single["model"] == model]
            for group in ORIENTATIONS:
                curve = part[part["group"] == group].groupby("epoch")["acc"].mean()
                (line,) = ax.plot(curve.index, curve.to_numpy(), lw=1.2, label=group)
                best = int(curve.to_numpy().argmax())
                ax.plot(curve.index[best], curve.iloc[best], "o", color=line.get_color(), ms=4)
            ax.set_title(f"{model}: test accuracy per epoch (diagnostic)")
            ax.set_xlabel("epoch")
            ax.set_ylabel("mean single-model test accuracy")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right")
        save_png(fig, path)


def _run(runs: list[Mapping[str, Any]], prefix: str, lr: float | None = None) -> Any:
    for r in runs:
        if str(r["run"]).startswith(prefix) and (lr is None or abs(float(r["lr"]) - lr) < 1e-12):
            return r
    return None


def round_interval(curves: pd.DataFrame | None, run: str) -> tuple[float, float] | None:
    """95 % t-interval of a run's best-epoch accuracy over its rounds (each round's fold-models
    averaged; rounds are the independent repeats), or None with fewer than 2 rounds."""
    from scipy import stats  # lazy: scipy only for the interval

    if curves is None or "round" not in curves:
        return None
    part = curves[curves["run"] == run]
    best = part.groupby(["round", "member"])["val_acc"].max().groupby("round").mean()
    if len(best) < 2:
        return None
    half = stats.t.ppf(0.975, len(best) - 1) * best.std(ddof=1) / np.sqrt(len(best))
    return float(best.mean() - half), float(best.mean() + half)


def verdicts(runs: list[Mapping[str, Any]], curves: pd.DataFrame | None = None) -> list[str]:
    """What the three runs say about the paper's 0.927 (each sentence names its run); with the
    fold curves, a run of several rounds is judged by its 95 % interval over rounds."""
    out = []
    target = paper.BEST_VALIDATION_ACC
    for r in runs:
        ci = round_interval(curves, r["run"])
        if ci is None:
            reached = "reaches" if r["acc_best_epoch"] >= target else "does not reach"
            where = ""
        else:
            reached = "reaches" if ci[1] >= target else "does not reach"
            where = f" [95 % interval over its {r['rounds']} rounds {ci[0]:.3f}, {ci[1]:.3f}]"
        out.append(
            f"`{r['run']}` ({describe(r)}, {r['rounds']} x {r['folds']} folds, {r['epochs']} "
            f"epochs) {reached} the paper's {target:.3f}: best epoch "
            f"{r['acc_best_epoch']:.3f}{where}, last epoch {r['acc_final']:.3f}; the per-fold "
            f"choice of the best of {r['epochs']} epochs adds {r['gap']:+.3f} (its best epochs "
            f"average {r['best_epoch_mean']:.0f}); {r['collapsed']} of {r['members']} fold-models "
            "collapsed."
        )
    lr01 = _run(runs, "authors", 0.01)
    if lr01 is not None:
        c, m = lr01["collapsed"], lr01["members"]
        what = (
            "trains: no fold-model collapsed"
            if c == 0
            else f"does not train: all {m} fold-models collapsed"
            if c == m
            else f"trains in part: {c} of {m} fold-models collapsed"
        )
        out.append(
            f"At the paper's lr 0.01 (batch 1, {lr01['scaling']} scaling) the authors' protocol "
            f"{what} over its {lr01['epochs']} epochs (last epoch {lr01['acc_final']:.3f})."
        )
    return out


def selection_sentences(
    selection: Mapping[str, Any], gen_entries: Mapping[str, Mapping[str, Any]]
) -> list[str]:
    """The diagnostic's reading, and whether it belongs to the current generalization runs."""
    out = []
    for role, entry in selection["models"].items():
        groups = entry["groups"]
        gains = ", ".join(f"{g} {groups[g]['gap']:+.3f}" for g in ORIENTATIONS)
        out.append(
            f"{role} ({entry['scaling']}, k = {entry['k']}, {entry['epochs']} epochs, "
            f"{entry['seeds']} seeds): choosing each model's best test epoch adds {gains} "
            f"(all test grasps {groups['all']['gap']:+.3f}) to the fixed-epoch accuracy."
        )
        fixed, chosen = (
            np.mean([abs(groups[g][key] - paper.GENERALIZATION[g].accuracy) for g in ORIENTATIONS])
            for key in ("acc_final", "acc_best_epoch")
        )
        table = ", ".join(f"{g} {paper.GENERALIZATION[g].accuracy:.3f}" for g in ORIENTATIONS)
        out.append(
            f"Against the paper's table ({table}) "
            f"the {role}'s fixed epoch is {fixed:.3f} off on average over the three test sets, "
            f"its best test epoch {chosen:.3f}."
        )
        if not entry["final_matches_generalization"]:
            out.append(
                f"Its last epoch differs from the generalization stage's by "
                f"{entry['final_max_difference']:.4f} (floating point on another machine)."
            )
        if not is_current(entry, gen_entries, role):
            out.append(
                f"**Stale**: made for the {role} run `{entry['generalization_run']}`, whose "
                "recipe or last-epoch test accuracies differ from what the generalization stage "
                "reports now: rerun the `paper_protocol` stage's last step "
                "(`python -m pipeline.paper_protocol`)."
            )
    return out


def protocol_section(
    protocol: ProtocolResults | None,
    gen_entries: Mapping[str, Mapping[str, Any]],
    tables: Path,
    figures: Path,
) -> list[str]:
    """The section's README lines; writes its tables and figures."""
    lines = ["## The paper's protocol, run in full (depth 5, k = 0)", ""]
    if protocol is None:
        return lines + [
            "Not run in this checkout (`results/paper_protocol/` is missing): "
            "`dvc unfreeze paper_protocol && dvc repro paper_protocol`.",
            "",
        ]
    runs = protocol.meta["runs"]
    table = runs_table(runs)
    write_table(table, tables / "paper_protocol")
    labels = {r["run"]: describe(r) for r in runs}
    plot_learning_curves(
        {r["run"]: protocol.curves[protocol.curves["run"] == r["run"]] for r in runs},
        figures / FIGURE,
    )
    machine = protocol.meta["machine"]
    ours = _run(runs, "ours")
    lines += [
        "The frozen `paper_protocol` stage (measured once on this project's "
        f"{machine['cpus']}-CPU machine, torch {machine['torch']}; `dvc repro` never reruns "
        "it) trains the paper's headline point with the paper's budget: "
        + "; ".join(f"`{name}`: {text}" for name, text in labels.items())
        + ". `val_acc_best_epoch` is the paper's statistic (per fold-model the best "
        "validation epoch, averaged), `val_acc_final` the last epoch's; `wall_min` is each "
        "run's wall time here.",
        "",
        to_markdown(table),
        *[f"- {line}" for line in verdicts(runs, protocol.curves)],
        "",
        "Validation accuracy and training loss over all epochs (thin: each fold-model, thick: "
        "their mean):",
        "",
        f"![paper protocol curves](figures/{FIGURE})",
        "",
    ]
    if ours is not None:
        hours = ours["wall_s"] * PAPER_CONFIGURATIONS / 3600.0
        lines += [
            "The depth and connectivity sweeps under the paper's budget stay a command for a "
            "GPU: `python train.py -m train=paper model.depth=1,2,3,4,5,6,7,8,9,10` and "
            "`python train.py -m train=paper graph.k=0,1,3,5,7,9,11,13,15,17,19,21,23` "
            f"(one configuration took {ours['wall_s'] / 60:.0f} min here, so the "
            f"{PAPER_CONFIGURATIONS} configurations ≈ {hours:.1f} h on this CPU).",
            "",
        ]
    selection = protocol.meta["test_selection"]
    frame = selection_table(selection)
    write_table(frame, tables / "test_epoch_selection")
    plot_test_epochs(protocol.test_epochs, figures / TEST_FIGURE)
    lines += [
        "### How much of the paper's test accuracy is test-epoch selection (diagnostic)",
        "",
        "**A diagnostic of the paper's protocol on the test sets, never used to choose "
        "anything.** The authors' code reports, per test set, the maximum test accuracy over "
        "epochs. Here the generalization stage's two models are retrained exactly as that "
        f"stage trains them (profile `{selection['profile']}`) and scored on the test sets "
        "after every epoch: `acc_fixed_epoch` is the last epoch (what this project reports), "
        "`acc_best_test_epoch` each model's best test epoch (what the authors' code would "
        "report), both the mean over seeds; `paper` is the paper's table.",
        "",
        to_markdown(frame),
        *[f"- {line}" for line in selection_sentences(selection, gen_entries)],
        "",
        f"![test epoch selection](figures/{TEST_FIGURE})",
        "",
    ]
    return lines
