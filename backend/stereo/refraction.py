"""Exact rays of a camera behind a flat port: Snell's law at both faces of the glass.

The port is perpendicular to the camera's optical axis (``FlatPort``): its inner face is the
plane ``z = distance_m`` of the camera frame, its outer face ``z = distance_m + thickness_m``. A
ray leaves the optical centre in air with direction ``a``, crosses the glass and enters water; its
azimuth is kept, and ``sin(theta_air) = n_glass sin(theta_glass) = n_water sin(theta_water)`` for
the angle to the axis. Because both faces are parallel, the direction in water does not depend on
the glass, only the ray's lateral offset does; the camera is not central (water rays, extended
back, do not meet in one point), which is why a pinhole with a larger focal length only
approximates it.

All directions are in the camera frame (OpenCV: x right, y down, z forward), unit length.
"""

from __future__ import annotations

import cv2
import numpy as np

from backend.stereo.model import CameraIntrinsics, FlatPort

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
"""Iterations of the distortion inverse (OpenCV's default 5 leave ~1e-5 px near the corners)."""

NEWTON_ITERATIONS = 12


def _with_sin(directions: np.ndarray, sin_new: np.ndarray) -> np.ndarray:
    """(N, 3) unit directions with the same azimuth as ``directions`` and a new sine to the axis."""
    rho = np.hypot(directions[:, 0], directions[:, 1])
    scale = np.divide(sin_new, rho, out=np.zeros_like(rho), where=rho > 0)
    out = np.empty_like(directions)
    out[:, 0] = directions[:, 0] * scale
    out[:, 1] = directions[:, 1] * scale
    out[:, 2] = np.sqrt(np.clip(1.0 - sin_new * sin_new, 0.0, None))
    return out


def _sin_to_axis(directions: np.ndarray) -> np.ndarray:
    return np.hypot(directions[:, 0], directions[:, 1]) / np.linalg.norm(directions, axis=1)


def water_directions(air: np.ndarray, port: FlatPort) -> np.ndarray:
    """Directions in water of (N, 3) unit air directions leaving the optical centre (z > 0)."""
    return _with_sin(air, _sin_to_axis(air) / port.n_water)


def air_directions(water: np.ndarray, port: FlatPort) -> tuple[np.ndarray, np.ndarray]:
    """The air directions at the optical centre that become (N, 3) unit water directions.

    Returns:
        (N, 3) unit air directions and (N,) bool valid (False where no air ray reaches that water
        direction: beyond the port's critical angle).
    """
    sin_air = _sin_to_axis(water) * port.n_water
    valid = (sin_air < 1.0) & (water[:, 2] > 0)
    return _with_sin(water, np.where(valid, sin_air, 0.0)), valid


def port_exit_points(air: np.ndarray, port: FlatPort) -> np.ndarray:
    """Where (N, 3) unit air directions from the optical centre leave the outer port face.

    Returns:
        (N, 3) float64 points on the plane ``z = distance_m + thickness_m``, camera frame, metres.
    """
    sin_air = _sin_to_axis(air)
    azimuth = air[:, :2] / np.maximum(sin_air, 1e-300)[:, None]
    reach = port.distance_m * _tan(sin_air) + port.thickness_m * _tan(sin_air / port.n_glass)
    out = np.empty_like(air)
    out[:, :2] = azimuth * reach[:, None]
    out[:, 2] = port.distance_m + port.thickness_m
    return out


def pixel_rays(camera: CameraIntrinsics, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rays in the outside medium of (N, 2) raw pixels of one camera.

    Args:
        camera: the camera; with a port the rays are traced through it, else they are the pinhole's.
        pixels: (N, 2) float64 raw (distorted) pixel coordinates.

    Returns:
        (N, 3) origins (the optical centre, or the exit point on the port's outer face) and (N, 3)
        unit directions, camera frame, metres.
    """
    pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    if len(pts) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    norm = cv2.undistortPointsIter(
        pts, camera.K_array, camera.dist_array, np.eye(3), np.eye(3), UNDISTORT_CRITERIA
    ).reshape(-1, 2)
    air = np.column_stack([norm, np.ones(len(norm))]).astype(np.float64)
    air = air / np.linalg.norm(air, axis=1, keepdims=True)
    if camera.port is None:
        return np.zeros_like(air), air
    return port_exit_points(air, camera.port), water_directions(air, camera.port)


def water_ray_origins(water: np.ndarray, port: FlatPort) -> tuple[np.ndarray, np.ndarray]:
    """Origins on the outer port face of the rays with (N, 3) unit water directions.

    Returns:
        (N, 3) origins, metres, camera frame, and (N,) bool valid (see ``air_directions``).
    """
    air, valid = air_directions(water, port)
    return port_exit_points(air, port), valid


def project_through_port(camera: CameraIntrinsics, points: np.ndarray) -> np.ndarray:
    """Raw pixels of (N, 3) points in water seen through the camera's port (the exact projection).

    Solves ``d tan(a) + t tan(g) + (Z - d - t) tan(w) = rho`` for the air angle ``a`` by Newton's
    method (the left side grows monotonically and is convex in ``sin a``), then applies the lens.

    Args:
        camera: a camera with a ``port``.
        points: (N, 3) float64 points in the camera frame, metres, beyond the outer port face.

    Returns:
        (N, 2) float64 raw pixel coordinates; NaN for points that are not beyond the port.
    """
    port = camera.port
    if port is None:
        raise ValueError("project_through_port needs a camera with a port")
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rho = np.hypot(points[:, 0], points[:, 1])
    z_water = points[:, 2] - port.distance_m - port.thickness_m
    ok = z_water > 0
    z_water = np.where(ok, z_water, 1.0)
    d, t, ng, nw = port.distance_m, port.thickness_m, port.n_glass, port.n_water
    # start from the paraxial solution (tan ~ sin): tan >= sin puts it at or above the root, from
    # where Newton's method on a convex increasing function descends monotonically
    s = np.clip(rho / (d + t / ng + z_water / nw), 0.0, 0.999)
    s = np.minimum(s, 0.999 * np.minimum(1.0, nw))
    for _ in range(NEWTON_ITERATIONS):
        value = d * _tan(s) + t * _tan(s / ng) + z_water * _tan(s / nw) - rho
        slope = d * _dtan(s) + t / ng * _dtan(s / ng) + z_water / nw * _dtan(s / nw)
        s = np.clip(s - value / slope, 0.0, 0.999999 * min(1.0, nw))
    tan_air = _tan(s)
    scale = np.divide(tan_air, rho, out=np.zeros_like(rho), where=rho > 0)
    norm = np.column_stack([points[:, 0] * scale, points[:, 1] * scale, np.ones(len(points))])
    pixels, _ = cv2.projectPoints(
        norm.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K_array, camera.dist_array
    )
    pixels = pixels.reshape(-1, 2)
    pixels[~ok] = np.nan
    return pixels


def _tan(s: np.ndarray) -> np.ndarray:
    """tan of the angle whose sine is ``s``."""
    return s / np.sqrt(1.0 - s * s)


def _dtan(s: np.ndarray) -> np.ndarray:
    """d tan / d sin."""
    return (1.0 - s * s) ** -1.5
