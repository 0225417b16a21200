"""Range accuracy of a calibration on a scene with known geometry (the simulator's ``truth.json``).

For every object of a view (bars, cone, pipe of the tank scene), two test points: the object's
reference point (``position_m``, on its axis at camera height, near the image centre) and, for
objects with an axis (bars, pipes), the point of the axis nearest to the top or bottom border that
both cameras still see (``edge``), where an approximate lens or port model errs most. Each point is
measured like ``vergecal measure`` does (SGBM window median), and compared with the true range to
the object's surface facing the cameras (exact ray intersections for pipes and cones).

The true pixels of a point come from the true in-air intrinsics, extrinsics and, in water, the
true flat port (``backend.stereo.refraction``), all read from the truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.stereo.measure import MeasurementError, measure_pixel
from backend.stereo.model import CameraIntrinsics, FlatPort, StereoModel
from backend.stereo.refraction import project_through_port

EDGE_MARGIN_PX = 4.0
"""How far from the border an edge point stays, in the camera nearer to the border, pixels."""

EDGE_KINDS = ("bar", "pipe")
AXIS_SAMPLES = 2401


@dataclass(frozen=True)
class RangeCheck:
    """One measured test point.

    Attributes:
        name: the object's name.
        where: "centre" (the reference point) or "edge" (near the top or bottom border).
        pixel: (x, y) raw left-image pixel measured.
        true_range_m: range to the object's facing surface along the ray, metres.
        range_m: measured range, metres, or None when measurement failed.
        error_percent: 100 (measured - true) / true, or None.
        note: why it failed, or "".
    """

    name: str
    where: str
    pixel: tuple[float, float]
    true_range_m: float
    range_m: float | None
    error_percent: float | None
    note: str = ""


def true_cameras(truth: dict[str, Any]) -> tuple[CameraIntrinsics, CameraIntrinsics]:
    """The true left and right cameras of a truth file (with the port when it is in water)."""
    port = None
    if truth["medium"] == "water":
        spec = truth["rig"]["port"]
        port = FlatPort(
            spec["distance_m"], spec["thickness_m"], spec["n_glass"], truth["rig"]["n_water"]
        )
    cameras = []
    for side in ("left", "right"):
        K = tuple(tuple(float(v) for v in row) for row in truth[side]["K"])
        dist = tuple(float(v) for v in truth[side]["dist"])
        cameras.append(CameraIntrinsics(K=K, dist=dist, rms_px=0.0, port=port))
    return cameras[0], cameras[1]


def true_pixels(truth: dict[str, Any], side: str, points_left: np.ndarray) -> np.ndarray:
    """(N, 2) true raw pixels in camera ``side`` of (N, 3) left-camera-frame points, metres."""
    points = np.asarray(points_left, dtype=np.float64).reshape(-1, 3)
    if side == "right":
        points = points @ np.array(truth["R"]).T + np.array(truth["T"])
    camera = true_cameras(truth)[0 if side == "left" else 1]
    if camera.port is not None:
        return project_through_port(camera, points)
    import cv2

    pixels, _ = cv2.projectPoints(
        points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K_array, camera.dist_array
    )
    return np.asarray(pixels.reshape(-1, 2), dtype=np.float64)


def surface_range(obj: dict[str, Any], point: np.ndarray) -> float:
    """True range to the object's surface facing the cameras, on the ray through axis ``point``.

    Pipes and cones: the exact intersection of the ray from the left camera centre with the
    cylinder or the cone's lateral surface (the nearer root). Bars: their front face, half a width
    nearer in depth than the axis (the face is square to the left camera's axis at verge 0).
    """
    distance = float(np.linalg.norm(point))
    if obj["kind"] == "bar":
        return distance * (point[2] - obj["width_m"] / 2) / point[2]
    u = np.asarray(point, dtype=np.float64) / distance
    axis = np.asarray(obj["axis_direction"], dtype=np.float64)
    axis /= np.linalg.norm(axis)
    if obj["kind"] == "cone":
        # apex A, half-angle tan = r / h; |w|^2 = (1 + k) (w.a)^2 on the surface, w = t u - A
        apex = np.asarray(obj["centre_m"]) + obj["length_m"] * axis
        k = (obj["radius_m"] / obj["length_m"]) ** 2
        ua, aa = float(u @ axis), float(apex @ axis)
        roots = _roots(
            1.0 - (1.0 + k) * ua * ua,
            -2.0 * float(u @ apex) + 2.0 * (1.0 + k) * ua * aa,
            float(apex @ apex) - (1.0 + k) * aa * aa,
        )
        along = [aa - t * ua for t in roots]  # distance from the apex toward the base
        hits = [t for t, s in zip(roots, along, strict=True) if 0.0 <= s <= obj["length_m"]]
    else:
        # cylinder through the axis point: |w - (w.a) a| = r, w = t u - C
        centre = np.asarray(point, dtype=np.float64)
        u_perp = u - (u @ axis) * axis
        c_perp = centre - (centre @ axis) * axis
        hits = _roots(
            float(u_perp @ u_perp),
            -2.0 * float(u_perp @ c_perp),
            float(c_perp @ c_perp) - obj["radius_m"] ** 2,
        )
    positive = [t for t in hits if t > 0]
    if not positive:
        raise ValueError(f"the ray through {obj['name']}'s axis point misses its surface")
    return float(min(positive))


def _roots(a: float, b: float, c: float) -> list[float]:
    """Real roots of a t^2 + b t + c = 0."""
    if abs(a) < 1e-15:
        return [-c / b] if b else []
    disc = b * b - 4.0 * a * c
    if disc < 0:
        return []
    root = np.sqrt(disc)
    return [(-b - root) / (2.0 * a), (-b + root) / (2.0 * a)]


def edge_point(truth: dict[str, Any], obj: dict[str, Any]) -> np.ndarray | None:
    """The point of an object's axis nearest to the top or bottom border seen by both cameras."""
    if obj["kind"] not in EDGE_KINDS or "centre_m" not in obj:
        return None
    width, height = truth["left"]["image_size"]
    half = obj["length_m"] / 2
    s = np.linspace(-half, half, AXIS_SAMPLES)
    points = np.array(obj["centre_m"]) + s[:, None] * np.array(obj["axis_direction"])
    pixels = np.stack([true_pixels(truth, side, points) for side in ("left", "right")])
    inside = np.all(
        (pixels[..., 0] >= EDGE_MARGIN_PX)
        & (pixels[..., 0] <= width - 1 - EDGE_MARGIN_PX)
        & (pixels[..., 1] >= EDGE_MARGIN_PX)
        & (pixels[..., 1] <= height - 1 - EDGE_MARGIN_PX),
        axis=0,
    )
    if not inside.any():
        return None
    rows = pixels[..., 1]
    gap = np.minimum(rows.min(axis=0), height - 1 - rows.max(axis=0))
    gap = np.where(inside, gap, np.inf)
    return np.asarray(points[int(np.argmin(gap))])


def check_ranges(
    model: StereoModel,
    left: np.ndarray,
    right: np.ndarray,
    truth: dict[str, Any],
    *,
    view: int = 0,
    window: int = 5,
    range_m: tuple[float, float] = (0.8, 5.0),
    objects: Sequence[str] | None = None,
) -> list[RangeCheck]:
    """Measure every test point of one view of a truth file with ``model``.

    Args:
        model: the calibration under test (any kind ``measure`` accepts).
        left: (h, w[, 3]) uint8 raw left image of the view.
        right: the raw right image.
        truth: the parsed ``truth.json`` of the capture.
        view: index of the view in ``truth["views"]``.
        window: measurement window, pixels (odd).
        range_m: working depths, metres (the disparity search range).
        objects: names of the objects to check (default all with ground truth).

    Returns:
        One ``RangeCheck`` per test point, centre first then edge, in the truth's object order.
    """
    checks = []
    for obj in truth["views"][view]["objects"]:
        if objects is not None and obj["name"] not in objects:
            continue
        points = [("centre", np.array(obj["position_m"]))]
        edge = edge_point(truth, obj)
        if edge is not None:
            points.append(("edge", edge))
        for where, point in points:
            ((x, y),) = true_pixels(truth, "left", point[None])
            expected = surface_range(obj, point)
            try:
                result = measure_pixel(model, left, right, x, y, window=window, range_m=range_m)
            except MeasurementError as exc:
                checks.append(
                    RangeCheck(obj["name"], where, (x, y), expected, None, None, str(exc))
                )
                continue
            error = 100.0 * (result.range_m - expected) / expected
            checks.append(
                RangeCheck(
                    obj["name"], where, (float(x), float(y)), expected, result.range_m, error
                )
            )
    return checks
