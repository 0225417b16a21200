"""RANSAC cylinder fit on synthetic clouds: half cylinders seen from the camera, noise, outliers."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from backend.stereo.cylinder import CylinderFitError, CylinderSettings, fit_cylinder


def unit(v: np.ndarray | list[float]) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def half_cylinder(
    rng: np.random.Generator,
    centre: list[float],
    direction: list[float],
    radius: float,
    length: float,
    count: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(count, 3) points of the side of a cylinder that faces the origin, and their normals."""
    a = unit(direction)
    e1 = unit(np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0]))
    e2 = np.cross(a, e1)
    points, normals = [], []
    while sum(len(p) for p in points) < count:
        theta = rng.uniform(0.0, 2.0 * np.pi, count)
        s = rng.uniform(-length / 2, length / 2, count)
        radial = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
        p = np.asarray(centre) + s[:, None] * a + radius * radial
        facing = np.einsum("ij,ij->i", radial, p) < 0.0  # the outward normal looks at the camera
        points.append(p[facing])
        normals.append(radial[facing])
    return np.concatenate(points)[:count], np.concatenate(normals)[:count]


def axis_truth(centre: list[float], direction: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """The axis point closest to the origin and the direction with its largest component > 0."""
    a = unit(direction)
    a = a if a[np.argmax(np.abs(a))] > 0 else -a
    c = np.asarray(centre, dtype=np.float64)
    return c - (c @ a) * a, a


def along_rays(rng: np.random.Generator, points: np.ndarray, sigma: float) -> np.ndarray:
    """Stereo-like noise: each point moved along its ray from the origin by N(0, sigma)."""
    rays = points / np.linalg.norm(points, axis=1, keepdims=True)
    return points + rays * rng.normal(0.0, sigma, (len(points), 1))


def clutter(rng: np.random.Generator, count: int, plane_z: float, plane_count: int) -> np.ndarray:
    """Uniform outliers in the view plus a noisy wall at depth ``plane_z`` behind the pipe."""
    box = rng.uniform([-0.6, -0.6, 1.5], [0.9, 0.6, plane_z], (count, 3))
    wall = np.column_stack(
        [
            rng.uniform(-0.6, 0.9, plane_count),
            rng.uniform(-0.6, 0.6, plane_count),
            plane_z + rng.normal(0.0, 0.002, plane_count),
        ]
    )
    return np.concatenate([box, wall])


def angle_deg(a: tuple[float, float, float] | np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(abs(float(np.dot(a, b))), 1.0)))


CASES = {
    "vertical": ([0.3, 0.0, 2.0], [0.0, 1.0, 0.0], 0.055),
    "tilted": ([-0.2, 0.1, 2.4], [0.3, 1.0, 0.2], 0.08),
    "across": ([0.0, 0.2, 1.6], [1.0, 0.05, 0.0], 0.04),
    "toward_camera": ([0.1, 0.25, 2.0], [0.1, 0.2, 1.0], 0.06),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_recovers_a_half_cylinder_among_outliers_and_a_wall(name: str) -> None:
    """40 % of the points are uniform outliers or a wall behind; noise 1.5 mm along the rays."""
    centre, direction, radius = CASES[name]
    rng = np.random.default_rng(7)
    surface, _ = half_cylinder(rng, centre, direction, radius, 0.7, 3000)
    surface = along_rays(rng, surface, 0.0015)
    cloud = np.concatenate([surface, clutter(rng, 1000, 2.9, 1000)])
    rng.shuffle(cloud)
    fit = fit_cylinder(cloud, settings=CylinderSettings(threshold_m=0.005))
    point, a = axis_truth(centre, direction)
    print(
        f"{name}: r {fit.radius_m:.4f} (true {radius}), axis {angle_deg(fit.axis_direction, a):.2f}"
        f" deg off, distance {fit.axis_distance_m:.4f} (true {np.linalg.norm(point):.4f}), "
        f"inliers {fit.inlier_count}/{fit.point_count}, rms {1000 * fit.rms_residual_m:.2f} mm, "
        f"{fit.iterations} hypotheses"
    )
    assert fit.radius_m == pytest.approx(radius, rel=0.03)
    assert angle_deg(fit.axis_direction, a) < 1.0
    assert np.linalg.norm(np.array(fit.axis_point_m) - point) < 0.003
    assert fit.axis_distance_m == pytest.approx(np.linalg.norm(point), abs=0.003)
    assert np.dot(fit.axis_point_m, fit.axis_direction) == pytest.approx(0.0, abs=1e-9)
    assert fit.axis_direction[int(np.argmax(np.abs(fit.axis_direction)))] > 0
    assert 2900 <= fit.inlier_count <= 3100 and fit.point_count == 5000
    assert fit.inlier_ratio == pytest.approx(fit.inlier_count / 5000)
    assert fit.rms_residual_m < 0.0025
    assert 0 < fit.radius_sigma_m < 0.002 and 0 < fit.axis_distance_sigma_m < 0.002
    assert 120.0 < fit.arc_deg < 185.0  # the part facing the camera


def test_visible_extent_along_the_axis() -> None:
    centre, direction = [0.3, 0.0, 2.0], [0.0, 1.0, 0.0]
    rng = np.random.default_rng(3)
    surface, _ = half_cylinder(rng, centre, direction, 0.05, 0.8, 2000)
    fit = fit_cylinder(surface, settings=CylinderSettings(threshold_m=0.002))
    # the axis point closest to the camera is (0.3, 0, 2.0): the pipe spans y = -0.4 .. 0.4
    assert fit.extent_m[0] == pytest.approx(-0.4, abs=0.01)
    assert fit.extent_m[1] == pytest.approx(0.4, abs=0.01)
    assert fit.visible_length_m == pytest.approx(0.8, abs=0.02)
    assert fit.inlier_count == 2000 and fit.inlier_ratio == 1.0


def test_given_normals_and_dropped_nan_rows() -> None:
    centre, direction, radius = [0.0, 0.0, 1.5], [0.2, 1.0, 0.0], 0.1
    rng = np.random.default_rng(11)
    surface, normals = half_cylinder(rng, centre, direction, radius, 0.6, 1500)
    surface[::10] = np.nan  # holes in a disparity map
    fit = fit_cylinder(surface, normals=-normals, settings=CylinderSettings(threshold_m=0.001))
    assert fit.point_count == 1350
    assert fit.radius_m == pytest.approx(radius, rel=1e-6)
    point, a = axis_truth(centre, direction)
    assert angle_deg(fit.axis_direction, a) < 1e-4
    assert np.allclose(fit.axis_point_m, point, atol=1e-6)


def test_repeatable_and_json() -> None:
    rng = np.random.default_rng(5)
    surface, _ = half_cylinder(rng, [0.1, 0.0, 2.0], [0.0, 1.0, 0.1], 0.06, 0.5, 1500)
    cloud = np.concatenate([along_rays(rng, surface, 0.002), clutter(rng, 800, 2.6, 400)])
    first = fit_cylinder(cloud, settings=CylinderSettings(threshold_m=0.006))
    again = fit_cylinder(cloud, settings=CylinderSettings(threshold_m=0.006))
    assert first == again  # the default generator is seeded
    other = fit_cylinder(
        cloud, settings=CylinderSettings(threshold_m=0.006), rng=np.random.default_rng(99)
    )
    assert other.radius_m == pytest.approx(first.radius_m, rel=0.02)
    out = json.loads(json.dumps(first.to_dict()))
    assert set(out) >= {
        "axis_point_m",
        "axis_direction",
        "radius_m",
        "axis_distance_m",
        "extent_m",
        "inlier_count",
        "inlier_ratio",
        "rms_residual_m",
    }
    assert out["inlier_ratio"] == pytest.approx(first.inlier_ratio)


def test_too_few_points() -> None:
    rng = np.random.default_rng(1)
    surface, _ = half_cylinder(rng, [0.0, 0.0, 2.0], [0.0, 1.0, 0.0], 0.05, 0.5, 20)
    with pytest.raises(CylinderFitError, match="only 20 finite points"):
        fit_cylinder(surface)
    with pytest.raises(CylinderFitError, match="only 0 finite points"):
        fit_cylinder(np.full((100, 3), np.nan))


def test_no_cylinder_in_a_plane_or_in_noise() -> None:
    rng = np.random.default_rng(2)
    wall = clutter(rng, 0, 2.5, 3000)
    with pytest.raises(CylinderFitError, match="no cylinder"):
        fit_cylinder(wall, settings=CylinderSettings(threshold_m=0.005, min_inlier_ratio=0.2))
    noise = rng.uniform([-0.5, -0.5, 1.5], [0.5, 0.5, 2.5], (3000, 3))
    with pytest.raises(CylinderFitError, match="no cylinder"):
        fit_cylinder(noise, settings=CylinderSettings(threshold_m=0.005, min_inlier_ratio=0.2))


def test_a_narrow_strip_is_not_a_pipe() -> None:
    """A flat 25 mm strip, or 10 degrees of a 0.15 m cylinder: no pipe (too flat, too narrow)."""
    rng = np.random.default_rng(6)
    y = rng.uniform(-0.4, 0.4, 2000)
    flat = np.column_stack([rng.uniform(-0.0125, 0.0125, 2000), y, np.full(2000, 1.2)])
    settings = CylinderSettings(threshold_m=0.001)
    with pytest.raises(CylinderFitError, match="no cylinder"):
        fit_cylinder(flat + rng.normal(0.0, 0.0003, flat.shape), settings=settings)
    theta = rng.uniform(-np.radians(5.0), np.radians(5.0), 2000)
    strip = np.column_stack([0.15 * np.sin(theta), y, 1.35 - 0.15 * np.cos(theta)])
    with pytest.raises(CylinderFitError, match=r"covers only 10 deg of its circumference"):
        fit_cylinder(strip, settings=settings)
    fit = fit_cylinder(strip, settings=replace(settings, min_arc_deg=5.0))
    assert fit.radius_m == pytest.approx(0.15, rel=1e-3) and 9.0 < fit.arc_deg < 10.0


def test_radius_bounds_exclude_the_pipe() -> None:
    rng = np.random.default_rng(4)
    surface, _ = half_cylinder(rng, [0.0, 0.0, 2.0], [0.0, 1.0, 0.0], 0.05, 0.6, 2000)
    with pytest.raises(CylinderFitError, match="no cylinder"):
        fit_cylinder(
            surface,
            settings=CylinderSettings(threshold_m=0.002, radius_min_m=0.1, radius_max_m=0.3),
        )


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        fit_cylinder(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="normals must have"):
        fit_cylinder(np.zeros((10, 3)), normals=np.zeros((9, 3)))
    with pytest.raises(ValueError, match="threshold_m"):
        CylinderSettings(threshold_m=0.0)
    with pytest.raises(ValueError, match="radius bounds"):
        CylinderSettings(radius_min_m=0.2, radius_max_m=0.1)
    with pytest.raises(ValueError, match="normal_angle_deg"):
        CylinderSettings(normal_angle_deg=120.0)
    with pytest.raises(ValueError, match="min_inliers >= 6"):
        CylinderSettings(min_inliers=3)
    with pytest.raises(ValueError, match="min_inlier_ratio"):
        CylinderSettings(min_inlier_ratio=1.5)
    with pytest.raises(ValueError, match="min_arc_deg"):
        CylinderSettings(min_arc_deg=-1.0)
    with pytest.raises(ValueError, match="iterations"):
        CylinderSettings(min_iterations=300, max_iterations=100)
