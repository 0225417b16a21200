"""Rectification: rows line up, every raw pixel stays inside, maps are cached by content."""

from __future__ import annotations

import cv2
import numpy as np

from backend.stereo import StereoModel, rectification, rectify_pair
from backend.stereo.calib_file import stereo_model_from_dict
from backend.stereo.rectify import UNDISTORT_CRITERIA
from tests.backend.stereo.helpers import calibration_from_truth
from tests.backend.stereo.test_calib_file import TRUTH


def verged_model() -> StereoModel:
    """The half-size tank rig turned 2 degrees inward per camera, with a little tilt."""
    R_right_left = cv2.Rodrigues(np.radians([0.3, -4.0, 0.2]))[0]
    data = calibration_from_truth({**TRUTH, "R": R_right_left.tolist(), "T": [-0.288, 0.001, 0.02]})
    return stereo_model_from_dict(data)


def test_rows_line_up_after_rectification() -> None:
    model = verged_model()
    rect = rectification(model)
    rng = np.random.default_rng(0)
    points_left = np.column_stack(
        [rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.4, 0.4, 200), rng.uniform(1.0, 5.0, 200)]
    )
    R = np.array(model.R_right_left)
    T = np.array(model.T_right_left)
    pixels = []
    for cam, rvec, tvec in (
        (model.left, np.zeros(3), np.zeros(3)),
        (model.right, cv2.Rodrigues(R)[0], T),
    ):
        px, _ = cv2.projectPoints(points_left, rvec, tvec, cam.K_array, cam.dist_array)
        pixels.append(px.reshape(-1, 2))
    left_r = rect.rectify_left_points(pixels[0], model)
    right_r = cv2.undistortPointsIter(
        pixels[1].reshape(-1, 1, 2),
        model.right.K_array,
        model.right.dist_array,
        rect.R2,
        rect.P2,
        UNDISTORT_CRITERIA,
    ).reshape(-1, 2)
    np.testing.assert_allclose(left_r[:, 1], right_r[:, 1], atol=1e-6)
    # depth from the rectified disparity: Z_rect = f B / d, then back into the left frame
    d = left_r[:, 0] - right_r[:, 0]
    z_rect = rect.focal_px * rect.baseline_m / d
    np.testing.assert_allclose(z_rect, (rect.R1 @ points_left.T)[2], rtol=1e-9)


def test_every_raw_pixel_stays_inside() -> None:
    model = verged_model()
    w, h = model.image_size
    edge = np.array(
        [[x, y] for x in (0, w / 2, w - 1) for y in (0, h / 2, h - 1) if (x, y) != (w / 2, h / 2)]
    )
    inside = rectification(model).rectify_left_points(edge, model)
    assert (inside >= -0.5).all() and (inside[:, 0] < w - 0.5).all() and (inside[:, 1] < h).all()


def test_maps_are_cached_by_content() -> None:
    first = rectification(verged_model())
    assert rectification(verged_model()) is first  # an equal model built anew: same maps
    other = stereo_model_from_dict(calibration_from_truth(TRUTH))
    assert rectification(other) is not first
    assert not first.map_left[0].flags.writeable


def test_rectify_pair_keeps_shape() -> None:
    model = verged_model()
    w, h = model.image_size
    image = np.random.default_rng(1).integers(0, 255, (h, w, 3), dtype=np.uint8)
    left, right = rectify_pair(model, image, image)
    assert left.shape == right.shape == image.shape and left.dtype == np.uint8
