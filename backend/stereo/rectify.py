"""Rectification of a stereo model: OpenCV ``stereoRectify`` plus the remap tables, cached.

``alpha = 1`` keeps every raw pixel inside the rectified image (the black corners are the price),
so a pixel near the border of the raw image still has a rectified position and can be measured.
``CALIB_ZERO_DISPARITY`` gives both rectified cameras the same principal point, so a rectified
disparity ``d`` means depth ``Z = f B / d``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from backend.stereo.model import StereoModel

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
"""Iterations of the distortion inverse (OpenCV's default 5 leave ~1e-5 px near the corners)."""

CACHE_SIZE = 8
"""Rectifications kept (one per calibration / verge position in use); each is ~4 maps of w x h."""


@dataclass(frozen=True, eq=False)
class Rectification:
    """Rectifying rotations, projections and remap tables of one stereo model.

    Attributes:
        R1: (3, 3) maps left-camera coordinates into the rectified left frame.
        R2: (3, 3) maps right-camera coordinates into the rectified right frame.
        P1: (3, 4) projection of the rectified left camera, pixels.
        P2: (3, 4) projection of the rectified right camera; ``P2[0, 3] = -f B``.
        focal_px: rectified focal length ``f``, pixels.
        baseline_m: rectified baseline ``B``, metres.
        map_left: (h, w) float32 x and y remap tables of the left camera (read-only).
        map_right: the same for the right camera.
    """

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    focal_px: float
    baseline_m: float
    map_left: tuple[np.ndarray, np.ndarray]
    map_right: tuple[np.ndarray, np.ndarray]

    def rectify_left_points(self, pixels: np.ndarray, model: StereoModel) -> np.ndarray:
        """Raw left-image pixels to rectified left-image pixels.

        Args:
            pixels: (N, 2) float64 pixels of the raw left image.
            model: the stereo model this rectification was made from.

        Returns:
            (N, 2) float64 pixels of the rectified left image.
        """
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPointsIter(
            pts, model.left.K_array, model.left.dist_array, self.R1, self.P1, UNDISTORT_CRITERIA
        )
        return out.reshape(-1, 2)


def rectification(model: StereoModel) -> Rectification:
    """The rectification of ``model``, from a small LRU cache keyed by the model's content.

    The live pipeline calls this per frame; the maps are built once per calibration.

    Raises:
        ValueError: the pair is not a horizontal one with the right camera on the right.
    """
    return _cached_rectification(model)


@functools.lru_cache(maxsize=CACHE_SIZE)
def _cached_rectification(model: StereoModel) -> Rectification:
    K1, d1 = model.left.K_array, model.left.dist_array
    K2, d2 = model.right.K_array, model.right.dist_array
    R = np.array(model.R_right_left, dtype=np.float64)
    T = np.array(model.T_right_left, dtype=np.float64)
    size = model.image_size
    R1, R2, P1, P2, _Q, _roi1, _roi2 = cv2.stereoRectify(
        K1, d1, K2, d2, size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=1.0
    )
    maps = []
    for K, d, Rr, P in ((K1, d1, R1, P1), (K2, d2, R2, P2)):
        mx, my = cv2.initUndistortRectifyMap(K, d, Rr, P, size, cv2.CV_32FC1)
        mx.setflags(write=False)
        my.setflags(write=False)
        maps.append((mx, my))
    for a in (R1, R2, P1, P2):
        a.setflags(write=False)
    if P2[1, 3] != 0.0 or P2[0, 3] >= 0.0:
        raise ValueError(
            "the right camera must sit to the right of the left one (a horizontal pair, T along -x)"
        )
    return Rectification(
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        focal_px=float(P1[0, 0]),
        baseline_m=float(-P2[0, 3] / P2[0, 0]),
        map_left=(maps[0][0], maps[0][1]),
        map_right=(maps[1][0], maps[1][1]),
    )


def rectify_pair(
    model: StereoModel, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rectify a raw pair with the model's cached maps (linear interpolation, black outside).

    Args:
        model: the stereo model.
        left: (h, w) or (h, w, 3) raw left image, the model's image size.
        right: the raw right image, same shape.

    Returns:
        The rectified left and right images, same shapes and dtype.
    """
    rect = rectification(model)
    out = []
    for image, (mx, my) in ((left, rect.map_left), (right, rect.map_right)):
        out.append(cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT))
    return out[0], out[1]
