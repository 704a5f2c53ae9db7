"""A configuration run's learning curves as artifacts: the per-fold table and the figure.

The figure is drawn again from the table when a run is restored from its archive
(:mod:`tactilegcn.tracking.archive`), so archives carry the table only.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

#: below this many figures one process draws them: starting workers costs more than it saves
PARALLEL_FROM = 32

if TYPE_CHECKING:  # a type only: restoring runs needs no sklearn
    from tactilegcn.training.folds import Fold


def fold_curves(folds: list[Fold], acc: np.ndarray, loss: np.ndarray) -> Any:
    """One row per fold-model and epoch: member, round, fold, epoch, val_acc, train_loss."""

    epochs = np.arange(1, acc.shape[0] + 1)
    return pd.concat(
        [
            pd.DataFrame(
                {
                    "member": m,
                    "round": f.round,
                    "fold": f.fold,
                    "epoch": epochs,
                    "val_acc": acc[:, m],
                    "train_loss": loss[:, m],
                }
            )
            for m, f in enumerate(folds)
        ],
        ignore_index=True,
    )


def learning_curve_figure(acc: np.ndarray, loss: np.ndarray, path: Path) -> None:
    """Fold-mean validation accuracy (± std) and training loss per epoch; acc, loss [E, M]."""
    import matplotlib  # lazy: matplotlib only when a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = np.arange(1, acc.shape[0] + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    mean, std = acc.mean(1), acc.std(1)
    ax.plot(epochs, mean, label="validation accuracy (mean over folds)")
    ax.fill_between(epochs, mean - std, mean + std, alpha=0.25, label="± std over folds")
    ax.set_xlabel("epoch")
    ax.set_ylabel("accuracy")
    ax2 = ax.twinx()
    ax2.plot(epochs, loss.mean(1), color="tab:red", label="training loss")
    ax2.set_ylabel("training NLL")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title("Learning curve")
    # fixed margins, not tight_layout: it draws the figure once more to measure it (a third of
    # the figure's time, a fifth of `restore-runs`, which draws every restored configuration's)
    fig.subplots_adjust(left=0.11, right=0.88, bottom=0.14, top=0.91)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw(job: tuple[np.ndarray, np.ndarray, Path]) -> None:
    learning_curve_figure(*job)


def draw_learning_curves(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]], folder: Path
) -> dict[str, Path]:
    """Each run's figure (:func:`learning_curve_figure`) as ``folder/<run id>.png``; many of
    them (:data:`PARALLEL_FROM`, as a restore of a whole results folder draws) in one process
    per available core: drawing was half of ``restore-runs``' time, in one process."""

    paths = {run_id: Path(folder) / f"{run_id}.png" for run_id in curves}
    jobs = [(acc, loss, paths[run_id]) for run_id, (acc, loss) in curves.items()]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = cores or 1
    if workers < 2 or len(jobs) < PARALLEL_FROM:
        for job in jobs:
            _draw(job)
        return paths
    # spawned, not forked: the parent holds MLflow's and SQLAlchemy's threads and locks
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        list(pool.map(_draw, jobs, chunksize=max(1, len(jobs) // (4 * workers))))
    return paths
