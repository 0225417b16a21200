"""Ground truth: the simulated rig in air and in water (rendered once per session)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration import (
    StereoCalibration,
    calibrate_stereo,
    water_air_focal_ratio,
)
from backend.calibration.uncertainty import rotation_angles
from tests.backend.calibration.conftest import SIM_BOARD, detect

pytestmark = pytest.mark.slow  # renders the captures (tens of seconds on 2 cores)


@pytest.fixture(scope="module")
def air(sim_air: tuple[Path, dict[str, Any]]) -> StereoCalibration:
    return calibrate_stereo(detect(sim_air[0], SIM_BOARD), SIM_BOARD, medium="air")


@pytest.fixture(scope="module")
def water(sim_water: tuple[Path, dict[str, Any]]) -> StereoCalibration:
    return calibrate_stereo(detect(sim_water[0], SIM_BOARD), SIM_BOARD, medium="water")


def test_air_against_truth(air: StereoCalibration, sim_air: tuple[Path, dict[str, Any]]) -> None:
    truth = sim_air[1]
    assert len(air.views_used) >= 20 and air.views_rejected == ()
    for side, model in (("left", air.left), ("right", air.right)):
        K = np.asarray(truth[side]["K"])
        assert model.K[0, 0] == pytest.approx(K[0, 0], rel=0.002)
        assert model.K[1, 1] == pytest.approx(K[1, 1], rel=0.002)
        assert model.K[:2, 2] == pytest.approx(K[:2, 2], abs=2.0)  # pixels at half size
    assert air.baseline == pytest.approx(truth["baseline_m"], rel=0.005)
    T = np.asarray(truth["T"])
    assert np.linalg.norm(air.T_right_left - T) < 0.001  # metres
    R = np.asarray(truth["R"])
    angle_error = np.subtract(rotation_angles(air.R_right_left), rotation_angles(R))
    yaw, pitch, roll = np.degrees(np.abs(angle_error))
    assert yaw < 0.02 and pitch < 0.1 and roll < 0.1  # pitch couples with the principal points
    assert air.rms_px < 0.2 and air.epipolar_mean_abs_px < 0.1


def test_air_uncertainty_covers_the_error(
    air: StereoCalibration, sim_air: tuple[Path, dict[str, Any]]
) -> None:
    truth, unc = sim_air[1], air.uncertainty
    fx_error = abs(air.left.K[0, 0] - truth["left"]["K"][0][0])
    assert fx_error < 4 * unc.left_std["fx"]
    assert abs(air.baseline - truth["baseline_m"]) < 4 * unc.baseline_std
    # range error under 1% from 1 to 3 m at 1 sigma
    assert all(r.percent < 1.0 for r in unc.range_error if 1.0 <= r.distance <= 3.0)


def test_water_focal_ratio(
    air: StereoCalibration, water: StereoCalibration, sim_water: tuple[Path, dict[str, Any]]
) -> None:
    n_water = sim_water[1]["rig"]["n_water"]
    for side in ("left", "right"):
        truth_fx = sim_water[1][side]["K"][0][0]
        assert getattr(water, side).K[0, 0] == pytest.approx(n_water * truth_fx, rel=0.03)
    ratio = water_air_focal_ratio(water, air)
    assert ratio.mean == pytest.approx(n_water, rel=0.03)
    assert math.isclose(ratio.mean, (ratio.left + ratio.right) / 2)
    assert water.medium == "water" and water.to_dict()["medium"] == "water"
    with pytest.raises(ValueError, match="water and an air"):
        water_air_focal_ratio(air, water)
