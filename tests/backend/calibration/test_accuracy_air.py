"""Issue 3, "Simulated rig, in air, 20+ views": focal lengths within 0.2 %, baseline within 0.5 %,
range error under 1 % from 1 to 3.2 m, through the CLI.

The in-air calibration is ``vergecal calibrate stereo`` of the session's 20 air views
(``underwater_fixtures.py``; ``test_stereo_sim.py`` checks the same views through the library),
and the ranges are measured with ``check_ranges`` on the tank scene in air at the same rig state
(seed, verge 0). ``pytest -s`` prints the figures.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration.accuracy import check_ranges
from backend.stereo import load_stereo_calibration
from tests.backend.calibration.underwater_fixtures import RigState, rig_state

pytestmark = pytest.mark.slow  # shares the session's renders (about two minutes once)


@pytest.fixture(scope="module")
def state(
    sim_air: tuple[Path, dict[str, Any]],
    sim_water: tuple[Path, dict[str, Any]],
    tmp_path_factory: pytest.TempPathFactory,
) -> RigState:
    return rig_state(sim_air, sim_water, tmp_path_factory)


def test_focal_lengths_and_baseline(state: RigState) -> None:
    calib = json.loads(state.air_calib.read_text(encoding="utf-8"))
    truth = state.air.truth
    assert calib["medium"] == "air" and calib["views_used"] >= 20
    print()
    for side in ("left", "right"):
        K, K_true = np.array(calib[side]["K"]), np.array(truth[side]["K"])
        errors = 100 * (np.diag(K)[:2] - np.diag(K_true)[:2]) / np.diag(K_true)[:2]
        print(f"{side}: fx {errors[0]:+.3f} %, fy {errors[1]:+.3f} %")
        assert np.all(np.abs(errors) < 0.2), (side, errors)
    baseline_true = float(np.linalg.norm(truth["T"]))
    baseline_error = 100 * (calib["baseline_m"] - baseline_true) / baseline_true
    print(f"baseline {calib['baseline_m']:.5f} m ({baseline_error:+.3f} %)")
    assert abs(baseline_error) < 0.5


def test_range_error_under_one_percent(state: RigState) -> None:
    left, right = state.tank_air.images()
    checks = check_ranges(
        load_stereo_calibration(state.air_calib), left, right, state.tank_air.truth
    )
    print()
    for c in checks:
        error = "failed" if c.error_percent is None else f"{c.error_percent:+.2f} %"
        print(f"{c.name:10s} {c.where:6s} {c.true_range_m:.3f} m: {error} {c.note}")
    assert all(c.error_percent is not None for c in checks), [c.note for c in checks]
    ranges = [c.true_range_m for c in checks]
    assert min(ranges) < 1.15 and max(ranges) > 3.1  # covers 1 to 3.2 m
    worst = max(abs(c.error_percent) for c in checks if c.error_percent is not None)
    assert worst < 1.0, worst
