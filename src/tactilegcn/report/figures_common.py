"""What the report's figure modules share: matplotlib setup, atomic PNG writing, input checks.

matplotlib is imported when a figure is drawn, not when a figure module is imported, and always
on the Agg backend (figures render to files on machines without a display). Every figure is
written atomically: an interrupted run never leaves a half-written figure under the final name.
The input checks turn rows (mappings or a DataFrame) into plain records and refuse bad input with
a message naming the plotting function.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from tactilegcn.files import atomic_path

DPI = 150
FONT = {"font.size": 10, "axes.titlesize": 11, "legend.fontsize": 9}


def pyplot():
    """pyplot on the Agg backend: figures render to files on machines without a display."""
    import matplotlib  # lazy: matplotlib only when drawing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib only when drawing

    return plt


def save_png(fig, path: str | os.PathLike) -> None:
    """Write ``fig`` as PNG to ``path`` atomically, then close it (also when saving fails)."""
    plt = pyplot()
    try:
        with atomic_path(path) as tmp:
            # The temporary name ends in ".part", so the format cannot come from the suffix.
            fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")
    finally:
        plt.close(fig)


def as_records(rows: Any, required: Sequence[str], what: str) -> list[dict[str, Any]]:
    """``rows`` (mappings or a DataFrame) as dicts, refusing empty input and missing keys."""
    if hasattr(rows, "to_dict") and hasattr(rows, "columns"):  # a pandas DataFrame
        records = rows.to_dict("records")
    elif isinstance(rows, Mapping):  # iterating it would silently yield its keys
        raise ValueError(f"{what}: rows must be a sequence of mappings or a DataFrame, not one")
    else:
        records = [dict(r) for r in rows]
    if not records:
        raise ValueError(f"{what}: rows is empty, there is nothing to plot")
    for i, rec in enumerate(records):
        missing = [key for key in required if key not in rec]
        if missing:
            raise ValueError(
                f"{what}: row {i} lacks the key {missing[0]!r} (needs {list(required)})"
            )
    return records


def as_number(value: Any) -> float:
    """A float, with None (and NaN) as NaN: a missing value, drawn as no point or no error bar."""
    return math.nan if value is None else float(value)


def as_integer(rec: Mapping[str, Any], key: str, what: str) -> int:
    value = as_number(rec[key])
    if not math.isfinite(value) or value != int(value):
        raise ValueError(f"{what}: {key!r} must be an integer, got {rec[key]!r}")
    return int(value)


def float_column(records: Iterable[Mapping[str, Any]], key: str) -> np.ndarray:
    """Values of ``key`` as floats; an absent key (optional std columns) gives NaN."""
    return np.array([as_number(r.get(key)) for r in records], dtype=np.float64)
