"""Fixtures of the stereo tests: one simulated tank scene in air and its exact calibration file."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.stereo import StereoModel, load_stereo_calibration
from hw.sim import capture
from tests.backend.stereo.helpers import calibration_from_truth, read_image

SCENE_SCALE = 0.5
"""Half size (646x482): the tank scene renders in a few seconds and the claims still hold."""


@dataclass(frozen=True)
class Scene:
    """A rendered tank scene pair with its truth and the true calibration written as a file."""

    folder: Path
    truth: dict[str, Any]
    calib_path: Path
    model: StereoModel
    left_path: Path
    right_path: Path
    left: np.ndarray
    right: np.ndarray

    @property
    def objects(self) -> list[dict[str, Any]]:
        """The truth's objects of the (only) view, left camera frame."""
        return self.truth["views"][0]["objects"]


@pytest.fixture(scope="session")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    """The tank scene in air at verge 0, half size, rendered once per session."""
    folder = tmp_path_factory.mktemp("tank_scene")
    truth = capture(folder, target="scene", pairs=1, medium="air", image_scale=SCENE_SCALE)
    calib_path = folder / "calib.json"
    calib_path.write_text(json.dumps(calibration_from_truth(truth)), encoding="utf-8")
    view = truth["views"][0]
    left_path, right_path = folder / view["left"], folder / view["right"]
    return Scene(
        folder=folder,
        truth=truth,
        calib_path=calib_path,
        model=load_stereo_calibration(calib_path),
        left_path=left_path,
        right_path=right_path,
        left=read_image(left_path),
        right=read_image(right_path),
    )
