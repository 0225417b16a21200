"""Rectification of a stereo model: OpenCV ``stereoRectify`` plus the remap tables, cached.

``alpha = 1`` keeps every raw pixel inside the rectified image (the black corners are the price),
so a pixel near the border of the raw image still has a rectified position and can be measured.
``CALIB_ZERO_DISPARITY`` gives both rectified cameras the same principal point, so a rectified
disparity ``d`` means depth ``Z = f B / d``.

A refractive model (cameras behind flat ports) is rectified in the space of water directions: the
rectified image of a camera shows, at each pixel, what arrives along one direction in water, so
rows line up as for a pinhole pair whose centres are the optical centres. The rays themselves are
offset by the port (a few millimetres), so matched pixels are triangulated with their exact rays
(``backend.stereo.triangulate``), not with ``Z = f B / d``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.refraction import UNDISTORT_CRITERIA, air_directions, pixel_rays

BORDER_SAMPLES = 256
"""Samples along each side of a raw image that fix a refractive rectification's field of view."""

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
        if model.refractive:
            _, directions = pixel_rays(model.left, pts.reshape(-1, 2))
            return _project(self.R1 @ directions.T, self.P1)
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
    R = np.array(model.R_right_left, dtype=np.float64)
    T = np.array(model.T_right_left, dtype=np.float64)
    size = model.image_size
    cameras = (model.left, model.right)
    # R1, R2 depend on R and T only; P1, P2 are the pinhole pair's (alpha = 1)
    R1, R2, P1, P2, _Q, _roi1, _roi2 = cv2.stereoRectify(
        *(cameras[0].K_array, cameras[0].dist_array),
        *(cameras[1].K_array, cameras[1].dist_array),
        size,
        R,
        T,
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=1.0,
    )
    _require_horizontal(R2 @ T)  # before the maps: a refused model costs nothing
    if model.refractive:
        # the projection and the maps from the exact rays, in water directions
        P1, P2 = _refractive_projections(model, R1, R2, T)
        maps = [
            _refractive_map(c, Rr, P, size)
            for c, Rr, P in zip(cameras, (R1, R2), (P1, P2), strict=True)
        ]
    else:
        maps = [
            cv2.initUndistortRectifyMap(c.K_array, c.dist_array, Rr, P, size, cv2.CV_32FC1)
            for c, Rr, P in zip(cameras, (R1, R2), (P1, P2), strict=True)
        ]
    for mx, my in maps:
        mx.setflags(write=False)
        my.setflags(write=False)
    for a in (R1, R2, P1, P2):
        a.setflags(write=False)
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


def check_pair_size(model: StereoModel, left: np.ndarray, right: np.ndarray) -> None:
    """Refuse a raw pair that is not the model's image size.

    Args:
        model: the stereo model (``image_size`` = (w, h), pixels).
        left: (h, w) or (h, w, 3) raw left image.
        right: the raw right image.

    Raises:
        ValueError: one line naming the image and both sizes.
    """
    width, height = model.image_size
    for side, image in (("left", left), ("right", right)):
        if image.shape[:2] != (height, width):
            raise ValueError(
                f"the {side} image is {image.shape[1]}x{image.shape[0]} px, the calibration "
                f"is {width}x{height} px"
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


HORIZONTAL_TOLERANCE = 1e-3
"""Largest share of the rectified baseline allowed off the x axis."""


def _require_horizontal(T_rect: np.ndarray) -> None:
    """Refuse a pair whose rectified baseline ``T_rect`` (3,) is not along -x."""
    length = float(np.linalg.norm(T_rect))
    if (
        length == 0.0
        or T_rect[0] >= 0.0
        or np.hypot(T_rect[1], T_rect[2]) > (HORIZONTAL_TOLERANCE * length)
    ):
        raise ValueError(
            "the right camera must sit to the right of the left one (a horizontal pair, T along -x)"
        )


def _project(points: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(3, N) points or directions of a rectified frame to (N, 2) pixels of projection ``P``."""
    x = P[:, :3] @ points
    return (x[:2] / x[2]).T


def _refractive_projections(
    model: StereoModel, R1: np.ndarray, R2: np.ndarray, T: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The shared rectified projection that keeps every raw pixel of both cameras in the image.

    The water directions of each raw image's border, rotated into the rectified frames, span a box
    of tangents; the focal length and principal point map the union of both boxes onto the image
    (``alpha = 1`` of ``stereoRectify``), centred.
    """
    width, height = model.image_size
    edge = np.linspace(0.0, 1.0, BORDER_SAMPLES)
    border = np.concatenate(
        [
            np.column_stack([edge * (width - 1), np.zeros_like(edge)]),
            np.column_stack([edge * (width - 1), np.full_like(edge, height - 1)]),
            np.column_stack([np.zeros_like(edge), edge * (height - 1)]),
            np.column_stack([np.full_like(edge, width - 1), edge * (height - 1)]),
        ]
    )
    tangents = []
    for camera, Rr in ((model.left, R1), (model.right, R2)):
        _, directions = pixel_rays(camera, border)
        rotated = Rr @ directions.T
        tangents.append((rotated[:2] / rotated[2]).T)
    lo, hi = np.concatenate(tangents).min(axis=0), np.concatenate(tangents).max(axis=0)
    f = float(min((width - 1) / (hi[0] - lo[0]), (height - 1) / (hi[1] - lo[1])))
    cx = ((width - 1) - f * (hi[0] + lo[0])) / 2
    cy = ((height - 1) - f * (hi[1] + lo[1])) / 2
    P1 = np.array([[f, 0.0, cx, 0.0], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]])
    P2 = P1.copy()
    P2[0, 3] = f * float((R2 @ T)[0])
    return P1, P2


def _refractive_map(
    camera: CameraIntrinsics, Rr: np.ndarray, P: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Remap tables of a camera behind a port: rectified pixel -> water direction -> raw pixel."""
    assert camera.port is not None
    width, height = size
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
    rect = np.stack([(u.ravel() - cx) / f, (v.ravel() - cy) / f, np.ones(u.size)])
    water = (Rr.T @ rect).T
    water /= np.linalg.norm(water, axis=1, keepdims=True)
    air, valid = air_directions(water, camera.port)
    raw, _ = cv2.projectPoints(
        air.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K_array, camera.dist_array
    )
    raw = raw.reshape(-1, 2).astype(np.float32)
    raw[~valid] = -1.0
    return raw[:, 0].reshape(height, width).copy(), raw[:, 1].reshape(height, width).copy()
