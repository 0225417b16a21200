"""Flat port refraction: Snell's law at both faces, the exact inverse, and grazing rays."""

from __future__ import annotations

import numpy as np

from hw.sim.port import air_ray_of, refract, through_port
from hw.sim.rig import FlatPort


def _rays(n: int, spread: float) -> np.ndarray:
    rng = np.random.default_rng(1)
    rays = np.column_stack([rng.uniform(-spread, spread, (n, 2)), np.ones(n)])
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def test_snell_invariant_and_ray_geometry() -> None:
    port = FlatPort()
    air = _rays(500, 0.6)
    water = through_port(air, port, n_water=1.333)
    assert water.valid.all()
    sin_air = np.hypot(air[:, 0], air[:, 1])
    sin_water = np.hypot(water.directions[:, 0], water.directions[:, 1])
    np.testing.assert_allclose(sin_air, 1.333 * sin_water, atol=1e-12)
    np.testing.assert_allclose(water.origins[:, 2], port.distance_m + port.thickness_m)
    # the ray stays in the plane of incidence (azimuth unchanged)
    np.testing.assert_allclose(
        np.arctan2(water.directions[:, 1], water.directions[:, 0]),
        np.arctan2(air[:, 1], air[:, 0]),
        atol=1e-12,
    )
    # lateral position on the outer face: tan(air) * d + tan(glass) * t
    sin_glass = sin_air / port.n_glass
    reach = port.distance_m * sin_air / air[:, 2] + port.thickness_m * sin_glass / np.sqrt(
        1 - sin_glass**2
    )
    np.testing.assert_allclose(np.hypot(water.origins[:, 0], water.origins[:, 1]), reach)


def test_air_ray_of_inverts_the_port() -> None:
    port = FlatPort(distance_m=0.05, thickness_m=0.012, n_glass=1.52)
    air = _rays(300, 0.5)
    water = through_port(air, port, n_water=1.34)
    depth = np.random.default_rng(2).uniform(0.3, 5.0, len(air))
    points = water.origins + water.directions * depth[:, None]
    np.testing.assert_allclose(air_ray_of(points, port, n_water=1.34), air[:, :2] / air[:, 2:])


def test_grazing_and_impossible_rays_are_flagged_not_nan() -> None:
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    water = through_port(directions, FlatPort(), n_water=1.333)
    assert water.valid.tolist() == [False, True, False]
    assert np.isfinite(water.origins).all() and np.isfinite(water.directions).all()
    # glass -> air beyond the critical angle: total internal reflection is reported, not computed
    steep = np.array([[np.sin(1.2), 0.0, np.cos(1.2)]])
    out, valid = refract(steep, np.array([0.0, 0.0, -1.0]), 1.49, 1.0)
    assert not valid[0] and np.isfinite(out).all()
