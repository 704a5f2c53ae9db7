"""``tactilegcn calibrate`` without ``--model`` calibrates for the registered champion (its
statistic and its minimum, as the served champion checks them), says so in one line, and names
``--model`` where there is no champion; ``predict`` and ``calibrate`` name an empty CSV (or one of
a header alone) in one line; and neither draws MLflow's "Downloading artifacts" bar."""

from __future__ import annotations

import json
import os
from pathlib import Path

import mlflow
import pandas as pd
import pytest
import torch
from test_serving import random_payload

from tactilegcn.cli import main
from tactilegcn.tracking import predict
from tactilegcn.tracking.serving import (
    ALIAS,
    BUNDLE,
    MODEL_NAME,
    _python_model_class,
    signature,
)

MINIMUM = 15  # the champion's own minimum: not the default 10


@pytest.fixture(scope="module")
def champion_store(tmp_path_factory) -> str:
    """A scratch SQLite store whose registered champion is an (untrained) per_session_grasp
    model asking for :data:`MINIMUM` calibration grasps. Registered through a client of that
    store alone: MLflow's process-wide URIs stay as they are (another test's store, the
    project's), which is what predict must not read."""
    root = tmp_path_factory.mktemp("champion_store")
    torch.save({**random_payload("per_session_grasp"), "min_calibration": MINIMUM}, root / BUNDLE)
    mlflow.pyfunc.save_model(
        str(root / "model"),
        python_model=_python_model_class()(),
        artifacts={"bundle": str(root / BUNDLE)},
        signature=signature(),
        pip_requirements=[],
    )
    store = f"sqlite:///{root}/mlflow.db"
    client = mlflow.MlflowClient(tracking_uri=store, registry_uri=store)
    client.create_registered_model(MODEL_NAME)
    version = client.create_model_version(MODEL_NAME, (root / "model").as_uri())
    client.set_registered_model_alias(MODEL_NAME, ALIAS, version.version)
    return store


@pytest.fixture
def session_rows(raw_dir, tmp_path, monkeypatch) -> dict[int, Path]:
    """12 and 15 grasps of one session as CSVs, in an empty current folder."""
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    paths = {}
    for n in (12, MINIMUM):
        paths[n] = tmp_path / f"s{n}.csv"
        frame.head(n).to_csv(paths[n], index=False)
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    return paths


def test_calibrate_without_model_takes_the_registered_champions_minimum(
    champion_store, session_rows, tmp_path, monkeypatch, capsys, caplog
):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", champion_store)
    monkeypatch.delenv(predict.PROGRESS_BAR_ENV, raising=False)  # unset, as a user's shell has it
    out = tmp_path / "params.json"
    with caplog.at_level("INFO", logger="tactilegcn"):
        assert main(["calibrate", str(session_rows[12]), "-o", str(out)]) == 1
    line = (
        "calibrate: no --model: for models:/tactilegcn-stability@champion of the MLflow store "
        f"{champion_store}: its per_session_grasp statistic (mean and SD), at least {MINIMUM} "
        "grasps"
    )
    assert line in caplog.text
    err = capsys.readouterr().err
    refusal = f"a session's calibration needs at least {MINIMUM} grasps, got 12"
    assert f"{session_rows[12]}: {refusal}" in err
    assert not out.exists()
    caplog.clear()
    with caplog.at_level("INFO", logger="tactilegcn"):
        assert main(["calibrate", str(session_rows[MINIMUM]), "-o", str(out)]) == 0
    assert line in caplog.text
    assert json.loads(out.read_text())["session_grasps"] == MINIMUM
    # no bar of MLflow's, and the variable is as it was (unset: the test's start) afterwards
    assert "Downloading artifacts" not in capsys.readouterr().err
    assert predict.PROGRESS_BAR_ENV not in os.environ
    # what calibrate wrote, the served champion accepts; 12 counted grasps it refuses
    model = predict.load_model("models:/tactilegcn-stability@champion", champion_store)
    grasp = pd.read_csv(session_rows[MINIMUM])[:1]
    params = json.loads(out.read_text())
    assert model.predict(grasp, params=params)["p_slip"].between(0, 1).all()
    with pytest.raises(predict.InputError, match=f"needs at least {MINIMUM} grasps"):
        model.predict(grasp, params={**params, "session_grasps": 12})


def test_calibrate_without_model_and_without_a_champion_names_model(
    session_rows, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "params.json"
    # no store at all: nothing set and no params.yaml in the current folder
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert main(["calibrate", str(session_rows[MINIMUM]), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("tactilegcn calibrate: error: no --model, and no registered champion")
    assert err[0].endswith(
        "name the model the calibration is for with --model URI (models:/, runs:/ or a model "
        "folder)"
    )
    # a store that is not there: named, and not created
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/none.db")
    assert main(["calibrate", str(session_rows[MINIMUM]), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no --model, and no registered champion" in err and "--model URI" in err
    assert f"sqlite:///{tmp_path}/none.db does not exist" in err
    assert not (tmp_path / "none.db").exists() and not out.exists()


def test_calibrate_without_model_in_a_store_without_a_champion_names_model(
    session_rows, tmp_path, monkeypatch, capsys
):
    store = f"sqlite:///{tmp_path}/empty.db"
    mlflow.MlflowClient(store).search_experiments()  # an existing store with no model in it
    capsys.readouterr()  # MLflow's lines as it makes the store
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    assert main(["calibrate", str(session_rows[MINIMUM])]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and captured.out == "", err
    assert err[0].startswith(
        "tactilegcn calibrate: error: no --model, and no registered champion to calibrate for "
        "(models:/tactilegcn-stability@champion: "
    )
    assert f"(MLflow store {store})" in err[0] and "with --model URI" in err[0]


EMPTY = (
    "empty: expected a CSV with a header line naming the 72 reading columns "
    "(ff_biotac_1 .. th_biotac_24) and one line per grasp"
)
HEADER_ONLY = (
    "a header line and no grasps: expected one line of 72 readings per grasp below the header"
)


@pytest.mark.parametrize("command", ["predict", "calibrate"])
@pytest.mark.parametrize(
    ("text", "message"),
    [("", EMPTY), ("\n\n", EMPTY), ("ff_biotac_1,ff_biotac_2\n", HEADER_ONLY)],
    ids=["empty", "blank-lines", "header-only"],
)
def test_an_empty_csv_is_named_in_one_line(
    command, text, message, raw_dir, tmp_path, monkeypatch, capsys
):
    csv = tmp_path / "in.csv"
    csv.write_text(text)
    monkeypatch.setattr(predict, "load_model", lambda uri, store: pytest.fail("model read"))
    out = tmp_path / "out"
    assert main([command, "--model", str(tmp_path), str(csv), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"tactilegcn {command}: error: {csv}: {message}"]
    assert not out.exists()
    if command == "predict":  # --calibrate's file is named the same way
        good = tmp_path / "good.csv"
        good.write_text("".join((raw_dir / "bts3v2_palm_45_test.csv").open().readlines()[:3]))
        assert main(["predict", "--calibrate", str(csv), str(good), "-o", str(out)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"tactilegcn predict: error: {csv}: {message}"]
        assert not out.exists()
