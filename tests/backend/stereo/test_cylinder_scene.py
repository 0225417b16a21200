"""Cylinder fit on the simulated tank scene's PVC pipe (radius 0.055 m, axis at 2.675 m).

The cloud comes from the real path: rectification, SGBM, ``points_from_disparity`` on a region of
the raw left image around the pipe; the truth is ``scene.objects`` (left camera frame). In air with
the session's scene and its true pinhole calibration; in water with a scene rendered here and the
true refractive (flat-port) calibration.
"""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
import pytest

from backend.stereo.calib_file import load_stereo_calibration
from backend.stereo.cylinder import (
    CylinderFitError,
    CylinderSettings,
    RegionCylinderFit,
    fit_cylinder_in_region,
)
from backend.stereo.measure import MeasurementError
from backend.stereo.model import StereoModel
from backend.stereo.refraction import project_through_port
from hw.sim import capture
from tests.backend.stereo.conftest import SCENE_SCALE, Scene
from tests.backend.stereo.helpers import calibration_from_truth, read_image

pytestmark = pytest.mark.slow  # shares the session's rendered tank scene (~8 s once)

MARGIN_PX = 10


def pipe(scene: Scene) -> dict[str, Any]:
    return next(o for o in scene.objects if o["name"] == "pvc_pipe")


def pipe_region(scene: Scene) -> tuple[float, float, float, float]:
    """The pipe's bounding box in the raw left image (its axis +- one radius), plus a margin."""
    obj = pipe(scene)
    c, a = np.array(obj["axis_point_m"]), np.array(obj["axis_direction"])
    s = np.linspace(-obj["length_m"] / 2, obj["length_m"] / 2, 50)
    points = np.concatenate(
        [
            c + s[:, None] * a + side * obj["radius_m"] * np.array([1.0, 0.0, 0.0])
            for side in (-1, 1)
        ]
    )
    if scene.model.refractive:
        pixels = project_through_port(scene.model.left, points)
    else:
        cam = scene.truth["left"]
        pixels, _ = cv2.projectPoints(
            points, np.zeros(3), np.zeros(3), np.array(cam["K"]), np.array(cam["dist"])
        )
    pixels = pixels.reshape(-1, 2)
    width, height = scene.model.image_size
    x0, y0 = np.maximum(pixels.min(axis=0) - MARGIN_PX, 0.0)
    x1, y1 = np.minimum(pixels.max(axis=0) + MARGIN_PX, [width - 1, height - 1])
    return float(x0), float(y0), float(x1), float(y1)


def truth_axis(scene: Scene) -> tuple[np.ndarray, np.ndarray, float]:
    """The true axis point closest to the left camera centre, the direction (y > 0), the radius."""
    obj = pipe(scene)
    c, a = np.array(obj["axis_point_m"]), np.array(obj["axis_direction"])
    a = a if a[np.argmax(np.abs(a))] > 0 else -a
    return c - (c @ a) * a, a, float(obj["radius_m"])


def compare(scene: Scene, result: RegionCylinderFit, label: str) -> tuple[float, float, float]:
    """Print and return the radius error (relative), axis distance error (m), axis angle (deg)."""
    point, a, radius = truth_axis(scene)
    fit = result.fit
    angle = float(np.degrees(np.arccos(min(abs(float(np.dot(fit.axis_direction, a))), 1.0))))
    dr = fit.radius_m / radius - 1.0
    dd = fit.axis_distance_m - float(np.linalg.norm(point))
    print(
        f"{label}: radius {fit.radius_m:.4f} m ({100 * dr:+.2f} %), axis distance "
        f"{fit.axis_distance_m:.4f} m (true {np.linalg.norm(point):.4f}, {1000 * dd:+.1f} mm), "
        f"axis {angle:.2f} deg off, axis point {np.round(fit.axis_point_m, 4)} (true "
        f"{np.round(point, 4)}), {fit.inlier_count}/{fit.point_count} inliers within "
        f"{1000 * fit.threshold_m:.1f} mm, rms {1000 * fit.rms_residual_m:.1f} mm, "
        f"visible {fit.extent_m[0]:+.3f}..{fit.extent_m[1]:+.3f} m"
    )
    return dr, dd, angle


def test_pipe_radius_and_axis_distance(scene: Scene) -> None:
    """Measured (half size, seed 0): radius -0.4 %, axis distance +3.9 mm (+0.14 %), 0.1 deg."""
    result = fit_cylinder_in_region(scene.model, scene.left, scene.right, pipe_region(scene))
    dr, dd, angle = compare(scene, result, "derived threshold")
    assert abs(dr) < 0.05
    assert abs(dd) < 0.01  # 0.4 % of 2.72 m
    assert angle < 1.0
    point, _a, _r = truth_axis(scene)
    assert np.linalg.norm(np.array(result.fit.axis_point_m) - point) < 0.015
    assert result.threshold_derived
    # 0.5 px of disparity at the pipe's front: (2.67 m)^2 / (f B) / 2 ~ 15 mm at half size
    assert 0.010 < result.fit.threshold_m < 0.020
    assert result.fit.inlier_ratio > 0.4
    assert result.fit.arc_deg > 120.0  # measured 192: the front half and a few silhouette points
    # the pipe stands on the floor (y = 0.45 m) and reaches 1.1 m up; the region holds most of it
    low, high = result.fit.extent_m
    assert result.fit.axis_point_m[1] + high == pytest.approx(0.45, abs=0.05)
    assert high - low > 0.9


def test_given_threshold(scene: Scene) -> None:
    result = fit_cylinder_in_region(
        scene.model, scene.left, scene.right, pipe_region(scene), threshold_m=0.01
    )
    dr, dd, angle = compare(scene, result, "10 mm threshold")
    assert not result.threshold_derived and result.fit.threshold_m == 0.01
    assert abs(dr) < 0.05 and abs(dd) < 0.01 and angle < 1.0


def test_no_cylinder_where_there_is_none(scene: Scene) -> None:
    """The back wall at 4 m (top right of the image): a plane, no pipe of 1-20 cm radius."""
    settings = CylinderSettings(radius_max_m=0.2)
    with pytest.raises(CylinderFitError, match=r"region 560,40,640,120: no cylinder found"):
        fit_cylinder_in_region(
            scene.model, scene.left, scene.right, (560, 40, 640, 120), settings=settings
        )


def test_the_flat_face_of_a_bar_is_not_a_pipe(scene: Scene) -> None:
    """Around the near bar (1.125 m, 25 mm square): a 0.16 m cylinder fits 13 deg of its face."""
    with pytest.raises(CylinderFitError, match=r"covers only \d+ deg of its circumference"):
        fit_cylinder_in_region(scene.model, scene.left, scene.right, (300, 300, 420, 420))


def test_bad_regions(scene: Scene) -> None:
    width = scene.model.image_size[0]
    args = (scene.model, scene.left, scene.right)
    with pytest.raises(CylinderFitError, match="not inside the 646x482 image"):
        fit_cylinder_in_region(*args, (0, 0, width, 10))
    with pytest.raises(CylinderFitError, match="X0 < X1"):
        fit_cylinder_in_region(*args, (50, 50, 50, 60))
    with pytest.raises(CylinderFitError, match="X0 < X1"):
        fit_cylinder_in_region(*args, (0, float("nan"), 10, 10))
    # the top-left corner: the right camera does not see most of it
    with pytest.raises(CylinderFitError, match=r"region 0,0,20,20: only \d+ finite points"):
        fit_cylinder_in_region(*args, (0, 0, 20, 20))
    with pytest.raises(MeasurementError, match="the left image is 323x241"):
        small = cv2.resize(scene.left, (323, 241))
        fit_cylinder_in_region(scene.model, small, scene.right, (0, 0, 10, 10))


@pytest.fixture(scope="module")
def water_scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    """The tank scene in water at verge 0, half size, with its true refractive calibration."""
    folder = tmp_path_factory.mktemp("tank_scene_water")
    truth = capture(folder, target="scene", pairs=1, medium="water", image_scale=SCENE_SCALE)
    calib = calibration_from_truth(truth)
    rig = truth["rig"]
    port = {key: rig["port"][key] for key in ("distance_m", "thickness_m", "n_glass")}
    for side in ("left", "right"):
        calib[side]["port"] = {**port, "n_water": rig["n_water"]}
    calib["model"] = "refractive"
    calib_path = folder / "calib.json"
    calib_path.write_text(json.dumps(calib), encoding="utf-8")
    model: StereoModel = load_stereo_calibration(calib_path)
    view = truth["views"][0]
    return Scene(
        folder=folder,
        truth=truth,
        calib_path=calib_path,
        model=model,
        left_path=folder / view["left"],
        right_path=folder / view["right"],
        left=read_image(folder / view["left"]),
        right=read_image(folder / view["right"]),
    )


def test_pipe_in_water_with_the_refractive_model(water_scene: Scene) -> None:
    """Measured (half size, seed 0): radius +7.5 %, axis distance +9.0 mm (+0.33 %), 0.11 deg.

    The cloud itself is flatter than the pipe in water (its front strip lies 6.5 mm behind the
    true surface, the flanks 2 mm; in air 3-4 mm everywhere): SGBM on the dimmer, blurred water
    images, which the fit follows.
    """
    assert water_scene.model.refractive
    region = pipe_region(water_scene)
    result = fit_cylinder_in_region(water_scene.model, water_scene.left, water_scene.right, region)
    dr, dd, angle = compare(water_scene, result, "water, refractive")
    assert abs(dr) < 0.10
    assert abs(dd) < 0.015
    assert angle < 1.0
    assert result.fit.inlier_ratio > 0.5
