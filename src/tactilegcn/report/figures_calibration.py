"""The calibration study's figure: accuracy on a held-out training file against the number of
grasps calibrating it, and against their share of slips, per model (leave-one-session-out)."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from tactilegcn.report.figures_common import FONT, as_records, pyplot, save_png

COLUMNS = ("study", "model", "session", "n", "slip_target", "draw", "acc")


def size_summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Per model and calibration size: the mean accuracy over held-out files and draws, with the
    range of the per-file means; sizes in increasing order, ``all`` last."""
    part = rows[rows["study"] == "size"].copy()
    part["order"] = [np.inf if n == "all" else float(n) for n in part["n"]]
    per_file = part.groupby(["model", "n", "order", "session"], as_index=False)["acc"].mean()
    out = per_file.groupby(["model", "n", "order"], as_index=False).agg(
        acc=("acc", "mean"), low=("acc", "min"), high=("acc", "max")
    )
    return out.sort_values(["model", "order"], kind="stable").reset_index(drop=True)


def mix_summary_frame(rows: pd.DataFrame) -> pd.DataFrame:
    """Per model and asked-for share of slips: mean accuracy and the share achieved."""
    part = rows[rows["study"] == "mix"]
    out = part.groupby(["model", "slip_target"], as_index=False).agg(
        acc=("acc", "mean"), slip_fraction=("slip_fraction", "mean")
    )
    return out.sort_values(["model", "slip_target"], kind="stable").reset_index(drop=True)


def plot_calibration_study(rows: pd.DataFrame, path_png: str | os.PathLike) -> list[str]:
    """Two panels: accuracy vs calibration size (``all`` at the right end) and vs the share of
    slips in a fixed-size calibration; one line per model. Returns the models drawn."""
    as_records(rows, COLUMNS, "plot_calibration_study")
    size, mix = size_summary(rows), mix_summary_frame(rows)
    models = list(dict.fromkeys(rows["model"]))
    sizes = size.drop_duplicates("order").sort_values("order")["n"].tolist()
    position = {n: i for i, n in enumerate(sizes)}
    plt = pyplot()
    with plt.rc_context(FONT):
        fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), sharey=True, layout="constrained")
        for m in models:
            s = size[size["model"] == m]
            x = [position[n] for n in s["n"]]
            left.plot(x, s["acc"], marker="o", label=m)
            left.fill_between(x, s["low"], s["high"], alpha=0.15, lw=0)
            q = mix[mix["model"] == m]
            right.plot(q["slip_target"], q["acc"], marker="o", label=m)
        left.set_xticks(range(len(sizes)), sizes)
        left.set_xlabel("grasps calibrating the held-out session")
        left.set_ylabel("accuracy on the held-out training file")
        left.set_title("calibration size (band: range over the held-out files)")
        n_mix = rows.loc[rows["study"] == "mix", "n"].iloc[0] if len(mix) else "?"
        right.set_xlabel(f"share of slips among {n_mix} calibration grasps")
        right.set_title("class mix of the calibration")
        for ax in (left, right):
            ax.grid(alpha=0.3)
        left.legend(loc="lower right")
        save_png(fig, path_png)
    return models
