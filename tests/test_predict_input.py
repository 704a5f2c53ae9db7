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
    calibration_params,
    missing_calibration,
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


def saved_model(root: Path, scaling: str) -> Path:
    """An untrained stack of ``scaling`` saved as the project's pyfunc model under ``root``."""
    import torch

    torch.save(random_payload(scaling), root / BUNDLE)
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
def model_dir(tmp_path_factory) -> Path:
    """The untrained stack saved as the project's pyfunc model (a model path: no store)."""
    return saved_model(tmp_path_factory.mktemp("model"), "zscore")


@pytest.fixture(scope="module")
def session_model_dir(tmp_path_factory) -> Path:
    """As :func:`model_dir`, of a per-session scaling (the champion's)."""
    return saved_model(tmp_path_factory.mktemp("session_model"), "per_session_grasp")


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


@pytest.fixture(scope="module")
def session_loaded(session_model_dir):
    return mlflow.pyfunc.load_model(str(session_model_dir))


@pytest.fixture(scope="module")
def session(raw_dir):
    """A recording session (the palm_45 test file) and its params, as calibrate writes them."""
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    return frame, json.loads(json.dumps(calibration_params(readings_from_frame(frame))))


def test_a_session_model_answers_one_grasp_with_params_and_refuses_one_without(
    session_loaded, loaded, session
):
    frame, params = session
    whole = session_loaded.predict(frame[list(COLUMNS)], params=params)["p_slip"].to_numpy()
    one = frame[list(COLUMNS)].iloc[[17]]
    got = session_loaded.predict(one, params=params)
    assert list(got.index) == [17] and got["p_slip"].iloc[0] == pytest.approx(whole[17], abs=1e-12)
    for rows in (one, frame.head(12), frame):  # the request's own rows never calibrate it
        with pytest.raises(InputError) as err:
            session_loaded.predict(rows)
        assert isinstance(err.value, MlflowException)
        assert err.value.error_code == "INVALID_PARAMETER_VALUE"  # 400 through serving
        assert str(err.value) == missing_calibration("per_session_grasp")
    python_model = session_loaded.unwrap_python_model()
    assert python_model.needs_calibration and not loaded.unwrap_python_model().needs_calibration
    with pytest.raises(InputError, match="pass the params session_mean and session_std"):
        python_model.predict_readings({c: int(one[c].iloc[0]) for c in COLUMNS})
    assert loaded.predict(one)["p_slip"].between(0, 1).all()  # another scaling: no params


def test_serving_answers_a_one_grasp_request_and_refuses_one_without_params(
    session_loaded, session
):
    """`mlflow models serve`'s handler: one grasp as dataframe_split and as dataframe_records."""
    from mlflow.pyfunc.scoring_server import invocations

    frame, params = session
    one = frame[list(COLUMNS)].head(1)
    want = session_loaded.predict(one, params=params)["p_slip"].iloc[0]
    split = {"columns": list(COLUMNS), "data": one.to_numpy().tolist()}
    records = one.to_dict(orient="records")

    class PassingWrapper:  # a wrapper as logged before it caught errors: predict only delegates
        _predictor = session_loaded.unwrap_python_model()._predictor
        metadata = session_loaded.metadata  # the served model's signature (its params)

        def predict(self, data, params=None):
            return self._predictor.predict_frame(data, params=params)

    for model in (session_loaded, PassingWrapper()):
        for body in ({"dataframe_split": split}, {"dataframe_records": records}):
            answer = invocations(json.dumps({**body, "params": params}), "application/json",
                                 model, None)  # fmt: skip
            assert answer.status == 200, answer.response
            assert json.loads(answer.response)["predictions"] == [
                {"p_slip": want, "label": int(want > 0.5)}
            ]
            with pytest.raises(MlflowException) as err:  # not "an unexpected error ... Verify"
                invocations(json.dumps(body), "application/json", model, None)
            assert err.value.get_http_status_code() == 400
            assert err.value.message.endswith(f"Error: {missing_calibration('per_session_grasp')}")
        bad = {"dataframe_split": {**split, "data": [[7] * 71 + [None]]}, "params": params}
        with pytest.raises(MlflowException) as err:
            invocations(json.dumps(bad), "application/json", model, None)
        assert "row 1, column th_biotac_24: None is not an integer reading" in err.value.message


def docs_serving_block(repo_root: Path) -> tuple[str, str]:
    """The manual's serving page and its request example (the bash block with `tactilegcn
    calibrate`); tests/test_docs.py runs the page against a real server, this test in-process."""
    page = (repo_root / "docs" / "serving.md").read_text()
    start = page.index("```bash\ntactilegcn calibrate")
    return page, page[start + 8 : page.index("\n```\n", start)]


def test_the_docs_serving_example_builds_a_request_the_model_answers(
    repo_root, raw_dir, session_loaded, session, tmp_path, monkeypatch, capsys
):
    """The manual's commands but the server's: calibrate, then its python builds request.json,
    which the model answers as it answers the grasp in-process; the refusal names the page."""
    import shlex
    import subprocess
    import sys

    from mlflow.pyfunc.scoring_server import invocations

    from tactilegcn.cli import SERVING_PORT

    page, block = docs_serving_block(repo_root)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "raw").symlink_to(raw_dir)
    monkeypatch.chdir(tmp_path)
    # calibrate without --model reads the registered champion: here the session model
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setattr(predict, "load_model", lambda uri, store: session_loaded)
    (calibrate,) = [line for line in block.splitlines() if line.startswith("tactilegcn calib")]
    assert main(shlex.split(calibrate)[1:]) == 0
    frame, params = session
    assert json.loads((tmp_path / "params.json").read_text()) == params
    start = block.index("python - ")
    script = block[start : block.index("\nEOF\n", start) + 4]
    assert "mlflow models serve -m models:/tactilegcn-stability@champion" in page
    proc = subprocess.run(["bash", "-c", sys.executable + script[len("python") :]],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    request = (tmp_path / "request.json").read_text()
    # the project's serving port, not mlflow ui's 5000
    assert f"--env-manager local -p {SERVING_PORT}\n" in page
    assert "-d @request.json" in block and f"http://127.0.0.1:{SERVING_PORT}/invocations" in block
    answer = invocations(request, "application/json", session_loaded, None)
    want = session_loaded.predict(frame[list(COLUMNS)].head(1), params=params)["p_slip"].iloc[0]
    assert json.loads(answer.response)["predictions"][0]["p_slip"] == want
    assert missing_calibration("per_session_grasp").endswith("see docs/serving.md")


def test_calibrate_writes_a_sessions_params_as_json(
    session, session_loaded, raw_dir, tmp_path, monkeypatch, capsys, caplog
):
    frame, params = session
    out = tmp_path / "params.json"
    # no --model: the registered champion of the store (here the session model, min 10)
    store = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    asked = []
    monkeypatch.setattr(
        predict, "load_model", lambda uri, store: asked.append((uri, store)) or session_loaded
    )
    with caplog.at_level("INFO", logger="tactilegcn"):
        assert main(["calibrate", str(raw_dir / "bts3v2_palm_45_test.csv"), "-o", str(out)]) == 0
    assert asked == [("models:/tactilegcn-stability@champion", store)]
    assert (
        "calibrate: no --model: for models:/tactilegcn-stability@champion of the MLflow store "
        f"{store}: its per_session_grasp statistic (mean and SD), at least 10 grasps"
    ) in caplog.text
    written = json.loads(out.read_text())
    assert list(written) == ["session_mean", "session_std", "session_grasps"]
    assert [len(written[k]) for k in ("session_mean", "session_std")] == [72, 72]
    assert written["session_grasps"] == len(frame) == 511
    # column order: ff_biotac_1 first, th_biotac_24 last; the population SD
    assert written["session_mean"][0] == frame["ff_biotac_1"].mean()
    assert written["session_std"][71] == pytest.approx(frame["th_biotac_24"].std(ddof=0), rel=1e-12)
    assert written == params
    # stdout without -o
    capsys.readouterr()
    assert main(["calibrate", str(raw_dir / "bts3v2_palm_45_test.csv")]) == 0
    assert json.loads(capsys.readouterr().out) == params
    # fewer than 10 grasps, a bad cell: refused by name, nothing written
    frame.head(9).to_csv(tmp_path / "nine.csv", index=False)
    assert main(["calibrate", str(tmp_path / "nine.csv"), "-o", str(tmp_path / "n.json")]) == 1
    err = capsys.readouterr().err
    assert (
        f"{tmp_path / 'nine.csv'}: a session's calibration needs at least 10 grasps, got 9" in err
    )
    assert (
        main(["calibrate", str(bad_csv(tmp_path / "g.csv")), "-o", str(tmp_path / "n.json")]) == 1
    )
    assert "g.csv: row 2, column ff_biotac_6: '12a4' is not an integer reading" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "n.json").exists()


def test_predict_passes_a_session_model_its_inputs_own_calibration(
    session_model_dir, session_loaded, session, raw_dir, tmp_path, monkeypatch, caplog, capsys
):
    monkeypatch.setattr(predict, "load_model", lambda uri, store: session_loaded)
    side = str(raw_dir / "bts3v2_palm_45_test.csv")
    model = str(session_model_dir)
    with caplog.at_level("INFO", logger="tactilegcn"):
        assert main(["predict", "--model", model, side, "-o", str(tmp_path / "self.csv")]) == 0
    assert f"no --calibrate: the 511 rows of {side} calibrate themselves" in caplog.text
    caplog.clear()
    with caplog.at_level("INFO", logger="tactilegcn"):
        code = main(
            ["predict", "--model", model, "--calibrate", side, side, "-o", str(tmp_path / "c.csv")]
        )  # noqa: E501
    assert code == 0 and "calibrate themselves" not in caplog.text
    assert (tmp_path / "self.csv").read_bytes() == (tmp_path / "c.csv").read_bytes()
    frame, params = session
    want = session_loaded.predict(frame[list(COLUMNS)], params=params)["p_slip"]
    np.testing.assert_array_equal(pd.read_csv(tmp_path / "c.csv")["p_slip"], want)
    # nine rows and no --calibrate: refused, saying how to calibrate; nothing written
    frame.head(9).to_csv(tmp_path / "nine.csv", index=False)
    assert (
        main(
            ["predict", "--model", model, str(tmp_path / "nine.csv"), "-o", str(tmp_path / "o.csv")]
        )
        == 1
    )  # noqa: E501
    err = capsys.readouterr().err
    assert "needs at least 10 grasps, got 9" in err and "--calibrate SESSION.csv" in err
    assert not (tmp_path / "o.csv").exists()
