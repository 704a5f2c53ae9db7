"""A format-2 served model: a mean ensemble of a network stack and scikit-learn members, checked
against each member's own answer (the network's format-1 model, the estimator's predict_proba on
the baselines' features)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import mlflow
import numpy as np
import pandas as pd
import pytest
import sklearn
import torch
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.svm import SVC

from tactilegcn.evaluation.classical import flat_scaled
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.tracking.payloads import classical_member, ensemble_payload
from tactilegcn.tracking.predict import calibrate_csv, predict_csv
from tactilegcn.tracking.serving import (
    BUNDLE,
    COLUMNS,
    InputError,
    Predictor,
    bundle_payload,
    calibration_from_params,
    calibration_params,
    missing_calibration,
    model_arguments,
    readings_from_frame,
)
from tactilegcn.training.cv import FittedMembers
from tactilegcn.training.scaling import scaling_method

SESSION = "per_session_grasp"
MINIMUM = 20  # the ensembles' min_calibration


def labelled(raw_dir, name: str) -> tuple[np.ndarray, np.ndarray]:
    frame = pd.read_csv(raw_dir / f"bts3v2_{name}.csv")
    return readings_from_frame(frame), frame["slipped"].to_numpy()


def fitted_classical(estimator, scaling: str, readings: np.ndarray, labels: np.ndarray):
    """``estimator`` fitted on one session's features scaled as the baselines scale them, and
    that scaler."""
    method = scaling_method(scaling)
    features = method.features(readings, sessions=["train"] * len(readings))
    scaler = method.fit(features)
    return estimator.fit(flat_scaled(scaler, features), labels), scaler


@pytest.fixture(scope="module", autouse=True)
def _one_openmp_thread():
    """Gradient boosting fits and predicts with OpenMP threads on every core; on a loaded
    machine their spin-waits turned a 0.2 s fit into 5 s."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="openmp"):
        yield


@pytest.fixture(scope="module")
def parts(raw_dir):
    """Members fitted on the palm_down training file's first 300 grasps: an untrained GCN stack
    of two seeds (its scaler fitted), a logistic regression per session + per grasp, the same
    with median/MAD, and a 5-iteration gradient boosting per grasp."""
    readings, labels = labelled(raw_dir, "palm_down")
    readings, labels = readings[:300], labels[:300]
    torch.manual_seed(0)
    features = scaling_method(SESSION).features(readings, sessions=["train"] * len(readings))
    halves = [torch.arange(0, 200), torch.arange(100, 300)]
    model = StackedDenseGCN(2, in_channels=3, widths=(8,), num_nodes=24)
    fitted = FittedMembers(
        model,
        SimpleNamespace(val_acc=torch.zeros(1, 2)),
        torch.rand(24, 24) / 24,
        scaling_method(SESSION).fit_members(features, halves),
        0.0,
        SESSION,
    )
    logreg = fitted_classical(LogisticRegression(max_iter=2000), SESSION, readings, labels)
    robust = fitted_classical(
        LogisticRegression(max_iter=2000), "per_session_grasp_robust", readings, labels
    )
    boosted = fitted_classical(
        HistGradientBoostingClassifier(max_iter=5, random_state=0), "per_grasp", readings, labels
    )
    return SimpleNamespace(
        network=bundle_payload(fitted, SimpleNamespace(depth=1)),
        logreg=logreg,
        robust=robust,
        boosted=boosted,
    )


@pytest.fixture(scope="module")
def session(raw_dir):
    """The palm_45 test file's readings and their session's calibration (all its grasps)."""
    readings, _ = labelled(raw_dir, "palm_45_test")
    return readings, calibration_params(readings, scaling=SESSION, minimum=MINIMUM)


def ensemble(parts) -> dict:
    """The network, the logistic regression (both per session + per grasp) and the boosting."""
    return ensemble_payload(
        [
            parts.network,
            classical_member(*parts.logreg, SESSION),
            classical_member(*parts.boosted, "per_grasp"),
        ],
        ["gcn", "logreg", "hist_gb"],
        min_calibration=MINIMUM,
    )


def test_an_ensemble_answers_the_mean_of_its_members_own_answers(parts, session):
    readings, params = session
    predictor = Predictor(ensemble(parts))
    assert list(predictor.members) == ["gcn", "logreg", "hist_gb"]
    assert [m.kind for m in predictor.members.values()] == ["network", "classical", "classical"]
    assert predictor.scaling == SESSION and predictor.needs_calibration
    assert predictor.min_calibration == MINIMUM
    calibration = calibration_from_params(params)
    network = Predictor(parts.network).p_slip(readings, calibration)
    # the classical members as the baselines stage scores a test file: each session
    # standardised by its own grasps (here the whole file, which is also the calibration)
    names = ["palm_45_test"] * len(readings)
    (logreg, scaler), (boosted, boosted_scaler) = parts.logreg, parts.boosted
    x = flat_scaled(scaler, scaling_method(SESSION).features(readings, sessions=names))
    x_boosted = flat_scaled(boosted_scaler, scaling_method("per_grasp").features(readings))
    own = [network, logreg.predict_proba(x)[:, 1], boosted.predict_proba(x_boosted)[:, 1]]
    want = (own[0] + own[1] + own[2]) / 3
    assert np.abs(own[0] - own[1]).max() > 0.05  # members that disagree: the mean is a test
    np.testing.assert_allclose(predictor.p_slip(readings, calibration), want, rtol=0, atol=1e-12)
    frame = pd.DataFrame(readings.transpose(0, 2, 1).reshape(len(readings), 72), columns=COLUMNS)
    served = predictor.predict_frame(frame, params=params)
    np.testing.assert_allclose(served["p_slip"], want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(served["label"], (want > 0.5).astype(int))
    # a format-1 payload answers as before: one member, the stack's own answer
    alone = Predictor(parts.network)
    assert list(alone.members) == ["network"] and alone.format == 1
    np.testing.assert_array_equal(alone.predict_frame(frame, params=params)["p_slip"], network)


def test_an_ensemble_survives_torch_save_and_a_weights_only_load(parts, session, tmp_path):
    readings, params = session
    payload = ensemble(parts)
    assert set(payload) == {"format", "members", "names", "min_calibration"}
    assert payload["format"] == 2 and payload["members"][0].keys() == parts.network.keys()
    member = payload["members"][1]
    assert member["kind"] == "classical" and member["estimator"].dtype == torch.uint8
    assert member["scaling"] == SESSION and member["sklearn_version"] == sklearn.__version__
    torch.save(payload, tmp_path / "m.pt")
    back = Predictor.load(tmp_path / "m.pt")  # torch.load(..., weights_only=True)
    calibration = calibration_from_params(params)
    np.testing.assert_array_equal(
        back.p_slip(readings, calibration), Predictor(payload).p_slip(readings, calibration)
    )


def test_a_session_ensemble_needs_a_calibration_of_its_minimum(parts, session):
    readings, _ = session
    # the per-grasp member first: the calibration follows the first per-session member
    payload = ensemble_payload(
        [classical_member(*parts.boosted, "per_grasp"), classical_member(*parts.robust,
         "per_session_grasp_robust")],
        ["hist_gb", "robust"],
        min_calibration=MINIMUM,
    )  # fmt: skip
    predictor = Predictor(payload)
    assert predictor.scaling == "per_session_grasp_robust"
    one = {c: int(v) for c, v in zip(COLUMNS, readings[0].T.reshape(-1), strict=True)}
    with pytest.raises(InputError) as err:
        predictor.predict_readings(one)
    assert str(err.value) == missing_calibration("per_session_grasp_robust", MINIMUM)
    params = calibration_params(
        readings[:MINIMUM], scaling="per_session_grasp_robust", minimum=MINIMUM
    )
    assert predictor.calibration_params(readings[:MINIMUM]) == params  # median and MAD
    assert predictor.predict_readings(one, params).shape == (1,)
    few = calibration_params(readings[: MINIMUM - 1], scaling=predictor.scaling, minimum=2)
    with pytest.raises(InputError, match=f"needs at least {MINIMUM} grasps for this model, got 19"):
        predictor.predict_readings(one, few)
    with pytest.raises(InputError, match=f"calibration needs at least {MINIMUM} grasps, got 19"):
        predictor.calibration_params(readings[: MINIMUM - 1])
    # members of no per-session scaling: no calibration needed
    plain = Predictor(ensemble_payload([classical_member(*parts.boosted, "per_grasp")], ["b"]))
    assert not plain.needs_calibration and plain.scaling == "per_grasp"
    assert plain.min_calibration == 10  # the default, as bundle_payload's
    assert plain.predict_readings(one).shape == (1,)


def test_an_ensemble_refuses_members_that_cannot_serve_together(parts):
    logreg, robust = (
        classical_member(*parts.logreg, SESSION),
        classical_member(*parts.robust, "per_session_grasp_robust"),
    )
    with pytest.raises(ValueError) as err:
        ensemble_payload([parts.network, logreg, robust], ["gcn", "a", "b"])
    assert "gcn (per_session_grasp: mean_sd), a (per_session_grasp: mean_sd), b " in str(err.value)
    assert "b (per_session_grasp_robust: median_mad)" in str(err.value)
    assert "a request carries one calibration" in str(err.value)
    boosted = classical_member(*parts.boosted, "per_grasp")  # no session: any statistic goes
    assert len(ensemble_payload([robust, boosted], ["r", "b"])["members"]) == 2
    for members, names, message in [
        ([], [], "at least one member"),
        ([logreg], ["a", "b"], "2 names for 1 members"),
        ([logreg, boosted], ["a", "a"], "names must be distinct"),
        ([logreg, {"scaling": SESSION}], ["a", "x"], "member x: expected a network payload"),
    ]:
        with pytest.raises(ValueError, match=message):
            ensemble_payload(members, names)
    with pytest.raises(ValueError, match="min_calibration: expected an integer >= 2"):
        ensemble_payload([logreg], ["a"], min_calibration=1)
    with pytest.raises(ValueError, match="model payload: unknown format 3"):
        Predictor({"format": 3})
    x, y = np.random.default_rng(0).normal(size=(40, 72)), np.arange(40) % 2
    scaler = parts.logreg[1]
    with pytest.raises(ValueError, match="classical_member: SVC has no predict_proba"):
        classical_member(SVC().fit(x, y), scaler, SESSION)
    with pytest.raises(ValueError, match="LogisticRegression must be fitted on the labels 0"):
        classical_member(LogisticRegression(), scaler, SESSION)
    stacked = scaling_method(SESSION).fit_members(torch.rand(50, 24, 3), [torch.arange(50)])
    with pytest.raises(ValueError, match=r"expected one fit's shift and factor of shape \[3\]"):
        classical_member(parts.logreg[0], stacked, SESSION)


def test_an_ensemble_as_an_mlflow_model_answers_through_pyfunc_and_serving(
    parts, session, raw_dir, tmp_path
):
    """The pyfunc model that log_and_register_payload logs (:func:`model_arguments`), saved and
    loaded without a store (a new SQLite store's migration alone takes seconds): predict with
    params, `mlflow models serve`'s handler on one grasp, `calibrate` and `predict`."""
    from mlflow.exceptions import MlflowException
    from mlflow.pyfunc.scoring_server import invocations

    readings, params = session
    payload = ensemble(parts)
    torch.save(payload, tmp_path / BUNDLE)
    mlflow.pyfunc.save_model(str(tmp_path / "model"), **model_arguments(tmp_path / BUNDLE))
    requirements = (tmp_path / "model" / "requirements.txt").read_text().split()
    assert f"scikit-learn=={sklearn.__version__}" in requirements
    assert not any("scikit-learn" in r for r in model_arguments_of(parts.network, tmp_path))
    loaded = mlflow.pyfunc.load_model(str(tmp_path / "model"))
    rows = pd.DataFrame(readings[:30].transpose(0, 2, 1).reshape(30, 72), columns=COLUMNS)
    got = loaded.predict(rows, params=params)
    want = Predictor(payload).p_slip(readings[:30], calibration_from_params(params))
    np.testing.assert_allclose(got["p_slip"], want, rtol=0, atol=1e-12)
    one = {"dataframe_split": {"columns": list(COLUMNS), "data": rows.head(1).values.tolist()}}
    answer = invocations(json.dumps({**one, "params": params}), "application/json", loaded, None)
    assert answer.status == 200, answer.response
    (served,) = json.loads(answer.response)["predictions"]
    assert served == {"p_slip": pytest.approx(want[0], abs=1e-12), "label": int(want[0] > 0.5)}
    with pytest.raises(MlflowException) as err:
        invocations(json.dumps(one), "application/json", loaded, None)
    assert err.value.get_http_status_code() == 400
    assert err.value.message.endswith(f"Error: {missing_calibration(SESSION, MINIMUM)}")
    # `tactilegcn calibrate --model` and `tactilegcn predict --calibrate` on the model's folder
    csv = str(raw_dir / "bts3v2_palm_45_test.csv")
    assert calibrate_csv(csv, str(tmp_path / "params.json"), str(tmp_path / "model")) == 511
    assert json.loads((tmp_path / "params.json").read_text()) == params
    predict_csv(str(tmp_path / "model"), csv, str(tmp_path / "p.csv"), calibrate=csv)
    whole = Predictor(payload).p_slip(readings, calibration_from_params(params))
    np.testing.assert_allclose(pd.read_csv(tmp_path / "p.csv")["p_slip"], whole, atol=1e-12)


def model_arguments_of(payload: dict, tmp_path) -> list[str]:
    """The pip requirements a payload's model is logged with."""
    torch.save(payload, tmp_path / "other.pt")
    return model_arguments(tmp_path / "other.pt")["pip_requirements"]
