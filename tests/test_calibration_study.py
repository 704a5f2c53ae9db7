"""The calibration study (size and class mix, on held-out training sessions), the robust session
statistics, and a served model's own minimum calibration."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import mlflow
import numpy as np
import pandas as pd
import pytest
import torch
from test_serving import random_payload

from tactilegcn.config.choices import SCALINGS
from tactilegcn.evaluation.calibration import (
    classical_held_out,
    gcn_held_out,
    minimum_calibration,
    mix_pick,
    mix_rows,
    mix_summary,
    size_rows,
)
from tactilegcn.tracking.predict import calibrate_csv, predict_csv
from tactilegcn.tracking.readings import COLUMNS
from tactilegcn.tracking.serving import (
    BUNDLE,
    InputError,
    Predictor,
    _python_model_class,
    bundle_payload,
    calibration_params,
    missing_calibration,
    signature,
)
from tactilegcn.training.cv import FittedMembers
from tactilegcn.training.folds import cv_folds
from tactilegcn.training.scaling import (
    Scaler,
    grasp_features,
    needs_sessions,
    robust_session_stats,
    session_stats,
)

# --- robust session statistics -------------------------------------------------------------


def test_robust_statistics_are_the_median_and_1_4826_mad_floored_at_one_count():
    x = np.full((6, 24, 3), 7.0)  # every other electrode constant: MAD 0, floored at 1
    x[:, 0, 0] = [1, 2, 3, 4, 100, 200]  # median (3 + 4) / 2; |dev| 2.5 1.5 .5 .5 96.5 196.5
    x[:, 5, 2] = [10, 10, 10, 13, 16, 40]  # median 11.5; |dev| 1.5 1.5 1.5 1.5 4.5 28.5
    median, scale = robust_session_stats(torch.from_numpy(x), minimum=6)
    assert median[0, 0] == 3.5 and scale[0, 0] == pytest.approx(1.4826 * 2.0)
    assert median[5, 2] == 11.5 and scale[5, 2] == pytest.approx(1.4826 * 1.5)
    assert median[1, 1] == 7.0 and scale[1, 1] == 1.0
    np.testing.assert_allclose(median.numpy(), np.median(x, 0))
    with pytest.raises(ValueError, match="at least 10 grasps, got 6"):
        robust_session_stats(torch.from_numpy(x))


def test_robust_scalings_standardise_each_session_by_its_median_and_mad():
    assert {"per_session_robust", "per_session_grasp_robust"} <= set(SCALINGS)
    assert needs_sessions("per_session_robust") and needs_sessions("per_session_grasp_robust")
    rng = np.random.default_rng(1)
    x = rng.integers(1000, 3000, (40, 24, 3)).astype(float)
    x[20:] += 400  # the second session's baseline
    sessions = np.array(["a"] * 20 + ["b"] * 20)
    hand = np.empty_like(x)
    for name in ("a", "b"):
        part = x[sessions == name]
        med = np.median(part, 0)
        mad = np.maximum(1.4826 * np.median(np.abs(part - med), 0), 1.0)
        hand[sessions == name] = (part - med) / mad
    got = grasp_features(torch.from_numpy(x), "per_session_robust", sessions)
    np.testing.assert_allclose(got.numpy(), hand, rtol=0, atol=1e-4)
    # a session's own statistics given as its calibration: the same features
    b = torch.from_numpy(x[20:])
    calibrated = grasp_features(b, "per_session_robust", calibration=robust_session_stats(b))
    torch.testing.assert_close(calibrated, got[20:])
    # ..._grasp_robust: then every grasp's finger over its 24 electrodes
    both = grasp_features(torch.from_numpy(x), "per_session_grasp_robust", sessions).numpy()
    per_grasp = (hand - hand.mean(1, keepdims=True)) / np.maximum(hand.std(1, keepdims=True), 1e-3)
    np.testing.assert_allclose(both, per_grasp, rtol=0, atol=1e-4)
    # the served params of a robust model are its statistic, not the mean and SD
    params = calibration_params(x[:20], scaling="per_session_robust")
    assert params["session_mean"][0] == np.median(x[:20, 0, 0])
    assert params["session_grasps"] == 20


def test_a_slip_heavy_calibration_moves_the_robust_statistics_less_than_mean_and_sd():
    rng = np.random.default_rng(0)
    stable = rng.normal(1000.0, 10.0, (90, 24, 3))
    slips = rng.normal(1300.0, 10.0, (60, 24, 3))  # slips read 300 counts higher
    usual = torch.from_numpy(np.concatenate([stable[:90], slips[:10]]))  # 10 % slips
    heavy = torch.from_numpy(np.concatenate([stable[:60], slips[:40]]))  # 40 % slips
    moved = {}
    for name, stats in (("mean_sd", session_stats), ("robust", robust_session_stats)):
        (loc0, sc0), (loc1, sc1) = stats(usual), stats(heavy)
        moved[name] = (float((loc1 - loc0).abs().mean()), float((sc1 - sc0).abs().mean()))
    # mean: + (0.4 - 0.1) * 300 = 90 counts; median: a few counts within the stable cluster
    assert moved["mean_sd"][0] == pytest.approx(90.0, abs=3.0)
    assert moved["robust"][0] < 10.0
    assert moved["robust"][1] < moved["mean_sd"][1] / 3  # SD 90 -> 147; MAD scale far less


# --- the study -----------------------------------------------------------------------------


def synthetic_sessions(n: int = 120) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:
    """Three sessions, each with its own baseline offset; a slip reads 20 counts higher on the
    first finger's first 12 electrodes than its session's stable grasps (noise SD 10)."""
    rng = np.random.default_rng(3)
    readings, labels, names = [], [], []
    for name, offset in (("s0", 0.0), ("s1", 400.0), ("s2", -300.0)):
        y = np.tile([0, 1], n // 2)
        x = rng.normal(2000.0 + offset, 10.0, (n, 24, 3))
        x[y == 1, :12, 0] += 20.0
        readings.append(x)
        labels.append(y)
        names += [name] * n
    return torch.from_numpy(np.concatenate(readings)), np.concatenate(labels), np.array(names)


@pytest.fixture(scope="module")
def logreg_sessions():
    readings, labels, names = synthetic_sessions()
    folds = cv_folds(labels, 1, 5, 0, method="session", groups=np.arange(len(labels)),
                     sessions=names)  # fmt: skip
    held = classical_held_out(
        "logreg", {"C": 1.0}, "per_session", 0, readings, labels, names, folds, trees=10
    )
    return held, readings, labels, names


def test_each_held_out_session_is_calibrated_by_its_own_grasps(logreg_sessions):
    held, readings, labels, names = logreg_sessions
    assert sorted(s.name for s in held) == ["s0", "s1", "s2"]
    for s in held:
        np.testing.assert_array_equal(s.labels, labels[names == s.name])
        assert s.accuracy(None) > 0.95  # the whole file: its offset removed
    # a calibration from another session (its offset 300-700 counts away): chance or worse
    s0 = next(s for s in held if s.name == "s0")
    other = session_stats(readings[torch.from_numpy(names == "s1")])
    assert (s0.predict(s0.readings, other) == s0.labels).mean() <= 0.6


def test_size_rows_draw_each_size_several_times_reproducibly(logreg_sessions):
    held = logreg_sessions[0]
    rows = size_rows("logreg", held, [5, 20, "all"], draws=4, seed=7)
    assert len(rows) == 3 * (4 + 4 + 1)
    assert {r["n"] for r in rows} == {"5", "20", "all"}
    assert rows == size_rows("logreg", held, [5, 20, "all"], draws=4, seed=7)
    whole = [r for r in rows if r["n"] == "all"]
    assert [r["slip_fraction"] for r in whole] == [0.5] * 3 and all(r["draw"] == 0 for r in whole)
    for n in ("5", "20"):
        fractions = [r["slip_fraction"] for r in rows if r["n"] == n]
        assert all(f * int(n) == round(f * int(n)) for f in fractions)  # shares of n grasps
    summary = minimum_calibration(rows)
    assert summary["by_model"]["logreg"]["full"] == np.mean([r["acc"] for r in whole])
    with pytest.raises(ValueError, match=r"calibration size 1: expected 'all' or an integer"):
        size_rows("logreg", held, [1], draws=1, seed=0)
    with pytest.raises(ValueError, match=r"in 2\.\.120 \(the grasps of session s"):
        size_rows("logreg", held, [121], draws=1, seed=0)


def test_a_slip_heavy_or_slip_poor_calibration_costs_accuracy(logreg_sessions):
    """Slips read 20 counts higher on 12 electrodes: a calibration of 90 % slips puts the
    session's mean 0.4 x 20 = 8 counts above a balanced one's there (and its SD 14.1 -> 11.7),
    so a slip standardises to 0.17 instead of 0.71 SDs above the mean, within the noise (0.85
    SDs per electrode): about a quarter of the slips look stable (10 % slips: stable grasps
    look like slips)."""
    held = logreg_sessions[0]
    rows = mix_rows("logreg", held, 40, [0.1, 0.5, 0.9], draws=3, seed=1)
    assert len(rows) == 3 * 3 * 3 and {r["n"] for r in rows} == {"40"}
    assert {r["slip_fraction"] for r in rows} == {0.1, 0.5, 0.9}  # the files have enough of both
    acc = {s["slip_target"]: s["acc"] for s in mix_summary(rows)}
    assert acc[0.5] > 0.95
    assert acc[0.9] < acc[0.5] - 0.1 and acc[0.1] < acc[0.5] - 0.1
    assert [s["draws"] for s in mix_summary(rows)] == [9, 9, 9]


def test_a_scarce_class_gives_what_it_has_and_the_share_achieved_is_recorded():
    labels = np.array([1] * 5 + [0] * 95)
    rng = np.random.default_rng(0)
    pick = mix_pick(labels, 50, 0.5, rng)
    assert len(pick) == len(np.unique(pick)) == 50
    assert labels[pick].sum() == 5  # every slip, 45 stable grasps
    pick = mix_pick(1 - labels, 50, 0.1, rng)  # 95 slips, 5 stable: 45 slips, not 5
    assert (1 - labels)[pick].sum() == 45
    assert labels[mix_pick(labels, 50, 0.0, rng)].sum() == 0
    with pytest.raises(ValueError, match=r"expected a share in \[0, 1\]"):
        mix_pick(labels, 50, 1.5, rng)
    with pytest.raises(ValueError, match=r"integer in 2\.\.100"):
        mix_pick(labels, 101, 0.5, rng)


def tiny_stack(scaling: str, members: int = 3) -> FittedMembers:
    """An untrained GCN stack (random weights) as fit_members returns one."""
    from tactilegcn.models.stacked_gcn import StackedDenseGCN

    torch.manual_seed(0)
    model = StackedDenseGCN(members, in_channels=3, widths=(8,), num_nodes=24)
    scale = Scaler(torch.zeros(members, 1, 1, 3), torch.ones(members, 1, 1, 3))
    history = SimpleNamespace(val_acc=torch.zeros(1, members))
    return FittedMembers(model, history, torch.eye(24), scale, 0.0, scaling)


def test_a_gcn_stacks_fold_models_each_predict_their_own_held_out_file():
    readings, labels, names = synthetic_sessions(20)
    folds = cv_folds(labels, 1, 5, 0, method="session", groups=np.arange(len(labels)),
                     sessions=names)  # fmt: skip
    fitted = tiny_stack("per_session_grasp")
    held = gcn_held_out(fitted, readings, labels, names, folds)
    for j, (s, f) in enumerate(zip(held, folds, strict=True)):
        assert [s.name] == list(np.unique(names[f.val_idx]))
        pick = np.arange(0, 20, 2)
        stats = session_stats(readings[f.val_idx][pick])  # mean and SD: the scaling's statistic
        want = fitted.log_proba(readings[f.val_idx], calibration=stats)[j].argmax(-1).numpy()
        assert s.accuracy(pick) == (want == labels[f.val_idx]).mean()
    with pytest.raises(ValueError, match="not a per-session scaling"):
        gcn_held_out(tiny_stack("zscore"), readings, labels, names, folds)
    with pytest.raises(ValueError, match="leave-one-session-out folds"):
        random = cv_folds(labels, 1, 3, 0, method="random")
        gcn_held_out(fitted, readings, labels, names, random)


# --- the derived minimum -------------------------------------------------------------------


def rows_of(model: str, means: dict[str, list[float]]) -> list[dict]:
    return [
        {"model": model, "session": f"s{i}", "n": n, "draw": 0, "acc": a}
        for n, accs in means.items()
        for i, a in enumerate(accs)
    ]


def test_the_minimum_is_the_smallest_size_from_which_on_accuracy_is_within_a_point():
    a = rows_of("a", {"all": [0.80, 0.80], "5": [0.70, 0.70], "10": [0.79, 0.80], "20": [0.8, 0.8]})
    # b: 5 within a point, 10 not (a dip), 20 within again: the minimum is 20, not 5
    b = rows_of("b", {"all": [0.9, 0.9], "5": [0.9, 0.89], "10": [0.85, 0.85], "20": [0.9, 0.9]})
    got = minimum_calibration(a + b)
    assert got["by_model"]["a"] == {
        "full": 0.80, "by_n": {"5": 0.70, "10": pytest.approx(0.795), "20": 0.8}, "minimum": 10,
    }  # fmt: skip
    assert got["by_model"]["b"]["minimum"] == 20
    assert got["minimum"] == 20 and got["tolerance"] == 0.01
    assert minimum_calibration(a)["minimum"] == 10
    loose = minimum_calibration(a + b, tolerance=0.06)
    assert (loose["by_model"]["b"]["minimum"], loose["minimum"]) == (5, 10)
    # better than the whole file is within too; exactly a point below counts as within
    within = minimum_calibration(rows_of("c", {"all": [0.8], "5": [0.79], "9": [0.9]}))
    assert within["minimum"] == 5
    with pytest.raises(ValueError, match="model d: no measured calibration size is within"):
        minimum_calibration(rows_of("d", {"all": [0.9], "5": [0.7], "50": [0.88]}))
    with pytest.raises(ValueError, match="model e: no 'all' calibration row"):
        minimum_calibration(rows_of("e", {"5": [0.7]}))


# --- a served model's own minimum ----------------------------------------------------------


def readings_of(n: int) -> np.ndarray:
    return np.random.default_rng(5).integers(1500, 2500, (n, 24, 3))


def test_a_model_saves_its_minimum_and_refuses_a_smaller_calibration():
    fitted = tiny_stack("per_session_grasp")
    payload = bundle_payload(fitted, SimpleNamespace(depth=1), min_calibration=25)
    assert payload["min_calibration"] == 25
    assert bundle_payload(fitted, SimpleNamespace(depth=1))["min_calibration"] == 10
    for bad in (1, 2.5, "20", True):
        with pytest.raises(ValueError, match="min_calibration: expected an integer >= 2"):
            bundle_payload(fitted, SimpleNamespace(depth=1), min_calibration=bad)
    predictor = Predictor(payload)
    one = {c: 2000 for c in COLUMNS}
    with pytest.raises(InputError, match="calibration needs at least 25 grasps, got 20"):
        predictor.calibration_params(readings_of(20))
    enough = predictor.calibration_params(readings_of(25))
    assert enough["session_grasps"] == 25 and predictor.predict_readings(one, enough).shape == (1,)
    twenty = calibration_params(readings_of(20))  # the default minimum (10) lets 20 through
    with pytest.raises(
        InputError,
        match="params session_grasps: a session's calibration needs at least 25 grasps for "
        "this model, got 20",
    ):
        predictor.predict_readings(one, twenty)
    uncounted = {k: v for k, v in twenty.items() if k != "session_grasps"}
    with pytest.raises(InputError, match="params session_grasps: missing .* at least 25"):
        predictor.predict_readings(one, uncounted)
    for bad in ([20], "x", 12.5, -3):
        with pytest.raises(InputError, match="params session_grasps: expected a number of grasps"):
            predictor.predict_readings(one, {**twenty, "session_grasps": bad})
    with pytest.raises(InputError) as err:
        predictor.predict_readings(one)
    assert str(err.value) == missing_calibration("per_session_grasp", 25)
    assert "from at least 25 grasps of the input's session" in str(err.value)
    # a payload saved before the minimum existed: the default, and the count not required
    old = Predictor(random_payload("per_session_grasp"))
    assert old.min_calibration == 10
    assert old.predict_readings(one, uncounted).shape == (1,)
    with pytest.raises(InputError, match="needs at least 10 grasps for this model, got 9"):
        old.predict_readings(one, {**uncounted, "session_grasps": 9})


@pytest.fixture(scope="module")
def strict_model(tmp_path_factory) -> Path:
    """A per-session pyfunc model (untrained) whose payload asks for 15 calibration grasps."""
    root = tmp_path_factory.mktemp("strict")
    torch.save({**random_payload("per_session_grasp"), "min_calibration": 15}, root / BUNDLE)
    mlflow.pyfunc.save_model(
        str(root / "model"),
        python_model=_python_model_class()(),
        artifacts={"bundle": str(root / BUNDLE)},
        signature=signature(),
        pip_requirements=[],
    )
    return root / "model"


def test_calibrate_and_predict_enforce_the_models_minimum(strict_model, raw_dir, tmp_path):
    frame = pd.read_csv(raw_dir / "bts3v2_palm_45_test.csv")
    frame.head(12).to_csv(tmp_path / "twelve.csv", index=False)
    frame.head(15).to_csv(tmp_path / "fifteen.csv", index=False)
    out = tmp_path / "params.json"
    with pytest.raises(InputError, match="twelve.csv: a session's calibration needs at least 15 "):
        calibrate_csv(str(tmp_path / "twelve.csv"), str(out), str(strict_model))
    assert not out.exists()
    # (without a model calibrate takes the registered champion's minimum: test_calibrate_champion)
    assert calibrate_csv(str(tmp_path / "fifteen.csv"), str(out), str(strict_model)) == 15
    params = json.loads(out.read_text())
    assert params["session_grasps"] == 15
    assert params["session_mean"][0] == frame["ff_biotac_1"].head(15).mean()
    pred = tmp_path / "p.csv"
    for calibrate in (str(tmp_path / "twelve.csv"), None):  # --calibrate, or the input itself
        with pytest.raises(InputError, match="needs at least 15 grasps, got 12"):
            predict_csv(str(strict_model), str(tmp_path / "twelve.csv"), str(pred), calibrate)
        assert not pred.exists()
    predict_csv(str(strict_model), str(tmp_path / "twelve.csv"), str(pred),
                str(tmp_path / "fifteen.csv"))  # fmt: skip
    # the pyfunc model: params of 15 grasps answer one grasp; of 12 (counted) are refused
    model = mlflow.pyfunc.load_model(str(strict_model))
    one = frame[list(COLUMNS)].head(1)
    want = pd.read_csv(pred)["p_slip"].iloc[0]
    assert model.predict(one, params=params)["p_slip"].iloc[0] == pytest.approx(want, abs=1e-6)
    twelve = calibration_params(frame[list(COLUMNS)].head(12).to_numpy().reshape(12, 3, 24)
                                .transpose(0, 2, 1).copy())  # fmt: skip
    with pytest.raises(InputError, match="at least 15 grasps for this model, got 12"):
        model.predict(one, params=twelve)
