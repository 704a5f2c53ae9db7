"""The served model's input: a table (or values) of the dataset's 72 reading columns, checked.

``ff_biotac_1 .. ff_biotac_24, mf_biotac_1 .. mf_biotac_24, th_biotac_1 .. th_biotac_24``, each an
integer in 0..4095; other columns are ignored. A bad cell is named by row and column
(:class:`InputError`), whether it comes from ``tactilegcn predict``, pyfunc ``predict`` or
``mlflow models serve`` (:mod:`tactilegcn.tracking.serving`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from tactilegcn.errors import ProjectError

FINGERS = ("ff", "mf", "th")  # index, middle, thumb: node features 0, 1, 2
COLUMNS = tuple(f"{f}_biotac_{i}" for f in FINGERS for i in range(1, 25))
READING_MAX = 4095


class InputError(ProjectError, ValueError):
    """A prediction input that is not a table of valid readings (names the row and column)."""


def readings_from_frame(frame: Any, source: str = "input") -> np.ndarray:
    """Validate the 72 reading columns of ``frame``; the readings as [N, 24, 3] int64.

    A reading is an integer in 0..4095 of any dtype pandas gives a column: integers (nullable
    too), integral floats (12.0) and text that reads as such a number ("12", as a CSV column
    holding any text arrives in pandas 3). NaN, missing values, booleans, dates and other text
    are refused. Row numbers in errors are 1-based data rows (the CSV line is that + 1 for the
    header); the first bad cell in reading order is named.

    Raises:
        InputError: a missing or repeated column, no rows, or a cell that is not a reading.
    """

    if not isinstance(frame, pd.DataFrame):
        raise InputError(f"{source}: expected a table with columns {COLUMNS[0]} .. {COLUMNS[-1]}")
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        shown = ", ".join(missing[:5]) + more
        raise InputError(f"{source}: missing reading column(s) {shown}")
    columns = [frame[c] for c in COLUMNS]
    for name, column in zip(COLUMNS, columns, strict=True):
        if isinstance(column, pd.DataFrame):  # a repeated name (or a level of a MultiIndex)
            raise InputError(f"{source}: column {name} appears {column.shape[1]} times")
    if len(frame) == 0:
        raise InputError(f"{source}: no rows")
    if all(isinstance(c.dtype, np.dtype) and c.dtype.kind in ("i", "u") for c in columns):
        values = np.stack([c.to_numpy(dtype=np.int64) for c in columns], axis=1)  # fast path
        if not ((values < 0) | (values > READING_MAX)).any():
            return values.reshape(len(frame), 3, 24).transpose(0, 2, 1).copy()
    floats = np.stack([column_numbers(c) for c in columns], axis=1)  # [N, 72]
    bad = ~np.isfinite(floats) | (floats != np.round(floats))
    bad |= (floats < 0) | (floats > READING_MAX)
    if bad.any():
        i, j = (int(v[0]) for v in np.nonzero(bad))  # the first bad cell, row by row
        cell = columns[j].iloc[i]
        shown = cell.item() if isinstance(cell, np.generic) else cell
        raise InputError(
            f"{source}: row {i + 1}, column {COLUMNS[j]}: {shown!r} is not an integer "
            f"reading in 0..{READING_MAX}"
        )
    values = floats.astype(np.int64)
    return values.reshape(len(frame), 3, 24).transpose(0, 2, 1).copy()


def column_numbers(column: pd.Series) -> np.ndarray:
    """A column's cells as floats, NaN for a cell that is no number (see readings_from_frame)."""
    if isinstance(column.dtype, np.dtype) and column.dtype.kind in ("i", "u", "f"):
        return column.to_numpy(dtype=float)
    if getattr(column.dtype, "kind", "O") in ("i", "u", "f"):  # nullable and other extensions
        try:
            return column.to_numpy(dtype=float, na_value=np.nan)
        except (TypeError, ValueError):
            pass  # judged cell by cell below
    cells = column.to_numpy(dtype=object)
    floats = np.fromiter((_number(v) for v in cells), dtype=float, count=len(cells))
    text = np.fromiter((isinstance(v, str) for v in cells), dtype=bool, count=len(cells))
    if text.any():  # numbers as text read as pandas reads them ("12", " 7", "1e3")
        parsed = pd.to_numeric(pd.Series(cells[text], dtype=object), errors="coerce")
        floats[text] = np.fromiter((_number(v) for v in parsed), dtype=float, count=len(parsed))
    return floats


def readings_from_values(values: Any, source: str = "input") -> np.ndarray:
    """Readings without pandas, for the fast Python path: a mapping of the 72 column names to
    one value each (one grasp) or to equal-length sequences, or an array [72] / [N, 72] in
    :data:`COLUMNS` order. The readings as [N, 24, 3] int64.

    Raises:
        InputError: a missing column, a wrong shape, a value that is not an integer reading in
            0..4095 (named by row and column).
    """
    if isinstance(values, Mapping):
        missing = [c for c in COLUMNS if c not in values]
        if missing:
            more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            raise InputError(f"{source}: missing reading column(s) {', '.join(missing[:5])}{more}")
        raw: Any = [values[c] for c in COLUMNS]
        transpose = True  # [72] or [72, N] -> grasps as rows
    else:
        raw, transpose = values, False
    try:
        block = np.array(raw)
        if block.dtype.kind not in "iuf":  # strings or mixed types: judged element by element
            block = np.array(raw, dtype=object)
    except ValueError:
        raise InputError(f"{source}: the columns' values differ in length") from None
    if transpose:
        block = block.T
    if block.ndim == 1:
        block = block[None, :]
    if block.ndim != 2 or block.shape[1] != len(COLUMNS) or block.shape[0] == 0:
        raise InputError(
            f"{source}: expected {len(COLUMNS)} readings per grasp ([N, {len(COLUMNS)}] in column "
            f"order {COLUMNS[0]} .. {COLUMNS[-1]}), got shape {tuple(np.shape(values))}"
        )
    if block.dtype.kind in "iu":
        ints = block.astype(np.int64, copy=False)
        bad = (ints < 0) | (ints > READING_MAX)
    else:
        if block.dtype.kind == "f":
            floats = block
        else:
            floats = np.array([_number(v) for v in block.ravel()]).reshape(block.shape)
        bad = ~np.isfinite(floats) | (floats != np.round(floats))
        bad |= (floats < 0) | (floats > READING_MAX)
        ints = np.where(bad, 0, floats).astype(np.int64)
    if bad.any():
        i, j = (int(v[0]) for v in np.nonzero(bad))
        shown = block[i, j].item() if isinstance(block[i, j], np.generic) else block[i, j]
        raise InputError(
            f"{source}: row {i + 1}, column {COLUMNS[j]}: {shown!r} is not an integer "
            f"reading in 0..{READING_MAX}"
        )
    return ints.reshape(len(ints), 3, 24).transpose(0, 2, 1).copy()  # a writable [N, 24, 3]


def _number(value: Any) -> float:
    """A reading as a float, NaN for what is not a real number (a string, None, a bool)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        return math.nan
    try:
        return float(value)
    except OverflowError:  # an int beyond float range: out of range all the same
        return math.inf
