"""Shared by the store tests: calibration documents built from known numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from calib_store.db import Store, open_store


def rotation(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """``Rz(roll) @ Ry(yaw) @ Rx(pitch)`` (radians), the ARCHITECTURE.md convention."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    Rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    return Rz @ Ry @ Rx


def stereo_doc(
    *,
    fx: float = 1625.0,
    baseline_m: float = 0.29,
    yaw: float = 0.0,
    medium: str = "air",
    k1: float = -0.12,
    rms_px: float = 0.2,
) -> dict[str, Any]:
    """A pinhole stereo calibration document (the ``calibrate stereo --out`` layout)."""
    K = [[fx, 0.0, 646.0], [0.0, fx, 482.0], [0.0, 0.0, 1.0]]
    camera = {"K": K, "dist": [k1, 0.05, 0.0, 0.0, 0.0], "rms_px": rms_px}
    return {
        "kind": "stereo",
        "model": "pinhole",
        "format_version": 1,
        "medium": medium,
        "image_size": [1292, 964],
        "left": dict(camera),
        "right": dict(camera),
        "R": rotation(yaw=yaw).tolist(),
        "T": [-baseline_m, 0.0, 0.0],
        "baseline_m": baseline_m,
        "rms_px": rms_px,
        "epipolar_rms_px": 0.1,
    }


def reopen(store: Store) -> Store:
    """A second, independent handle on the same store (as another process would open it)."""
    return open_store(store.data_dir, url=store.engine.url.render_as_string(hide_password=False))
