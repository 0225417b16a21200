"""Range to one pixel of a raw stereo pair, with its 1-sigma uncertainty.

The pixel of the raw left image is mapped into the rectified left image (a pixel of the rectified
image, ``frame="rectified"``, is taken as it is), the median of the valid
SGBM disparities in a small window around it gives ``d``, and the matched pair of rectified pixels
is triangulated (``backend.stereo.triangulate``: ``Z = f B / d`` for a pinhole model, the exact
refracted rays for a model with flat ports). The uncertainty combines the window's disparity
spread (1.4826 x MAD, a robust sigma) with a 0.25 px matching floor in quadrature and propagates it
as ``dZ = Z^2 / (f B) dd``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import cv2
import numpy as np

from backend.stereo.disparity import DisparitySearch, SgbmSettings, rectified_disparity
from backend.stereo.model import StereoModel
from backend.stereo.rectify import Rectification, rectification
from backend.stereo.triangulate import triangulate_rectified

MATCHING_FLOOR_PX = 0.25
"""Disparity sigma that SGBM's sub-pixel matching reaches at best, pixels."""

MAD_TO_SIGMA = 1.4826
"""Median absolute deviation to standard deviation of a normal distribution."""

LOW_SUPPORT_FRACTION = 0.5
"""Below this share of valid disparities in the window a measurement is flagged ``low_support``."""

DEFAULT_WINDOW = 5
DEFAULT_RANGE_M = (0.5, 10.0)

Frame = Literal["raw", "rectified"]
"""Which left image a measured pixel belongs to: the camera's raw one, or the rectified one."""
FRAMES: tuple[str, ...] = get_args(Frame)


class MeasurementError(ValueError):
    """The pixel cannot be measured (outside the image, no valid disparity, bad arguments)."""


@dataclass(frozen=True)
class Measurement:
    """The stereo range to one pixel of the raw left image.

    Attributes:
        pixel: (x, y) the pixel of the raw left image, pixels.
        rectified_pixel: (x, y) where it lies in the rectified left image, pixels.
        disparity_px: median of the valid disparities in the window, rectified pixels.
        z_m: depth along the left optical axis (left camera frame), metres.
        range_m: Euclidean distance from the left camera centre, metres.
        point_m: (x, y, z) the point in the left camera frame, metres.
        valid_count: valid disparities in the window.
        window_count: pixels of the window inside the image.
        window: side of the square window, pixels.
        disparity_sigma_px: 1-sigma disparity error (window spread and matching floor), pixels.
        z_sigma_m: 1-sigma error of ``z_m``, metres.
        range_sigma_m: 1-sigma error of ``range_m``, metres.
        search: the disparity interval searched.
    """

    pixel: tuple[float, float]
    rectified_pixel: tuple[float, float]
    disparity_px: float
    z_m: float
    range_m: float
    point_m: tuple[float, float, float]
    valid_count: int
    window_count: int
    window: int
    disparity_sigma_px: float
    z_sigma_m: float
    range_sigma_m: float
    search: DisparitySearch

    @property
    def valid_fraction(self) -> float:
        """Share of the window's pixels with a valid disparity."""
        return self.valid_count / self.window_count

    @property
    def low_support(self) -> bool:
        """Fewer than half the window's pixels agree on a disparity: treat the range with doubt.

        Typical of an edge, an occlusion, or a surface outside the working range that SGBM matched
        to something else.
        """
        return self.valid_fraction < LOW_SUPPORT_FRACTION

    def to_dict(self) -> dict[str, object]:
        """JSON-ready fields (``measure --json``)."""
        return {
            "pixel": list(self.pixel),
            "rectified_pixel": list(self.rectified_pixel),
            "disparity_px": self.disparity_px,
            "z_m": self.z_m,
            "range_m": self.range_m,
            "point_m": list(self.point_m),
            "valid_count": self.valid_count,
            "valid_fraction": self.valid_fraction,
            "low_support": self.low_support,
            "window": self.window,
            "disparity_sigma_px": self.disparity_sigma_px,
            "z_sigma_m": self.z_sigma_m,
            "range_sigma_m": self.range_sigma_m,
            "min_disparity": self.search.min_disparity,
            "num_disparities": self.search.num_disparities,
        }


def measure_pixel(
    model: StereoModel,
    left: np.ndarray,
    right: np.ndarray,
    x: float,
    y: float,
    *,
    window: int = DEFAULT_WINDOW,
    range_m: tuple[float, float] = DEFAULT_RANGE_M,
    settings: SgbmSettings | None = None,
    frame: Frame = "raw",
) -> Measurement:
    """Measure the range to pixel (x, y) of the raw (or the rectified) left image.

    Args:
        model: the stereo calibration.
        left: (h, w) or (h, w, 3) uint8 raw left image of the model's image size.
        right: the raw right image, same shape.
        x: column of the left image, pixels (origin at the centre of the top-left pixel).
        y: row of the left image, pixels.
        window: side of the square window of disparities around the pixel, odd, >= 1.
        range_m: (Z_min, Z_max) working depths, metres; sets the disparity search range.
        settings: SGBM settings (default ``SgbmSettings()``).
        frame: ``"raw"``: (x, y) is a pixel of the raw left image; ``"rectified"``: of the
            rectified left image (the frame of the disparity map and the live view's images).

    Returns:
        The measurement, in the left camera frame.

    Raises:
        MeasurementError: images of the wrong size, a pixel outside the image, a bad window or
            range, or no valid disparity in the window.
    """
    try:
        matched = rectified_disparity(model, left, right, range_m=range_m, settings=settings)
    except ValueError as exc:
        raise MeasurementError(str(exc)) from None
    return measure_in_disparity(
        model, matched.disparity, x, y, window=window, search=matched.search, frame=frame
    )


def measure_in_disparity(
    model: StereoModel,
    disparity: np.ndarray,
    x: float,
    y: float,
    *,
    window: int,
    search: DisparitySearch,
    frame: Frame = "raw",
) -> Measurement:
    """Measure pixel (x, y) of the raw (or rectified) left image in a rectified disparity map.

    A raw pixel is rectified first (``Rectification.rectify_left_points``); a rectified pixel
    is used as it is, and its raw pixel read from the left remap table. Both then enter the
    same window median and triangulation at the rectified pixel.

    Args:
        model: the stereo calibration.
        disparity: (h, w) float32 rectified disparity, pixels, NaN invalid (``compute_disparity``).
        x: column of the left image, pixels.
        y: row of the left image, pixels.
        window: side of the square window, odd, >= 1.
        search: the disparity interval the map was searched with.
        frame: ``"raw"`` or ``"rectified"``: which left image (x, y) is a pixel of.

    Returns:
        The measurement, in the left camera frame.
    """
    width, height = model.image_size
    if frame not in FRAMES:
        raise MeasurementError(f"frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    if not (-0.5 <= x < width - 0.5 and -0.5 <= y < height - 0.5):
        image = "rectified image" if frame == "rectified" else "image"  # raw: as vergecal measure
        raise MeasurementError(f"pixel ({x:g}, {y:g}) is outside the {width}x{height} {image}")
    if window < 1 or window % 2 == 0:
        raise MeasurementError(f"the window must be an odd number of pixels >= 1, got {window}")
    rect = rectification(model)
    if frame == "raw":
        raw = (float(x), float(y))
        xr, yr = (float(v) for v in rect.rectify_left_points(np.array([[x, y]]), model)[0])
    else:
        xr, yr = float(x), float(y)
        raw = _raw_of_rectified(rect, xr, yr)
        if not (-0.5 <= raw[0] < width - 0.5 and -0.5 <= raw[1] < height - 0.5):
            raise MeasurementError(
                f"rectified pixel ({x:g}, {y:g}) is in the black border: no raw left pixel "
                "maps there"
            )
    return _measure_rectified(model, disparity, raw, (xr, yr), window=window, search=search)


def _raw_of_rectified(rect: Rectification, xr: float, yr: float) -> tuple[float, float]:
    """The raw left pixel that rectified pixel (xr, yr) samples (the remap table, bilinear)."""
    at_x, at_y = np.array([[xr]], np.float32), np.array([[yr]], np.float32)
    raw = [
        float(cv2.remap(table, at_x, at_y, cv2.INTER_LINEAR, borderValue=-1.0)[0, 0])
        for table in rect.map_left
    ]
    return raw[0], raw[1]


def _measure_rectified(
    model: StereoModel,
    disparity: np.ndarray,
    raw: tuple[float, float],
    rectified: tuple[float, float],
    *,
    window: int,
    search: DisparitySearch,
) -> Measurement:
    """The window median of the disparities around the rectified pixel, triangulated."""
    x, y = raw
    xr, yr = rectified
    col, row = round(xr), round(yr)
    half = window // 2
    rows = slice(max(row - half, 0), max(row + half + 1, 0))
    cols = slice(max(col - half, 0), max(col + half + 1, 0))
    patch = disparity[rows, cols]
    values = patch[np.isfinite(patch)]
    if values.size == 0:
        raise MeasurementError(
            f"no valid disparity in the {window}x{window} window around pixel ({x:g}, {y:g}) "
            f"(rectified ({xr:.1f}, {yr:.1f})): no texture, occluded, not seen by the right "
            f"camera, or outside the working range"
        )
    d = float(np.median(values))
    if d <= 0.0:
        raise MeasurementError(f"disparity {d:g} px at pixel ({x:g}, {y:g}) is not positive")
    spread = MAD_TO_SIGMA * float(np.median(np.abs(values - d)))
    sigma_d = math.hypot(spread, MATCHING_FLOOR_PX)
    point_left = triangulate_rectified(model, np.array([xr]), np.array([yr]), np.array([d]))[0]
    if not np.all(np.isfinite(point_left)):
        raise MeasurementError(f"the rays of pixel ({x:g}, {y:g}) do not meet (d = {d:g} px)")
    z = float(point_left[2])
    rng = float(np.linalg.norm(point_left))
    # Z ~ f B / d: a disparity error moves the point along its ray, every length scales alike
    scale = sigma_d / d
    return Measurement(
        pixel=(float(x), float(y)),
        rectified_pixel=(float(xr), float(yr)),
        disparity_px=d,
        z_m=z,
        range_m=rng,
        point_m=(float(point_left[0]), float(point_left[1]), z),
        valid_count=int(values.size),
        window_count=int(patch.size),
        window=window,
        disparity_sigma_px=sigma_d,
        z_sigma_m=abs(z) * scale,
        range_sigma_m=rng * scale,
        search=search,
    )
