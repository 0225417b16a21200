"""Is the stated uncertainty honest? Coverage against the simulator's truth (seeded, deterministic).

24 simulated sessions in air (half size, the 34 mm board, six views each as in the story test),
with the true corner pixels plus N(0, 0.2 px) noise: the scatter ``find_corners`` shows on the
rendered images (``bench/uncertainty_coverage.py``, whose rendered study this repeats in seconds).
An honest 1-sigma holds about 68% of the errors, 2 sigma 95%, and the RMS of error / sigma is 1.
Measured on these seeds: yaw 0.50 within 1 sigma, RMS 1.07; range at 1/2/3 m 0.67/0.71/0.54,
RMS 1.00/0.98/1.03. The bootstrap over views with the intrinsics fixed, before, held 21% of the
yaw errors on these seeds (RMS 8.7: a principal point's error moves the yaw) and overstated the
range error (RMS 0.68/0.52/0.57).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from backend.calibration.uncertainty import (
    free_intrinsics,
    range_test_points,
    triangulate_midpoints,
)
from bench.uncertainty_coverage import DISTANCES, Outcome, coverage, evaluate, synthetic_session

SEEDS = range(101, 125)
NOISE_PX = 0.2
VIEWS = 6


@pytest.fixture(scope="module")
def outcomes() -> list[Outcome]:
    return [evaluate(synthetic_session(seed, VIEWS, NOISE_PX), VIEWS) for seed in SEEDS]


def _rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


@pytest.mark.slow
def test_yaw_std_covers_the_yaw_error(outcomes: list[Outcome]) -> None:
    z = [o.yaw_z for o in outcomes]
    print(f"yaw: within 1 sigma {coverage(z):.2f}, 2 sigma {coverage(z, 2):.2f}, RMS {_rms(z):.2f}")
    assert 0.4 <= coverage(z) <= 0.9 and coverage(z, 2) >= 0.85
    assert 0.7 <= _rms(z) <= 1.4


@pytest.mark.slow
def test_range_sigma_covers_the_range_error(outcomes: list[Outcome]) -> None:
    for k, distance in enumerate(DISTANCES):
        z = [o.range_z[k] for o in outcomes]
        print(
            f"range {distance:g} m: within 1 sigma {coverage(z):.2f}, 2 sigma "
            f"{coverage(z, 2):.2f}, RMS {_rms(z):.2f}"
        )
        assert 0.4 <= coverage(z) <= 0.9 and coverage(z, 2) >= 0.85
        assert 0.7 <= _rms(z) <= 1.4
    for o in outcomes:
        assert list(o.range_sigma_m) == sorted(o.range_sigma_m)


def test_triangulation_inverts_the_projection() -> None:
    K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    dist = np.array([-0.12, 0.05, 0.001, -0.001, 0.0])
    R = cv2.Rodrigues(np.array([0.01, -0.03, 0.002]))[0]
    T = np.array([-0.29, 0.002, 0.004])
    points = range_test_points(R, T, (0.5, 1.0, 3.0))
    assert points[:, 2].tolist() == [0.5, 1.0, 3.0]
    left = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)[0].reshape(-1, 2)
    right = cv2.projectPoints(points, cv2.Rodrigues(R)[0], T, K, dist)[0].reshape(-1, 2)
    again = triangulate_midpoints((K, dist), (K, dist), R, T, left, right)
    assert again == pytest.approx(points, abs=1e-9)


def test_free_intrinsics_follow_the_flags() -> None:
    assert free_intrinsics(0) == tuple(range(9))
    assert free_intrinsics(cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_K3) == (
        0,
        1,
        4,
        5,
        6,
        7,
    )
    assert free_intrinsics(cv2.CALIB_ZERO_TANGENT_DIST, 8) == (0, 1, 2, 3, 4, 5, 8, 9, 10, 11)
