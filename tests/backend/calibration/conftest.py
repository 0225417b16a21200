"""Fixtures of the calibration tests: the OpenCV sample's detections and simulated rig captures.

The simulated captures are rendered once per session (half size; 20 pairs in air, 12 in water)
into a temporary folder. The board is 9x6 inner corners of 72 mm squares (a 10x7 board of the
tank's larger kind): at the simulator's 0.6-2.5 m the 34 mm board covers too little of the image
to pin the focal length down to 0.2% (its own 1-sigma focal uncertainty is ~0.2% at half size).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from backend.calibration import ChessBoard, DetectionSettings, PairDetection, detect_pairs
from hw.cameras import find_pairs
from hw.sim import Board, capture

SIM_AIR_PAIRS = 20
SIM_WATER_PAIRS = 12
SIM_SCALE = 0.5
SIM_SQUARE_M = 0.072
OPENCV_BOARD = ChessBoard(9, 6, 1.0)
SIM_BOARD = ChessBoard(9, 6, SIM_SQUARE_M)


def detect(folder: Path, board: ChessBoard, window: int = 5) -> list[PairDetection]:
    """Detections of every pair of ``folder`` (no cache)."""
    settings = DetectionSettings(subpix_window=window)
    return detect_pairs(find_pairs(folder), board, settings=settings).pairs


@pytest.fixture(scope="session")
def opencv_detections(opencv_pairs: Path) -> list[PairDetection]:
    """The OpenCV sample's detections with the reference 5x5 refinement window."""
    return detect(opencv_pairs, OPENCV_BOARD)


def _render(folder: Path, medium: str, pairs: int) -> tuple[Path, dict[str, Any]]:
    capture(
        folder,
        pairs=pairs,
        medium=medium,
        seed=1,
        image_scale=SIM_SCALE,
        board=Board(cols=9, rows=6, square_m=SIM_SQUARE_M, margin_m=SIM_SQUARE_M),
    )
    return folder, json.loads((folder / "truth.json").read_text())


@pytest.fixture(scope="session")
def sim_air(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """(pairs folder, truth) of the simulated rig in air."""
    return _render(tmp_path_factory.mktemp("sim_air"), "air", SIM_AIR_PAIRS)


@pytest.fixture(scope="session")
def sim_water(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """(pairs folder, truth) of the simulated rig in water."""
    return _render(tmp_path_factory.mktemp("sim_water"), "water", SIM_WATER_PAIRS)
