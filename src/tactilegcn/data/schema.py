"""Schema of the biotacsp-stability-set-v2 CSVs, and a validating reader.

Each row: ``object`` (grasped object's name), ``slipped`` (0 = stable, 1 = slip), then 72
electrode readings ``ff_biotac_1..24`` (index finger), ``mf_biotac_1..24`` (middle finger),
``th_biotac_1..24`` (thumb): integers of the sensor's 12-bit ADC, 0..4095.
"""

from __future__ import annotations

import csv
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tactilegcn.config.views import DataFile
from tactilegcn.errors import ProjectError

FINGERS = ("ff", "mf", "th")  # index, middle, thumb: node feature columns 0, 1, 2
NUM_TAXELS = 24
READING_MIN, READING_MAX = 0, 4095
READING_COLUMNS = tuple(f"{f}_biotac_{i}" for f in FINGERS for i in range(1, NUM_TAXELS + 1))
COLUMNS = ("object", "slipped", *READING_COLUMNS)
_INTEGER = re.compile(r"[+-]?[0-9]+")


class SchemaError(ProjectError, ValueError):
    """A CSV does not match the dataset's schema or the expected counts."""


@dataclass(frozen=True)
class Grasps:
    """Validated contents of one CSV.

    Attributes:
        objects: object name per row.
        labels: int64 [N], 1 = slip, 0 = stable.
        readings: int16 [N, 24, 3]; readings[n, t, f] is taxel t+1 of finger FINGERS[f].
    """

    objects: tuple[str, ...]
    labels: np.ndarray
    readings: np.ndarray

    def __len__(self) -> int:
        return len(self.objects)


def read_grasps(path: str | os.PathLike, expected: DataFile | None = None) -> Grasps:
    """Read and validate one dataset CSV.

    Args:
        path: the CSV file.
        expected: when given, its row, class and object counts must match.

    Raises:
        SchemaError: naming the file, and the line and column where the data is wrong.
    """
    path = Path(path)
    label = expected.name if expected is not None else path.name
    try:
        return _read_grasps(path, label, expected)
    except UnicodeDecodeError as exc:
        raise SchemaError(f"{label}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _read_grasps(path: Path, label: str, expected: DataFile | None) -> Grasps:
    # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the first column's name
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        try:
            return _parse(reader, label, expected)
        except csv.Error as exc:  # a field over csv's size limit (NUL bytes pass since 3.11)
            raise SchemaError(f"{label}: line {reader.line_num}: unreadable CSV ({exc})") from None


def _parse(reader: Any, label: str, expected: DataFile | None) -> Grasps:
    header = next(reader, None)
    if header is None:
        raise SchemaError(f"{label}: file is empty, expected a header of {len(COLUMNS)} columns")
    _check_header(label, header)
    objects: list[str] = []
    labels: list[int] = []
    rows: list[list[str]] = []
    for row in reader:
        line = reader.line_num
        if not row:
            continue
        if len(row) != len(COLUMNS):
            hint = " (truncated row?)" if len(row) < len(COLUMNS) else ""
            raise SchemaError(
                f"{label}: line {line}: expected {len(COLUMNS)} fields, got {len(row)}{hint}"
            )
        obj, slipped = row[0].strip(), row[1].strip()
        if not obj:
            raise SchemaError(f"{label}: line {line}, column 'object': missing value")
        if slipped not in ("0", "1"):
            raise SchemaError(
                f"{label}: line {line}, column 'slipped': expected 0 or 1, got {row[1]!r}"
            )
        objects.append(obj)
        labels.append(int(slipped))
        rows.append(row[2:])
        _check_readings(label, line, row)
    if not rows:
        raise SchemaError(f"{label}: no data rows")
    readings = np.asarray(rows, dtype=np.int16)  # validated above: all fit
    # columns are finger-major (ff_1..24, mf_.., th_..): [N, finger, taxel] -> [N, taxel, finger]
    readings = readings.reshape(len(rows), len(FINGERS), NUM_TAXELS).transpose(0, 2, 1).copy()
    grasps = Grasps(tuple(objects), np.asarray(labels, dtype=np.int64), readings)
    if expected is not None:
        check_counts(grasps, expected)
    return grasps


def _check_header(label: str, header: list[str]) -> None:
    header = [h.strip() for h in header]
    if header == list(COLUMNS):
        return
    missing = [c for c in COLUMNS if c not in header]
    unknown = [c for c in header if c not in COLUMNS]
    parts = []
    if missing:
        parts.append(f"missing column(s) {missing}")
    if unknown:
        parts.append(f"unexpected column(s) {unknown}")
    if not parts:
        parts.append("columns in the wrong order")
    raise SchemaError(
        f"{label}: line 1 (header): {'; '.join(parts)}; expected {len(COLUMNS)} columns "
        f"'object, slipped, ff_biotac_1..24, mf_biotac_1..24, th_biotac_1..24'"
    )


def _check_readings(label: str, line: int, row: list[str]) -> None:
    for col, raw in zip(READING_COLUMNS, row[2:], strict=True):
        text = raw.strip()
        if not text:
            raise SchemaError(f"{label}: line {line}, column '{col}': missing value")
        # ASCII digits only: int() would also take "1_0" (10) and other scripts' digits
        if not _INTEGER.fullmatch(text):
            raise SchemaError(
                f"{label}: line {line}, column '{col}': expected an integer reading, got {raw!r}"
            )
        value = int(text)
        if not READING_MIN <= value <= READING_MAX:
            raise SchemaError(
                f"{label}: line {line}, column '{col}': reading {value} outside "
                f"{READING_MIN}..{READING_MAX}"
            )


def check_counts(grasps: Grasps, expected: DataFile) -> None:
    """Compare row, class and object counts with the configured (paper's) values."""
    slip = int(grasps.labels.sum())
    found = {
        "rows": len(grasps),
        "stable": len(grasps) - slip,
        "slip": slip,
        "objects": len(set(grasps.objects)),
    }
    want = {k: getattr(expected, k) for k in found}
    wrong = [f"{k}: expected {want[k]}, found {found[k]}" for k in found if found[k] != want[k]]
    if wrong:
        raise SchemaError(
            f"{expected.name}: counts differ from the dataset table: {'; '.join(wrong)}"
        )
