"""Refraction through a flat port (air -> glass -> water) by Snell's law in vector form.

The port is perpendicular to the optical axis: its inner face is the plane z = distance_m of the
camera frame, its outer face z = distance_m + thickness_m. Camera-frame rays start at the optical
centre in air, cross the glass and leave the outer face into water.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hw.sim.rig import FlatPort

GRAZING_COS = 1e-6


@dataclass(frozen=True)
class WaterRays:
    """Rays after the port, in the camera frame.

    Attributes:
        origins: (N, 3) float64 points on the outer port face, metres.
        directions: (N, 3) float64 unit directions in water.
        valid: (N,) bool, False where a ray grazes a face (no image there).
    """

    origins: np.ndarray
    directions: np.ndarray
    valid: np.ndarray


def refract(
    directions: np.ndarray, normal: np.ndarray, n1: float, n2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Snell's law in vector form at a plane.

    Args:
        directions: (N, 3) unit incident directions.
        normal: (3,) unit surface normal pointing back toward the incident side.
        n1: refractive index on the incident side.
        n2: refractive index on the far side.

    Returns:
        (N, 3) unit refracted directions and (N,) bool valid; invalid rays (total internal
        reflection or grazing incidence) get the incident direction and ``False``.
    """
    eta = n1 / n2
    cos_i = -(directions @ normal)
    sin2_t = eta * eta * np.clip(1.0 - cos_i * cos_i, 0.0, None)
    cos_t2 = 1.0 - sin2_t
    valid = (cos_i > GRAZING_COS) & (cos_t2 > GRAZING_COS**2)
    cos_t = np.sqrt(np.where(valid, cos_t2, 1.0))
    out = eta * directions + (eta * cos_i - cos_t)[:, None] * normal[None, :]
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[~valid] = directions[~valid]
    return out, valid


def through_port(directions_air: np.ndarray, port: FlatPort, *, n_water: float) -> WaterRays:
    """Carry (N, 3) unit camera-frame rays from the optical centre through the port into water."""
    normal = np.array([0.0, 0.0, -1.0])
    dz = directions_air[:, 2]
    ok = dz > GRAZING_COS
    inner = directions_air * (port.distance_m / np.where(ok, dz, 1.0))[:, None]
    in_glass, ok_glass = refract(directions_air, normal, 1.0, port.n_glass)
    outer = inner + in_glass * (port.thickness_m / np.maximum(in_glass[:, 2], GRAZING_COS))[:, None]
    in_water, ok_water = refract(in_glass, normal, port.n_glass, n_water)
    return WaterRays(origins=outer, directions=in_water, valid=ok & ok_glass & ok_water)


def air_ray_of(points_cam: np.ndarray, port: FlatPort, *, n_water: float) -> np.ndarray:
    """The in-air ray through the optical centre that reaches each underwater point.

    Solves for the air-side angle by bisection on the (monotonic) radial distance reached at the
    point's depth, so ``camera.distort`` of the result is the refractive projection.

    Args:
        points_cam: (N, 3) points in the camera frame, metres, beyond the outer port face.

    Returns:
        (N, 2) float64 undistorted normalized coordinates (x/z, y/z of the in-air ray).
    """
    points_cam = np.asarray(points_cam, dtype=np.float64)
    rho = np.hypot(points_cam[:, 0], points_cam[:, 1])
    z_water = points_cam[:, 2] - port.distance_m - port.thickness_m
    if np.any(z_water <= 0):
        raise ValueError("points must lie in water, beyond the outer port face")
    lo: np.ndarray = np.zeros(len(rho))
    hi: np.ndarray = np.full(len(rho), 1.0 - 1e-12)
    for _ in range(60):
        sin_a = 0.5 * (lo + hi)
        reach = (
            port.distance_m * _tan_of_sin(sin_a)
            + port.thickness_m * _tan_of_sin(sin_a / port.n_glass)
            + z_water * _tan_of_sin(sin_a / n_water)
        )
        below = reach < rho
        lo = np.where(below, sin_a, lo)
        hi = np.where(below, hi, sin_a)
    tan_a = _tan_of_sin(0.5 * (lo + hi))
    scale = np.divide(tan_a, rho, out=np.zeros_like(rho), where=rho > 0)
    return points_cam[:, :2] * scale[:, None]


def _tan_of_sin(s: np.ndarray) -> np.ndarray:
    return s / np.sqrt(1.0 - s * s)
