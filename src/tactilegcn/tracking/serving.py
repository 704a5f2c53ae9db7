"""The trained network as an MLflow model: save, log, register, load, predict.

The generalization stage trains ``train.rounds`` models (one per seed) on all training grasps;
together they are one MLflow ``pyfunc`` model whose prediction is their ensemble (the mean slip
probability). Everything it needs travels inside the model: the weights, the graph's normalised
adjacency and the scaling statistics fitted on the training grasps, so it depends on neither the
project's data folder nor its config.

Input: a table with the dataset's 72 reading columns ``ff_biotac_1 .. ff_biotac_24,
mf_biotac_1 .. mf_biotac_24, th_biotac_1 .. th_biotac_24`` (integers in 0..4095; other columns
are ignored), checked by the model itself (:func:`readings_from_frame`), so a bad cell is named
by row and column whether it comes from ``predict``, pyfunc ``predict`` or ``mlflow models
serve``. Output: ``p_slip`` (probability of a slip) and ``label`` (1 = slip, 0 = stable).

A model trained with a per-session scaling (``per_session``, ``per_session_grasp``) standardises
the readings of a recording session by statistics of that session's own unlabeled grasps
(:func:`tactilegcn.training.scaling.session_stats`, at least
:data:`~tactilegcn.training.scaling.MIN_SESSION_GRASPS` grasps). Give them as the MLflow
params ``session_mean`` and ``session_std`` (72 values each, in column order:
:func:`calibration_params`); without them the input table itself is taken as one session and
calibrates itself, so it needs at least that many rows. Models of other scalings ignore both.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mlflow
import mlflow.pyfunc
import numpy as np
import pandas as pd
from mlflow.exceptions import MlflowException
from mlflow.models import ModelSignature
from mlflow.protos.databricks_pb2 import INVALID_PARAMETER_VALUE
from mlflow.types import ColSpec, ParamSchema, ParamSpec, Schema

from tactilegcn.config.views import ModelConfig, model_config
from tactilegcn.errors import ProjectError

FINGERS = ("ff", "mf", "th")  # index, middle, thumb: node features 0, 1, 2
COLUMNS = tuple(f"{f}_biotac_{i}" for f in FINGERS for i in range(1, 25))
READING_MAX = 4095
MODEL_NAME = "tactilegcn-stability"
ALIAS = "champion"
BUNDLE = "tactilegcn_model.pt"


class InputError(ProjectError, ValueError):
    """A prediction input that is not a table of valid readings (names the row and column)."""


class ServedInputError(InputError, MlflowException):
    """:class:`InputError` as the pyfunc model raises it: also an ``MlflowException`` (invalid
    parameter value), so ``mlflow models serve`` answers 400 with its message; any other
    exception it reports as "an unexpected error", without the message."""

    def __init__(self, message: str):
        MlflowException.__init__(self, message, error_code=INVALID_PARAMETER_VALUE)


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


def bundle_payload(fitted: Any, model_cfg: ModelConfig) -> dict[str, Any]:
    """What :class:`StabilityModel` needs, from a trained :class:`FittedMembers` stack."""
    model = fitted.model
    shift, factor = fitted.scale  # [S, 1, 1, 3] each
    from tactilegcn.models.stacked_gcn import StackedDenseGCN  # lazy: torch only when saving

    if isinstance(model, StackedDenseGCN):  # the GCN's stack: its own architecture record
        arch = {
            "arch": {
                "num_members": model.num_members,
                "in_channels": model.in_channels,
                "widths": list(model.widths),
                "num_nodes": model.num_nodes,
                "hidden_channels": model.hidden_channels,
                "num_classes": model.num_classes,
                "head_activation": model.head_activation,
            }
        }
    else:  # another family: its members rebuilt from their config node, then the weights
        shape = {"num_members": model.num_members, "in_channels": 3, "num_nodes": 24}
        arch = {"family": {"model": dict(model_cfg.kwargs(), _target_=model_cfg.target), **shape}}
    return {
        "format": 1,
        **arch,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "adj": fitted.adj.detach().cpu(),
        "shift": shift.detach().cpu(),
        "factor": factor.detach().cpu(),
        "scaling": fitted.scaling,
        "depth": model_cfg.depth,
    }


def _family_ensemble(family: Mapping[str, Any]) -> Any:
    """An untrained ensemble of a family's members, shaped for the saved weights."""
    from tactilegcn.models.ensemble import MemberEnsemble  # lazy: torch only when loading
    from tactilegcn.training.members import build_members  # lazy: as MemberEnsemble

    cfg = model_config(family["model"])
    members = build_members(
        cfg, int(family["num_members"]), 0, "glorot", family["in_channels"], family["num_nodes"]
    )
    return MemberEnsemble(members)


class Predictor:
    """The ensemble of a saved stack, applied to raw readings (no MLflow needed)."""

    def __init__(self, payload: Mapping[str, Any]):
        import torch  # lazy: torch only when a model is loaded

        from tactilegcn.models.stacked_gcn import StackedDenseGCN
        from tactilegcn.training.scaling import Scaler, scaling_method

        if "family" in payload:
            self.model = _family_ensemble(payload["family"])
        else:
            self.model = StackedDenseGCN(**payload["arch"])
        self.model.load_state_dict(payload["state_dict"])
        self.model.eval()
        self.adj = payload["adj"]
        # the saved format: the fitted scaler's tensors and the scaling's name
        self.scaler = Scaler(payload["shift"], payload["factor"])
        self.scaling = str(payload["scaling"])
        self.method = scaling_method(self.scaling)
        self._torch = torch

    @classmethod
    def load(cls, path: str | Path) -> Predictor:
        import torch  # lazy: as in __init__

        return cls(torch.load(path, map_location="cpu", weights_only=True))

    def p_slip(
        self, readings: np.ndarray, calibration: tuple[Any, Any] | None = None
    ) -> np.ndarray:
        """Ensemble slip probability for raw readings [N, 24, 3].

        ``calibration``: a session's (mean, std) [24, 3] for the per-session scalings; None
        takes ``readings`` as one session calibrating itself.
        """
        torch = self._torch
        from tactilegcn.training.scaling import session_stats  # lazy: as in __init__

        with torch.inference_mode():  # no autograd bookkeeping at all (cheaper than no_grad)
            readings = torch.as_tensor(readings)
            if self.method.needs_sessions and calibration is None:
                try:
                    calibration = session_stats(readings)
                except ValueError as exc:
                    raise InputError(
                        f"this model calibrates each recording session on its own grasps: {exc} "
                        "(give a calibration set of the session: tactilegcn predict --calibrate)"
                    ) from None
            feats = self.method.features(readings, calibration=calibration)
            x = self.scaler.transform(feats.unsqueeze(0))
            proba = self.model(x, self.adj).exp()  # [S, N, 2]
        return proba.mean(0)[:, 1].double().numpy()

    def predict_readings(self, values: Any, params: Mapping[str, Any] | None = None) -> np.ndarray:
        """Slip probabilities [N] of readings as :func:`readings_from_values` takes them (named
        columns or column order), ``params`` as the pyfunc model's: the fast Python path."""
        return self.p_slip(readings_from_values(values), calibration_from_params(params))

    def predict_frame(
        self, frame: Any, source: str = "input", params: Mapping[str, Any] | None = None
    ) -> Any:
        p = self.p_slip(readings_from_frame(frame, source), calibration_from_params(params))
        return pd.DataFrame({"p_slip": p, "label": (p > 0.5).astype(np.int64)}, index=frame.index)


def _python_model_class():
    class StabilityModel(mlflow.pyfunc.PythonModel):
        """MLflow pyfunc wrapper of :class:`Predictor` (artifact ``bundle``).

        ``mlflow.pyfunc.load_model(uri).unwrap_python_model()`` is this object: its
        :meth:`predict_readings` skips MLflow's pyfunc wrapper and pandas (the
        fast path for a control loop), with the same names, checks and answers as ``predict``.
        """

        def load_context(self, context):
            self._predictor = Predictor.load(context.artifacts["bundle"])

        # the hint MLflow asks for (a pd.DataFrame hint adds no validation and no inferred
        # signature: the model checks its 72 columns itself); without one it warns at every log
        def predict(self, context, model_input: pd.DataFrame, params=None):
            try:
                return self._predictor.predict_frame(model_input, params=params)
            except InputError as exc:
                raise ServedInputError(str(exc)) from None

        def predict_readings(self, values, params=None):
            return self._predictor.predict_readings(values, params)

    return StabilityModel


def calibration_params(readings: np.ndarray, source: str = "calibration") -> dict[str, list]:
    """The MLflow params ``session_mean`` / ``session_std`` of a session's raw readings [N, 24, 3].

    Raises:
        InputError: fewer than ``MIN_SESSION_GRASPS`` grasps (names ``source``).
    """
    from tactilegcn.training.scaling import session_stats  # lazy: torch only when calibrating

    try:
        mean, std = session_stats(readings)
    except ValueError as exc:
        raise InputError(f"{source}: {exc}") from None
    return {  # column order: ff 1..24, mf 1..24, th 1..24
        "session_mean": mean.T.reshape(-1).tolist(),
        "session_std": std.T.reshape(-1).tolist(),
    }


def calibration_from_params(params: Mapping[str, Any] | None) -> tuple[Any, Any] | None:
    """The pyfunc params ``session_mean`` / ``session_std`` as a (mean, std) [24, 3] pair for
    :meth:`Predictor.p_slip`, or None when neither is given.

    Raises:
        InputError: not 72 values each, or an SD that is not finite and > 0.
    """
    mean = list((params or {}).get("session_mean") or [])  # the signature's default: []
    std = list((params or {}).get("session_std") or [])
    if not mean and not std:
        return None
    n = len(COLUMNS)
    if len(mean) != n or len(std) != n:
        raise InputError(f"params session_mean and session_std need {n} values each (column order)")
    if not all(np.isfinite(std)) or min(std) <= 0:
        raise InputError("params session_std: every value must be finite and > 0")
    return (
        np.asarray(mean, dtype=float).reshape(3, 24).T.copy(),
        np.asarray(std, dtype=float).reshape(3, 24).T.copy(),
    )


def signature():
    """The model's output and params. No input schema: MLflow would enforce one before the model
    sees its input and answer a bad cell with its own message, which names neither the row nor,
    for a CSV, the column; the model checks the 72 columns itself (:func:`readings_from_frame`)."""
    return ModelSignature(
        outputs=Schema([ColSpec("double", "p_slip"), ColSpec("long", "label")]),
        params=ParamSchema(
            [ParamSpec(name, "double", [], (-1,)) for name in ("session_mean", "session_std")]
        ),
    )


def log_bundle(path: str | Path, name: str = MODEL_NAME) -> Any:
    """Log a saved bundle as the active run's ``model`` (pyfunc) and register it as ``name``.

    Returns MLflow's ``ModelInfo`` (``model_uri``, ``registered_model_version``).
    """
    import torch  # lazy: torch only when a model is logged

    requirements = [
        f"torch=={torch.__version__.split('+')[0]}",
        f"mlflow=={mlflow.__version__}",
        f"numpy=={np.__version__}",
        f"pandas=={__import__('pandas').__version__}",
    ]
    return mlflow.pyfunc.log_model(
        name="model",
        python_model=_python_model_class()(),
        artifacts={"bundle": str(path)},
        signature=signature(),
        pip_requirements=requirements,
        registered_model_name=name,
    )


def log_and_register(
    fitted: Any, model_cfg: ModelConfig, tmp_dir: str | Path, name: str = MODEL_NAME
) -> dict[str, Any]:
    """Log the stack as the active run's ``model`` (pyfunc) and register it as ``name@champion``.

    Returns the model URI of the run's model, the registered version and its alias URI.
    """
    import torch  # lazy: as in log_bundle

    path = Path(tmp_dir) / BUNDLE
    torch.save(bundle_payload(fitted, model_cfg), path)
    info = log_bundle(path, name)
    version = str(info.registered_model_version)
    client = mlflow.MlflowClient()
    client.set_registered_model_alias(name, ALIAS, version)
    return {
        "model_uri": info.model_uri,
        "registered_model": name,
        "version": version,
        "alias_uri": f"models:/{name}@{ALIAS}",
    }
