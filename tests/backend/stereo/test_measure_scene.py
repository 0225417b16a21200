"""Range to the tank scene's objects with the true calibration (simulated rig in air, half size)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import pytest

from backend.stereo import MeasurementError, measure_pixel, rectification
from backend.stereo.disparity import rectified_disparity
from backend.stereo.measure import DEFAULT_RANGE_M, measure_in_disparity
from tests.backend.stereo.conftest import Scene

pytestmark = pytest.mark.slow  # the session's scene takes ~8 s to render on 2 cores

TOLERANCE = 0.02
"""Relative range error allowed with the true calibration (measured: under 0.5 %)."""


def project(scene: Scene, side: str, points_left: np.ndarray) -> np.ndarray:
    """(N, 2) true pixels of (N, 3) left-camera-frame points in camera ``side``."""
    rvec: np.ndarray = np.zeros(3)
    tvec: np.ndarray = np.zeros(3)
    if side == "right":
        rvec = cv2.Rodrigues(np.array(scene.truth["R"]))[0].ravel()
        tvec = np.array(scene.truth["T"])
    cam = scene.truth[side]
    pixels, _ = cv2.projectPoints(
        np.asarray(points_left, dtype=np.float64).reshape(-1, 1, 3),
        rvec,
        tvec,
        np.array(cam["K"]),
        np.array(cam["dist"]),
    )
    return pixels.reshape(-1, 2)


def near_surface_range(obj: dict[str, Any], point: np.ndarray) -> float:
    """True range to the object's surface facing the cameras, on the ray through ``point``.

    ``point`` lies on the object's axis; the bars' front face is half a width nearer in depth,
    a round object's surface one radius nearer along the ray (the cone's radius at its centroid,
    a quarter of its height above the base, is 3/4 of the base radius).
    """
    distance = float(np.linalg.norm(point))
    if obj["kind"] == "bar":
        return distance * (point[2] - obj["width_m"] / 2) / point[2]
    radius = obj["radius_m"] * (0.75 if obj["kind"] == "cone" else 1.0)
    return distance - radius


def check(scene: Scene, obj: dict[str, Any], point: np.ndarray, *, window: int = 5) -> float:
    ((x, y),) = project(scene, "left", point[None])
    result = measure_pixel(scene.model, scene.left, scene.right, x, y, window=window)
    expected = near_surface_range(obj, point)
    error = (result.range_m - expected) / expected
    print(
        f"{obj['name']:>9} pixel ({x:6.1f}, {y:6.1f}) d {result.disparity_px:7.2f} px range "
        f"{result.range_m:.4f} m (true {expected:.4f}) error {100 * error:+.2f} % "
        f"sigma {1000 * result.range_sigma_m:.1f} mm"
    )
    assert result.valid_count > 0
    assert abs(error) < TOLERANCE
    # z and the point agree with the range and each other (left camera frame)
    assert np.linalg.norm(result.point_m) == pytest.approx(result.range_m)
    assert result.point_m[2] == result.z_m
    assert result.z_m == pytest.approx(expected * point[2] / np.linalg.norm(point), rel=TOLERANCE)
    # the 1-sigma is honest: the error is within 4 sigma plus the truth's own 1 mm slack
    assert abs(result.range_m - expected) < 4 * result.range_sigma_m + 0.001
    return error


def test_objects_at_their_true_ranges(scene: Scene) -> None:
    names = {o["name"] for o in scene.objects}
    assert names >= {"bar_left", "bar_right", "cone", "pvc_pipe", "bar_far"}
    depths = []
    for obj in scene.objects:
        check(scene, obj, np.array(obj["position_m"]))
        depths.append(obj["z_m"])
    assert min(depths) < 1.2 and max(depths) > 3.0  # 1.125 .. 3.125 m


def test_a_rectified_pixel_measures_as_the_raw_pixel_it_maps_from(scene: Scene) -> None:
    """``frame="rectified"`` enters at the rectified pixel: the same range as its raw pixel."""
    matched = rectified_disparity(scene.model, scene.left, scene.right, range_m=DEFAULT_RANGE_M)
    for obj in scene.objects:
        ((x, y),) = project(scene, "left", np.array(obj["position_m"])[None])
        raw = measure_in_disparity(
            scene.model, matched.disparity, x, y, window=5, search=matched.search
        )
        xr, yr = raw.rectified_pixel
        rect = measure_in_disparity(
            scene.model,
            matched.disparity,
            xr,
            yr,
            window=5,
            search=matched.search,
            frame="rectified",
        )
        assert rect.rectified_pixel == (xr, yr)
        assert rect.pixel == pytest.approx((x, y), abs=0.05)  # read back from the remap table
        assert (rect.range_m, rect.z_m, rect.disparity_px) == (
            raw.range_m,
            raw.z_m,
            raw.disparity_px,
        )
        expected = near_surface_range(obj, np.array(obj["position_m"]))
        assert abs(rect.range_m - expected) / expected < TOLERANCE, obj["name"]
    height = scene.model.image_size[1]
    for x, y in ((-1.0, 10.0), (10.0, height - 0.5)):
        with pytest.raises(MeasurementError, match="outside the 646x482 rectified image"):
            measure_pixel(scene.model, scene.left, scene.right, x, y, frame="rectified")
    with pytest.raises(MeasurementError, match="no valid disparity"):
        flat = np.full_like(scene.left, 128)
        measure_pixel(scene.model, flat, flat, 300.0, 200.0, frame="rectified")
    with pytest.raises(MeasurementError, match="frame must be one of raw, rectified"):
        measure_pixel(scene.model, scene.left, scene.right, 9.0, 9.0, frame="warped")  # type: ignore[arg-type]


BORDER_PX = 3
"""How close to the image border the border points are, in the camera nearer to its border."""


def _axis_point_near_border(scene: Scene, obj: dict[str, Any], edge: str) -> np.ndarray:
    """The point on a bar's axis closest to the top or bottom border that both cameras see."""
    height = scene.model.image_size[1]
    s = np.linspace(-obj["length_m"] / 2, obj["length_m"] / 2, 4801)
    points = np.array(obj["position_m"]) + s[:, None] * np.array(obj["axis_direction"])
    rows = np.stack([project(scene, side, points)[:, 1] for side in ("left", "right")])
    gap = rows.min(axis=0) if edge == "top" else height - 1 - rows.max(axis=0)
    gap = np.where(gap >= BORDER_PX, gap, np.inf)
    return points[int(np.argmin(gap))]


@pytest.mark.parametrize(("name", "edge"), [("bar_right", "top"), ("bar_left", "bottom")])
def test_object_at_the_image_border(scene: Scene, name: str, edge: str) -> None:
    """A bar 3 px from the top or bottom border (of the nearer camera) still gets a range."""
    width, height = scene.model.image_size
    obj = next(o for o in scene.objects if o["name"] == name)
    point = _axis_point_near_border(scene, obj, edge)
    rows = []
    for side in ("left", "right"):
        x, y = project(scene, side, point[None])[0]
        assert 0 <= x < width and 0 <= y < height, f"the {side} camera must see the point"
        rows.append(y)
    assert min(min(rows), height - 1 - max(rows)) < BORDER_PX + 0.5
    check(scene, obj, point, window=3)


def test_no_valid_disparity_fails_clearly(scene: Scene) -> None:
    flat = np.full_like(scene.left, 128)
    with pytest.raises(MeasurementError, match="no valid disparity"):
        measure_pixel(scene.model, flat, flat, 300.0, 200.0)


def test_pixel_the_right_camera_does_not_see(scene: Scene) -> None:
    """The top-left corner (the back wall, ~56 px of disparity) lies left of the right image."""
    with pytest.raises(MeasurementError, match="no valid disparity"):
        measure_pixel(scene.model, scene.left, scene.right, 5.0, 5.0)


def test_bad_arguments(scene: Scene) -> None:
    with pytest.raises(MeasurementError, match="outside"):
        measure_pixel(scene.model, scene.left, scene.right, 646.0, 10.0)
    with pytest.raises(MeasurementError, match="outside"):
        measure_pixel(scene.model, scene.left, scene.right, 10.0, -1.0)
    with pytest.raises(MeasurementError, match="odd"):
        measure_pixel(scene.model, scene.left, scene.right, 10.0, 10.0, window=4)
    with pytest.raises(MeasurementError, match="0 < min < max"):
        measure_pixel(scene.model, scene.left, scene.right, 10.0, 10.0, range_m=(3.0, 1.0))
    with pytest.raises(MeasurementError, match="the left image is 323x241"):
        small = cv2.resize(scene.left, (323, 241))
        measure_pixel(scene.model, small, scene.right, 10.0, 10.0)


def test_working_range_limits_the_search(scene: Scene) -> None:
    """Limited to 2-4 m, the near bar (1.125 m) is not searched: no range, or a doubtful one."""
    bar = next(o for o in scene.objects if o["name"] == "bar_left")
    ((x, y),) = project(scene, "left", np.array(bar["position_m"])[None])
    near = measure_pixel(scene.model, scene.left, scene.right, x, y, range_m=(0.5, 10.0))
    rect = rectification(scene.model)
    assert near.search.max_disparity >= rect.focal_px * rect.baseline_m / 0.5
    assert not near.low_support and near.valid_fraction == 1.0
    try:
        limited = measure_pixel(scene.model, scene.left, scene.right, x, y, range_m=(2.0, 4.0))
    except MeasurementError:
        return
    assert limited.low_support  # measured: 3 of 25 valid, a false match at 3.78 m
    assert limited.range_m > 1.9  # whatever it found lies inside the searched range
