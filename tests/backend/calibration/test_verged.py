"""The verged model's math on synthetic data: angles, exact fit, cross-validation, extrapolation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from backend.calibration import ChessBoard, PairDetection, calibrate_stereo
from backend.calibration.result import CameraModel
from backend.calibration.uncertainty import rotation_angles
from backend.calibration.verged import (
    PARAMETERS,
    VergedError,
    VergedModel,
    compare,
    fit_verged,
    fit_verged_parameters,
    predicted_calibration,
    rotation_from_angles,
)
from backend.stereo.calib_file import stereo_model_from_dict
from tests.backend.calibration.conftest import OPENCV_BOARD

K = np.array([[812.5, 0.0, 322.75], [0.0, 812.5, 240.75], [0.0, 0.0, 1.0]])
CAMERA = CameraModel(K, np.array([-0.12, 0.05, 0.0, 0.0, 0.0]), 0.1)
BOARD = ChessBoard(9, 6, 0.072)
# (6, 3): yaw, pitch, roll (rad), Tx, Ty, Tz (m) as c0 + c1 S + c2 S^2
TRUE = np.array(
    [
        [0.002, 0.19, 0.004],
        [0.001, 0.0002, -0.00005],
        [-0.0015, 0.0001, 0.00003],
        [-0.29, -0.0015, 0.0008],
        [0.0005, 0.00002, 0.0],
        [0.0, 0.004, -0.0003],
    ]
)


def _params(steps: np.ndarray) -> np.ndarray:
    return np.stack([TRUE @ np.power(float(s), np.arange(3)) for s in steps])


def _fit(steps: list[int], params: np.ndarray) -> VergedModel:
    return fit_verged_parameters(
        steps, params, image_size=(646, 482), medium="air", board=BOARD, left=CAMERA, right=CAMERA
    )


def write_verged_model(path: Path) -> Path:
    """The model fitted to the exact parameters at S = -3..0, written to ``path`` (CLI tests)."""
    steps = [-3, -2, -1, 0]
    path.write_text(_fit(steps, _params(np.array(steps))).to_json(), encoding="utf-8")
    return path


def test_angles_round_trip() -> None:
    rng = np.random.default_rng(0)
    for yaw, pitch, roll in rng.uniform(-1.2, 1.2, (50, 3)):
        R = rotation_from_angles(yaw, pitch, roll)
        assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12) and np.linalg.det(R) > 0
        assert rotation_angles(R) == pytest.approx((yaw, pitch, roll), abs=1e-12)
    # the convention: yaw about y turns +z toward +x
    assert rotation_from_angles(0.1, 0.0, 0.0) @ [0, 0, 1] == pytest.approx(
        [math.sin(0.1), 0.0, math.cos(0.1)]
    )


def test_exact_fit_with_three_positions() -> None:
    steps = [-3, 0, -1]
    model = _fit(steps, _params(np.array(steps)))
    assert model.positions == (-3, -1, 0)
    assert model.coefficients == pytest.approx(TRUE, abs=1e-12)
    assert np.abs(model.residuals).max() < 1e-9
    p = model.predict(-2.5)
    want = _params(np.array([-2.5]))[0]
    assert rotation_angles(p.R_right_left) == pytest.approx(tuple(want[:3]), abs=1e-12)
    assert p.T_right_left == pytest.approx(want[3:], abs=1e-12) and not p.extrapolated
    # three positions: each fold fits a line through the other two
    assert [h.degree for h in model.cross_validation] == [1, 1, 1]
    assert [h.extrapolated for h in model.cross_validation] == [True, False, True]


def test_least_squares_and_cross_validation_with_known_noise() -> None:
    steps = np.arange(-4, 3)
    rng = np.random.default_rng(1)
    sigma_yaw, sigma_t = math.radians(0.05), 0.0005
    noise = np.zeros((len(steps), 6))
    noise[:, 0] = rng.normal(0.0, sigma_yaw, len(steps))
    noise[:, 3:] = rng.normal(0.0, sigma_t, (len(steps), 3))
    model = _fit(list(steps), _params(steps) + noise)
    assert model.coefficients == pytest.approx(TRUE, abs=5 * sigma_yaw)
    # residual RMS of a least-squares fit with 7 points and 3 coefficients: sigma sqrt(4/7)
    res = model.residuals
    assert float(np.sqrt(np.mean(res[:, 0] ** 2))) == pytest.approx(
        0.05 * math.sqrt(4 / 7), rel=0.6
    )
    folds = model.cross_validation
    assert [h.verge_steps for h in folds] == list(steps) and all(h.degree == 2 for h in folds)
    cv_yaw = np.array([h.comparison.angles_deg[0] for h in folds])
    # held-out errors are larger than the noise (the fit's own error adds), never absurd
    assert 0.05 < float(np.sqrt(np.mean(cv_yaw**2))) < 0.25
    inner = [h for h in folds if not h.extrapolated]
    assert len(inner) == 5 and folds[0].extrapolated and folds[-1].extrapolated
    data = model.to_dict()
    assert data["kind"] == "verged_model" and set(data["coefficients"]) == set(PARAMETERS)
    assert data["fit_residual_rms"]["yaw_deg"] == pytest.approx(
        float(np.sqrt(np.mean(res[:, 0] ** 2)))
    )
    again = VergedModel.from_json(model.to_json())
    assert again.coefficients == pytest.approx(model.coefficients, abs=1e-15)
    assert json.loads(again.to_json()) == json.loads(model.to_json())


def test_range_error_formulas() -> None:
    R = rotation_from_angles(0.1, 0.0, 0.0)
    T = np.array([-0.29, 0.0, 0.01])
    dyaw = math.radians(0.1)
    c = compare(rotation_from_angles(0.1 + dyaw, 0.0, 0.0), T * 1.01, R, T, distances=(1, 2, 3))
    B = float(np.linalg.norm(T))
    assert c.angles_deg[0] == pytest.approx(0.1) and c.baseline_mm == pytest.approx(10 * B)
    for r in c.range_error:
        assert r.from_yaw == pytest.approx(-(r.distance**2) / B * dyaw)
        assert r.from_baseline == pytest.approx(r.distance * 0.01)
        assert r.percent == pytest.approx(100 * abs(r.from_yaw + r.from_baseline) / r.distance)


def test_refuses_silent_extrapolation() -> None:
    model = _fit([-3, -2, -1, 0], _params(np.array([-3, -2, -1, 0])))
    with pytest.raises(VergedError, match=r"outside the calibrated range \[-3, 0\]"):
        model.predict(1)
    p = model.predict(1, allow_extrapolation=True)
    assert p.extrapolated
    with pytest.raises(VergedError, match="outside"):
        predicted_calibration(model, -3.5)
    data = predicted_calibration(model, 1, allow_extrapolation=True)
    assert (
        data["extrapolated"]
        and "extrapolated by the verged model at S=1" in (data["provenance"]["method"])
    )


def test_bad_positions() -> None:
    with pytest.raises(VergedError, match="3 or more"):
        _fit([-1, 0], _params(np.array([-1, 0])))
    with pytest.raises(VergedError, match=r"more than once: \[-1\]"):
        _fit([-1, 0, -1], _params(np.array([-1, 0, -1])))
    with pytest.raises(ValueError, match="not a verged model"):
        VergedModel.from_dict({"kind": "stereo"})


def test_predicted_calibration_is_read_by_measure() -> None:
    model = _fit([-3, -2, -1, 0], _params(np.array([-3, -2, -1, 0])))
    data = json.loads(json.dumps(predicted_calibration(model, -1.5), allow_nan=False))
    assert data["kind"] == "stereo" and not data["extrapolated"]
    assert data["provenance"]["method"].startswith("predicted by the verged model at S=-1.5")
    stereo = stereo_model_from_dict(data)
    assert np.asarray(stereo.T_right_left) == pytest.approx(data["T"])
    assert data["baseline_m"] == pytest.approx(np.linalg.norm(data["T"]))


def test_fixed_intrinsics_solve(opencv_detections: list[PairDetection]) -> None:
    """``calibrate_stereo(intrinsics=...)`` keeps them and finds the same extrinsics."""
    free = calibrate_stereo(opencv_detections, OPENCV_BOARD)
    fixed = calibrate_stereo(opencv_detections, OPENCV_BOARD, intrinsics=(free.left, free.right))
    assert np.array_equal(fixed.left.K, free.left.K) and np.array_equal(
        fixed.right.dist, free.right.dist
    )
    assert fixed.T_right_left == pytest.approx(free.T_right_left, abs=1e-6)
    assert fixed.R_right_left == pytest.approx(free.R_right_left, abs=1e-8)
    assert fixed.views_used == free.views_used and fixed.uncertainty.left_std["fx"] == 0.0
    assert fixed.per_view_rms_left_px.keys() == free.per_view_rms_left_px.keys()


def test_fit_verged_needs_shared_intrinsics(opencv_detections: list[PairDetection]) -> None:
    free = calibrate_stereo(opencv_detections, OPENCV_BOARD)
    other = calibrate_stereo(opencv_detections[:8], OPENCV_BOARD)
    with pytest.raises(VergedError, match="other intrinsics than position -1"):
        fit_verged([(-1, free), (0, free), (1, other)])
    model = fit_verged([(-1, free), (0, free), (1, free)])
    assert model.positions == (-1, 0, 1) and np.abs(model.coefficients[:, 1:]).max() < 1e-12
