"""The paper's published numbers in ``tactilegcn.report.paper`` equal what its LaTeX source says."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from tactilegcn.config.views import ORIENTATIONS
from tactilegcn.report.paper import (
    BEST_VALIDATION_ACC,
    CONNECTIVITY,
    DATASET,
    DEPTH_WIDTH,
    EPOCHS,
    GENERALIZATION,
    DepthWidthPoint,
    GeneralizationMetrics,
    SplitCounts,
)

_NUM = r"-?\d+(?:\.\d+)?"


@pytest.fixture(scope="module")
def tex(repo_root: Path) -> str:
    path = repo_root.parent / "shared" / "paper" / "tactilegcn.tex"
    if not path.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"paper source {path} missing in CI")
        pytest.skip(f"paper source {path} not available")
    return path.read_text(encoding="utf-8")


def section(tex: str, start: str, end: str) -> str:
    """The text from the first ``start`` to the next ``end`` (both must exist)."""
    i = tex.index(start)
    return tex[i : tex.index(end, i)]


def addplot_series(axis: str) -> list[list[tuple[float, float]]]:
    """Every ``\\addplot coordinates {...}`` series of one pgfplots axis, as (x, y) pairs."""
    blocks = re.findall(r"\\addplot\s*(?:\[[^\]]*\])?\s*coordinates\s*\{([^}]*)\}", axis)
    pair = rf"\(\s*({_NUM})\s*,\s*({_NUM})\s*\)"
    return [[(float(x), float(y)) for x, y in re.findall(pair, b)] for b in blocks]


def tabular_rows(tex: str, label: str, first_cell: str, n_values: int) -> dict[str, list[str]]:
    """Rows ``<first_cell> & v1 & ... & vn \\\\`` of the tabular following ``\\label{label}``."""
    body = section(tex[tex.index(rf"\label{{{label}}}") :], r"\begin{tabular}", r"\end{tabular}")
    values = r"\s*&\s*".join([rf"({_NUM})"] * n_values)
    rx = rf"^\s*({first_cell})\s*&\s*{values}\s*\\\\"
    return {m[0]: list(m[1:]) for m in re.findall(rx, body, flags=re.M)}


# -- against the LaTeX source -------------------------------------------------------------------
def test_depth_width_equals_paper_figure(tex):
    axis = section(tex, "title={Validation Accuracy vs Network Depth (and Width)}", r"\end{axis}")
    series = addplot_series(axis)
    legend = re.search(r"\\legend\{([^}]*)\}", axis).group(1)
    widths = [int(w) for w in re.findall(r"Width\s+(\d+)", legend)]
    assert len(series) == len(widths) == 5
    parsed = [
        DepthWidthPoint(int(d), w, acc)
        for w, pts in zip(widths, series, strict=True)
        for d, acc in pts
    ]
    assert parsed == list(DEPTH_WIDTH)


def test_connectivity_equals_paper_figure(tex):
    axis = section(tex, "title={Validation Accuracy vs Connectivity}", r"\end{axis}")
    (series,) = addplot_series(axis)
    assert len(series) == 13
    assert {int(k): acc for k, acc in series} == dict(CONNECTIVITY)
    assert [int(k) for k, _ in series] == list(CONNECTIVITY)  # same (paper) order


def test_generalization_equals_paper_table(tex):
    rows = tabular_rows(tex, "table:generalization_tests", r"Down|45|Side", 4)
    names = {"Down": "palm_down", "45": "palm_45", "Side": "palm_side"}
    parsed = {names[r]: GeneralizationMetrics(*map(float, v)) for r, v in rows.items()}
    assert parsed == dict(GENERALIZATION)
    assert list(parsed) == list(GENERALIZATION)  # same (paper) order


def test_dataset_equals_paper_table(tex):
    rows = tabular_rows(tex, "table:datasets", r"Palm Down|Palm Side|Palm 45|All", 4)
    names = {
        "Palm Down": "palm_down",
        "Palm Side": "palm_side",
        "Palm 45": "palm_45",
        "All": "total",
    }
    parsed = {names[r]: SplitCounts(*map(int, v)) for r, v in rows.items()}
    assert parsed == dict(DATASET)
    assert list(parsed) == list(DATASET)


def test_best_validation_accuracy_is_quoted_in_text(tex):
    quoted = re.findall(r"\(\$?(\d+\.\d+)\\%\$?\)", tex)  # "($92.7\%$)"
    assert f"{BEST_VALIDATION_ACC * 100:.1f}" in quoted


def test_epochs_are_quoted_in_text(tex):
    assert re.findall(r"train our models for \$(\d+)\$ epochs", tex) == [str(EPOCHS)]


# -- internal consistency (no LaTeX needed) -------------------------------------------------------
def test_dataset_total_is_sum_of_orientations():
    rows = [v for k, v in DATASET.items() if k != "total"]
    assert DATASET["total"] == SplitCounts(*(sum(col) for col in zip(*rows, strict=True)))


def test_orientation_names_match_config():
    assert set(GENERALIZATION) == set(ORIENTATIONS)
    assert set(DATASET) - {"total"} == set(ORIENTATIONS)


def test_best_accuracy_is_the_best_point_of_both_figures():
    assert max(p.acc for p in DEPTH_WIDTH) == BEST_VALIDATION_ACC
    assert max(CONNECTIVITY.values()) == CONNECTIVITY[0] == BEST_VALIDATION_ACC
    best = max(DEPTH_WIDTH, key=lambda p: p.acc)
    assert (best.depth, best.width) == (5, 32)


def test_constants_are_read_only():
    with pytest.raises(TypeError):
        CONNECTIVITY[2] = 0.5  # type: ignore[index]
    with pytest.raises(TypeError):
        DATASET["total"] = SplitCounts(0, 0, 0, 0)  # type: ignore[index]
