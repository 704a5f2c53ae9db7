"""Report tables on fixed inputs, checked against the paper's numbers."""

import pandas as pd

from tactilegcn.config.views import data_config
from tactilegcn.report.tables import (
    connectivity_table,
    dataset_mismatches,
    dataset_table,
    depth_table,
    to_markdown,
)


def test_dataset_table_equals_paper(raw_dir, project_params):
    params = {**project_params, "data": {**project_params["data"], "raw_dir": str(raw_dir)}}
    table = dataset_table(data_config(params))
    # the paper's Table "Summary of the extended BioTacSp dataset", typed in from the paper
    assert table.loc["palm_down"].tolist() == [667, 609, 153, 163]
    assert table.loc["palm_side"].tolist() == [603, 670, 157, 165]
    assert table.loc["palm_45"].tolist() == [1058, 1075, 250, 261]
    assert table.loc["total"].tolist() == [2328, 2354, 560, 589]
    assert dataset_mismatches(table) == []
    table.loc["palm_45", "test_slip"] = 260
    assert dataset_mismatches(table) == ["palm_45/test_slip: paper 261, data 260"]


def point(depth, k, best, final):
    return {
        "depth": depth,
        "k": k,
        "width": {1: 8, 5: 32}.get(depth),
        "acc_best_epoch": best,
        "acc_best_epoch_std": 0.01,
        "acc_final": final,
        "acc_final_std": 0.02,
    }


def test_sweep_tables_put_paper_beside_ours():
    depth = depth_table([point(5, 0, 0.9, 0.85), point(1, 0, 0.8, 0.79)])
    assert depth["depth"].tolist() == [1, 5]
    assert depth["paper"].tolist() == [0.867, 0.927]
    assert depth["ours_final"].tolist() == [0.79, 0.85]
    conn = connectivity_table([point(5, 2, 0.7, 0.6), point(5, 3, 0.8, 0.7)])
    assert conn["k"].tolist() == [2, 3]
    assert pd.isna(conn["paper"][0]) and conn["paper"][1] == 0.866  # the paper has odd k only


def test_markdown_rendering():
    frame = pd.DataFrame({"k": [0, 1], "acc": [0.9271, None]})
    assert to_markdown(frame) == "| k | acc |\n|---|---|\n| 0 | 0.927 |\n| 1 | – |\n"
