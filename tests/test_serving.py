"""The trained network as a registered MLflow model, and ``tactilegcn predict``."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import mlflow
import numpy as np
import pandas as pd
import pytest
from stores import sqlite_tracking

from tactilegcn.config.compose import compose_config
from tactilegcn.tracking.registry import MODEL_DESCRIPTION, version_record
from tactilegcn.tracking.serving import (
    COLUMNS,
    InputError,
    Predictor,
    calibration_params,
    missing_calibration,
    readings_from_frame,
    readings_from_values,
)
from tests.overrides import SMALL_GENERALIZATION


def test_readings_are_the_csv_columns_by_finger(raw_dir):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    readings = readings_from_frame(frame)
    assert readings.shape == (511, 24, 3)
    for f, finger in enumerate(("ff", "mf", "th")):
        for i in (1, 13, 24):
            np.testing.assert_array_equal(readings[:, i - 1, f], frame[f"{finger}_biotac_{i}"])


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "nan"),
        ("NaN", "nan"),
        ("4096", "4096"),
        ("-1", "-1"),
        ("12.5", "12.5"),
        ("inf", "inf"),
        ("x", "'x'"),
        ("12a4", "'12a4'"),  # pandas 3 reads the column as text (StringDtype)
        ("True", "'True'"),
    ],
)
def test_a_bad_value_is_named_by_row_and_column(raw_dir, tmp_path, text, why):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_down_test.csv").head(5)
    lines = frame.to_csv(index=False).splitlines()
    cells = lines[4].split(",")  # data row 4 (line 5 of the file)
    cells[list(frame.columns).index("mf_biotac_7")] = text
    lines[4] = ",".join(cells)
    (tmp_path / "t.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"t\.csv: row 4, column mf_biotac_7: {why} is not"):
        readings_from_frame(pd.read_csv(tmp_path / "t.csv"), "t.csv")


def test_integral_numbers_of_any_column_type_are_readings(raw_dir, tmp_path):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_down_test.csv").head(5)
    want = readings_from_frame(frame)
    as_floats = frame.astype({c: float for c in COLUMNS})  # 12.0: a CSV written with floats
    as_text = frame.astype({c: "string" for c in COLUMNS})
    nullable = frame.astype({c: "Int64" for c in COLUMNS})
    for other in (as_floats, as_text, nullable):
        np.testing.assert_array_equal(readings_from_frame(other), want)
    as_floats.to_csv(tmp_path / "f.csv", index=False)
    assert f",{frame['ff_biotac_1'].iloc[0]}.0," in (tmp_path / "f.csv").read_text()
    np.testing.assert_array_equal(readings_from_frame(pd.read_csv(tmp_path / "f.csv")), want)


def test_missing_columns_are_named(raw_dir):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_down_test.csv").drop(columns=["th_biotac_24"])
    with pytest.raises(InputError, match="missing reading column.*th_biotac_24"):
        readings_from_frame(frame)


def random_payload(scaling: str, members: int = 3) -> dict:
    """The saved form of an untrained stack (random weights and scaling): answers to compare."""
    import torch

    from tactilegcn.models.stacked_gcn import StackedDenseGCN

    torch.manual_seed(0)
    arch = {"num_members": members, "in_channels": 3, "widths": [8, 16], "num_nodes": 24}
    model = StackedDenseGCN(**arch)
    adj = torch.rand(24, 24) / 24
    return {
        "arch": {**arch, "hidden_channels": 128, "num_classes": 2, "head_activation": None},
        "state_dict": model.state_dict(),
        "adj": adj,
        "shift": torch.randn(members, 1, 1, 3),
        "factor": torch.rand(members, 1, 1, 3) + 0.5,
        "scaling": scaling,
    }


def random_predictor(scaling: str, members: int = 3) -> Predictor:
    """A Predictor of an untrained stack (:func:`random_payload`)."""
    return Predictor(random_payload(scaling, members))


@pytest.mark.parametrize("scaling", ["zscore", "per_session_grasp"])
def test_fast_python_path_answers_what_the_frame_path_answers(raw_dir, scaling):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    predictor = random_predictor(scaling)
    params = calibration_params(readings_from_frame(frame))
    want = predictor.predict_frame(frame, params=params)["p_slip"].to_numpy()
    # all rows by name (column -> values), all rows as [N, 72], one grasp as a dict of ints
    by_name = {c: frame[c].tolist() for c in COLUMNS}
    np.testing.assert_array_equal(predictor.predict_readings(by_name, params), want)
    array = frame[list(COLUMNS)].to_numpy()
    np.testing.assert_array_equal(predictor.predict_readings(array, params), want)
    for i in (0, 17, len(frame) - 1):
        one = {c: int(frame[c].iloc[i]) for c in COLUMNS}
        got = predictor.predict_readings(one, params)
        assert got.shape == (1,) and got[0] == pytest.approx(want[i], abs=1e-12)
    # readings land as [N, 24, 3] by finger, as from the table
    np.testing.assert_array_equal(readings_from_values(array), readings_from_frame(frame))


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({c: 1 for c in COLUMNS[1:]}, "missing reading column(s) ff_biotac_1"),
        ({**{c: 1 for c in COLUMNS}, "th_biotac_24": 4096}, "row 1, column th_biotac_24: 4096"),
        ({**{c: 1 for c in COLUMNS}, "mf_biotac_2": 2.5}, "row 1, column mf_biotac_2: 2.5"),
        ({**{c: 1 for c in COLUMNS}, "ff_biotac_9": "x"}, "row 1, column ff_biotac_9: 'x'"),
        (np.ones((2, 71), dtype=int), "expected 72 readings per grasp"),
        (np.ones((0, 72), dtype=int), "expected 72 readings per grasp"),
        (np.full((3, 72), -1), "row 1, column ff_biotac_1: -1"),
    ],
)
def test_fast_python_path_names_bad_input(values, message):
    with pytest.raises(InputError) as err:
        readings_from_values(values)
    assert message in str(err.value)


def test_a_session_model_refuses_readings_without_calibration_however_many(raw_dir):
    predictor = random_predictor("per_session")
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv").head(12)
    message = missing_calibration("per_session")
    for values in ({c: 100 for c in COLUMNS}, frame[list(COLUMNS)].to_numpy()):
        with pytest.raises(InputError) as err:
            predictor.predict_readings(values)
        assert str(err.value) == message
    with pytest.raises(InputError) as err:
        predictor.predict_frame(frame)
    assert str(err.value) == message
    for part in ("params session_mean and session_std, 72 values each in column order",
                 "at least 10 grasps", "tactilegcn calibrate SESSION.csv -o params.json",
                 "see docs/serving.md"):  # fmt: skip
        assert part in message
    # a model of another scaling needs none
    assert random_predictor("per_grasp").predict_readings({c: 100 for c in COLUMNS}).shape == (1,)


@pytest.mark.parametrize("orientation", ["palm_down", "palm_45", "palm_side"])
def test_explicit_calibration_answers_what_self_calibration_answered(raw_dir, orientation):
    """A test file's params, as `tactilegcn calibrate` writes them and a request carries them
    (JSON), answer bit for bit what the file calibrating itself answered (the removed path:
    ``session_stats`` of the readings given)."""
    import json

    import torch

    from tactilegcn.training.scaling import session_stats

    frame = pd.read_csv(raw_dir / f"bts3v2_{orientation}_test.csv")
    predictor = random_predictor("per_session_grasp")
    readings = readings_from_frame(frame)
    itself = predictor.p_slip(readings, session_stats(torch.as_tensor(readings)))
    params = json.loads(json.dumps(calibration_params(readings)))
    np.testing.assert_array_equal(predictor.predict_frame(frame, params=params)["p_slip"], itself)
    assert len(np.unique(itself)) > len(itself) // 2  # answers that differ from grasp to grasp


def predict(repo_root, store, *args):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env |= {"MLFLOW_TRACKING_URI": store, "CI": "true"}
    return subprocess.run(
        [sys.executable, "-m", "tactilegcn.cli", "predict", *args],
        cwd=repo_root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def champion(repo_root, graph_root, tmp_path_factory):
    """One generalization stage with a registered champion, shared by the module's slow tests
    (~40 s on this CPU): the folder of its results, its store and the champion's payload."""
    from tactilegcn.evaluation.generalization import generalization_stage

    root = tmp_path_factory.mktemp("champion")
    store = f"sqlite:///{root}/mlflow.db"
    cfg = compose_config(
        repo_root / "conf",
        [
            "train=ci",
            "train.epochs=3",
            "train.rounds=2",
            "pipeline.generalization.seeds=2",
            "pipeline.generalization.candidates.k=[3]",  # two candidates: 1 and 3 epochs
            "pipeline.generalization.candidates.scaling=[per_session]",
            "pipeline.generalization.candidates.augment=[none]",
            "pipeline.generalization.calibration_draws=1",
            *SMALL_GENERALIZATION,
            f"graph.root={graph_root}",
            f"tracking.uri={store}",
            f"tracking.artifact_root={root}/mlruns",
            f"pipeline.results_dir={root}/results",
        ],
    )
    with pytest.MonkeyPatch.context() as mp:  # only while the stage runs
        mp.setenv("CI", "true")
        mp.setenv("MLFLOW_TRACKING_URI", store)
        payload = generalization_stage(cfg)["champion"]
    return root, store, payload


@pytest.mark.slow
def test_registered_champion_predicts_what_its_run_logged(
    champion, repo_root, raw_dir, tmp_path, monkeypatch
):
    root, store, payload = champion
    monkeypatch.setenv("CI", "true")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    mlflow.set_tracking_uri(store)  # models:/ URIs below: the champion's registry
    assert payload["scaling"] == "per_session"
    client = mlflow.MlflowClient(store)
    version = client.get_model_version_by_alias("tactilegcn-stability", "champion")
    assert version.run_id == payload["run_id"]
    assert payload["model"]["version"] == str(version.version)
    # the registry says what the model is; the version, its test numbers, input, calibration
    assert client.get_registered_model("tactilegcn-stability").description == MODEL_DESCRIPTION
    ensemble = payload["test"]["all"]["ensemble"]
    acc, (lo, hi) = ensemble["acc"], ensemble["ci95"]["acc"]
    assert version.tags["test/all/acc"] == f"{acc:.3f} (95 % CI {lo:.3f} to {hi:.3f})"
    assert version.tags["scaling"] == "per_session"
    assert version.tags["calibration"].startswith("per session (per_session): give the")
    assert version.tags["input"].startswith("a table with the 72 integer reading columns")
    assert f"all {acc:.3f} (95 % CI" in version.description
    model = mlflow.pyfunc.load_model("models:/tactilegcn-stability@champion")
    assert model.metadata.get_input_schema() is None  # the model checks its 72 columns itself
    assert model.metadata.get_output_schema().input_names() == ["p_slip", "label"]

    logged = client.get_run(payload["run_id"]).data.metrics
    out = tmp_path / "pred.csv"
    side = str(raw_dir / "bts3v2_palm_side_test.csv")
    # the registered model's Python object: the fast path answers what pyfunc predict answers
    table = pd.read_csv(side)
    params = calibration_params(readings_from_frame(table))
    want = model.predict(table[list(COLUMNS)].astype("int64"), params=params)["p_slip"]
    fast = model.unwrap_python_model().predict_readings(
        {c: table[c].tolist() for c in COLUMNS}, params
    )
    np.testing.assert_array_equal(fast, want.to_numpy())
    proc = predict(repo_root, store, "--calibrate", side, side, "-o", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    pred = pd.read_csv(out)
    original = pd.read_csv(raw_dir / "bts3v2_palm_side_test.csv")
    assert list(pred.columns) == [*original.columns, "p_slip", "label"]
    pd.testing.assert_frame_equal(pred[original.columns], original)
    assert ((pred["p_slip"] > 0.5).astype(int) == pred["label"]).all()
    acc = (pred["label"] == pred["slipped"]).mean()
    assert acc == pytest.approx(logged["test/palm_side/acc_ensemble"], abs=0.005)
    assert f"accuracy {acc:.4f}" in proc.stderr

    # without --calibrate the whole file is its own session: the same answers
    proc = predict(repo_root, store, side, "-o", str(tmp_path / "self.csv"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    np.testing.assert_array_equal(pd.read_csv(tmp_path / "self.csv")["p_slip"], pred["p_slip"])

    # a calibration set below the minimum (10 grasps): refused by name, nothing written
    original.head(9).to_csv(tmp_path / "nine.csv", index=False)
    proc = predict(
        repo_root,
        store,
        "--calibrate",
        str(tmp_path / "nine.csv"),
        side,
        "-o",
        str(tmp_path / "o.csv"),
    )
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "nine.csv: a session's calibration needs at least 10 grasps, got 9" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o.csv").exists()
    # ... and so is an input of 9 rows without a calibration set
    proc = predict(repo_root, store, str(tmp_path / "nine.csv"), "-o", str(tmp_path / "o.csv"))
    assert proc.returncode == 1 and "--calibrate" in proc.stderr
    assert not (tmp_path / "o.csv").exists()

    # stdin in, stdout out, extra columns kept and no `slipped` needed
    rows = original.drop(columns=["slipped"]).head(7).assign(note="x")
    proc = subprocess.run(
        [sys.executable, "-m", "tactilegcn.cli", "predict", "--calibrate", side, "-"],
        input=rows.to_csv(index=False),
        cwd=repo_root,
        env={**os.environ, "MLFLOW_TRACKING_URI": store},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    back = pd.read_csv(__import__("io").StringIO(proc.stdout))
    assert list(back["note"]) == ["x"] * 7
    np.testing.assert_allclose(back["p_slip"], pred["p_slip"].head(7), rtol=0, atol=1e-6)

    # a bad value: a clear error naming the first bad cell by row and column, nothing written
    bad = original.head(4).astype(object)
    bad.loc[2, "ff_biotac_3"] = 5000
    bad.to_csv(tmp_path / "bad.csv", index=False)
    proc = predict(repo_root, store, str(tmp_path / "bad.csv"), "-o", str(tmp_path / "o.csv"))
    assert proc.returncode == 1
    assert "row 3, column ff_biotac_3" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o.csv").exists()
    bad.loc[1, "mf_biotac_4"] = "12a4"  # text: pandas reads the column as strings
    bad.to_csv(tmp_path / "bad.csv", index=False)
    proc = predict(repo_root, store, str(tmp_path / "bad.csv"), "-o", str(tmp_path / "o.csv"))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "bad.csv: row 2, column mf_biotac_4: '12a4' is not an integer reading" in proc.stderr
    with pytest.raises(InputError, match=r"row 2, column mf_biotac_4: '12a4'"):
        model.predict(pd.read_csv(tmp_path / "bad.csv"))  # pyfunc predict: the same message

    # a model the store does not hold: the error names the store
    from tactilegcn.tracking.predict import StoreError, predict_csv

    with pytest.raises(StoreError, match="no-such-model") as err:
        predict_csv("models:/no-such-model@champion", side, str(tmp_path / "n.csv"))
    assert f"(MLflow store {store})" in str(err.value) and not (tmp_path / "n.csv").exists()

    # the stage's archive, restored into an empty store (a fresh clone): same run id, and the
    # champion there predicts exactly what the original predicted
    from tactilegcn.tracking.archive import FILENAME
    from tactilegcn.tracking.restore import restore_archives

    fresh = sqlite_tracking(tmp_path, "fresh").uri
    monkeypatch.delenv("MLFLOW_TRACKING_URI")
    with warnings.catch_warnings(record=True) as shown:  # MLflow's known warnings silenced
        warnings.simplefilter("always")
        counts = restore_archives(
            [root / "results" / "generalization" / FILENAME],
            sqlite_tracking(tmp_path, "fresh"),
        )
    assert [f"{w.category.__name__}: {w.message}" for w in shown] == []
    assert counts == {"restored": 2, "present": 0, "models": 1}  # reproduction and champion
    fresh_client = mlflow.MlflowClient(fresh)
    again = fresh_client.get_model_version_by_alias("tactilegcn-stability", "champion")
    assert again.run_id == payload["run_id"]
    assert (again.description, again.tags) == (version.description, version.tags)
    assert fresh_client.get_registered_model("tactilegcn-stability").description == (
        MODEL_DESCRIPTION
    )
    proc = predict(repo_root, fresh, "--calibrate", side, side, "-o", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    np.testing.assert_array_equal(pd.read_csv(out)["p_slip"], pred["p_slip"])


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_mlflow_models_serve_answers_like_predict(champion, repo_root, raw_dir, tmp_path):
    """`mlflow models serve -m models:/tactilegcn-stability@champion --env-manager local`."""
    import json
    import time
    import urllib.error
    import urllib.request

    _, store, _ = champion
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env |= {"MLFLOW_TRACKING_URI": store, "CI": "true"}
    session = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    rows = session.head(20)
    # the session's calibration as the model's MLflow params (from all its grasps)
    params = calibration_params(readings_from_frame(session))
    port = free_port()
    bin_dir = os.path.dirname(sys.executable)  # mlflow execs uvicorn from PATH
    mlflow_bin = os.path.join(bin_dir, "mlflow")
    env["PATH"] = bin_dir + os.pathsep + env.get("PATH", "")
    server = subprocess.Popen(
        [mlflow_bin, "models", "serve", "-m", "models:/tactilegcn-stability@champion",
         "--env-manager", "local", "-h", "127.0.0.1", "-p", str(port), "-w", "1"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        body = json.dumps(
            {
                "dataframe_split": {
                    "columns": list(COLUMNS),
                    "data": rows[list(COLUMNS)].values.tolist(),
                },
                "params": params,
            }
        ).encode()
        deadline, answer = time.time() + 120, None
        while time.time() < deadline and server.poll() is None:
            try:
                req = urllib.request.Request(
                    f"http://127.0.0.1:{port}/invocations",
                    data=body,
                    headers={"Content-Type": "application/json"},
                )
                with urllib.request.urlopen(req, timeout=10) as resp:
                    answer = json.loads(resp.read())
                break
            except OSError:
                time.sleep(0.5)
        assert answer is not None, server.stdout.read().decode()[-3000:] if server.poll() else ""

        def invocation(payload: dict) -> urllib.request.Request:
            return urllib.request.Request(
                f"http://127.0.0.1:{port}/invocations",
                data=json.dumps(payload).encode(),
                headers={"Content-Type": "application/json"},
            )

        # a CSV with a text cell: 400 and the row and column, as from predict
        text = rows[list(COLUMNS)].head(3).to_csv(index=False).splitlines()
        text[2] = ",".join(["12a4", *text[2].split(",")[1:]])
        req = urllib.request.Request(
            f"http://127.0.0.1:{port}/invocations",
            data=("\n".join(text) + "\n").encode(),
            headers={"Content-Type": "text/csv"},
        )
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=10)
        assert err.value.code == 400
        assert "row 2, column ff_biotac_1: '12a4' is not an integer" in err.value.read().decode()
        # one grasp with the session's params answers (as dataframe_split and _records); a
        # request without params is refused, however many rows, saying how to pass them
        one = rows[list(COLUMNS)].head(1)
        split = {"columns": list(COLUMNS), "data": one.values.tolist()}
        ones = []
        for frame in ({"dataframe_split": split}, {"dataframe_records": one.to_dict("records")}):
            with urllib.request.urlopen(invocation({**frame, "params": params}), timeout=10) as r:
                ones.append(json.loads(r.read())["predictions"])
        for frame in ({"dataframe_split": split}, json.loads(body) | {"params": {}}):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(invocation(frame), timeout=10)
            assert err.value.code == 400
            assert missing_calibration("per_session") in json.loads(err.value.read())["message"]
    finally:
        server.terminate()
        server.wait(timeout=30)
    served = pd.DataFrame(answer["predictions"])
    assert list(served.columns) == ["p_slip", "label"] and len(served) == 20
    # the same rows through `tactilegcn predict`
    rows.to_csv(tmp_path / "rows.csv", index=False)
    whole = str(raw_dir / "bts3v2_palm_45_test.csv")
    proc = predict(
        repo_root,
        store,
        "--calibrate",
        whole,
        str(tmp_path / "rows.csv"),
        "-o",
        str(tmp_path / "p.csv"),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    expected = pd.read_csv(tmp_path / "p.csv")
    np.testing.assert_allclose(served["p_slip"], expected["p_slip"], rtol=0, atol=1e-6)
    assert (served["label"] == expected["label"]).all()
    for (got,) in ones:  # the first of the 20 rows, alone
        assert got["p_slip"] == pytest.approx(served["p_slip"][0], abs=1e-6)  # float32 batches
        assert got["label"] == expected["label"][0]
    assert len(ones) == 2


def test_a_model_version_states_its_test_numbers_input_and_calibration():
    metrics = {
        "test/palm_45/acc_ensemble": 0.7553,
        "test/all/acc_ensemble": 0.78,
        "test/all/acc_ensemble_ci_low": 0.7269,
        "test/all/acc_ensemble_ci_high": 0.8309,
        "test/all/f1_ensemble": 0.5,
    }
    params = {"train.scaling": "zscore", "train.augment": "none", "graph.k": "0"}
    description, tags = version_record(metrics, params | {"train.epochs": "64"})
    columns = (
        "a table with the 72 integer reading columns ff_biotac_1 .. ff_biotac_24, mf_biotac_1 .. "
        "mf_biotac_24, th_biotac_1 .. th_biotac_24 (0..4095; other columns are ignored)"
    )
    none = "none: the zscore scaling reads no statistics of the input's session"
    assert tags == {
        "test/palm_45/acc": "0.755",  # palm_down and palm_side: not logged, not stated
        "test/all/acc": "0.780 (95 % CI 0.727 to 0.831)",
        "input": columns,
        "output": "p_slip (the probability of a slip) and label (1 = slip, 0 = stable) per row",
        "scaling": "zscore",
        "calibration": none,
    }
    assert description == (
        "Recipe: scaling zscore, augment none, graph k = 0, epochs 64. Test accuracy of the "
        "ensemble (slip is the positive class): palm_45 0.755; all 0.780 (95 % CI 0.727 to "
        f"0.831). Input: {columns}. Calibration: {none}."
    )
    _, tags = version_record({}, {"train.scaling": "per_session_grasp"})
    assert tags["calibration"] == (
        "per session (per_session_grasp): give the unlabeled grasps of the input's recording "
        "session as the params session_mean and session_std (72 values each, in column order, "
        "from at least 10 grasps: `tactilegcn calibrate SESSION.csv --model URI`); a request "
        "without them is "
        "refused (`tactilegcn predict` takes --calibrate SESSION.csv, else its input as one "
        "session)"
    )
    # the registering run's minimum and, across families, its members
    description, tags = version_record(
        {"calibration/min_grasps": 100.0},
        {"train.scaling": "per_session_grasp", "champion.members": "hist_gb"},
    )
    assert "from at least 100 grasps" in tags["calibration"] and tags["members"] == "hist_gb"
    assert description.startswith("Members: hist_gb (mean slip probability); network recipe: ")
