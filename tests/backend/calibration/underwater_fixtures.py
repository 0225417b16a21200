"""One rig state rendered once, calibrated four ways through the real ``vergecal`` console script.

Shared by ``test_underwater_cli.py``, ``test_underwater_compare.py`` and ``test_accuracy_air.py``.
The chessboard views are the session's ``sim_air`` (20 views) and ``sim_water`` (12 views) of
``conftest.py`` (seed 1, verge 0, half size, 9x6 corners of 72 mm), so they are rendered once for
these tests and ``test_stereo_sim.py`` together. On top of them, at the same rig state (same seed,
verge 0, so the mount's slop is the same in every capture): 3 pipe pairs in water (with their label
images ``masks/NAME.png``) and the tank scene in water and in air.

The calibration files come from subprocess runs of ``vergecal calibrate stereo`` (air, and water:
the chessboard method) and ``vergecal calibrate underwater --method scale|maris|refractive --out
FILE --json``; each run's completed process is kept for the tests to check.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.underwater_compare import METHODS
from hw.sim import capture
from tests.backend.calibration.conftest import SIM_SCALE, SIM_SQUARE_M
from tests.backend.cli_helpers import run_vergecal
from tests.backend.stereo.helpers import read_image

SEED = 1
"""The seed of ``conftest.py``'s chessboard captures: the same rig state for every capture."""

PIPE_PAIRS = 3

BOARD_ARGS = ("--board", "9x6", "--square", str(SIM_SQUARE_M))


def underwater(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    """``vergecal calibrate underwater ARGV...``."""
    return run_vergecal("calibrate", "underwater", *argv)


@dataclass(frozen=True)
class Capture:
    """A rendered capture: its pairs folder, truth and (for single-view scenes) the raw images."""

    folder: Path
    truth: dict[str, Any]

    def image_paths(self, view: int = 0) -> tuple[Path, Path]:
        """(left, right) raw image paths of one view."""
        entry = self.truth["views"][view]
        return self.folder / entry["left"], self.folder / entry["right"]

    def images(self, view: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) raw BGR images of one view, (h, w, 3) uint8."""
        left, right = self.image_paths(view)
        return read_image(left), read_image(right)


@dataclass(frozen=True)
class RigState:
    """Every capture of the one rig state, and the calibration runs made from them.

    Attributes:
        air: 20 chessboard views in air (``sim_air``).
        water: 12 chessboard views in water (``sim_water``).
        pipes: pipe pairs in water, with ``masks/NAME.png``.
        tank: the tank scene in water.
        tank_air: the tank scene in air.
        work: folder of the calibration files and corner caches.
        air_calib: ``vergecal calibrate stereo`` of the air views (``--out``).
        runs: method -> the completed ``--out FILE --json`` run (chessboard: ``calibrate stereo
            --medium water`` of the water views).
        files: method -> the calibration file that run wrote.
    """

    air: Capture
    water: Capture
    pipes: Capture
    tank: Capture
    tank_air: Capture
    work: Path
    air_calib: Path
    runs: dict[str, subprocess.CompletedProcess[str]]
    files: dict[str, Path]

    def json_of(self, method: str) -> dict[str, Any]:
        """The ``--json`` result printed by a method's run (fails the test if it failed)."""
        done = self.runs[method]
        assert done.returncode == 0, done.stderr
        data: dict[str, Any] = json.loads(done.stdout)
        return data


_STATES: dict[Path, RigState] = {}
"""Built once per session (keyed by the session's base temporary folder)."""


def _render(folder: Path, **job: Any) -> Capture:
    truth = capture(folder, seed=SEED, image_scale=SIM_SCALE, **job)
    return Capture(folder, truth)


def rig_state(
    sim_air: tuple[Path, dict[str, Any]],
    sim_water: tuple[Path, dict[str, Any]],
    tmp_path_factory: pytest.TempPathFactory,
) -> RigState:
    """The session's ``RigState`` (rendered and calibrated on the first call)."""
    key = tmp_path_factory.getbasetemp()
    if key in _STATES:
        return _STATES[key]
    state: dict[str, Any] = {
        "air": Capture(*sim_air),
        "water": Capture(*sim_water),
        "pipes": _render(
            tmp_path_factory.mktemp("uw_pipes"), target="pipes", pairs=PIPE_PAIRS, medium="water"
        ),
        "tank": _render(
            tmp_path_factory.mktemp("uw_tank"), target="scene", medium="water", pairs=1
        ),
        "tank_air": _render(
            tmp_path_factory.mktemp("uw_tank_air"), target="scene", medium="air", pairs=1
        ),
    }
    work = tmp_path_factory.mktemp("uw_calibrations")
    air_calib, runs, files = _calibrate_all(state, work)
    _STATES[key] = RigState(**state, work=work, air_calib=air_calib, runs=runs, files=files)
    return _STATES[key]


def _calibrate_all(
    state: dict[str, Any], work: Path
) -> tuple[Path, dict[str, subprocess.CompletedProcess[str]], dict[str, Path]]:
    air_calib = work / "air.json"
    air = run_vergecal(
        "calibrate", "stereo", state["air"].folder, *BOARD_ARGS, "--out", air_calib, "--json"
    )
    assert air.returncode == 0, air.stderr
    files = {method: work / f"{method}.json" for method in METHODS}
    pairs = {"maris": state["pipes"].folder, "refractive": state["water"].folder}
    runs = {
        "chessboard": run_vergecal(
            "calibrate",
            "stereo",
            state["water"].folder,
            *BOARD_ARGS,
            "--medium",
            "water",
            "--air",
            air_calib,
            "--out",
            files["chessboard"],
            "--json",
        )
    }
    for method in ("scale", "maris", "refractive"):
        extra: list[str | Path] = ["--pairs", pairs[method]] if method in pairs else []
        if method == "refractive":
            extra += ["--cache", work / "water_corners"]
        runs[method] = underwater(
            "--air", air_calib, "--method", method, *extra, "--out", files[method], "--json"
        )
    return air_calib, runs, files
