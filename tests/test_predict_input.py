"""Bad input to ``predict``, the pyfunc model and serving: a result or the project's InputError
naming the first bad cell, never a traceback (Hypothesis over the column types pandas makes);
and the store ``predict`` reads: named, and never created."""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest
from mlflow.exceptions import MlflowException

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from test_serving import random_payload, random_predictor  # noqa: E402

from tactilegcn.cli import main  # noqa: E402
from tactilegcn.tracking import predict  # noqa: E402
from tactilegcn.tracking.serving import (  # noqa: E402
    BUNDLE,
    COLUMNS,
    InputError,
    _python_model_class,
    readings_from_frame,
    signature,
)

FILLER = 100  # column j of a generated frame holds FILLER + j unless a drawn column replaces it

# Cells by the column type they come in, each with the reading it stands for (None: refused).
in_range = st.integers(0, 4095).map(lambda v: (v, v))
out_of_range = st.sampled_from([-1, -4095, 4096, 10**6]).map(lambda v: (v, None))
ints = st.one_of(in_range, out_of_range)
floats = st.one_of(
    ints.map(lambda c: (float(c[0]), c[1])),  # 12.0 is the reading 12
    # no subnormals: a CLI test of the same process may have set torch's flush-denormal mode,
    # in which Hypothesis refuses to draw them (a subnormal is no integral reading anyway)
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=False).map(
        lambda v: (v, int(v) if math.isfinite(v) and v == int(v) and 0 <= v <= 4095 else None)
    ),
)
TEXTS = [("12", 12), (" 7", 7), ("1e3", 1000), ("4095.0", 4095), ("0", 0), ("4096", None),
         ("-1", None), ("12.5", None), ("12a4", None), ("", None), ("nan", None), ("inf", None),
         ("True", None), ("0x10", None)]  # fmt: skip
texts = st.one_of(
    st.sampled_from(TEXTS),
    in_range.map(lambda c: (str(c[0]), c[1])),
    st.text(alphabet="abcxyz -", min_size=1, max_size=5).map(lambda v: (v, None)),
)
missing = st.sampled_from([None, pd.NA]).map(lambda v: (v, None))
others = st.sampled_from([True, False, b"12", 1 + 0j, pd.Timestamp(0), 2**70]).map(
    lambda v: (v, None)
)
CELLS = {  # column type -> (strategy of its cells, how the column is made from them)
    "int64": (ints, lambda v: pd.Series(v, dtype=np.int64)),
    "uint64": (in_range, lambda v: pd.Series(v, dtype=np.uint64)),
    "float64": (floats, lambda v: pd.Series(v, dtype=float)),
    "Int64": (st.one_of(ints, missing), lambda v: pd.Series(pd.array(v, dtype="Int64"))),
    "Float64": (st.one_of(ints, missing), lambda v: pd.Series(pd.array(v, dtype="Float64"))),
    "string": (st.one_of(texts, missing), lambda v: pd.Series(pd.array(v, dtype="string"))),
    "bool": (st.booleans().map(lambda v: (v, None)), lambda v: pd.Series(v, dtype=bool)),
    "boolean": (st.booleans().map(lambda v: (v, None)), lambda v: pd.Series(v, dtype="boolean")),
    "category": (ints, lambda v: pd.Series(pd.Categorical(v))),
    "datetime": (in_range.map(lambda c: (c[0], None)), lambda v: pd.Series(pd.to_datetime(v))),
    "object": (st.one_of(ints, floats, texts, missing, others), lambda v: pd.Series(v, dtype=object)),  # noqa: E501
}  # fmt: skip
FIXTURES = HealthCheck.function_scoped_fixture  # module-scoped, or reset by the test itself
LAYOUTS = ("as is", "shuffled", "extra columns", "a column missing", "a column twice")


@st.composite
def frames(draw, max_rows: int = 4):
    """A frame of the 72 reading columns (a few of them of a drawn type and cells) and the
    error it must get: a message fragment, or None with the readings [N, 72] it stands for."""
    n = draw(st.integers(0, max_rows))
    filler = np.tile(np.arange(FILLER, FILLER + len(COLUMNS), dtype=np.int64), (n, 1))
    frame = pd.DataFrame(filler, columns=list(COLUMNS))
    want = filler.astype(object)
    for j in draw(st.lists(st.integers(0, len(COLUMNS) - 1), max_size=3, unique=True)):
        cells, make = CELLS[draw(st.sampled_from(sorted(CELLS)))]
        drawn = draw(st.lists(cells, min_size=n, max_size=n))
        frame[COLUMNS[j]] = make([value for value, _ in drawn])
        want[:, j] = [reading for _, reading in drawn]
    layout, j = draw(st.sampled_from(LAYOUTS)), draw(st.integers(0, len(COLUMNS) - 1))
    if layout == "shuffled":
        frame = frame[list(draw(st.permutations(list(frame.columns))))]
    elif layout == "extra columns":
        frame.insert(0, "object", ["cup"] * n)
        frame["notes"] = pd.Series(["12a4"] * n, dtype="string")
    elif layout == "a column missing":
        return frame.drop(columns=COLUMNS[j]), f"missing reading column(s) {COLUMNS[j]}", None
    elif layout == "a column twice":
        frame = pd.concat([frame, frame[[COLUMNS[j]]]], axis=1)
        return frame, f"column {COLUMNS[j]} appears 2 times", None
    if n == 0:
        return frame, "no rows", None
    bad = np.array([[v is None for v in row] for row in want], dtype=bool)
    if bad.any():
        i, k = (int(v[0]) for v in np.nonzero(bad))  # the first bad cell, row by row
        return frame, f"row {i + 1}, column {COLUMNS[k]}: ", None
    return frame, None, want.astype(np.int64)


def as_readings(table: np.ndarray) -> np.ndarray:
    """[N, 72] in COLUMNS order -> [N, 24, 3] (electrode, finger), as the readers return."""
    return table.reshape(len(table), 3, 24).transpose(0, 2, 1)


@settings(max_examples=100, deadline=None)
@given(frames())
def test_readings_from_frame_answers_every_frame(case):
    frame, error, want = case
    if error is None:
        got = readings_from_frame(frame, "t")
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, as_readings(want))
    else:
        with pytest.raises(InputError) as err:
            readings_from_frame(frame, "t")
        assert str(err.value).startswith(f"t: {error}")


@pytest.fixture(scope="module")
def served():
    """The registered model's Python class around an untrained stack, and its predictor."""
    model = _python_model_class()()
    model._predictor = random_predictor("zscore")
    return model


@settings(max_examples=50, deadline=None, suppress_health_check=[FIXTURES])
@given(frames())
def test_the_pyfunc_model_answers_every_frame(served, case):
    frame, error, want = case
    if error is None:
        got = served.predict(None, frame)
        want_p = served._predictor.p_slip(as_readings(want))
        np.testing.assert_array_equal(got["p_slip"].to_numpy(), want_p)
        np.testing.assert_array_equal(got["label"].to_numpy(), (want_p > 0.5).astype(np.int64))
    else:
        with pytest.raises(InputError) as err:  # and an MLflow error: serving answers 400
            served.predict(None, frame)
        assert isinstance(err.value, MlflowException)
        assert err.value.error_code == "INVALID_PARAMETER_VALUE"
        assert str(err.value).startswith(f"input: {error}")


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory) -> Path:
    """The untrained stack saved as the project's pyfunc model (a model path: no store)."""
    import torch

    root = tmp_path_factory.mktemp("model")
    torch.save(random_payload("zscore"), root / BUNDLE)
    path = root / "model"
    mlflow.pyfunc.save_model(
        str(path),
        python_model=_python_model_class()(),
        artifacts={"bundle": str(root / BUNDLE)},
        signature=signature(),
        pip_requirements=[],  # not inferred (that imports the model in a subprocess: seconds)
    )
    return path


@pytest.fixture(scope="module")
def loaded(model_dir):
    return mlflow.pyfunc.load_model(str(model_dir))


@settings(max_examples=50, deadline=None, suppress_health_check=[FIXTURES])
@given(frames(), st.text(max_size=6), st.integers(0, 80), st.booleans())
def test_predict_answers_every_csv(model_dir, loaded, tmp_path, case, cell, where, corrupt):
    """Real CSV text (a cell maybe replaced by any text): a result, or InputError and no output."""
    frame, _, _ = case
    lines = frame.to_csv(index=False).splitlines()
    if corrupt and len(lines) > 1:
        cells = lines[1].split(",")
        cells[where % len(cells)] = cell.replace("\n", " ")
        lines[1] = ",".join(cells)
    (tmp_path / "in.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.csv"
    out.unlink(missing_ok=True)
    with pytest.MonkeyPatch.context() as mp:  # the model read once, not per example
        mp.setattr(predict, "load_model", lambda uri, store: loaded)
        try:
            result = predict.predict_csv(str(model_dir), str(tmp_path / "in.csv"), str(out))
        except InputError:
            assert not out.exists()
            return
    written = pd.read_csv(out)
    assert result["rows"] == len(written) == len(lines) - 1 and result["store"] is None
    assert written["p_slip"].between(0, 1).all() and written["label"].isin([0, 1]).all()


def bad_csv(path: Path, text: str = "12a4") -> Path:
    """Three grasps; data row 2, column ff_biotac_6 holds ``text``."""
    rows = [[str(FILLER + j) for j in range(len(COLUMNS))] for _ in range(3)]
    rows[1][5] = text
    path.write_text("\n".join(",".join(r) for r in [list(COLUMNS), *rows]) + "\n")
    return path


def test_predict_names_a_non_numeric_reading_by_row_and_column(model_dir, tmp_path, capsys):
    out = tmp_path / "out.csv"
    csv = bad_csv(tmp_path / "g.csv")
    code = main(["predict", "--model", str(model_dir), str(csv), "-o", str(out)])
    assert code == 1 and not out.exists()
    message = f"{tmp_path / 'g.csv'}: row 2, column ff_biotac_6: '12a4' is not an integer reading"
    assert message in capsys.readouterr().err


def test_serving_names_a_bad_cell_by_row_and_column(loaded, model_dir, tmp_path):
    """What `mlflow models serve` does with a request body (its invocations handler)."""
    from mlflow.pyfunc.scoring_server import invocations

    schema = loaded.metadata.get_input_schema()
    text = bad_csv(tmp_path / "g.csv").read_text()
    with pytest.raises(MlflowException) as err:  # the server answers 400 with its message
        invocations(text, "text/csv", loaded, schema)
    assert err.value.get_http_status_code() == 400
    assert "row 2, column ff_biotac_6: '12a4' is not an integer reading" in err.value.message
    body = {"dataframe_split": {"columns": list(COLUMNS), "data": [[7] * 72, [7] * 71 + [None]]}}
    with pytest.raises(MlflowException) as err:
        invocations(json.dumps(body), "application/json", loaded, schema)
    assert "row 2, column th_biotac_24: nan is not an integer reading" in err.value.message
    good = "\n".join(text.splitlines()[:2] + text.splitlines()[3:]) + "\n"  # without row 2
    answer = invocations(good, "text/csv", loaded, schema)
    assert answer.status == 200
    served = pd.DataFrame(json.loads(answer.response)["predictions"])
    (tmp_path / "good.csv").write_text(good)
    predict.predict_csv(str(model_dir), str(tmp_path / "good.csv"), str(tmp_path / "p.csv"))
    expected = pd.read_csv(tmp_path / "p.csv")
    np.testing.assert_allclose(served["p_slip"], expected["p_slip"], rtol=0, atol=1e-6)
    assert (served["label"] == expected["label"]).all()


@pytest.fixture
def empty_cwd(tmp_path, monkeypatch) -> Path:
    """An empty current folder (outside the project), the input CSV beside it."""
    (tmp_path / "here").mkdir()
    pd.read_csv(io.StringIO(bad_csv(tmp_path / "g.csv").read_text())).drop(index=1).to_csv(
        tmp_path / "in.csv", index=False
    )
    monkeypatch.chdir(tmp_path / "here")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    return tmp_path / "here"


def test_predict_reads_only_a_store_that_exists(empty_cwd, monkeypatch, capsys):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db")
    assert main(["predict", str(empty_cwd.parent / "in.csv")]) == 1
    err = capsys.readouterr().err
    assert "the MLflow store sqlite:///mlflow.db does not exist" in err
    assert str(empty_cwd / "mlflow.db") in err
    assert os.listdir(empty_cwd) == []  # no mlflow.db, no mlruns/


def test_predict_without_a_store_says_where_it_looks(empty_cwd, capsys):
    code = main(["predict", "--model", "runs:/0123/model", str(empty_cwd.parent / "in.csv")])
    assert code == 1
    err = capsys.readouterr().err
    assert "MLFLOW_TRACKING_URI is not set and there is no params.yaml here" in err
    assert os.listdir(empty_cwd) == []


def test_predict_from_a_model_path_writes_only_its_output(empty_cwd, model_dir, caplog):
    with caplog.at_level("INFO", logger="tactilegcn"):
        code = main(["predict", "--model", str(model_dir), "../in.csv", "-o", "p.csv"])
    assert code == 0 and os.listdir(empty_cwd) == ["p.csv"]
    assert len(pd.read_csv("p.csv")) == 2
    assert f"predict: {model_dir}: 2 rows to p.csv" in caplog.text
