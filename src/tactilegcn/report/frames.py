"""The baselines stage's results as DataFrames: per method, per test group, across orientations.

Each builder takes the :class:`~tactilegcn.report.collect.BaselineResults` the report read back
from MLflow; the paper's row comes from :mod:`tactilegcn.report.paper`.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from tactilegcn.report import paper

# the baselines stage's test groups in the report's order (the paper's: palm_down, palm_45,
# palm_side), then all of them
REPORT_GROUPS = (*paper.GENERALIZATION, "all")

# test grasps per orientation, from the paper's dataset table (the size weights of its test_all)
PAPER_TEST_N = {
    o: paper.DATASET[o].test_stable + paper.DATASET[o].test_slip for o in paper.GENERALIZATION
}


def baselines_frame(b: Any) -> pd.DataFrame:
    """Method x (random CV, grouped CV, test per orientation, test all) from the MLflow runs."""
    rows = []
    for method in b.run_ids:
        m, r = b.metrics[method], b.details["methods"][method]
        row = {
            "method": method,
            "scaling": r["scaling"],
            "chosen": ", ".join(f"{k}={v}" for k, v in r["params"].items()) or "-",
            "cv_random": m["cv_random"],
            "cv_grouped": m["cv_grouped"],
        }
        for g in REPORT_GROUPS:
            row[f"test_{g}"] = m[f"test/{g}/acc"]
        row["test_all_ci95"] = f"{m['test/all/acc_ci_low']:.3f}-{m['test/all/acc_ci_high']:.3f}"
        rows.append(row)
    paper_all = sum(paper.GENERALIZATION[g].accuracy * n for g, n in PAPER_TEST_N.items()) / sum(
        PAPER_TEST_N.values()
    )
    rows.append(
        {
            "method": "paper (GCN, best epoch; test epoch likely chosen on the test set)",
            "scaling": "-",
            "chosen": "-",
            "cv_random": paper.BEST_VALIDATION_ACC,
            "cv_grouped": float("nan"),
            **{f"test_{g}": paper.GENERALIZATION[g].accuracy for g in PAPER_TEST_N},
            "test_all": paper_all,
            "test_all_ci95": "-",
        }
    )
    return pd.DataFrame(rows)


def baselines_test_frame(b: Any) -> pd.DataFrame:
    """Per method and test group: accuracy, precision, recall, F1 with 95 % bootstrap CIs, and
    the confusion matrix (tn, fp, fn, tp; slip is the positive class)."""
    rows = []
    for method in b.run_ids:
        m = b.metrics[method]
        for g in REPORT_GROUPS:
            row = {"method": method, "test": g}
            for key in ("acc", "precision", "recall", "f1"):
                row[key] = m[f"test/{g}/{key}"]
                row[f"{key}_ci95"] = (
                    f"{m[f'test/{g}/{key}_ci_low']:.3f}-{m[f'test/{g}/{key}_ci_high']:.3f}"
                )
            (tn, fp), (fn, tp) = b.details["methods"][method]["test"][g]["confusion"]
            row.update(n=tn + fp + fn + tp, tn=tn, fp=fp, fn=fn, tp=tp)
            rows.append(row)
    return pd.DataFrame(rows)


def cross_orientation_frame(b: Any) -> pd.DataFrame:
    rows = []
    for method in b.run_ids:
        cross = {k.split("/")[1]: v for k, v in b.metrics[method].items() if k.startswith("cross/")}
        if cross:
            rows.append(
                {
                    "method": method,
                    **{f"held_out_{o}": cross.get(o, float("nan")) for o in PAPER_TEST_N},
                    "trained_on_all_three_test_all": b.metrics[method]["test/all/acc"],
                }
            )
    return pd.DataFrame(rows)
