"""``refine_maris`` on rendered pipes in water (half size) with the true in-air calibration."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import pytest

from backend.calibration.underwater import (
    REFINEMENTS,
    MarisResult,
    MarisSettings,
    UnderwaterError,
    match_pairs,
    plane_distances,
    refine_maris,
    scale_to_water,
    triangulate_midpoint,
    undistort_points,
)
from backend.stereo import MeasurementError, StereoModel, closest_point_midpoints, measure_pixel
from backend.stereo.calib_file import stereo_model_from_dict
from hw.sim import capture
from hw.sim.camera import PinholeCamera
from hw.sim.port import air_ray_of, through_port
from hw.sim.rig import FlatPort
from tests.backend.stereo.helpers import calibration_from_truth, read_image

pytestmark = pytest.mark.slow

PAIRS = 3
SMALL = MarisSettings(max_points_per_pair=1500)
"""Few points per pair: the exhaustive search of the same objective stays a few seconds."""


@dataclass(frozen=True)
class Pipes:
    """Rendered pipe pairs in water, their truth and the models to start from."""

    truth: dict[str, Any]
    pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    air: StereoModel
    scaled: StereoModel


@pytest.fixture(scope="module")
def pipes(tmp_path_factory: pytest.TempPathFactory) -> Pipes:
    folder = tmp_path_factory.mktemp("maris_pipes")
    truth = capture(folder, target="pipes", pairs=PAIRS, medium="water", image_scale=0.5, seed=3)
    calib = calibration_from_truth(truth)
    calib["medium"] = "air"  # the true in-air calibration
    air = stereo_model_from_dict(calib)
    pairs = [
        (
            read_image(folder / view["left"]),
            read_image(folder / view["right"]),
            read_image(folder / view["mask"], cv2.IMREAD_UNCHANGED),
        )
        for view in truth["views"]
    ]
    return Pipes(truth, pairs, air, scale_to_water(air, n_water=truth["rig"]["n_water"]))


@pytest.fixture(scope="module")
def fast(pipes: Pipes) -> MarisResult:
    return refine_maris(pipes.scaled, pipes.pairs)


def test_fast_search_finds_the_exhaustive_minimum(pipes: Pipes) -> None:
    fast = refine_maris(pipes.scaled, pipes.pairs, settings=SMALL)
    full = refine_maris(
        pipes.scaled,
        pipes.pairs,
        settings=MarisSettings(max_points_per_pair=1500, search="exhaustive"),
    )
    assert np.all(np.isfinite(full.grid_m)) and full.evaluations >= 51 * 51
    assert np.count_nonzero(np.isfinite(fast.grid_m)) < 400
    assert fast.evaluations < 400
    # the same objective: wherever the fast search evaluated, the exhaustive grid agrees
    seen = np.isfinite(fast.grid_m)
    np.testing.assert_allclose(fast.grid_m[seen], full.grid_m[seen], rtol=1e-12)
    assert np.abs(np.subtract(fast.best_cell, full.best_cell)).max() <= 1
    assert abs(fast.dk1 - full.dk1) <= SMALL.step and abs(fast.dk2 - full.dk2) <= SMALL.step
    assert fast.j_zero_m == full.j_zero_m


def test_minimum_removes_most_of_the_bend(pipes: Pipes, fast: MarisResult) -> None:
    """J falls from J(0, 0) to near the bend-free floor: J of the exact (refracted) rays.

    J never reaches 0: the visible half of a pipe is itself curved across its axis (about a
    third of its radius from its PCA plane), which no distortion removes.
    """
    matches = match_pairs(pipes.scaled, pipes.pairs, settings=fast.settings)
    exact = plane_distances(
        _exact_points(pipes.truth, matches.left_px, matches.right_px), matches.cloud, matches.clouds
    ).sum()
    assert fast.j_best_m < fast.j_zero_m
    assert fast.j_best_m - exact < 0.2 * (fast.j_zero_m - exact), (fast.j_best_m, exact)
    # along the flat valley the 3x3 paraboloid may come out not convex: then the cell is kept
    assert fast.refinement in REFINEMENTS and fast.j_best_m <= fast.j_best_cell_m
    # n = 1.333, k1_air = -0.12: about 0.29 (k1, k2 trade off along a flat valley, see the docs)
    assert 0.2 < fast.dk1 <= 0.3
    i, j = fast.best_cell
    edges = {"dk1_min": i == 0, "dk1_max": i == 50, "dk2_min": j == 0, "dk2_max": j == 50}
    assert set(fast.boundary) == {name for name, hit in edges.items() if hit}
    assert fast.on_boundary == bool(fast.boundary)
    # dK1 is pinned down to a few steps, dK2 is not (k1 and k2 trade off along J's valley)
    assert fast.near_dk1[0] <= fast.best_cell_dk[0] <= fast.near_dk1[1]
    assert fast.near_dk1[1] - fast.near_dk1[0] < 0.1
    assert fast.near_dk2[0] <= fast.best_cell_dk[1] <= fast.near_dk2[1]
    assert fast.near_dk2[1] - fast.near_dk2[0] > 0.1
    assert all(5000 < n <= 10_000 for n in fast.points_per_pair)
    assert fast.clouds_per_pair == (4,) * PAIRS and fast.pair_count == PAIRS
    assert set(fast.seconds) == {"match", "search", "refine"}
    for camera, before in (
        (fast.model.left, pipes.scaled.left),
        (fast.model.right, pipes.scaled.right),
    ):
        assert camera.dist[0] == pytest.approx(before.dist[0] + fast.dk1)
        assert camera.dist[1] == pytest.approx(before.dist[1] + fast.dk2)
        assert camera.K == before.K
    out = json.loads(json.dumps(fast.to_dict(), allow_nan=False))
    assert out["dk1"] == fast.dk1 and out["on_boundary"] == fast.on_boundary
    assert len(out["grid"]["j_m"]) == 51 and out["grid"]["j_m"][0][0] == fast.j_zero_m
    assert sum(v is not None for row in out["grid"]["j_m"] for v in row) == np.count_nonzero(
        np.isfinite(fast.grid_m)
    )
    assert stereo_model_from_dict(out["model"]) == fast.model


def test_maris_model_measures_the_pipes_better_than_scale(pipes: Pipes, fast: MarisResult) -> None:
    """Points on the pipes' surfaces (truth: axis and radius) and ranges measured by ``measure``."""
    matches = match_pairs(pipes.scaled, pipes.pairs, settings=fast.settings)
    surface = {}
    for name, model in (("scale", pipes.scaled), ("maris", fast.model)):
        points = _triangulate(model, matches.left_px, matches.right_px)
        errors = []
        first = 0
        for view, count, clouds in zip(
            pipes.truth["views"], matches.points_per_pair, matches.clouds_per_pair, strict=True
        ):
            rows = slice(first, first + count)
            cloud = matches.cloud[rows] - matches.cloud[rows].min()
            assert clouds == 4
            for k, pipe in enumerate(p for p in view["objects"] if p["kind"] == "pipe"):
                errors.append(_surface_error(points[rows][cloud == k], pipe))
            first += count
        surface[name] = np.mean(np.abs(np.concatenate(errors)))
    assert surface["maris"] < 0.5 * surface["scale"], surface
    # metres; the exact rays give ~3 mm (matching), a pinhole cannot model the port's offset rays
    assert surface["maris"] < 0.01, surface

    range_errors: dict[str, list[float]] = {"scale": [], "maris": []}
    for view, (left, right, mask) in zip(pipes.truth["views"], pipes.pairs, strict=True):
        for k, pipe in enumerate((p for p in view["objects"] if p["kind"] == "pipe"), start=1):
            pixel = _project_left(pipes.truth, np.array([pipe["axis_point_m"]]))[0]
            u, v = np.rint(pixel).astype(int)
            h, w = mask.shape
            if not (0 <= u < w and 0 <= v < h) or mask[v, u] != k:
                continue  # the pipe's centre is out of view or hidden
            true_range = _true_surface_range(pipes.truth, pixel, pipe)
            try:
                measured = {
                    name: measure_pixel(model, left, right, *map(float, pixel), range_m=(1.0, 6.0))
                    for name, model in (("scale", pipes.scaled), ("maris", fast.model))
                }
            except MeasurementError:
                continue  # not seen by the right camera
            for name, m in measured.items():
                range_errors[name].append(abs(m.range_m - true_range) / true_range)
    assert len(range_errors["maris"]) >= 2 * PAIRS
    assert np.mean(range_errors["maris"]) < np.mean(range_errors["scale"]), range_errors
    assert np.max(range_errors["maris"]) < 0.01, range_errors


def test_binary_mask_and_no_mask(pipes: Pipes) -> None:
    """A 0/255 mask is one cloud per connected component; no mask is one cloud per image."""
    left, right, labels = pipes.pairs[0]
    binary = refine_maris(
        pipes.scaled, [(left, right, (labels > 0).astype(np.uint8) * 255)], settings=SMALL
    )
    components = cv2.connectedComponents((labels > 0).astype(np.uint8), connectivity=8)[0] - 1
    assert 1 <= binary.clouds_per_pair[0] <= components
    whole = refine_maris(pipes.scaled, [(left, right, None)], settings=SMALL)
    assert whole.clouds_per_pair == (1,)
    grey = refine_maris(
        pipes.scaled,
        [(cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY), labels)],
        settings=SMALL,
    )
    assert grey.clouds_per_pair == (4,)


def test_bad_input_names_the_pair(pipes: Pipes) -> None:
    left, right, labels = pipes.pairs[0]
    with pytest.raises(UnderwaterError, match="at least one"):
        refine_maris(pipes.scaled, [])
    small = cv2.resize(left, (320, 240))
    with pytest.raises(UnderwaterError, match=r"pair 1: the left image must be 646x482"):
        refine_maris(pipes.scaled, [pipes.pairs[0], (small, small, None)], settings=SMALL)
    with pytest.raises(UnderwaterError, match=r"pair 1: the labels"):
        refine_maris(pipes.scaled, [pipes.pairs[0], (left, right, labels[:100])], settings=SMALL)
    with pytest.raises(UnderwaterError, match=r"pair 2: no cloud"):
        empty = (left, right, np.zeros_like(labels))
        refine_maris(pipes.scaled, [pipes.pairs[0], pipes.pairs[1], empty], settings=SMALL)
    with pytest.raises(UnderwaterError, match=r"pair 0: no cloud"):
        speck = np.zeros_like(labels)
        speck[200:204, 300:304] = 1  # 16 pixels: fewer than min_cloud_points
        refine_maris(pipes.scaled, [(left, right, speck)], settings=SMALL)


# --- the exact (refractive) geometry of the simulated rig, from its truth -----------------------


def _camera(truth: dict[str, Any], side: str) -> PinholeCamera:
    return PinholeCamera(
        K=np.array(truth[side]["K"]),
        dist=np.array(truth[side]["dist"]),
        image_size=tuple(truth[side]["image_size"]),
    )


def _port(truth: dict[str, Any]) -> FlatPort:
    return FlatPort(**truth["rig"]["port"])


def _water_rays(
    truth: dict[str, Any], side: str, pixels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact rays in water of raw pixels: (N, 3) origins (outer port face), (N, 3) directions."""
    camera = _camera(truth, side)
    xy = undistort_points(pixels, camera.K, camera.dist)
    air = np.column_stack([xy, np.ones(len(xy))])
    air /= np.linalg.norm(air, axis=1, keepdims=True)
    rays = through_port(air, _port(truth), n_water=truth["rig"]["n_water"])
    return rays.origins, rays.directions


def _exact_points(truth: dict[str, Any], left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """Midpoints of the exact refracted rays of matched pixels, left camera frame."""
    R, T = np.array(truth["R"]), np.array(truth["T"])
    o1, d1 = _water_rays(truth, "left", left_px)
    o2, d2 = _water_rays(truth, "right", right_px)
    o2, d2 = (o2 - T) @ R, d2 @ R  # right camera frame to the left one: R^T (x - T)
    return closest_point_midpoints(o1, d1, o2, d2)


def _triangulate(model: StereoModel, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    xy = [
        undistort_points(px, camera.K_array, camera.dist_array)
        for camera, px in ((model.left, left_px), (model.right, right_px))
    ]
    return triangulate_midpoint(
        xy[0], xy[1], np.array(model.R_right_left), np.array(model.T_right_left)
    )


def _surface_error(points: np.ndarray, pipe: dict[str, Any]) -> np.ndarray:
    """(N,) signed distance of points to a pipe's true surface, metres."""
    axis = np.array(pipe["axis_direction"])
    rel = points - np.array(pipe["axis_point_m"])
    radial = rel - np.outer(rel @ axis, axis)
    return np.linalg.norm(radial, axis=1) - pipe["radius_m"]


def _project_left(truth: dict[str, Any], points_left: np.ndarray) -> np.ndarray:
    """True left-image pixels of left-camera points in water (through the port)."""
    xy = air_ray_of(points_left, _port(truth), n_water=truth["rig"]["n_water"])
    return _camera(truth, "left").distort(xy)


def _true_surface_range(truth: dict[str, Any], pixel: np.ndarray, pipe: dict[str, Any]) -> float:
    """Range from the left camera centre to where the pixel's exact ray meets the pipe, metres."""
    origins, directions = _water_rays(truth, "left", pixel[None, :])
    o, d = origins[0], directions[0]
    axis = np.array(pipe["axis_direction"])
    w = o - np.array(pipe["axis_point_m"])
    dp, wp = d - (d @ axis) * axis, w - (w @ axis) * axis
    a, b, c = dp @ dp, 2 * dp @ wp, wp @ wp - pipe["radius_m"] ** 2
    t = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)  # the nearer intersection
    return float(np.linalg.norm(o + t * d))
