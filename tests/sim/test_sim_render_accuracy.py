"""Rendered images against the geometry: chessboard corners in air, focal length in water."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from hw.sim import SimRig, capture
from tests.sim.conftest import Detector, board_order, corner_errors, true_corners_mount


@pytest.mark.slow
def test_air_corners_match_the_true_projection(detector: Detector) -> None:
    """OpenCV corners in a full-size, 2x2-supersampled air image within 0.3 px (median) of
    ``cv2.projectPoints`` with the true pose, K and dist (the right camera: the water test)."""
    sim = SimRig(target="chessboard", supersample=2, seed=11)
    truth = sim.truth()
    rvec, _ = cv2.Rodrigues(np.array(truth["R_left_board"]))
    tvec = np.array(truth["T_left_board"])
    camera = sim.cameras["left"]
    expected, _ = cv2.projectPoints(sim.board.corners(), rvec, tvec, camera.K, camera.dist)
    corners = detector(sim.render_side("left"), (sim.board.cols, sim.board.rows))
    assert corners is not None
    errors = corner_errors(corners, expected.reshape(-1, 2))
    assert np.median(errors) < 0.3
    assert np.percentile(errors, 95) < 0.5


def test_half_size_corners_match_in_water_when_verged(detector: Detector) -> None:
    """The exact refractive projection (``SimRig.project``) predicts the corners behind the port,
    in both cameras of a verged, tilted, loose mount."""
    sim = SimRig(target="chessboard", medium="water", supersample=2, image_scale=0.5, seed=12)
    sim.set_steps(-1, -1)
    sim.next_view()
    for side in ("left", "right"):
        corners = detector(sim.render_side(side), (sim.board.cols, sim.board.rows))
        assert corners is not None
        expected = sim.project(side, true_corners_mount(sim))
        assert np.median(corner_errors(corners, expected)) < 0.3
        # corners are compared in the board's exact order: the 180-degree turn is far off
        assert np.median(corner_errors(corners, expected[::-1])) > 5.0


def test_right_image_matches_the_written_extrinsics(tmp_path: Path, detector: Detector) -> None:
    """truth.json's ``R``, ``T`` against the right image: corners detected in the right PNG of a
    half-size verged air capture within 0.3 px (median) of ``cv2.projectPoints`` of the board
    corners with ``R_left_board``, ``T_left_board`` then ``R``, ``T`` and the right K, dist, in
    the board's exact order (origin at the first inner corner, x along a row, y down the columns).
    """
    capture(tmp_path, pairs=2, verge_steps=-2, seed=21, image_scale=0.5, supersample=2)
    truth = json.loads((tmp_path / "truth.json").read_text())
    board = truth["board"]
    pattern = (board["cols"], board["rows"])
    i, j = np.meshgrid(np.arange(board["cols"]), np.arange(board["rows"]))
    corners_board = np.stack([i.ravel(), j.ravel(), 0.0 * i.ravel()], axis=1) * board["square_m"]
    R, T = np.array(truth["R"]), np.array(truth["T"])
    K, dist = np.array(truth["right"]["K"]), np.array(truth["right"]["dist"])
    for view in truth["views"]:
        R_right_board = R @ np.array(view["R_left_board"])
        T_right_board = R @ np.array(view["T_left_board"]) + T
        rvec, _ = cv2.Rodrigues(R_right_board)
        expected, _ = cv2.projectPoints(corners_board, rvec, T_right_board, K, dist)
        expected = expected.reshape(-1, 2)
        image = cv2.imread(str(tmp_path / view["right"]))
        corners = detector(image, pattern)
        assert corners is not None, view["name"]
        assert np.median(corner_errors(corners, expected)) < 0.3
        # the exact order matters: a board frame turned by 180 degrees would be pixels off
        assert np.median(corner_errors(corners, expected[::-1])) > 5.0
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        np.testing.assert_array_equal(board_order(gray, corners[::-1].copy(), pattern), corners)


@pytest.mark.slow
def test_water_focal_length_is_n_water_times_air(detector: Detector) -> None:
    """A plain pinhole calibration behind the flat port sees fx about n_water times the air fx."""
    sim = SimRig(target="chessboard", medium="water", supersample=2, image_scale=0.5, seed=13)
    pattern = (sim.board.cols, sim.board.rows)
    object_points, image_points = [], []
    for k in range(12):
        if k:
            sim.next_view()
        corners = detector(sim.render_side("left"), pattern)
        if corners is not None:
            object_points.append(sim.board.corners().astype(np.float32))
            image_points.append(corners.astype(np.float32))
    assert len(object_points) >= 10
    rms, K, _, _, _ = cv2.calibrateCamera(object_points, image_points, sim.image_size, None, None)
    fx_air = sim.cameras["left"].K[0, 0]
    assert rms < 0.5
    assert K[0, 0] / fx_air == pytest.approx(sim.rig.n_water, rel=0.03)
    assert K[1, 1] / fx_air == pytest.approx(sim.rig.n_water, rel=0.03)
