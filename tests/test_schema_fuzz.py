"""Fuzzed CSVs: the reader returns valid grasps or raises SchemaError naming the file, never
anything from deep inside csv/numpy (Hypothesis)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tactilegcn.data.schema import COLUMNS, READING_COLUMNS, SchemaError, read_grasps  # noqa: E402

HEADER = ",".join(COLUMNS)


def good_row(i: int) -> list[str]:
    return [f"obj{i % 3}", str(i % 2), *(str((i * 37 + j) % 4096) for j in range(72))]


def render(rows: list[list[str]], header: str = HEADER, newline: str = "\n") -> str:
    return newline.join([header, *(",".join(r) for r in rows)]) + newline


# one corruption of an otherwise valid 3-row file: (kind, where, text)
corruptions = st.one_of(
    st.tuples(st.just("cell"), st.integers(0, 73), st.text(max_size=6)),
    st.tuples(
        st.just("reading"),
        st.integers(0, 71),
        st.sampled_from(["nan", "NaN", "1.5", "-1", "4096", "1e3", "", " ", "0x10", "١٢"]),
    ),  # fmt: skip
    st.tuples(st.just("label"), st.integers(0, 2), st.sampled_from(["2", "-1", "", "yes", "0.0"])),
    st.tuples(st.just("truncate"), st.integers(1, 2000), st.just("")),
    st.tuples(
        st.just("header"),
        st.integers(0, 73),
        st.sampled_from(["", "x", "ff_biotac_99", "ff_biotac_1"]),
    ),
    st.tuples(st.just("drop_column"), st.integers(0, 73), st.just("")),
    st.tuples(st.just("extra_column"), st.integers(0, 74), st.just("extra")),
    st.tuples(st.just("duplicate_header"), st.just(0), st.just("")),
    st.tuples(st.just("bytes"), st.integers(0, 2000), st.binary(min_size=1, max_size=4)),
    st.tuples(st.just("empty"), st.just(0), st.just("")),
)


def corrupt(kind: str, where: int, text) -> bytes:
    rows = [good_row(i) for i in range(3)]
    header = HEADER
    if kind == "cell":
        rows[1][where] = text
    elif kind == "reading":
        rows[2][2 + where] = text
    elif kind == "label":
        rows[where][1] = text
    elif kind == "header":
        cols = list(COLUMNS)
        cols[where] = text
        header = ",".join(cols)
    elif kind == "drop_column":
        header = ",".join(c for i, c in enumerate(COLUMNS) if i != where)
        rows = [[c for i, c in enumerate(r) if i != where] for r in rows]
    elif kind == "extra_column":
        header = ",".join([*COLUMNS[:where], text, *COLUMNS[where:]])
        rows = [[*r[:where], "1", *r[where:]] for r in rows]
    elif kind == "duplicate_header":
        return (render(rows) + HEADER + "\n").encode()
    elif kind == "empty":
        return b""
    data = render(rows, header).encode()
    if kind == "truncate":
        return data[: min(where, len(data) - 1)]
    if kind == "bytes":
        at = min(where, len(data))
        return data[:at] + text + data[at:]
    return data


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(corruptions)
def test_a_corrupted_csv_is_read_or_refused_by_name(tmp_path_factory, case):
    path = Path(tmp_path_factory.mktemp("fuzz")) / "sample.csv"
    path.write_bytes(corrupt(*case))
    try:
        grasps = read_grasps(path)
    except SchemaError as exc:
        assert str(exc).startswith("sample.csv: "), exc
        return
    # accepted: then it really is a valid table (e.g. a cell changed to an equal value)
    assert len(grasps.labels) >= 1 and set(np.unique(grasps.labels)) <= {0, 1}
    assert grasps.readings.shape[1:] == (24, 3)
    assert grasps.readings.min() >= 0 and grasps.readings.max() <= 4095


@pytest.mark.parametrize("newline", ["\n", "\r\n"], ids=["LF", "CRLF"])
@pytest.mark.parametrize("bom", [b"", b"\xef\xbb\xbf"], ids=["plain", "BOM"])
def test_line_endings_and_a_utf8_bom_read_the_same(tmp_path, newline, bom):
    rows = [good_row(i) for i in range(4)]
    path = tmp_path / "sample.csv"
    path.write_bytes(bom + render(rows, newline=newline).encode())
    grasps = read_grasps(path)
    assert grasps.objects == ("obj0", "obj1", "obj2", "obj0")
    assert grasps.labels.tolist() == [0, 1, 0, 1]
    assert int(grasps.readings[3, 0, 0]) == int(rows[3][2 + READING_COLUMNS.index("ff_biotac_1")])


@pytest.mark.parametrize("text", ["1_0", "١٢", "０", "0x10", "1e3", "12.0"])
def test_only_ascii_integers_are_readings(tmp_path, text):
    rows = [good_row(i) for i in range(2)]
    rows[1][5] = text
    path = tmp_path / "sample.csv"
    path.write_text(render(rows))
    with pytest.raises(SchemaError, match=r"sample.csv: line 3, column 'ff_biotac_4': expected an"):
        read_grasps(path)


def flip_a_reading(data: bytes) -> bytes:
    """The cache's bytes with one bit of one stored reading flipped (torch still loads it)."""
    import io

    import torch

    readings = torch.load(io.BytesIO(data), weights_only=True)["x"].contiguous().numpy()
    at = data.find(readings.tobytes()[:256]) + 1000
    assert at > 1000
    return data[:at] + bytes([data[at] ^ 1]) + data[at + 1 :]


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty", "flipped_bit"])
def test_a_damaged_graph_cache_is_refused_by_path_and_rebuilt(
    raw_dir, graph_root, tmp_path, damage, project_params
):
    import shutil

    from tactilegcn.config.views import data_config, graph_config
    from tactilegcn.data.graphs import CacheError, build_graph_caches, cache_path, load_graphs

    root = tmp_path / "graphs"
    shutil.copytree(graph_root, root)
    path = cache_path(root, 3, "train")
    good = path.read_bytes()
    damaged = {
        "truncate": lambda: good[: len(good) // 2],
        "garbage": lambda: b"\x00garbage" * 50,
        "empty": lambda: b"",
        "flipped_bit": lambda: flip_a_reading(good),
    }
    path.write_bytes(damaged[damage]())
    message = {"flipped_bit": "content does not match its sha256 \\(modified\\)"}.get(
        damage, "(unreadable graph cache|not a graph cache)"
    )
    with pytest.raises(CacheError, match=rf"{path}: {message}"):
        load_graphs(3, "train", root)
    # the caches' builder finds it unreadable and writes it again (same bytes as before)
    params = {**project_params, "graph": {**project_params["graph"], "root": str(root)}}
    params["graph"]["cache_ks"] = [3]
    params["data"] = {**project_params["data"], "raw_dir": str(raw_dir)}
    assert build_graph_caches(data_config(params), graph_config(params), progress=False) == [path]
    assert path.read_bytes() == good  # rebuilt to the same bytes; the test cache was kept
    assert len(load_graphs(3, "train", root)) == 4682


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"\x00", r"sample.csv: line 1 \(header\): .*mf_biotac\\x00"),  # csv 3.11 keeps NULs
        (b"\xff\xfe", r"sample.csv: not UTF-8 text"),
        (b"9" * 200_000, r"sample.csv: line \d+: unreadable CSV \(field larger than field limit"),
    ],
    ids=["NUL", "not-UTF-8", "oversize-field"],
)
def test_bytes_that_are_not_csv_text_are_named(tmp_path, data, message):
    text = render([good_row(i) for i in range(2)]).encode()
    path = tmp_path / "sample.csv"
    path.write_bytes(text[:500] + data + text[500:])
    with pytest.raises(SchemaError, match=message):
        read_grasps(path)
