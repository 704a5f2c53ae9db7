"""``tactilegcn predict``: score a CSV of readings with an MLflow model, from a named store;
``tactilegcn calibrate``: a session's calibration as the params of a serving request.

A ``models:/`` or ``runs:/`` URI is looked up in one MLflow store: ``MLFLOW_TRACKING_URI``, else
``tracking.uri`` of the params file (``params.yaml``: the project's ``sqlite:///mlflow.db``).
That store must exist: predict only reads, so a SQLite file or a store folder that is not there
is an error naming it, never a new, empty store (opening one with MLflow would create it). A
model path (or any other artifact URI) needs no store.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import mlflow
import mlflow.artifacts
import mlflow.pyfunc
import numpy as np
import pandas as pd
from mlflow.exceptions import MlflowException

from tactilegcn.config.views import load_params, tracking_config
from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path
from tactilegcn.tracking.readings import COLUMNS, InputError, column_numbers, readings_from_frame
from tactilegcn.tracking.serving import calibration_params, session_predictor
from tactilegcn.tracking.store import tracking_uri

STORE_SCHEMES = ("models:", "runs:")  # model URIs resolved through a tracking store

log = logging.getLogger(__name__)


class StoreError(ProjectError, LookupError):
    """The MLflow store predict reads is not there, or it does not hold the model."""


def predict_store(params_path: str | Path = "params.yaml") -> str:
    """The store a ``models:/`` or ``runs:/`` URI is read from: ``MLFLOW_TRACKING_URI``, else
    ``tracking.uri`` of the params file.

    Raises:
        StoreError: neither is there.
    """
    if os.environ.get("MLFLOW_TRACKING_URI"):
        return os.environ["MLFLOW_TRACKING_URI"]
    if not Path(params_path).is_file():
        raise StoreError(
            f"which MLflow store? MLFLOW_TRACKING_URI is not set and there is no {params_path} "
            "here (its tracking.uri names the project's store): run predict in the project "
            "folder, or set MLFLOW_TRACKING_URI (e.g. sqlite:////path/to/tactilegcn/mlflow.db)"
        )
    return tracking_uri(tracking_config(load_params(params_path)["tracking"]))


def local_store_path(uri: str) -> Path | None:
    """The file or folder of a store on this machine (``sqlite:///``, ``file:``, a plain path),
    None for a server, another database, or SQLite in memory."""
    if uri.startswith("sqlite:///"):
        return Path(uri[len("sqlite:///") :].split("?", 1)[0])
    if uri.startswith("file:"):
        return Path(uri[len("file:") :].removeprefix("//"))
    if "://" in uri or uri.startswith("sqlite:"):
        return None
    return Path(uri)


def load_model(model_uri: str, store: str | None) -> Any:
    """The pyfunc model at ``model_uri``; a ``models:/`` or ``runs:/`` URI read from ``store``.

    Raises:
        StoreError: the store is not there (nothing is created), or MLflow cannot give the model
            (the message names the store).
    """
    if store is None:
        return mlflow.pyfunc.load_model(model_uri)
    path = local_store_path(store)
    if path is not None and not path.exists():
        raise StoreError(
            f"{model_uri}: the MLflow store {store} does not exist (no {path.resolve()}); "
            "predict reads MLFLOW_TRACKING_URI, else tracking.uri of params.yaml: run it in "
            "the project folder or point MLFLOW_TRACKING_URI at the store"
        )
    with tempfile.TemporaryDirectory(prefix="tactilegcn-model-") as tmp:
        try:
            local = mlflow.artifacts.download_artifacts(
                artifact_uri=model_uri, dst_path=tmp, tracking_uri=store, registry_uri=store
            )
        except MlflowException as exc:
            raise StoreError(f"{model_uri}: {exc.message} (MLflow store {store})") from None
        return mlflow.pyfunc.load_model(local)  # loads the weights: the folder may go


def _read_csv(path: str) -> tuple[Any, str]:
    source = "stdin" if path == "-" else path
    try:
        return pd.read_csv(sys.stdin if path == "-" else path), source
    except (OSError, ValueError) as exc:  # pandas' parser and empty-file errors, bad bytes
        raise InputError(f"{source}: cannot read a CSV: {exc}") from None


def _labels(frame: Any, source: str) -> np.ndarray | None:
    """The optional ``slipped`` column as 0/1 floats (None when absent)."""
    if "slipped" not in frame.columns:
        return None
    column = frame["slipped"]
    if isinstance(column, pd.DataFrame):
        raise InputError(f"{source}: column slipped appears {column.shape[1]} times")
    truth = column_numbers(column)
    if not np.isin(truth, (0, 1)).all():
        i = int(np.flatnonzero(~np.isin(truth, (0, 1)))[0])
        raise InputError(f"{source}: row {i + 1}, column slipped: expected 0 or 1")
    return truth


def predict_csv(
    model_uri: str,
    input_path: str,
    output_path: str | None,
    calibrate: str | None = None,
    params_path: str | Path = "params.yaml",
) -> dict[str, Any]:
    """Score a CSV (``-`` for stdin) with an MLflow model URI.

    Writes the input's columns plus ``p_slip`` and ``label`` to ``output_path`` (atomically;
    stdout when None). Returns the row count, the store read (None for a model path) and, when
    the input has ``slipped``, the accuracy. ``calibrate``: a CSV of unlabeled grasps of the
    input's recording session (at least the model's ``min_calibration`` rows), whose statistics
    calibrate a per-session model; without it the params of such a model are computed from the
    input itself, taken as one session (and logged as such). Every input is checked before
    anything is written.
    """
    frame, source = _read_csv(input_path)
    readings = readings_from_frame(frame, source)  # clear errors before loading or writing
    cal_readings, cal_source = None, ""
    if calibrate is not None:
        cal_frame, cal_source = _read_csv(calibrate)
        cal_readings = readings_from_frame(cal_frame, cal_source)
    truth = _labels(frame, source)
    store = predict_store(params_path) if model_uri.startswith(STORE_SCHEMES) else None
    model = load_model(model_uri, store)
    predictor, params = session_predictor(model), None
    if predictor is not None and cal_readings is not None:  # the model's statistic and minimum
        params = predictor.calibration_params(cal_readings, cal_source)
    elif cal_readings is not None:  # ignored by the model, checked all the same
        params = calibration_params(cal_readings, cal_source)
    elif predictor is not None:
        params = _self_calibration(predictor, readings, source)
    table = readings.transpose(0, 2, 1).reshape(len(frame), len(COLUMNS))  # COLUMNS order
    pred = model.predict(pd.DataFrame(table, columns=list(COLUMNS)), params=params)
    out = frame.copy()
    out["p_slip"] = np.asarray(pred["p_slip"], dtype=float)
    out["label"] = np.asarray(pred["label"], dtype=np.int64)
    if output_path is None:
        out.to_csv(sys.stdout, index=False)
    else:
        with atomic_path(Path(output_path)) as tmp:
            out.to_csv(tmp, index=False)
    result: dict[str, Any] = {"rows": len(out), "store": store}
    if truth is not None:
        result["accuracy"] = float((out["label"].to_numpy() == truth).mean())
    return result


def _self_calibration(predictor: Any, readings: np.ndarray, source: str) -> dict[str, Any]:
    """A per-session model's params from the input itself, taken as one recording session."""
    try:
        params = predictor.calibration_params(readings, source)
    except InputError as exc:
        raise InputError(
            f"{exc} (the model calibrates by the input's recording session: give its unlabeled "
            "grasps with --calibrate SESSION.csv, or an input of that many rows)"
        ) from None
    log.info(
        "predict: a per-session model and no --calibrate: the %d rows of %s calibrate "
        "themselves, as one recording session",
        len(readings),
        source,
    )
    return params


def calibrate_csv(
    input_path: str,
    output_path: str | None,
    model_uri: str | None = None,
    params_path: str | Path = "params.yaml",
) -> int:
    """Write a session's calibration, ``{"session_mean": [...], "session_std": [...],
    "session_grasps": N}`` (72 values each, column order, and their number of grasps: the
    params of an MLflow serving request), from a CSV (``-`` for stdin) of its unlabeled grasps
    to ``output_path`` (atomically; stdout when None). Returns the number of grasps.

    ``model_uri``: the per-session model the calibration is for (read as :func:`predict_csv`
    reads it): its statistic (mean and SD, or median and MAD scale) and its
    ``min_calibration``; None: mean and SD, at least ``MIN_SESSION_GRASPS`` grasps.

    Raises:
        InputError: a bad cell (named by row and column), fewer grasps than the minimum, or a
            model that takes no calibration.
    """
    frame, source = _read_csv(input_path)
    readings = readings_from_frame(frame, source)
    if model_uri is None:
        params = calibration_params(readings, source)
    else:
        store = predict_store(params_path) if model_uri.startswith(STORE_SCHEMES) else None
        predictor = session_predictor(load_model(model_uri, store))
        if predictor is None:
            raise InputError(
                f"{model_uri}: not a per-session model of this project: it takes no calibration"
            )
        params = predictor.calibration_params(readings, source)
    text = json.dumps(params) + "\n"  # floats exact (repr)
    if output_path is None:
        sys.stdout.write(text)
    else:
        with atomic_path(Path(output_path)) as tmp:
            tmp.write_text(text)
    return len(readings)
