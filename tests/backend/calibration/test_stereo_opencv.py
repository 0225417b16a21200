"""Stereo calibration of OpenCV's real sample against the reference numbers of shared/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from backend.calibration import (
    CalibrationError,
    Detection,
    PairDetection,
    SolveSettings,
    StereoCalibration,
    calibrate_stereo,
)
from tests.backend.calibration.conftest import OPENCV_BOARD, detect


@pytest.fixture(scope="module")
def calibration(opencv_detections: list[PairDetection]) -> StereoCalibration:
    return calibrate_stereo(opencv_detections, OPENCV_BOARD)


def test_reference_numbers(calibration: StereoCalibration) -> None:
    # plain OpenCV: stereo 0.217 px, cameras 0.196 / 0.207, baseline 3.328, mean |dy| 0.136 px
    assert calibration.rms_px <= 0.217
    # the per-camera references are rounded to 3 decimals: compare at that precision
    assert round(calibration.left.rms_px, 3) <= 0.196
    assert round(calibration.right.rms_px, 3) <= 0.207
    assert calibration.baseline == pytest.approx(3.328, rel=0.005)
    assert calibration.epipolar_mean_abs_px <= 0.136
    assert calibration.epipolar_rms_px >= calibration.epipolar_mean_abs_px
    assert calibration.views_rejected == ()
    assert len(calibration.views_used) == 13
    assert set(calibration.per_view_rms_px) == {f"{k:02d}" for k in range(1, 15) if k != 10}


def test_extrinsics_follow_opencv(calibration: StereoCalibration) -> None:
    # the right camera sits at +x of the left: in the left frame its centre is -R^T T
    centre_right = -calibration.R_right_left.T @ calibration.T_right_left
    assert centre_right[0] > 3.0
    assert np.allclose(calibration.R_right_left @ calibration.R_right_left.T, np.eye(3))


def test_11x11_window_rejects_pair_02(opencv_pairs: Path) -> None:
    result = calibrate_stereo(detect(opencv_pairs, OPENCV_BOARD, window=11), OPENCV_BOARD)
    assert result.views_rejected == ("02",)
    assert result.rejections[0].rms_px == pytest.approx(1.2, abs=0.1)
    assert result.rejections[0].rms_px > result.rejections[0].threshold_px
    assert "02" not in result.per_view_rms_px
    kept = calibrate_stereo(
        detect(opencv_pairs, OPENCV_BOARD, window=11),
        OPENCV_BOARD,
        settings=SolveSettings(reject_outliers=False),
    )
    assert kept.per_view_rms_px["02"] == pytest.approx(1.2, abs=0.1)
    assert kept.rms_px > result.rms_px


def test_fix_k3_holds_k3_at_zero_and_says_so(
    opencv_detections: list[PairDetection], calibration: StereoCalibration
) -> None:
    held = calibrate_stereo(
        opencv_detections, OPENCV_BOARD, settings=SolveSettings.for_views(fix_k3=True)
    )
    assert held.left.dist[4] == 0.0 and held.right.dist[4] == 0.0
    assert calibration.left.dist[4] != 0.0  # free, it is fitted
    assert held.provenance["solve"]["fixed_intrinsics"] == ["k3"]
    assert calibration.provenance["solve"]["fixed_intrinsics"] == []
    # a held k3 is known: no uncertainty of its own, and one free term fewer to explain the views
    assert held.uncertainty.left_std["k3"] == 0.0 < calibration.uncertainty.left_std["k3"]
    assert calibration.rms_px <= held.rms_px < calibration.rms_px * 1.2
    assert held.baseline == pytest.approx(calibration.baseline, rel=0.01)


def test_coverage_and_uncertainty_reported(calibration: StereoCalibration) -> None:
    for cov in calibration.coverage.values():
        assert all(0.0 <= v <= 1.0 for v in (cov.x, cov.y, cov.size, cov.skew))
        assert set(cov.low) <= {"x", "y", "size", "skew"}
    unc = calibration.uncertainty
    assert 0 < unc.left_std["fx"] < 5 and 0 < unc.baseline_std < 0.05
    assert [r.distance for r in unc.range_error] == [0.5, 1.0, 2.0, 3.0, 5.0]
    # distances in squares: up to 2 the mid point is outside the images (the parallel-camera
    # terms); at 3 it is near their edge, where the distortion is least known, so above 5's
    assert all(0 < r.sigma < 0.01 and r.percent > 0 for r in unc.range_error)


def test_json_round_trip(calibration: StereoCalibration) -> None:
    text = calibration.to_json()
    again = StereoCalibration.from_json(text)
    assert again.to_json() == text
    assert np.array_equal(again.left.K, calibration.left.K)
    assert np.array_equal(again.rectification.Q, calibration.rectification.Q)
    data = calibration.to_dict()
    assert data["kind"] == "stereo" and data["model"] == "pinhole" and data["medium"] == "air"
    assert data["views_used"] == 13 and data["baseline_m"] == pytest.approx(3.328, rel=0.005)


def test_wrong_kind_is_refused(calibration: StereoCalibration) -> None:
    data = calibration.to_dict()
    data["kind"] = "verged"
    with pytest.raises(ValueError, match="not a stereo calibration"):
        StereoCalibration.from_dict(data)
    with pytest.raises(ValueError, match="malformed"):
        StereoCalibration.from_json('{"kind": "stereo", "model": "pinhole"}')


def test_too_few_views(opencv_detections: list[PairDetection]) -> None:
    with pytest.raises(CalibrationError, match="need 3"):
        calibrate_stereo(opencv_detections[:2], OPENCV_BOARD)
    blind = [
        PairDetection(p.name, p.left, Detection(p.name, (640, 480), None))
        for p in opencv_detections
    ]
    with pytest.raises(CalibrationError, match="found in no pair"):
        calibrate_stereo(blind, OPENCV_BOARD)
