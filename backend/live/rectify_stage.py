"""Rectification stage: the maps of the calibration in use, cached per (calibration, image size).

A calibration made at one resolution serves frames of another with the same aspect ratio (a
camera streaming at half size): K is scaled as the simulator scales it, a pixel edge staying a
pixel edge (``c' = (c + 0.5) s - 0.5``, ``f' = f s``); distortion and ports are unchanged. The
maps are rebuilt only when the calibration key or the frame size changes.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.rectify import Rectification, rectification

ASPECT_TOLERANCE = 0.01
"""Largest relative difference of the two scale factors (x, y) a frame size may have."""


def scaled_model(model: StereoModel, size: tuple[int, int]) -> StereoModel:
    """The model for images of ``size`` (w, h) pixels: K scaled, everything else as it was.

    Raises:
        ValueError: the aspect ratio differs from the calibration's.
    """
    if tuple(size) == tuple(model.image_size):
        return model
    w, h = model.image_size
    sx, sy = size[0] / w, size[1] / h
    if abs(sx - sy) > ASPECT_TOLERANCE * max(sx, sy):
        raise ValueError(
            f"frames are {size[0]}x{size[1]}, the calibration {w}x{h}: another aspect ratio"
        )

    def scale(camera: CameraIntrinsics) -> CameraIntrinsics:
        K = np.array(camera.K, dtype=np.float64)
        K[0, 0] *= sx
        K[0, 1] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return dataclasses.replace(camera, K=tuple(tuple(float(v) for v in row) for row in K))

    return dataclasses.replace(
        model,
        image_size=(int(size[0]), int(size[1])),
        left=scale(model.left),
        right=scale(model.right),
    )


class RectifyCache:
    """The rectification in use; rebuilt when the calibration key or the frame size changes."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._key: tuple[str, tuple[int, int]] | None = None
        self._entry: tuple[StereoModel, Rectification] | None = None
        self.builds = 0
        """How many times the maps were built (a figure for tests and the status)."""

    def get(
        self, key: str, model: StereoModel, size: tuple[int, int]
    ) -> tuple[StereoModel, Rectification]:
        """The model scaled to ``size`` and its rectification.

        Args:
            key: the calibration's key (``LiveCalibration.key``): equal keys, equal models.
            model: the calibration.
            size: (w, h) of the frames, pixels.

        Raises:
            ValueError: another aspect ratio, or a model that does not rectify horizontally.
        """
        wanted = (key, (int(size[0]), int(size[1])))
        with self._lock:
            if self._key == wanted and self._entry is not None:
                return self._entry
            scaled = scaled_model(model, wanted[1])
            entry = (scaled, rectification(scaled))
            self._key, self._entry = wanted, entry
            self.builds += 1
            return entry
