"""The stereo model that measurement works on (what a calibration file describes).

Each camera is a pinhole with Brown distortion; behind a flat port (``port`` set) its rays are
refracted at both faces of the port glass into water, so the camera is no longer central (its rays
do not meet in one point) and measurement traces the exact rays (``backend.stereo.refraction``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class FlatPort:
    """A flat port window in front of one camera, perpendicular to its optical axis.

    Attributes:
        distance_m: optical centre to the inner face of the glass, along the axis, metres.
        thickness_m: thickness of the glass, metres.
        n_glass: refractive index of the glass.
        n_water: refractive index of the water outside.
    """

    distance_m: float
    thickness_m: float
    n_glass: float
    n_water: float


@dataclass(frozen=True)
class CameraIntrinsics:
    """One pinhole camera with Brown distortion (OpenCV model).

    Attributes:
        K: 3x3 camera matrix, pixels (nested tuples, so the model is hashable).
        dist: distortion coefficients in OpenCV order (k1, k2, p1, p2, k3, ...), 5 or more.
        rms_px: reprojection RMS of the calibration that produced it, pixels.
        port: the flat port the camera looks through into water, or None (a pinhole camera whose
            K and dist already describe the medium).
    """

    K: Matrix
    dist: tuple[float, ...]
    rms_px: float
    port: FlatPort | None = None

    @property
    def K_array(self) -> np.ndarray:  # noqa: N802 (K is the standard name)
        """(3, 3) float64 camera matrix, pixels."""
        return np.array(self.K, dtype=np.float64)

    @property
    def dist_array(self) -> np.ndarray:
        """(N,) float64 distortion coefficients, OpenCV order."""
        return np.array(self.dist, dtype=np.float64)


@dataclass(frozen=True)
class StereoModel:
    """A calibrated pinhole stereo pair; the rig frame is the left camera's frame.

    Equal content means equal hash, so caches (rectification maps) are keyed by the content.

    Attributes:
        image_size: (width, height) pixels of both cameras.
        left: left camera intrinsics.
        right: right camera intrinsics.
        R_right_left: 3x3 rotation, maps left-camera coordinates to right-camera coordinates.
        T_right_left: (3,) translation, metres: ``X_right = R_right_left @ X_left + T_right_left``.
        medium: "air" or "water" (what the calibration is for).
    """

    image_size: tuple[int, int]
    left: CameraIntrinsics
    right: CameraIntrinsics
    R_right_left: Matrix
    T_right_left: tuple[float, float, float]
    medium: str

    @property
    def refractive(self) -> bool:
        """Whether the cameras look through flat ports (exact refracted rays, not a pinhole)."""
        return self.left.port is not None

    @property
    def baseline_m(self) -> float:
        """Distance between the two optical centres, metres."""
        return float(np.linalg.norm(self.T_right_left))
