"""The served model as an MLflow model: log, register, load, predict.

One MLflow ``pyfunc`` model, :class:`StabilityModel`, with one signature and one ``predict``
contract, serves a bundle of either format (:mod:`tactilegcn.tracking.payloads`):

* format 1 (:func:`bundle_payload`): the ``train.rounds`` networks (one per seed) that the
  generalization stage trains on all training grasps, as one stack of a graph family or the
  tactile CNN; its prediction is their ensemble (the mean slip probability);
* format 2 (:func:`~tactilegcn.tracking.payloads.ensemble_payload`): a mean ensemble of named
  members of any family, each a format-1 network stack or a fitted scikit-learn classifier
  (:func:`~tactilegcn.tracking.payloads.classical_member`) with its own scaling; its prediction
  is the unweighted mean of the members' slip probabilities (a network member's own being its
  seeds' mean). Its per-session members share one calibration statistic, so one request's
  calibration serves them all, and the payload's ``min_calibration`` is the model's.

Everything a model needs travels inside it: the weights or the pickled estimator, the graph's
normalised adjacency and the scaling statistics fitted on the training grasps, so it depends on
neither the project's data folder nor its config. :func:`log_and_register_payload` logs either
format (its pip requirements add scikit-learn when a classical member is present).

Input: a table with the dataset's 72 reading columns ``ff_biotac_1 .. ff_biotac_24,
mf_biotac_1 .. mf_biotac_24, th_biotac_1 .. th_biotac_24`` (integers in 0..4095; other columns
are ignored), checked by the model itself (:mod:`tactilegcn.tracking.readings`), so a bad cell is
named by row and column whether it comes from ``predict``, pyfunc ``predict`` or ``mlflow models
serve``. Output: ``p_slip`` (probability of a slip) and ``label`` (1 = slip, 0 = stable).

A model with a per-session scaling (``per_session``, ``per_session_grasp`` and their ``_robust``
twins; in a format-2 model, any member's) standardises the readings of a recording session by
statistics of that session's own unlabeled grasps (the scaling's
:meth:`~tactilegcn.training.scaling.ScalingMethod.calibration_stats`). They are required: the
MLflow params ``session_mean`` and ``session_std`` (72 values each, in column order) and
``session_grasps`` (how many grasps they come from), as :func:`calibration_params` and
``tactilegcn calibrate`` write them. A request without them is refused
(:func:`missing_calibration`) rather than calibrated on its own rows, which would make one
grasp's answer depend on what else the request holds; so is a calibration of fewer grasps than
the model's ``min_calibration`` (saved in its payload by :func:`bundle_payload` and
:func:`~tactilegcn.tracking.payloads.ensemble_payload`; a payload saved before it existed falls
back to :data:`~tactilegcn.training.scaling.MIN_SESSION_GRASPS` and, its signature having no
``session_grasps``, does not require the count). Models of other scalings ignore all three.
"""

from __future__ import annotations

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

from tactilegcn.config.views import ModelConfig
from tactilegcn.tracking.payloads import (
    bundle_payload,
    default_minimum,
    load_members,
    sklearn_requirement,
)
from tactilegcn.tracking.readings import (
    COLUMNS,
    InputError,
    readings_from_frame,
    readings_from_values,
)

MODEL_NAME = "tactilegcn-stability"
ALIAS = "champion"
CHAMPION_URI = f"models:/{MODEL_NAME}@{ALIAS}"  # what predict and calibrate read by default
BUNDLE = "tactilegcn_model.pt"


class ServedInputError(InputError, MlflowException):
    """:class:`InputError` as :class:`Predictor`'s ``predict_*`` raise it (and so the pyfunc
    model): also an ``MlflowException`` (invalid parameter value), so ``mlflow models serve``
    answers 400 with its message; any other exception it reports as "an unexpected error ...
    Verify that the serialized input Dataframe is compatible", without the message. Raised by
    the Predictor, which a logged model's pickled wrapper calls by reference, so a model logged
    with an older wrapper (one that passed InputError on) answers the same way."""

    def __init__(self, message: str):
        MlflowException.__init__(self, message, error_code=INVALID_PARAMETER_VALUE)


class Predictor:
    """A saved model applied to raw readings (no MLflow needed): a format-1 payload's stack, or
    the mean of a format-2 payload's members (:mod:`tactilegcn.tracking.payloads`).

    ``members``: the members by name (format 1: one, ``network``), each with its ``kind``
    (``network`` or ``classical``) and ``scaling``. ``scaling``: the scaling whose statistic a
    calibration holds, the first per-session member's (else the first member's).
    """

    def __init__(self, payload: Mapping[str, Any]):
        self.members = load_members(payload)  # ValueError: an unknown format or a bad ensemble
        self.format = int(payload.get("format", 1))
        session = [m for m in self.members.values() if m.method.needs_sessions]
        first = (session or list(self.members.values()))[0]
        self.scaling, self.method = first.scaling, first.method
        # older payloads: the default minimum, and no session_grasps in their signature
        self.min_calibration = int(payload.get("min_calibration", default_minimum()))
        self.requires_count = "min_calibration" in payload

    @classmethod
    def load(cls, path: str | Path) -> Predictor:
        import torch  # lazy: torch only when a model is loaded

        return cls(torch.load(path, map_location="cpu", weights_only=True))

    @property
    def needs_calibration(self) -> bool:
        """Whether a member standardises by a session's statistics (the per-session scalings)."""
        return any(m.method.needs_sessions for m in self.members.values())

    def p_slip(
        self, readings: np.ndarray, calibration: tuple[Any, Any] | None = None
    ) -> np.ndarray:
        """Ensemble slip probability for raw readings [N, 24, 3]: a stack's mean over its seeds,
        and a format-2 model's unweighted mean over its members.

        ``calibration``: a session's (mean, std) [24, 3], required by the per-session scalings.

        Raises:
            InputError: a per-session model without ``calibration`` (:func:`missing_calibration`).
        """
        if self.needs_calibration and calibration is None:
            raise InputError(missing_calibration(self.scaling, self.min_calibration))
        answers = [m.p_slip(readings, calibration) for m in self.members.values()]
        return answers[0] if len(answers) == 1 else np.mean(answers, axis=0)

    def calibration_params(self, readings: np.ndarray, source: str = "calibration") -> dict:
        """:func:`calibration_params` of a session's raw readings [N, 24, 3] with this model's
        statistic and minimum (raises InputError as it does)."""
        return calibration_params(
            readings, source, scaling=self.scaling, minimum=self.min_calibration
        )

    def calibration(self, params: Mapping[str, Any] | None) -> tuple[Any, Any] | None:
        """:func:`calibration_from_params`, and a calibration's size checked against the model's
        ``min_calibration`` (``session_grasps``, required unless the payload predates it).

        Raises:
            InputError: bad params, or too few (or uncounted) calibration grasps.
        """
        calibration = calibration_from_params(params)
        if calibration is None or not self.needs_calibration:
            return calibration
        count = (params or {}).get("session_grasps") or 0  # the signature's default: 0
        if not count and not self.requires_count:
            return calibration
        number = isinstance(count, int | float | np.number) and not isinstance(count, bool)
        if not number or not float(count).is_integer() or count < 0:
            raise InputError(f"params session_grasps: expected a number of grasps, got {count!r}")
        if not count:
            raise InputError(
                "params session_grasps: missing (how many grasps session_mean and session_std "
                f"come from; this model needs at least {self.min_calibration}): tactilegcn "
                "calibrate SESSION.csv -o params.json writes all three"
            )
        if count < self.min_calibration:
            raise InputError(
                f"params session_grasps: a session's calibration needs at least "
                f"{self.min_calibration} grasps for this model, got {int(count)}"
            )
        return calibration

    def predict_readings(self, values: Any, params: Mapping[str, Any] | None = None) -> np.ndarray:
        """Slip probabilities [N] of readings as :func:`readings_from_values` takes them (named
        columns or column order), ``params`` as the pyfunc model's: the fast Python path.

        Raises:
            ServedInputError: bad readings or params, or a per-session model without params.
        """
        try:
            return self.p_slip(readings_from_values(values), self.calibration(params))
        except InputError as exc:
            raise ServedInputError(str(exc)) from None

    def predict_frame(
        self, frame: Any, source: str = "input", params: Mapping[str, Any] | None = None
    ) -> Any:
        """``p_slip`` and ``label`` of a table's rows (pyfunc ``predict``; raises as
        :meth:`predict_readings`)."""
        try:
            p = self.p_slip(readings_from_frame(frame, source), self.calibration(params))
        except InputError as exc:
            raise ServedInputError(str(exc)) from None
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
            return self._predictor.predict_frame(model_input, params=params)  # ServedInputError

        def predict_readings(self, values, params=None):
            return self._predictor.predict_readings(values, params)

        @property
        def needs_calibration(self) -> bool:
            return self._predictor.needs_calibration

    return StabilityModel


def missing_calibration(scaling: str, minimum: int | None = None) -> str:
    """Why a per-session model refuses a request without calibration, and how to give one;
    ``minimum``: the model's ``min_calibration`` (None: the default minimum)."""
    minimum = default_minimum() if minimum is None else minimum
    return (
        f"this model ({scaling} scaling) standardises each recording session by statistics of "
        "that session's unlabeled grasps, and the request has none: pass the params "
        f"session_mean and session_std, {len(COLUMNS)} values each in column order "
        f"({COLUMNS[0]} .. {COLUMNS[-1]}), from at least {minimum} grasps of the "
        "input's session, and their number as session_grasps: tactilegcn calibrate "
        "SESSION.csv -o params.json writes them as a request's params (by the registered "
        "champion's statistic and minimum; --model URI: by another model's; in Python: "
        "tactilegcn.tracking.serving.calibration_params); see docs/serving.md"
    )


def session_predictor(model: Any) -> Predictor | None:
    """The :class:`Predictor` of a loaded pyfunc model when it is one of this project's
    per-session models, else None (another scaling, or any other model)."""
    try:
        predictor = model.unwrap_python_model()._predictor
    except (AttributeError, MlflowException):
        return None
    return predictor if getattr(predictor, "needs_calibration", False) else None


def needs_calibration(model: Any) -> bool:
    """Whether a loaded pyfunc model is one of this project's per-session models (False for
    any other model)."""
    return session_predictor(model) is not None


def calibration_params(
    readings: np.ndarray,
    source: str = "calibration",
    *,
    scaling: str = "per_session",
    minimum: int | None = None,
) -> dict[str, Any]:
    """The MLflow params of a session's raw readings [N, 24, 3]: ``session_mean`` /
    ``session_std`` (72 values each, column order), the statistics of ``scaling``
    (:meth:`~tactilegcn.training.scaling.ScalingMethod.calibration_stats`: mean and SD, or
    median and MAD scale for the ``_robust`` scalings), and ``session_grasps``, their count.

    Raises:
        InputError: fewer than ``minimum`` grasps (None: ``MIN_SESSION_GRASPS``; names
            ``source``).
    """
    from tactilegcn.training.scaling import scaling_method  # lazy: torch only when calibrating

    minimum = default_minimum() if minimum is None else minimum
    try:
        mean, std = scaling_method(scaling).calibration_stats(readings, minimum)
    except ValueError as exc:
        raise InputError(f"{source}: {exc}") from None
    return {  # column order: ff 1..24, mf 1..24, th 1..24
        "session_mean": mean.T.reshape(-1).tolist(),
        "session_std": std.T.reshape(-1).tolist(),
        "session_grasps": len(readings),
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
            + [ParamSpec("session_grasps", "long", 0)]  # 0: not given
        ),
    )


def model_arguments(path: str | Path) -> dict[str, Any]:
    """The pyfunc model of a saved bundle (either format) as ``mlflow.pyfunc.log_model`` and
    ``save_model`` take it: the wrapper, the bundle as its artifact, :func:`signature` and the
    pip requirements (scikit-learn too when the bundle holds a classical member)."""
    import torch  # lazy: torch only when a model is logged

    payload = torch.load(path, map_location="cpu", weights_only=True)
    requirements = [
        f"torch=={torch.__version__.split('+')[0]}",
        f"mlflow=={mlflow.__version__}",
        f"numpy=={np.__version__}",
        f"pandas=={pd.__version__}",
        *sklearn_requirement(payload),
    ]
    return {
        "python_model": _python_model_class()(),
        "artifacts": {"bundle": str(path)},
        "signature": signature(),
        "pip_requirements": requirements,
    }


def log_bundle(path: str | Path, name: str = MODEL_NAME) -> Any:
    """Log a saved bundle (either format) as the active run's ``model`` (pyfunc,
    :func:`model_arguments`) and register it as ``name``.

    Returns MLflow's ``ModelInfo`` (``model_uri``, ``registered_model_version``).
    """
    return mlflow.pyfunc.log_model(
        name="model", **model_arguments(path), registered_model_name=name
    )


def log_and_register_payload(
    payload: Mapping[str, Any], tmp_dir: str | Path, name: str = MODEL_NAME
) -> dict[str, Any]:
    """Save a payload (format 1: :func:`bundle_payload`; format 2:
    :func:`~tactilegcn.tracking.payloads.ensemble_payload`) as ``tmp_dir``/:data:`BUNDLE`, log
    it as the active run's ``model`` (pyfunc) and register it as ``name@champion``.

    Returns the model URI of the run's model, the registered version and its alias URI.

    Raises:
        ValueError: a payload :class:`Predictor` cannot load (checked before anything is logged).
    """
    import torch  # lazy: as in log_bundle

    Predictor(payload)  # a model that would not load is never logged
    path = Path(tmp_dir) / BUNDLE
    torch.save(dict(payload), path)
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


def log_and_register(
    fitted: Any,
    model_cfg: ModelConfig,
    tmp_dir: str | Path,
    name: str = MODEL_NAME,
    min_calibration: int | None = None,
) -> dict[str, Any]:
    """Log the stack as the active run's ``model`` (pyfunc) and register it as ``name@champion``
    (:func:`log_and_register_payload` of :func:`bundle_payload`; ``min_calibration`` as that
    takes it)."""
    payload = bundle_payload(fitted, model_cfg, min_calibration)
    return log_and_register_payload(payload, tmp_dir, name)
