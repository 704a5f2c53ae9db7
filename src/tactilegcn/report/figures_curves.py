"""The report's per-epoch plots: learning curves of a few configurations, fold by fold.

Every function renders one PNG (:mod:`tactilegcn.report.figures_common`) and returns the labels
of the series it plotted, in legend order, so callers and tests can check what was drawn.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from tactilegcn.report.figures_common import FONT, as_records, pyplot, save_png


def plot_learning_curves(
    curves: Mapping[str, Any],
    path: str | os.PathLike,
    reference: float | None = None,
    reference_label: str = "paper (IJCNN 2019)",
) -> list[str]:
    """Validation accuracy and training loss per epoch of a few configurations, fold by fold.

    A thin line per fold-model and a thick line for their mean, one colour per configuration;
    left validation accuracy, right training loss on a log axis (a loss that falls from 0.7 to
    0.01 is flat on a linear one).

    Args:
        curves: label -> rows (mappings or a DataFrame) with keys ``member``, ``epoch``,
            ``val_acc`` and ``train_loss``, one row per fold-model and epoch (a configuration
            run's ``fold_curves.csv``), in the legend order wanted.
        path: the PNG to write.
        reference: a validation accuracy to mark (the paper's number), or None.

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
        if reference is not None:
            ax_acc.axhline(reference, color="0.2", linestyle="--", lw=1.0, label=reference_label)
            labels.append(reference_label)
        ax_acc.set_ylabel("validation accuracy [fraction]")
        ax_acc.set_title("Validation accuracy per epoch")
        ax_loss.set_yscale("log")
        ax_loss.set_ylabel("training loss [NLL, log scale]")
        ax_loss.set_title("Training loss per epoch")
        for ax in (ax_acc, ax_loss):
            ax.set_xlabel("epoch")
            ax.grid(alpha=0.3)
        handles = ax_loss.get_legend_handles_labels()[0] + (
            ax_acc.get_legend_handles_labels()[0][-1:] if reference is not None else []
        )
        ax_loss.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
        fig.suptitle("Learning curves: thin lines one fold-model each, thick lines their mean")
        save_png(fig, path)
    return labels


__all__ = ["plot_learning_curves"]
