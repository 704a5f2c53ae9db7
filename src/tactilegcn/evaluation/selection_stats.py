"""The test-epoch diagnostic's arithmetic, without torch (the report reads it too).

Rows are ``{epoch, group, member, acc}`` with ``member`` an int or ``"ensemble"``
(:func:`tactilegcn.evaluation.epoch_selection.epoch_accuracies`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tactilegcn.config.views import TEST_GROUPS

RECIPE = ("scaling", "k", "epochs", "augment", "seeds")  # a generalization model's training


def selection_summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per test group: the fixed last epoch beside the test-chosen epoch.

    ``acc_final`` / ``acc_best_epoch``: the single models' mean accuracy at the last epoch / at
    each model's own best test epoch (the authors' code, per test set); ``best_epoch_mean`` the
    mean of those epochs; ``ensemble_final`` / ``ensemble_best_epoch`` / ``ensemble_best_at`` the
    same for the ensemble; ``gap`` = best minus final of the single models.
    """
    import pandas as pd  # lazy: pandas only for the summary

    table = pd.DataFrame(list(rows))
    out: dict[str, dict[str, Any]] = {}
    last = int(table["epoch"].max())
    for group in TEST_GROUPS:
        part = table[table["group"] == group]
        single = part[part["member"] != "ensemble"]
        per = single.pivot(index="epoch", columns="member", values="acc").sort_index()
        ens = part[part["member"] == "ensemble"].set_index("epoch")["acc"].sort_index()
        best_at = per.to_numpy().argmax(0) + 1  # first epoch of each member's maximum
        final = float(per.loc[last].mean())
        best = float(per.max(axis=0).mean())
        out[group] = {
            "acc_final": final,
            "acc_best_epoch": best,
            "gap": best - final,
            "best_epoch_mean": float(best_at.mean()),
            "ensemble_final": float(ens.loc[last]),
            "ensemble_best_epoch": float(ens.max()),
            "ensemble_best_at": int(ens.to_numpy().argmax() + 1),
        }
    return out


def matches_generalization(
    summary: Mapping[str, Mapping[str, Any]], entry: Mapping[str, Any], tol: float = 1e-9
) -> tuple[bool, float]:
    """Whether the last epoch reproduces the generalization stage's per-seed test accuracies
    (the same training, batch for batch), and the largest difference."""
    worst = 0.0
    for group in TEST_GROUPS:
        seeds = entry["test"][group]["acc_per_seed"]
        worst = max(worst, abs(float(np.mean(seeds)) - summary[group]["acc_final"]))
        worst = max(
            worst, abs(entry["test"][group]["ensemble"]["acc"] - summary[group]["ensemble_final"])
        )
    return worst <= tol, worst
