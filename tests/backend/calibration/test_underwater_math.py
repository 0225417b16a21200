"""The math of ``scale`` and ``maris``: scaling, undistortion, triangulation, PCA planes, search."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import pytest

from backend.calibration.maris_match import _lattice
from backend.calibration.maris_math import refine_cell, valley_search
from backend.calibration.underwater import (
    MarisSettings,
    UnderwaterError,
    corrected_model,
    plane_distances,
    scale_to_water,
    triangulate_midpoint,
    undistort_points,
)
from backend.stereo import CameraIntrinsics, StereoModel
from backend.stereo.calib_file import stereo_model_from_dict, stereo_model_to_dict

K = np.array([[1625.0, 0.0, 646.2], [0.0, 1630.0, 481.7], [0.0, 0.0, 1.0]])


def _model() -> StereoModel:
    cameras = [
        CameraIntrinsics(
            K=tuple(map(tuple, K)), dist=(-0.12, 0.05, 0.001, -0.0005, 0.002), rms_px=0.2
        )
        for _ in range(2)
    ]
    R = np.asarray(cv2.Rodrigues(np.array([0.01, -0.03, 0.002]))[0], dtype=np.float64)
    return StereoModel(
        image_size=(1292, 964),
        left=cameras[0],
        right=cameras[1],
        R_right_left=tuple(tuple(float(v) for v in row) for row in R),
        T_right_left=(-0.29, 0.002, 0.001),
        medium="air",
    )


def test_scale_to_water_multiplies_the_focal_lengths_only() -> None:
    air = _model()
    water = scale_to_water(air, n_water=1.34)
    assert water.medium == "water" and air.medium == "air"
    for before, after in ((air.left, water.left), (air.right, water.right)):
        np.testing.assert_allclose(
            after.K_array[[0, 1], [0, 1]], 1.34 * before.K_array[[0, 1], [0, 1]]
        )
        np.testing.assert_array_equal(after.K_array[:, 2], before.K_array[:, 2])
        assert after.K_array[0, 1] == before.K_array[0, 1]
        assert after.dist == before.dist and after.rms_px == before.rms_px
    assert water.R_right_left == air.R_right_left and water.T_right_left == air.T_right_left
    assert scale_to_water(air).left.K_array[0, 0] == pytest.approx(1.333 * 1625.0)
    with pytest.raises(UnderwaterError, match="n_water"):
        scale_to_water(air, n_water=0.9)


def test_corrected_model_adds_to_k1_k2_of_both_cameras_and_round_trips_as_a_file() -> None:
    model = corrected_model(scale_to_water(_model()), 0.25, 0.1)
    for camera in (model.left, model.right):
        assert camera.dist[:2] == pytest.approx((0.13, 0.15))
        assert camera.dist[2:] == (0.001, -0.0005, 0.002)
    assert stereo_model_from_dict(stereo_model_to_dict(model)) == model


@pytest.mark.parametrize(
    "dist",
    [
        (-0.12, 0.05, 0.0, 0.0, 0.0),
        (0.18, 0.16, 0.0, 0.0, 0.0),  # a maris correction: pincushion
        (0.12, 0.35, 0.0007, -0.0011, -0.05),
        (0.1, -0.05, 0.001, -0.002, 0.01, 0.01, 0.002, 0.001),  # rational
        (0.1, -0.05, 0.001, -0.002, 0.01, 0.01, 0.002, 0.001, 1e-3, 2e-4, -1e-3, 3e-4),  # prism
    ],
)
def test_undistort_points_matches_opencv(dist: tuple[float, ...]) -> None:
    rng = np.random.default_rng(1)
    pixels = np.concatenate(
        [rng.uniform((0, 0), (1292, 964), (5000, 2)), [[0, 0], [1291, 963], [0, 963], [1291, 0]]]
    )
    ours = undistort_points(pixels, K, dist)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    theirs = cv2.undistortPointsIter(
        pixels.reshape(-1, 1, 2), K, np.array(dist), np.eye(3), np.eye(3), criteria
    ).reshape(-1, 2)
    np.testing.assert_allclose(ours, theirs, atol=1e-11, rtol=0)
    # and it inverts the forward model exactly
    points = np.column_stack([ours, np.ones(len(ours))])
    back, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, np.array(dist))
    np.testing.assert_allclose(back.reshape(-1, 2), pixels, atol=1e-8)


def test_undistort_points_refuses_tilted_sensor_terms() -> None:
    with pytest.raises(UnderwaterError, match="tilted"):
        undistort_points(np.zeros((1, 2)), K, (0.1,) * 14)


def test_midpoint_triangulation_of_noise_free_rays_is_exact() -> None:
    model = _model()
    R, T = np.array(model.R_right_left), np.array(model.T_right_left)
    rng = np.random.default_rng(2)
    points = rng.uniform((-1.0, -0.8, 0.8), (1.0, 0.8, 5.0), (1000, 3))
    right = points @ R.T + T
    xy_left = points[:, :2] / points[:, 2:]
    xy_right = right[:, :2] / right[:, 2:]
    np.testing.assert_allclose(triangulate_midpoint(xy_left, xy_right, R, T), points, atol=1e-9)
    # skew rays: the midpoint of the common perpendicular, as OpenCV's linear method nearly is
    xy_right_noisy = xy_right + rng.normal(0, 2e-4, xy_right.shape)
    ours = triangulate_midpoint(xy_left, xy_right_noisy, R, T)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([R, T[:, None]])
    h = cv2.triangulatePoints(P1, P2, xy_left.T, xy_right_noisy.T)
    np.testing.assert_allclose(ours, (h[:3] / h[3]).T, atol=5e-3)


def test_plane_distances_match_a_per_cloud_pca() -> None:
    rng = np.random.default_rng(3)
    clouds, rows, expected = 4, [], []
    for k in range(clouds):
        R, _ = cv2.Rodrigues(rng.normal(0, 1, 3))
        local = rng.normal(0, 1, (300 + 100 * k, 3)) * [0.5, 0.2, 0.01 * (k + 1)]
        cloud = local @ R.T + rng.uniform(-2, 2, 3)
        centred = cloud - cloud.mean(axis=0)
        normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
        expected.append(np.mean(np.abs(centred @ normal)))
        rows.append(cloud)
    points = np.concatenate(rows)
    labels = np.repeat(np.arange(clouds), [len(r) for r in rows])
    order = rng.permutation(len(points))
    got = plane_distances(points[order], labels[order], clouds)
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    # points on an exact plane: zero
    flat = np.column_stack([rng.uniform(-1, 1, (100, 2)), np.full(100, 2.0)])
    assert plane_distances(flat, np.zeros(100, dtype=int), 1)[0] < 1e-12


def _bowl(
    center: tuple[float, float], settings: MarisSettings
) -> tuple[Any, Any, np.ndarray, list]:
    """An objective over the grid with its minimum at ``center`` (plus a tilted valley)."""
    dk1_axis, dk2_axis = settings.axes()
    calls: list[tuple[float, float]] = []

    def objective(dk1: float, dk2: float) -> float:
        calls.append((dk1, dk2))
        a, b = dk1 - center[0], dk2 - center[1]
        return 1.0 + 40 * a * a + 10 * a * b + 5 * b * b

    grid = np.full((len(dk1_axis), len(dk2_axis)), np.nan)

    def cell(i: int, j: int) -> float:
        if math.isnan(grid[i, j]):
            grid[i, j] = objective(float(dk1_axis[i]), float(dk2_axis[j]))
        return float(grid[i, j])

    return objective, cell, grid, calls


@pytest.mark.parametrize(
    "center", [(0.1234, 0.0567), (0.2871, 0.2999), (0.01, 0.2), (0.31, -0.02), (0.29, 0.11)]
)
def test_valley_search_finds_the_exhaustive_best_cell(center: tuple[float, float]) -> None:
    settings = MarisSettings()
    _, cell, grid, calls = _bowl(center, settings)
    valley_search(cell, grid, settings.coarse_stride)
    best = np.unravel_index(np.nanargmin(grid), grid.shape)
    _, full_cell, full, _ = _bowl(center, settings)
    for i in range(full.shape[0]):
        for j in range(full.shape[1]):
            full_cell(i, j)
    assert best == np.unravel_index(np.argmin(full), full.shape)
    assert len(calls) < 400  # of 2,601


def _refined(center: tuple[float, float]) -> tuple[float, float, str, float, np.ndarray]:
    settings = MarisSettings()
    objective, cell, grid, _ = _bowl(center, settings)
    valley_search(cell, grid, settings.coarse_stride)
    bi, bj = np.unravel_index(np.nanargmin(grid), grid.shape)
    return (*refine_cell(cell, objective, grid, (int(bi), int(bj)), settings), grid)


def test_paraboloid_recovers_the_sub_step_minimum() -> None:
    dk1, dk2, how, value, grid = _refined((0.1234, 0.0567))
    assert how == "paraboloid"
    assert (dk1, dk2) == pytest.approx((0.1234, 0.0567), abs=1e-9)  # exact for a quadratic
    assert value < np.nanmin(grid)


def test_paraboloid_minimum_beyond_the_range_is_clamped_to_the_neighbourhood() -> None:
    dk1, _, _, value, grid = _refined((0.33, 0.15))
    assert dk1 == pytest.approx(0.3)  # the grid's edge, not 0.33
    assert value <= np.nanmin(grid)


def test_lattice_thins_evenly_to_the_cap() -> None:
    ys, xs = np.mgrid[0:300, 0:400]
    xs, ys = xs.ravel(), ys.ravel()
    keep = _lattice(xs, ys, np.ones(xs.size, dtype=bool), 5000)
    assert 2000 < np.count_nonzero(keep) <= 5000
    stride = int(np.diff(np.unique(xs[keep]))[0])
    assert np.all(xs[keep] % stride == 0) and np.all(ys[keep] % stride == 0)
    assert np.count_nonzero(_lattice(xs, ys, xs < 10, 5000)) == 3000


def test_settings_check_the_grid() -> None:
    settings = MarisSettings()
    dk1, dk2 = settings.axes()
    assert len(dk1) == len(dk2) == 51 and dk1[0] == 0.0 and dk1[-1] == pytest.approx(0.3)
    wide = MarisSettings(dk1_range=(0.0, 0.6))
    assert len(wide.axes()[0]) == 101
    for bad in (
        {"dk1_range": (0.0, 0.301)},
        {"step": 0.0},
        {"search": "greedy"},
        {"paraboloid_cells": 4},
    ):
        with pytest.raises(UnderwaterError):
            MarisSettings(**bad)
