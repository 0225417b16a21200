"""Flat-port models: exact rays, projection, rectification, triangulation, the calibration file."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.stereo import (
    CalibrationFileError,
    CameraIntrinsics,
    FlatPort,
    StereoModel,
    load_stereo_calibration,
    rectification,
    stereo_model_from_dict,
    stereo_model_to_dict,
    triangulate_rectified,
)
from backend.stereo.refraction import pixel_rays, project_through_port
from hw.sim.port import through_port
from hw.sim.rig import FlatPort as SimPort

PORT = FlatPort(distance_m=0.03, thickness_m=0.008, n_glass=1.49, n_water=1.333)
K = ((812.5, 0.0, 322.75), (0.0, 822.3, 240.75), (0.0, 0.0, 1.0))
DIST = (-0.12, 0.05, 0.001, -0.002, 0.0)
SIZE = (646, 482)


def camera(port: FlatPort | None = PORT) -> CameraIntrinsics:
    return CameraIntrinsics(K=K, dist=DIST, rms_px=0.0, port=port)


def model(*, yaw_deg: float = 2.0) -> StereoModel:
    """A slightly converged refractive pair, 0.29 m baseline, half-size tank-rig cameras."""
    R = cv2.Rodrigues(np.array([0.001, np.radians(yaw_deg), 0.002]))[0]
    return StereoModel(
        image_size=SIZE,
        left=camera(),
        right=camera(),
        R_right_left=tuple(tuple(float(v) for v in row) for row in R),
        T_right_left=(-0.29, 0.002, 0.004),
        medium="water",
    )


def random_pixels(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform((0, 0), (SIZE[0] - 1, SIZE[1] - 1), (n, 2))


def test_rays_match_the_simulators_independent_port() -> None:
    pixels = random_pixels(2000)
    origins, directions = pixel_rays(camera(), pixels)
    norm = cv2.undistortPointsIter(
        pixels.reshape(-1, 1, 2),
        camera().K_array,
        camera().dist_array,
        np.eye(3),
        np.eye(3),
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12),
    ).reshape(-1, 2)
    air = np.column_stack([norm, np.ones(len(norm))])
    air /= np.linalg.norm(air, axis=1, keepdims=True)
    sim = through_port(
        air, SimPort(distance_m=0.03, thickness_m=0.008, n_glass=1.49), n_water=1.333
    )
    np.testing.assert_allclose(origins, sim.origins, atol=1e-12)
    np.testing.assert_allclose(directions, sim.directions, atol=1e-12)
    # Snell at both faces: the sine to the axis shrinks by exactly n_water in water
    sin_air = np.hypot(air[:, 0], air[:, 1])
    sin_water = np.hypot(directions[:, 0], directions[:, 1])
    np.testing.assert_allclose(sin_water * 1.333, sin_air, rtol=1e-12)
    # a pinhole camera's rays start at the optical centre
    o, d = pixel_rays(camera(None), pixels)
    assert not o.any()
    np.testing.assert_allclose(d, air, atol=1e-12)


def test_projection_inverts_the_rays() -> None:
    pixels = random_pixels(2000, seed=1)
    origins, directions = pixel_rays(camera(), pixels)
    depth = np.random.default_rng(2).uniform(0.3, 6.0, (len(pixels), 1))
    back = project_through_port(camera(), origins + depth * directions)
    np.testing.assert_allclose(back, pixels, atol=1e-8)
    inside_port = project_through_port(camera(), np.array([[0.0, 0.0, 0.02]]))
    assert np.isnan(inside_port).all()
    with pytest.raises(ValueError, match="port"):
        project_through_port(camera(None), np.array([[0.0, 0.0, 1.0]]))


def water_points(m: StereoModel, n: int, seed: int = 3) -> np.ndarray:
    """(n, 3) left-frame points at 0.8-4 m that both cameras see."""
    rng = np.random.default_rng(seed)
    origins, directions = pixel_rays(m.left, random_pixels(4 * n, seed))
    points = origins + rng.uniform(0.8, 4.0, (len(origins), 1)) * directions
    right = project_through_port(m.right, right_frame(m, points))
    seen = np.all((right >= 0) & (right <= np.array(SIZE) - 1), axis=1)
    return points[seen][:n]


def right_frame(m: StereoModel, points_left: np.ndarray) -> np.ndarray:
    return points_left @ np.array(m.R_right_left).T + np.array(m.T_right_left)


def rectified_right(m: StereoModel, raw: np.ndarray) -> np.ndarray:
    rect = rectification(m)
    _, directions = pixel_rays(m.right, raw)
    x = rect.P2[:, :3] @ (rect.R2 @ directions.T)
    return (x[:2] / x[2]).T


def test_rectified_rows_line_up_and_rays_triangulate_exactly() -> None:
    m = model()
    points = water_points(m, 500)
    assert len(points) > 200
    left_raw = project_through_port(m.left, points)
    right_raw = project_through_port(m.right, right_frame(m, points))
    rect = rectification(m)
    left_rect = rect.rectify_left_points(left_raw, m)
    right_rect = rectified_right(m, right_raw)
    rows = left_rect[:, 1] - right_rect[:, 1]
    # the port offsets the rays by millimetres: rows agree to a fraction of a pixel, not exactly
    assert np.max(np.abs(rows)) < 0.5
    disparity = left_rect[:, 0] - right_rect[:, 0]
    assert np.all(disparity > 0)
    found = triangulate_rectified(m, left_rect[:, 0], left_rect[:, 1], disparity)
    error = np.linalg.norm(found - points, axis=1) / np.linalg.norm(points, axis=1)
    assert np.max(error) < 2e-4  # exact rays: only the row mismatch is left
    # the paraxial pinhole (Z = f B / d) would be off by up to several percent at the border
    z_pinhole = rect.focal_px * rect.baseline_m / disparity
    pinhole_error = np.abs(z_pinhole - (rect.R1 @ points.T)[2]) / (rect.R1 @ points.T)[2]
    assert np.max(pinhole_error) > 10 * np.max(error)


def test_rectification_keeps_every_raw_pixel_and_maps_back() -> None:
    m = model()
    rect = rectification(m)
    width, height = SIZE
    border = np.array([[0, 0], [width - 1, 0], [0, height - 1], [width - 1, height - 1]], float)
    inside = rect.rectify_left_points(border, m)
    assert np.all(inside >= -0.5) and np.all(inside <= np.array(SIZE) - 0.5)
    assert np.all(rectified_right(m, border) >= -0.5)
    # the remap table sends a rectified pixel to the raw pixel that rectifies back onto it
    rows, cols = np.mgrid[40:440:50, 40:600:50]
    raw = np.column_stack(
        [rect.map_left[0][rows, cols].ravel(), rect.map_left[1][rows, cols].ravel()]
    )
    back = rect.rectify_left_points(raw.astype(np.float64), m)
    np.testing.assert_allclose(back, np.column_stack([cols.ravel(), rows.ravel()]), atol=1e-3)


def test_calibration_file_round_trip(tmp_path: Path) -> None:
    m = model()
    path = tmp_path / "refractive.json"
    path.write_text(json.dumps(stereo_model_to_dict(m)), encoding="utf-8")
    again = load_stereo_calibration(path)
    assert again.refractive and again.left.port == PORT
    assert rectification(again).focal_px == pytest.approx(rectification(m).focal_px)
    pinhole = dataclasses.replace(m, medium="air", left=camera(None), right=camera(None))
    assert stereo_model_from_dict(stereo_model_to_dict(pinhole)) == pinhole


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda d: d["left"].pop("port"), "'left.port' is missing"),
        (lambda d: d["right"]["port"].pop("n_glass"), "'right.port.n_glass' is missing"),
        (lambda d: d["left"]["port"].update(distance_m=30.0), "'left.port.distance_m'"),
        (lambda d: d["left"]["port"].update(n_water="x"), "'left.port.n_water'"),
        (lambda d: d.update(medium="air"), "'medium' must be water"),
    ],
)
def test_bad_refractive_files_are_named(change, named: str) -> None:  # type: ignore[no-untyped-def]
    data = copy.deepcopy(stereo_model_to_dict(model()))
    change(data)
    with pytest.raises(CalibrationFileError, match=named):
        stereo_model_from_dict(data)
