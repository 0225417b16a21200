"""Fixtures of the format tests: a real stereo calibration of OpenCV's chessboard sample."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest


@pytest.fixture(scope="session")
def real_calibration_file(opencv_pairs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``vergecal calibrate stereo`` of OpenCV's 13 sample pairs (9x6, square 1.0), run once."""
    out = tmp_path_factory.mktemp("real") / "stereo.json"
    argv = [sys.executable, "-m", "backend.cli.main", "calibrate", "stereo", str(opencv_pairs)]
    argv += ["--board", "9x6", "--square", "1.0", "--out", str(out)]
    subprocess.run(argv, check=True, capture_output=True, text=True)
    return out


@pytest.fixture
def real_calibration(real_calibration_file: Path) -> dict[str, Any]:
    """The calibration document (a fresh copy per test, so tests may change it)."""
    return json.loads(real_calibration_file.read_text(encoding="utf-8"))


@pytest.fixture
def no_k3_calibration(real_calibration: dict[str, Any]) -> dict[str, Any]:
    """The real calibration with k3 = 0 on both cameras (what Kalibr's radtan can hold)."""
    doc = copy.deepcopy(real_calibration)
    for side in ("left", "right"):
        doc[side]["dist"][4] = 0.0
    return doc


@pytest.fixture
def refractive_calibration(real_calibration: dict[str, Any]) -> dict[str, Any]:
    """The real calibration made a refractive one (flat ports in water)."""
    doc = copy.deepcopy(real_calibration)
    doc["model"], doc["medium"] = "refractive", "water"
    for side in ("left", "right"):
        doc[side]["port"] = {
            "distance_m": 0.03,
            "thickness_m": 0.008,
            "n_glass": 1.49,
            "n_water": 1.333,
        }
    return doc
