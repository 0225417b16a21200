"""3D points from rectified disparities, for pinhole and refractive (flat-port) stereo models.

A rectified left pixel ``(x, y)`` with disparity ``d`` matches the rectified right pixel
``(x - d, y)``. For a pinhole model the point is ``((x - c_x) Z / f, (y - c_y) Z / f, Z)`` with
``Z = f B / d`` in the rectified left frame, rotated back into the left camera frame (``R1^T``).
For a refractive model each rectified pixel stands for one direction in water; the two exact rays
(from the outer port faces, ``backend.stereo.refraction``) are intersected in the least-squares
sense (the midpoint of their closest approach, ``closest_point_midpoints``, which maris's
triangulation of undistorted pixels uses too).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backend.stereo.model import StereoModel
from backend.stereo.rectify import Rectification, rectification
from backend.stereo.refraction import water_ray_origins

PARALLEL_EPS = 1e-12


@dataclass(frozen=True)
class CloudPoints:
    """Points triangulated from a disparity map.

    Attributes:
        points_m: (N, 3) float64 points in the left camera frame, metres.
        rectified_px: (N, 2) float64 (column, row) of each point in the rectified left image.
        raw_left_px: (N, 2) float64 where each point lies in the raw left image, pixels.
    """

    points_m: np.ndarray
    rectified_px: np.ndarray
    raw_left_px: np.ndarray


def triangulate_rectified(
    model: StereoModel, x: np.ndarray, y: np.ndarray, disparity: np.ndarray
) -> np.ndarray:
    """Points of rectified left pixels and their disparities.

    Args:
        model: the stereo model the disparities were matched with (its rectification).
        x: (N,) columns of the rectified left image, pixels.
        y: (N,) rows of the rectified left image, pixels.
        disparity: (N,) positive disparities, rectified pixels.

    Returns:
        (N, 3) float64 points in the left camera frame, metres; NaN where the disparity is not
        positive, the rays do not meet, or they meet behind the cameras.
    """
    rect = rectification(model)
    x, y, raw = (np.asarray(a, dtype=np.float64).ravel() for a in (x, y, disparity))
    d = np.where(raw > 0, raw, np.nan)
    f, cx, cy = rect.focal_px, float(rect.P1[0, 2]), float(rect.P1[1, 2])
    if not model.refractive:
        z = f * rect.baseline_m / d
        rectified = np.stack([(x - cx) * z / f, (y - cy) * z / f, z])
        return np.asarray((rect.R1.T @ rectified).T)
    points = _refractive_points(model, rect, x, y, d)
    points[~(points[:, 2] > 0)] = np.nan
    return points


def _refractive_points(
    model: StereoModel, rect: Rectification, x: np.ndarray, y: np.ndarray, d: np.ndarray
) -> np.ndarray:
    """Midpoints of the closest approach of the left and right water rays (see the module doc)."""
    assert model.left.port is not None and model.right.port is not None
    f, cx, cy = rect.focal_px, float(rect.P1[0, 2]), float(rect.P1[1, 2])
    R = np.array(model.R_right_left, dtype=np.float64)
    T = np.array(model.T_right_left, dtype=np.float64)
    rays = []
    for port, Rr, column in ((model.left.port, rect.R1, x), (model.right.port, rect.R2, x - d)):
        direction = (Rr.T @ np.stack([(column - cx) / f, (y - cy) / f, np.ones_like(y)])).T
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        origin, valid = water_ray_origins(direction, port)
        origin[~valid] = np.nan
        rays.append((origin, direction))
    (o1, u1), (o2_right, u2_right) = rays
    o2 = (o2_right - T) @ R  # R^T (X_right - T): the right ray in the left frame
    return closest_point_midpoints(o1, u1, o2, u2_right @ R)


def closest_point_midpoints(
    o1: np.ndarray, u1: np.ndarray, o2: np.ndarray, u2: np.ndarray
) -> np.ndarray:
    """Midpoints of the closest approach of pairs of rays ``o1 + s u1`` and ``o2 + t u2``.

    Args:
        o1: (N, 3) or (3,) origins of the first rays (one origin shared by all: (3,)).
        u1: (N, 3) directions of the first rays (any non-zero length).
        o2: (N, 3) or (3,) origins of the second rays, in the same frame.
        u2: (N, 3) directions of the second rays.

    Returns:
        (N, 3) float64 midpoints, in the rays' frame and unit (NaN for parallel rays, whose
        ``1 - cos^2`` of the angle between them is at most ``PARALLEL_EPS``, or NaN input).
    """
    w = o1 - o2
    a = np.einsum("ij,ij->i", u1, u1)
    b = np.einsum("ij,ij->i", u1, u2)
    c = np.einsum("ij,ij->i", u2, u2)
    if w.ndim == 1:
        d, e = u1 @ w, u2 @ w
    else:
        d, e = np.einsum("ij,ij->i", u1, w), np.einsum("ij,ij->i", u2, w)
    denom = a * c - b * b
    with np.errstate(invalid="ignore"):
        denom = np.where(denom > PARALLEL_EPS * a * c, denom, np.nan)
    s = (b * e - c * d) / denom
    t = (a * e - b * d) / denom
    return np.asarray(0.5 * (s[:, None] * u1 + t[:, None] * u2 + (o1 + o2)))


def points_from_disparity(
    model: StereoModel,
    disparity: np.ndarray,
    *,
    region: tuple[float, float, float, float] | None = None,
    step: int = 1,
) -> CloudPoints:
    """The point cloud of a rectified disparity map.

    Args:
        model: the stereo model the map was computed with.
        disparity: (h, w) float32 rectified disparity, pixels, NaN invalid
            (``backend.stereo.compute_disparity``).
        region: (x0, y0, x1, y1) keep only points whose raw left pixel lies in this box (inclusive,
            raw left-image pixels), or None for all.
        step: keep every ``step``-th row and column (a regular sub-sample), >= 1.

    Returns:
        The valid points, in the left camera frame.

    Raises:
        ValueError: a map of the wrong size, or a bad ``step`` or ``region``.
    """
    width, height = model.image_size
    if disparity.shape != (height, width):
        raise ValueError(
            f"the disparity map is {disparity.shape[1]}x{disparity.shape[0]}, "
            f"the calibration is {width}x{height}"
        )
    if step < 1:
        raise ValueError(f"step must be >= 1, got {step}")
    rect = rectification(model)
    rows, cols = np.mgrid[0:height:step, 0:width:step]
    d = disparity[rows, cols]
    keep = np.isfinite(d) & (d > 0)
    raw_x = rect.map_left[0][rows, cols]
    raw_y = rect.map_left[1][rows, cols]
    if region is not None:
        x0, y0, x1, y1 = region
        if not (x0 <= x1 and y0 <= y1):
            raise ValueError(f"region must be x0,y0,x1,y1 with x0 <= x1 and y0 <= y1, got {region}")
        keep &= (raw_x >= x0) & (raw_x <= x1) & (raw_y >= y0) & (raw_y <= y1)
    x, y = cols[keep].astype(np.float64), rows[keep].astype(np.float64)
    points = triangulate_rectified(model, x, y, d[keep])
    finite = np.all(np.isfinite(points), axis=1)
    return CloudPoints(
        points_m=points[finite],
        rectified_px=np.column_stack([x, y])[finite],
        raw_left_px=np.column_stack([raw_x[keep], raw_y[keep]]).astype(np.float64)[finite],
    )
