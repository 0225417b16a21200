"""Calibration documents for the rig tests: stereo versions with range-error figures, a model."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.result import CameraModel
from backend.calibration.verged import fit_verged_parameters
from tests.calib_store.store_docs import stereo_doc

YAW_PER_STEP_RAD = -math.radians(2 * 5.625)
"""The yaw of R_right_left per verge step (+ converged, so negative per step)."""


def stereo_at(
    steps: int, percents: dict[float, float], *, medium: str = "water", yaw_slop_deg: float = 0.0
) -> dict[str, Any]:
    """A stereo document made at verge ``steps`` with ``uncertainty.range_error`` (m -> %)."""
    doc = stereo_doc(medium=medium, yaw=steps * YAW_PER_STEP_RAD + math.radians(yaw_slop_deg))
    doc["uncertainty"] = {
        "range_error": [
            {"distance_m": z, "percent": p, "sigma_m": z * p / 100} for z, p in percents.items()
        ]
    }
    return doc


def verged_model_doc(positions: list[int], *, medium: str = "water") -> dict[str, Any]:
    """A verged model fitted at ``positions`` to yaws with a little slop (so its LOO is not 0)."""
    K = np.array([[1625.0, 0.0, 646.0], [0.0, 1625.0, 482.0], [0.0, 0.0, 1.0]])
    camera = CameraModel(K, np.array([-0.12, 0.05, 0.0, 0.0, 0.0]), 0.2)
    slop = np.radians([0.2, -0.2, 0.1, -0.1, 0.15, -0.15])[: len(positions)]
    calibrated = np.array(
        [
            [s * YAW_PER_STEP_RAD + e, 0.0, 0.0, -0.29, 0.0, 0.0]
            for s, e in zip(positions, slop, strict=True)
        ]
    )
    model = fit_verged_parameters(
        positions,
        calibrated,
        image_size=(1292, 964),
        medium=medium,
        board=ChessBoard(9, 6, 0.034),
        left=camera,
        right=camera,
    )
    return model.to_dict()
