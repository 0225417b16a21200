"""Helpers of the live tests: synthetic pairs, calibration documents, the simulated truth."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from tests.backend.stereo.helpers import calibration_from_truth


def texture(width: int, height: int, *, seed: int = 0, colour: bool = True) -> np.ndarray:
    """A random blob texture that block matchers lock on to: (h, w, 3) BGR or (h, w) uint8."""
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (height, width, 3 if colour else 1)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 1.5)
    blurred = blurred.reshape(height, width, -1)
    low, high = blurred.min(), blurred.max()
    image = np.rint(255 * (blurred - low) / (high - low)).astype(np.uint8)
    return image if colour else image[:, :, 0]


def shifted_pair(
    width: int, height: int, disparity: int, *, seed: int = 0, colour: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel textured plane: the left pixel x is the right pixel x - ``disparity``."""
    wide = texture(width + disparity, height, seed=seed, colour=colour)
    return wide[:, :width].copy(), wide[:, disparity:].copy()


def pinhole_doc(
    width: int, height: int, *, fx: float, baseline_m: float, medium: str = "air"
) -> dict[str, Any]:
    """An ideal parallel pinhole pair (no distortion, centred principal points)."""
    K = [[fx, 0.0, (width - 1) / 2], [0.0, fx, (height - 1) / 2], [0.0, 0.0, 1.0]]
    camera = {"K": K, "dist": [0.0] * 5, "rms_px": 0.0}
    return {
        "kind": "stereo",
        "model": "pinhole",
        "medium": medium,
        "image_size": [width, height],
        "left": dict(camera),
        "right": dict(camera),
        "R": np.eye(3).tolist(),
        "T": [-baseline_m, 0.0, 0.0],
    }


def water_doc_from_truth(truth: dict[str, Any]) -> dict[str, Any]:
    """The exact refractive calibration of a simulated rig in water, from its truth."""
    doc = calibration_from_truth(truth)
    rig = truth["rig"]
    port = {key: rig["port"][key] for key in ("distance_m", "thickness_m", "n_glass")}
    for side in ("left", "right"):
        doc[side]["port"] = {**port, "n_water": rig["n_water"]}
    doc["model"] = "refractive"
    return doc
