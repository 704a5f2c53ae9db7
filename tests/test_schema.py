"""CSV schema validation: clear errors naming file, line and column; the paper's counts."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from tactilegcn.config.views import data_config
from tactilegcn.data.schema import SchemaError, read_grasps

# The paper's dataset table (Table "Summary of the extended BioTacSp dataset"): stable, slippery.
PAPER_TABLE = {
    "bts3v2_palm_down.csv": (667, 609),
    "bts3v2_palm_side.csv": (603, 670),
    "bts3v2_palm_45.csv": (1058, 1075),
    "bts3v2_palm_down_test.csv": (153, 163),
    "bts3v2_palm_side_test.csv": (157, 165),
    "bts3v2_palm_45_test.csv": (250, 261),
}


def head_lines(mirror: Path, n: int = 6) -> list[str]:
    with open(mirror / "bts3v2_palm_down.csv") as fh:
        return [next(fh) for _ in range(n)]


def write(tmp_path: Path, lines: list[str], name: str = "sample.csv") -> Path:
    path = tmp_path / name
    path.write_text("".join(lines))
    return path


def test_real_files_match_paper_table(raw_dir, project_params):
    cfg = data_config(project_params)
    assert {f.name: (f.stable, f.slip) for f in cfg.files} == PAPER_TABLE
    for spec in cfg.files:
        grasps = read_grasps(raw_dir / spec.name, expected=spec)
        stable, slip = PAPER_TABLE[spec.name]
        assert len(grasps) == stable + slip
        assert int((grasps.labels == 0).sum()) == stable
        assert grasps.readings.shape == (stable + slip, 24, 3)


def test_readings_layout_matches_pandas(raw_dir):
    """readings[n, t, f] is column '{ff,mf,th}_biotac_{t+1}' of row n (pandas as 2nd reader)."""
    path = raw_dir / "bts3v2_palm_45_test.csv"
    grasps = read_grasps(path)
    df = pd.read_csv(path)
    for n in (0, 17, len(df) - 1):
        for t in (0, 11, 23):
            for f, finger in enumerate(("ff", "mf", "th")):
                assert grasps.readings[n, t, f] == df[f"{finger}_biotac_{t + 1}"].iloc[n]
    assert list(grasps.labels) == df["slipped"].tolist()
    assert list(grasps.objects) == df["object"].tolist()


def test_missing_column(tmp_path, mirror_dir):
    lines = head_lines(mirror_dir)
    cells = [line.rstrip("\n").split(",") for line in lines]
    drop = cells[0].index("mf_biotac_7")
    lines = [",".join(c[:drop] + c[drop + 1 :]) + "\n" for c in cells]
    with pytest.raises(
        SchemaError,
        match=r"sample\.csv: line 1 \(header\): missing column\(s\) "
        r"\['mf_biotac_7'\]",
    ):
        read_grasps(write(tmp_path, lines))


def test_label_two(tmp_path, mirror_dir):
    lines = head_lines(mirror_dir)
    cells = lines[3].split(",")
    cells[1] = "2"
    lines[3] = ",".join(cells)
    with pytest.raises(
        SchemaError,
        match=r"sample\.csv: line 4, column 'slipped': expected 0 or 1, "
        r"got '2'",
    ):
        read_grasps(write(tmp_path, lines))


def test_non_numeric_reading(tmp_path, mirror_dir):
    lines = head_lines(mirror_dir)
    cells = lines[2].split(",")
    cells[2 + 24 + 4] = "12a"  # mf_biotac_5
    lines[2] = ",".join(cells)
    with pytest.raises(
        SchemaError,
        match=r"sample\.csv: line 3, column 'mf_biotac_5': expected an "
        r"integer reading, got '12a'",
    ):
        read_grasps(write(tmp_path, lines))


def test_reading_out_of_range_and_missing_value(tmp_path, mirror_dir):
    lines = head_lines(mirror_dir)
    cells = lines[1].split(",")
    cells[2 + 48] = "4096"  # th_biotac_1
    lines[1] = ",".join(cells)
    with pytest.raises(SchemaError, match=r"line 2, column 'th_biotac_1': reading 4096 outside"):
        read_grasps(write(tmp_path, lines))
    lines = head_lines(mirror_dir)
    cells = lines[5].split(",")
    cells[2 + 23] = ""  # ff_biotac_24
    lines[5] = ",".join(cells)
    with pytest.raises(SchemaError, match=r"line 6, column 'ff_biotac_24': missing value"):
        read_grasps(write(tmp_path, lines))


def test_truncated_last_row(tmp_path, mirror_dir):
    lines = head_lines(mirror_dir)
    lines[-1] = lines[-1][: len(lines[-1]) // 2]  # cut mid-row, as an interrupted write would
    with pytest.raises(
        SchemaError,
        match=r"sample\.csv: line 6: expected 74 fields, got \d+ "
        r"\(truncated row\?\)",
    ):
        read_grasps(write(tmp_path, lines))


def test_counts_checked_against_config(tmp_path, mirror_dir, project_params):
    spec = data_config(project_params).files[0]  # palm_down: 1276 rows
    with pytest.raises(
        SchemaError,
        match=r"bts3v2_palm_down\.csv: counts differ from the dataset "
        r"table: rows: expected 1276, found 5",
    ):
        read_grasps(write(tmp_path, head_lines(mirror_dir)), expected=spec)
