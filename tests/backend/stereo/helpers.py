"""Helpers of the stereo tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np


def calibration_from_truth(truth: dict[str, Any]) -> dict[str, Any]:
    """The exact pinhole stereo calibration file of a simulated rig in air, from its truth."""
    cameras = {
        side: {"K": truth[side]["K"], "dist": truth[side]["dist"], "rms_px": 0.0}
        for side in ("left", "right")
    }
    return {
        "kind": "stereo",
        "model": "pinhole",
        "medium": truth["medium"],
        "image_size": truth["left"]["image_size"],
        **cameras,
        "R": truth["R"],
        "T": truth["T"],
    }


def read_image(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """The image at ``path``; fails the test when it cannot be read."""
    image = cv2.imread(str(path), flags)
    assert image is not None, f"cannot read {path}"
    return np.asarray(image)
