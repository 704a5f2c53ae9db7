"""The report's per-epoch plots: the authors'-protocol runs and the sweeps' learning curves.

Every function renders one PNG (:mod:`tactilegcn.report.figures_common`) and returns the labels
of the series it plotted, in legend order, so callers and tests can check what was drawn.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from tactilegcn.report.figures_common import FONT, as_records, pyplot, save_png
from tactilegcn.report.figures_results import PAPER_LABEL

NOT_RUN_LABEL = "not run"


def plot_training_curves(
    curves: Any,
    labels: Mapping[str, str],
    path: str | os.PathLike,
    title: str,
    reference: float | None = None,
    reference_label: str = PAPER_LABEL,
    protocol_epochs: int | None = None,
) -> list[str]:
    """Mean validation accuracy per epoch of several runs, one line each.

    Args:
        curves: mappings (or a DataFrame) with keys ``run_id``, ``epoch`` and ``val_acc``.
        labels: run id -> legend label; runs not named here are left out.
        path: the PNG to write.
        title: the figure's title.
        reference: a horizontal line (e.g. the paper's number) to draw, or None.
        protocol_epochs: the epochs the protocol asks for; when the runs stopped earlier, the
            x axis still reaches it and the epochs not run are shaded and labelled
            :data:`NOT_RUN_LABEL`.

    Returns:
        The legend labels, in drawing order (:data:`NOT_RUN_LABEL` last when shaded).

    Raises:
        ValueError: no curve of a named run.
    """
    what = "plot_training_curves"
    records = as_records(curves, ("run_id", "epoch", "val_acc"), what)
    plt = pyplot()
    drawn = []
    with plt.rc_context(FONT):
        fig, ax = plt.subplots(figsize=(9.0, 4.2))
        last = 0
        for run_id, label in labels.items():
            pts = sorted(
                (int(r["epoch"]), float(r["val_acc"])) for r in records if r["run_id"] == run_id
            )
            if not pts:
                raise ValueError(f"{what}: no curve for run {run_id}")
            ax.plot(*zip(*pts, strict=True), lw=1.4, label=label)
            last = max(last, pts[-1][0])
            drawn.append(label)
        if reference is not None:
            ax.axhline(reference, color="0.25", linestyle="--", lw=1.0, label=reference_label)
            drawn.append(reference_label)
        if protocol_epochs is not None and protocol_epochs > last:
            ax.axvspan(last, protocol_epochs, color="0.88", zorder=0, label=NOT_RUN_LABEL)
            ax.axvline(last, color="0.4", lw=1.0, zorder=1)
            ax.text(
                (last + protocol_epochs) / 2,
                0.5,
                f"not run: stopped at epoch {last}\nof the protocol's {protocol_epochs}",
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="center",
                color="0.3",
            )
            ax.set_xlim(0, protocol_epochs)
            ax.set_xticks(np.linspace(0, protocol_epochs, 5))
            drawn.append(NOT_RUN_LABEL)
        ax.set_xlabel("epoch")
        ax.set_ylabel("validation accuracy (mean over folds)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        # Outside the axes: inside it would cover some curve wherever it lies.
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        save_png(fig, path)
    return drawn


def plot_learning_curves(curves: Mapping[str, Any], path: str | os.PathLike) -> list[str]:
    """Validation accuracy and training loss per epoch of a few configurations, fold by fold.

    A thin line per fold-model and a thick line for their mean, one colour per configuration;
    left validation accuracy, right training loss.

    Args:
        curves: label -> rows (mappings or a DataFrame) with keys ``member``, ``epoch``,
            ``val_acc`` and ``train_loss``, one row per fold-model and epoch (a configuration
            run's ``fold_curves.csv``), in the legend order wanted.
        path: the PNG to write.

    Returns:
        The legend labels: each configuration's label with its number of fold-models.

    Raises:
        ValueError: no configuration, or a configuration's rows lack a key or are empty.
    """
    what = "plot_learning_curves"
    if not curves:
        raise ValueError(f"{what}: no configuration to plot")
    plt = pyplot()
    cmap = plt.get_cmap("tab10")
    labels = []
    with plt.rc_context(FONT):
        fig, (ax_acc, ax_loss) = plt.subplots(1, 2, figsize=(12.0, 4.4), layout="constrained")
        for i, (name, rows) in enumerate(curves.items()):
            records = as_records(rows, ("member", "epoch", "val_acc", "train_loss"), what)
            members = sorted({int(r["member"]) for r in records})
            epochs = sorted({int(r["epoch"]) for r in records})
            acc = np.full((len(epochs), len(members)), np.nan)
            loss = np.full_like(acc, np.nan)
            e_at = {e: j for j, e in enumerate(epochs)}
            m_at = {m: j for j, m in enumerate(members)}
            for r in records:
                at = e_at[int(r["epoch"])], m_at[int(r["member"])]
                acc[at], loss[at] = float(r["val_acc"]), float(r["train_loss"])
            color = cmap(i % 10)
            label = f"{name} ({len(members)} fold-models)"
            for ax, values in ((ax_acc, acc), (ax_loss, loss)):
                ax.plot(epochs, values, color=color, lw=0.6, alpha=0.3)
                ax.plot(epochs, np.nanmean(values, axis=1), color=color, lw=2.0, label=label)
            labels.append(label)
        ax_acc.set_ylabel("validation accuracy")
        ax_acc.set_title("Validation accuracy per epoch")
        ax_loss.set_ylabel("training loss (NLL)")
        ax_loss.set_title("Training loss per epoch")
        for ax in (ax_acc, ax_loss):
            ax.set_xlabel("epoch")
            ax.grid(alpha=0.3)
        ax_loss.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
        fig.suptitle("Learning curves: thin lines one fold-model each, thick lines their mean")
        save_png(fig, path)
    return labels


__all__ = ["NOT_RUN_LABEL", "plot_learning_curves", "plot_training_curves"]
