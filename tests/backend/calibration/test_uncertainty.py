"""The sensitivity formulas and the angle convention of the uncertainty module."""

from __future__ import annotations

import math

import numpy as np
import pytest

from backend.calibration.uncertainty import range_errors, rotation_angles


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw, pitch, roll) for f in (math.cos, math.sin))
    Rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return Rz @ Ry @ Rx


def test_rotation_angles_invert_the_convention() -> None:
    angles = (0.2, -0.05, 0.03)
    assert rotation_angles(_rotation(*angles)) == pytest.approx(angles, abs=1e-12)


def test_range_error_terms() -> None:
    (r,) = range_errors(0.3, 0.003, 1600.0, 8.0, 0.001, distances=(2.0,))
    assert r.from_baseline == pytest.approx(2.0 / 0.3 * 0.003)
    assert r.from_focal == pytest.approx(2.0 * 8.0 / 1600.0)
    assert r.from_yaw == pytest.approx(4.0 / 0.3 * 0.001)
    assert r.sigma == pytest.approx(math.hypot(r.from_baseline, r.from_focal, r.from_yaw))
    assert r.percent == pytest.approx(100 * r.sigma / 2.0)
