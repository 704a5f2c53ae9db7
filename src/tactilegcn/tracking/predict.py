"""``tactilegcn predict``: score a CSV of readings with an MLflow model, from a named store;
``tactilegcn calibrate``: a session's calibration as the params of a serving request, for a
model (by default the registered champion, the model ``predict`` reads by default).

A ``models:/`` or ``runs:/`` URI is looked up in one MLflow store: ``MLFLOW_TRACKING_URI``, else
``tracking.uri`` of the params file (``params.yaml``: the project's ``sqlite:///mlflow.db``).
That store must exist: predict only reads, so a SQLite file or a store folder that is not there
is an error naming it, never a new, empty store (opening one with MLflow would create it). A
model path (or any other artifact URI) needs no store.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import sys
import tempfile
from collections.abc import Iterator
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
from tactilegcn.tracking.serving import CHAMPION_URI, calibration_params, session_predictor
from tactilegcn.tracking.store import tracking_uri

STORE_SCHEMES = ("models:", "runs:")  # model URIs resolved through a tracking store
#: MLflow's switch for the tqdm bar it draws while it copies a model's artifacts
PROGRESS_BAR_ENV = "MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"
#: how a calibration's statistic reads in a message (ScalingMethod.statistic)
STATISTICS = {"mean_sd": "mean and SD", "median_mad": "median and MAD scale"}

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


@contextlib.contextmanager
def artifacts_progress_bar_off() -> Iterator[None]:
    """Within the block, MLflow draws no "Downloading artifacts" bar (``predict`` and
    ``calibrate`` print one line, not a bar per model read); a value the user set for
    :data:`PROGRESS_BAR_ENV` is kept. Warnings and errors are untouched."""
    if PROGRESS_BAR_ENV in os.environ:
        yield
        return
    os.environ[PROGRESS_BAR_ENV] = "false"  # MLflow reads it each time it would draw a bar
    try:
        yield
    finally:
        os.environ.pop(PROGRESS_BAR_ENV, None)


def load_model(model_uri: str, store: str | None) -> Any:
    """The pyfunc model at ``model_uri``; a ``models:/`` or ``runs:/`` URI read from ``store``
    (without MLflow's progress bar: :func:`artifacts_progress_bar_off`).

    Raises:
        StoreError: the store is not there (nothing is created), or MLflow cannot give the model
            (the message names the store).
    """
    with artifacts_progress_bar_off():
        return _load_model(model_uri, store)


def _load_model(model_uri: str, store: str | None) -> Any:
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
                artifact_uri=_registered_location(model_uri, store),
                dst_path=tmp,
                tracking_uri=store,
                registry_uri=store,
            )
        except MlflowException as exc:
            raise StoreError(f"{model_uri}: {exc.message} (MLflow store {store})") from None
        return mlflow.pyfunc.load_model(local)  # loads the weights: the folder may go


_REGISTERED = re.compile(r"^models:/(?P<name>[^/@]+)(?:@(?P<alias>[^/]+)|/(?P<version>\d+))$")


def _registered_location(model_uri: str, store: str) -> str:
    """A registered version's URI (``models:/<name>@<alias>``, ``models:/<name>/<version>``) as
    the location of its files, looked up in ``store``; any other URI as it is.

    MLflow resolves a ``models:/`` URI through its process-wide registry URI, whatever
    ``registry_uri`` ``download_artifacts`` is given: a process that had used another store
    (a test, a notebook) would read that store's champion. The public client takes the store.

    Raises:
        MlflowException: the store holds no such model, alias or version.
    """
    match = _REGISTERED.match(model_uri)
    if match is None:
        return model_uri
    client = mlflow.MlflowClient(tracking_uri=store, registry_uri=store)
    name, version = match["name"], match["version"]
    if match["alias"] is not None:
        version = client.get_model_version_by_alias(name, match["alias"]).version
    return client.get_model_version_download_uri(name, version)


def _read_csv(path: str) -> tuple[Any, str]:
    """The CSV at ``path`` (``-``: stdin) and its name in messages; an empty file, or one of a
    header and no grasps, is refused here in the project's words (not pandas')."""
    source = "stdin" if path == "-" else path
    try:
        frame = pd.read_csv(sys.stdin if path == "-" else path)
    except pd.errors.EmptyDataError:  # no bytes, or blank lines only
        raise InputError(
            f"{source}: empty: expected a CSV with a header line naming the {len(COLUMNS)} "
            f"reading columns ({COLUMNS[0]} .. {COLUMNS[-1]}) and one line per grasp"
        ) from None
    except (OSError, ValueError) as exc:  # pandas' parser errors, bad bytes, no such file
        raise InputError(f"{source}: cannot read a CSV: {exc}") from None
    if len(frame) == 0:
        raise InputError(
            f"{source}: a header line and no grasps: expected one line of {len(COLUMNS)} "
            "readings per grasp below the header"
        )
    return frame, source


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
    reads it); None: the registered champion, :data:`~tactilegcn.tracking.serving.CHAMPION_URI`
    of the store :func:`predict_store` names (the model ``predict`` reads by default). The
    calibration takes that model's statistic (mean and SD, or median and MAD scale) and its
    ``min_calibration``; one log line says which model, statistic and minimum.

    Raises:
        InputError: a bad cell (named by row and column), fewer grasps than the minimum, or a
            model that takes no calibration.
        StoreError: no such model (without ``model_uri``: no registered champion, the message
            naming ``--model``).
    """
    frame, source = _read_csv(input_path)
    readings = readings_from_frame(frame, source)
    uri = model_uri or CHAMPION_URI
    try:
        store = predict_store(params_path) if uri.startswith(STORE_SCHEMES) else None
        model = load_model(uri, store)
    except StoreError as exc:
        if model_uri is not None:
            raise
        raise StoreError(
            f"no --model, and no registered champion to calibrate for ({exc}): name the model "
            "the calibration is for with --model URI (models:/, runs:/ or a model folder)"
        ) from None
    predictor = session_predictor(model)
    if predictor is None:
        raise InputError(f"{uri}: not a per-session model of this project: it takes no calibration")
    log.info(  # before the count is checked: a refusal's minimum is then the model's, named
        "calibrate: %sfor %s%s: its %s statistic (%s), at least %d grasps",
        "" if model_uri else "no --model: ",
        uri,
        f" of the MLflow store {store}" if store else "",
        predictor.scaling,
        STATISTICS.get(predictor.method.statistic, predictor.method.statistic),
        predictor.min_calibration,
    )
    params = predictor.calibration_params(readings, source)
    text = json.dumps(params) + "\n"  # floats exact (repr)
    if output_path is None:
        sys.stdout.write(text)
    else:
        with atomic_path(Path(output_path)) as tmp:
            tmp.write_text(text)
    return len(readings)
