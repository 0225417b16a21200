"""The four ways to a water calibration, compared through the CLI on the simulated rig.

The files are those of ``underwater_fixtures.py`` (one rig state, half size): chessboard (``vergecal
calibrate stereo --medium water`` on the 12 water views), scale, maris (3 pipe pairs) and refractive
(``vergecal calibrate underwater``) from the in-air calibration of the 20 air views. Each is
measured with ``check_ranges`` on the tank scene in water (1.1 to 3.2 m, centre and edge of the
image). ``pytest -s`` prints the table (``bench/underwater_compare.py`` makes the same one through
the library, at any size).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from backend.calibration.accuracy import RangeCheck, check_ranges
from backend.stereo import load_stereo_calibration
from bench.underwater_compare import table
from tests.backend.calibration.underwater_fixtures import METHODS, RigState, rig_state

pytestmark = pytest.mark.slow  # shares the session's renders (about two minutes once)

ISSUE_BAR_PERCENT = 2.0
"""Issue 3: range error under 2 % at 1.125-3.125 m for the best method in water."""


@pytest.fixture(scope="module")
def results(
    sim_air: tuple[Path, dict[str, Any]],
    sim_water: tuple[Path, dict[str, Any]],
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, list[RangeCheck]]:
    state: RigState = rig_state(sim_air, sim_water, tmp_path_factory)
    left, right = state.tank.images()
    return {
        method: check_ranges(
            load_stereo_calibration(state.files[method]), left, right, state.tank.truth
        )
        for method in METHODS
    }


def _worst(checks: list[RangeCheck], where: str | None = None) -> float:
    """The largest |error| in percent (inf when a point failed to measure)."""
    errors = [
        math.inf if c.error_percent is None else abs(c.error_percent)
        for c in checks
        if where is None or c.where == where
    ]
    return max(errors)


def test_four_way_comparison(results: dict[str, list[RangeCheck]]) -> None:
    print("\n" + table(results))
    for method, checks in results.items():
        assert all(c.range_m is not None for c in checks), (method, [c.note for c in checks])
    ranges = [c.true_range_m for c in results["chessboard"]]
    assert min(ranges) < 1.15 and max(ranges) > 3.1  # the issue's 1.125 to 3.125 m
    assert {c.where for c in results["chessboard"]} == {"centre", "edge"}
    worst = {method: _worst(checks) for method, checks in results.items()}
    best = min(worst, key=worst.__getitem__)
    assert worst[best] < ISSUE_BAR_PERCENT, worst
    # refraction matters at the edge: a pinhole with n_water x focal errs most there
    assert worst["scale"] > worst["refractive"], worst
    assert _worst(results["scale"], "edge") > _worst(results["refractive"], "edge")
    assert _worst(results["scale"], "edge") > _worst(results["scale"], "centre")
