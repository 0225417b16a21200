"""The distance curve of a single target: background subtraction, centroids, z = a * d^b.

The method of the FPGA rig (``docs/calibration.md``, "Distance curve"): a bright target is shown at
known distances; in each raw image it is found by subtracting an image of the empty scene, its
centre of mass gives ``x_L`` and ``x_R``, and the disparity ``d = x_L - x_R`` (pixels of the raw,
unrectified images, as the FPGA rig measured it) is mapped to the distance by a power law
``z = a * d^b`` fitted to the known distances. No camera model is involved, so the curve is only
valid for that rig, its verge position and its medium, and only inside the common field of view of
the two cameras (targets cut off by an image border or seen on different rows are left out).

Manifest (``read_manifest``): a CSV file with the header ``left,right,distance_m`` (more columns
are ignored), image paths relative to the CSV file's folder, distances in metres.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, overload

import cv2
import numpy as np

from backend.calibration.result import parse_json

KIND = "distance_curve"
FORMAT_VERSION = 1
MANIFEST_COLUMNS = ("left", "right", "distance_m")
MIN_POINTS = 3
MIN_DISTANCES = 2
MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per median absolute deviation


class CurveError(ValueError):
    """No target found, images of different sizes, a bad manifest or too few points (one line)."""


@dataclass(frozen=True)
class SpotSettings:
    """How a target is told from the background.

    Attributes:
        threshold_sigma: a pixel belongs to the target when its difference from the background
            exceeds this many noise sigmas (the noise is estimated from the difference image's
            median absolute deviation).
        min_threshold_dn: the threshold is at least this, grey levels (noise-free images).
        open_px: side of the elliptic kernel of the morphological open that drops speckle, pixels
            (1 = no open).
        min_area_px: a blob smaller than this (after the open) is not a target, pixels.
    """

    threshold_sigma: float = 6.0
    min_threshold_dn: float = 5.0
    open_px: int = 3
    min_area_px: int = 12


@dataclass(frozen=True)
class CurveSettings:
    """When a point lies outside the common field of view, and how the fit iterates.

    Attributes:
        max_row_difference: a target whose centroid rows differ between the two images by more
            than this fraction of the image height is outside (a rig that sees the same target on
            different rows sees something else, or through the distorted corner of a lens).
        gauss_newton_iterations: at most this many refinements of the log-log start.
    """

    max_row_difference: float = 0.02
    gauss_newton_iterations: int = 20


@dataclass(frozen=True)
class TargetSpot:
    """The target found in one image.

    Attributes:
        centroid_px: (x, y) intensity-weighted centre of mass, pixels (origin at the centre of the
            top-left pixel).
        area_px: pixels of the blob (after the open).
        bbox: (x, y, w, h) bounding box of the blob, pixels.
        touches_border: the blob reaches the first or last row or column: it is cut off and its
            centroid is biased toward the inside of the image.
        image_size: (w, h) of the image, pixels.
        threshold_dn: the difference threshold used, grey levels.
        noise_dn: the noise sigma of one channel of the difference image, grey levels.
        contrast_dn: the median difference from the background inside the blob, grey levels.
        blobs: blobs of at least ``min_area_px`` found (the largest is the target).
    """

    centroid_px: tuple[float, float]
    area_px: int
    bbox: tuple[int, int, int, int]
    touches_border: bool
    image_size: tuple[int, int]
    threshold_dn: float
    noise_dn: float
    contrast_dn: float
    blobs: int

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        out = asdict(self)
        for key in ("centroid_px", "bbox", "image_size"):
            out[key] = list(out[key])
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TargetSpot:
        """Inverse of ``to_dict``."""
        x, y = (float(v) for v in data["centroid_px"])
        bx, by, bw, bh = (int(v) for v in data["bbox"])
        w, h = (int(v) for v in data["image_size"])
        return cls(
            centroid_px=(x, y),
            area_px=int(data["area_px"]),
            bbox=(bx, by, bw, bh),
            touches_border=bool(data["touches_border"]),
            image_size=(w, h),
            threshold_dn=float(data["threshold_dn"]),
            noise_dn=float(data["noise_dn"]),
            contrast_dn=float(data["contrast_dn"]),
            blobs=int(data["blobs"]),
        )


def _difference(image: np.ndarray, background: np.ndarray) -> tuple[np.ndarray, float]:
    """(h, w) float32 RMS over channels of image - background, and the per-channel noise sigma."""
    signed = image.astype(np.float32) - background.astype(np.float32)
    if signed.ndim == 2:
        signed = signed[:, :, None]
    # the target covers (much) less than half the image: the median and MAD are the background's
    centred = signed - np.median(signed, axis=(0, 1))
    noise = MAD_TO_SIGMA * float(np.median(np.abs(centred)))
    return np.sqrt(np.mean(np.square(signed), axis=2)), noise


def locate_target(
    image: np.ndarray, background: np.ndarray, *, settings: SpotSettings = SpotSettings()
) -> TargetSpot:
    """Find the target in ``image`` by subtracting ``background`` (the same view without it).

    The difference (RMS over the colour channels) is thresholded at ``threshold_sigma`` noise
    sigmas, opened to drop speckle, and the largest blob is the target. Its centre of mass is
    weighted by coverage (``_coverage``): inside pixels count fully, the anti-aliased rim in
    proportion to its difference, so the centroid is sub-pixel without being pulled toward the
    lit side of a shaded target.

    Args:
        image: (h, w) or (h, w, c) image with the target, any integer or float type.
        background: the same camera's image of the scene without the target, same shape.
        settings: threshold and blob rules.

    Returns:
        The target's centroid (pixels of ``image``), area, bounding box and border flag.

    Raises:
        CurveError: the images differ in size, or no blob is found.
    """
    if image.shape[:2] != background.shape[:2] or image.ndim != background.ndim:
        raise CurveError(
            f"the image is {_size_text(image)} but its background is {_size_text(background)}"
        )
    if image.ndim == 3 and image.shape[2] != background.shape[2]:
        raise CurveError(
            f"the image has {image.shape[2]} channels but its background {background.shape[2]}"
        )
    h, w = image.shape[:2]
    difference, noise = _difference(image, background)
    threshold = max(settings.threshold_sigma * noise, settings.min_threshold_dn)
    mask = (difference > threshold).astype(np.uint8)
    if settings.open_px > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (settings.open_px,) * 2)
        mask = np.asarray(cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel), np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = np.flatnonzero(areas >= settings.min_area_px)
    if len(big) == 0:
        largest = int(areas.max()) if len(areas) else 0
        raise CurveError(
            f"no target found: no blob of {settings.min_area_px} px or more differs from the "
            f"background by over {threshold:.1f} grey levels (largest {largest} px)"
        )
    label = 1 + int(big[np.argmax(areas[big])])
    blob = labels == label
    x0, y0, bw, bh = (int(v) for v in stats[label, :4])
    rows, cols, weights = _coverage(difference, blob, noise=noise, threshold=threshold)
    total = float(weights.sum())
    centroid = (float(weights @ cols) / total, float(weights @ rows) / total)
    return TargetSpot(
        centroid_px=centroid,
        area_px=int(stats[label, cv2.CC_STAT_AREA]),
        bbox=(x0, y0, bw, bh),
        touches_border=x0 == 0 or y0 == 0 or x0 + bw == w or y0 + bh == h,
        image_size=(w, h),
        threshold_dn=float(threshold),
        noise_dn=noise,
        contrast_dn=float(np.median(difference[blob])),
        blobs=len(big),
    )


def _coverage(
    difference: np.ndarray, blob: np.ndarray, *, noise: float, threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and weights (how much of each pixel the target covers) of a blob.

    Pixels inside the blob (its neighbours in it too) count fully; the rim (the blob's edge and
    one pixel around it) counts in proportion to its difference above the noise, relative to the
    target's own contrast next to it (the largest inside difference within two pixels). So shading
    across the target does not pull the centroid, and anti-aliased edges still place it to a small
    fraction of a pixel.
    """
    square = np.ones((3, 3), np.uint8)
    mask = blob.astype(np.uint8)
    inner = cv2.erode(mask, square).astype(bool)
    rim = cv2.dilate(mask, square).astype(bool) & ~inner
    local = cv2.dilate(
        np.where(inner, difference, 0.0).astype(np.float32), np.ones((5, 5), np.uint8)
    )
    local = np.maximum(local, threshold)
    weights = np.zeros_like(difference)
    weights[inner] = 1.0
    weights[rim] = np.clip((difference[rim] - noise) / (local[rim] - noise), 0.0, 1.0)
    rows, cols = np.nonzero(inner | rim)
    return rows, cols, weights[rows, cols]


def _size_text(image: np.ndarray) -> str:
    return f"{image.shape[1]}x{image.shape[0]} px"


@dataclass(frozen=True)
class CurvePoint:
    """One target position: the target in both images and its known distance.

    Attributes:
        label: names the point for the user (the manifest row, e.g. "row 3 (left/0003.png)").
        distance_m: known distance of the target (depth along the optical axis), metres.
        left: the target in the left image.
        right: the target in the right image.
    """

    label: str
    distance_m: float
    left: TargetSpot
    right: TargetSpot

    @property
    def disparity_px(self) -> float:
        """``x_L - x_R`` of the raw images, pixels."""
        return self.left.centroid_px[0] - self.right.centroid_px[0]

    @property
    def row_difference_px(self) -> float:
        """``y_L - y_R`` of the raw images, pixels."""
        return self.left.centroid_px[1] - self.right.centroid_px[1]

    def outside_reasons(self, settings: CurveSettings = CurveSettings()) -> tuple[str, ...]:
        """Why the point lies outside the common field of view (empty: it lies inside)."""
        reasons = [
            f"cut off by the {side} image border"
            for side, spot in (("left", self.left), ("right", self.right))
            if spot.touches_border
        ]
        limit = settings.max_row_difference * max(self.left.image_size[1], 1)
        if abs(self.row_difference_px) > limit:
            reasons.append(f"rows differ by {self.row_difference_px:+.1f} px (over {limit:.1f})")
        return tuple(reasons)


@dataclass(frozen=True)
class FittedPoint:
    """A point as the fit saw it.

    Attributes:
        point: the measured point.
        outside: reasons it lies outside the common field of view (empty: inside).
        used: whether it was fitted (inside, or outside with ``include_outside``).
        predicted_m: the curve's distance at its disparity, metres (NaN for a disparity <= 0).
    """

    point: CurvePoint
    outside: tuple[str, ...]
    used: bool
    predicted_m: float

    @property
    def residual_m(self) -> float:
        """Predicted minus known distance, metres."""
        return self.predicted_m - self.point.distance_m

    @property
    def error_percent(self) -> float:
        """Residual relative to the known distance, percent."""
        return 100.0 * self.residual_m / self.point.distance_m

    def to_dict(self) -> dict[str, Any]:
        """JSON form (NaN as null)."""
        p = self.point
        return {
            "label": p.label,
            "distance_m": p.distance_m,
            "disparity_px": p.disparity_px,
            "row_difference_px": p.row_difference_px,
            "predicted_m": _finite_or_none(self.predicted_m),
            "residual_m": _finite_or_none(self.residual_m),
            "error_percent": _finite_or_none(self.error_percent),
            "outside": bool(self.outside),
            "outside_reasons": list(self.outside),
            "used": self.used,
            "left": p.left.to_dict(),
            "right": p.right.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FittedPoint:
        """Inverse of ``to_dict``."""
        point = CurvePoint(
            label=str(data["label"]),
            distance_m=float(data["distance_m"]),
            left=TargetSpot.from_dict(data["left"]),
            right=TargetSpot.from_dict(data["right"]),
        )
        predicted = data["predicted_m"]
        return cls(
            point=point,
            outside=tuple(str(r) for r in data["outside_reasons"]),
            used=bool(data["used"]),
            predicted_m=math.nan if predicted is None else float(predicted),
        )


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class DistanceCurve:
    """The fitted power law ``z = a * d^b`` (z metres, d = x_L - x_R raw-image pixels).

    Attributes:
        a: scale, metres per pixel^b.
        b: exponent (about -1: a pinhole pair gives z = f B / d).
        a_sigma: 1-sigma uncertainty of ``a`` from the fit residuals (NaN with only 2 points).
        b_sigma: 1-sigma uncertainty of ``b``.
        rmse_m: RMS of predicted minus known distance over the fitted points, metres.
        rmse_percent: RMS of the relative error over the fitted points, percent.
        max_error_percent: largest absolute relative error of a fitted point, percent.
        points: every point in input order, fitted or not.
        include_outside: whether points outside the common field of view were fitted.
        settings: the outside rules used.
        provenance: inputs and run record (manifest, image hashes, argv, code version).
        medium: "air" or "water", the medium the targets were in (None: not recorded).
        verge_steps: the stepper position of both cameras, verge steps (None: not recorded).
    """

    a: float
    b: float
    a_sigma: float
    b_sigma: float
    rmse_m: float
    rmse_percent: float
    max_error_percent: float
    points: tuple[FittedPoint, ...]
    include_outside: bool = False
    settings: CurveSettings = CurveSettings()
    provenance: dict[str, Any] = field(default_factory=dict)
    medium: str | None = None
    verge_steps: int | None = None

    @overload
    def distance(self, disparity_px: float) -> float: ...
    @overload
    def distance(self, disparity_px: np.ndarray) -> np.ndarray: ...
    def distance(self, disparity_px: float | np.ndarray) -> float | np.ndarray:
        """Distance(s), metres, predicted for disparity(ies) ``x_L - x_R``, pixels (NaN if <= 0)."""
        d = np.asarray(disparity_px, dtype=np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(d > 0, self.a * np.power(np.where(d > 0, d, 1.0), self.b), np.nan)
        return float(z) if z.ndim == 0 else z

    @property
    def outside_points(self) -> tuple[FittedPoint, ...]:
        """Points outside the common field of view (fitted only with ``include_outside``)."""
        return tuple(p for p in self.points if p.outside)

    @property
    def outside_rmse_percent(self) -> float | None:
        """RMS relative error of the outside points with a prediction, percent (None: none)."""
        errors = [p.error_percent for p in self.outside_points if math.isfinite(p.predicted_m)]
        return float(np.sqrt(np.mean(np.square(errors)))) if errors else None

    def to_dict(self) -> dict[str, Any]:
        """The curve JSON object (``kind: "distance_curve"``, see ``docs/calibration.md``)."""
        return {
            "kind": KIND,
            "format_version": FORMAT_VERSION,
            "model": "z = a * d^b",
            "units": {"z": "m", "d": "px, x_left - x_right of the raw images"},
            "medium": self.medium,
            "verge_steps": self.verge_steps,
            "a": self.a,
            "b": self.b,
            "a_sigma": _finite_or_none(self.a_sigma),
            "b_sigma": _finite_or_none(self.b_sigma),
            "rmse_m": self.rmse_m,
            "rmse_percent": self.rmse_percent,
            "max_error_percent": self.max_error_percent,
            "points_used": sum(p.used for p in self.points),
            "points_outside": len(self.outside_points),
            "outside_rmse_percent": self.outside_rmse_percent,
            "include_outside": self.include_outside,
            "settings": asdict(self.settings),
            "points": [p.to_dict() for p in self.points],
            "provenance": self.provenance,
        }

    def to_json(self, *, indent: int | None = 2) -> str:
        """The curve JSON file's text."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Any) -> DistanceCurve:
        """Read a curve JSON object.

        Raises:
            ValueError: not a distance curve, or a field is missing or malformed.
        """
        if not isinstance(data, dict) or data.get("kind") != KIND:
            raise ValueError(f"not a distance curve (kind must be {KIND!r})")
        try:
            return cls._read(data)
        except ValueError as exc:
            raise ValueError(f"malformed distance curve: {exc}") from None

    @classmethod
    def _read(cls, data: dict[str, Any]) -> DistanceCurve:
        """``from_dict`` past the kind: ValueError naming the field that is wrong."""
        points = data.get("points")
        if not isinstance(points, list):
            raise ValueError(f"field 'points' must be a list, got {_short(points)}")
        fitted = []
        for k, point in enumerate(points):
            try:
                fitted.append(FittedPoint.from_dict(point))
            except KeyError as exc:
                raise ValueError(f"field 'points.{k}' lacks {exc}") from None
            except (TypeError, ValueError, AttributeError) as exc:
                raise ValueError(f"field 'points.{k}' is malformed: {exc}") from None
        settings = data.get("settings")
        if not isinstance(settings, dict):
            raise ValueError(f"field 'settings' must be an object, got {_short(settings)}")
        try:
            curve_settings = CurveSettings(**settings)
        except TypeError as exc:
            raise ValueError(f"field 'settings' is malformed: {exc}") from None
        return cls(
            a=_number(data, "a"),
            b=_number(data, "b"),
            a_sigma=_number(data, "a_sigma", null=True),
            b_sigma=_number(data, "b_sigma", null=True),
            rmse_m=_number(data, "rmse_m"),
            rmse_percent=_number(data, "rmse_percent"),
            max_error_percent=_number(data, "max_error_percent"),
            points=tuple(fitted),
            include_outside=bool(data.get("include_outside", False)),
            settings=curve_settings,
            provenance=dict(data.get("provenance") or {}),
            medium=_medium(data.get("medium")),
            verge_steps=_optional_int(data.get("verge_steps"), "verge_steps"),
        )

    @classmethod
    def from_json(cls, text: str) -> DistanceCurve:
        """Read the curve JSON file's text (see ``from_dict``)."""
        return cls.from_dict(parse_json(text))


def _number(data: dict[str, Any], name: str, *, null: bool = False) -> float:
    """The number ``data[name]`` (NaN for null when ``null``), or one line naming the field."""
    if name not in data:
        raise ValueError(f"field {name!r} is missing")
    value = data[name]
    if value is None and null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"field {name!r} must be a number, got {_short(value)}")
    return float(value)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _medium(value: Any) -> str | None:
    if value is not None and value not in ("air", "water"):
        raise ValueError(f"field 'medium' must be 'air', 'water' or null, got {value!r}")
    return None if value is None else str(value)


def _optional_int(value: Any, name: str) -> int | None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f"field {name!r} must be an integer or null, got {value!r}")
    return value


def _power_law(d: np.ndarray, z: np.ndarray, iterations: int) -> tuple[float, float, np.ndarray]:
    """Fit ``z = a d^b`` minimising the relative error; (a, b, (2, 2) covariance of (ln a, b)).

    A straight line in log-log coordinates starts it (that minimises ``ln(z_fit / z)``, nearly the
    relative error already); Gauss-Newton on ``r = a d^b / z - 1`` then minimises the relative
    error itself, the figure the user is given.
    """
    log_d = np.log(d)
    b, log_a = np.polyfit(log_d, np.log(z), 1)
    params = np.array([log_a, b])
    for _ in range(iterations):
        ratio = np.exp(params[0] + params[1] * log_d) / z
        jacobian = np.column_stack([ratio, ratio * log_d])
        step, *_ = np.linalg.lstsq(jacobian, -(ratio - 1.0), rcond=None)
        params = params + step
        if np.max(np.abs(step)) < 1e-12:
            break
    ratio = np.exp(params[0] + params[1] * log_d) / z
    jacobian = np.column_stack([ratio, ratio * log_d])
    dof = len(d) - 2
    if dof > 0:
        s2 = float(np.sum((ratio - 1.0) ** 2)) / dof
        covariance = s2 * np.linalg.pinv(jacobian.T @ jacobian)
    else:
        covariance = np.full((2, 2), np.nan)
    return float(np.exp(params[0])), float(params[1]), covariance


def fit_curve(
    points: Sequence[CurvePoint],
    *,
    include_outside: bool = False,
    settings: CurveSettings = CurveSettings(),
    provenance: dict[str, Any] | None = None,
    medium: str | None = None,
    verge_steps: int | None = None,
) -> DistanceCurve:
    """Fit ``z = a * d^b`` to targets at known distances.

    Points outside the common field of view (``CurvePoint.outside_reasons``) are left out unless
    ``include_outside``; every point is predicted by the result, so their errors are reported too.

    Args:
        points: the measured targets, at least 3 usable at 2 or more distinct distances.
        include_outside: fit the outside points as well.
        settings: outside rules and iteration limit.
        provenance: stored with the result.
        medium: "air" or "water", recorded with the result (the curve holds in that medium only).
        verge_steps: the verge position the targets were measured at, recorded with the result.

    Returns:
        The curve with a, b (and their 1-sigma uncertainties), RMSE and per-point residuals.

    Raises:
        CurveError: a fitted point's disparity is not positive, or too few usable points.
    """
    outside = [p.outside_reasons(settings) for p in points]
    used = [include_outside or not reasons for reasons in outside]
    for point, use in zip(points, used, strict=True):
        if use and not point.disparity_px > 0:
            raise CurveError(
                f"{point.label}: disparity x_L - x_R = {point.disparity_px:.2f} px is not "
                "positive, so z = a * d^b cannot hold (is the pair swapped, or the rig verged "
                "past parallel?)"
            )
    fitted = [p for p, use in zip(points, used, strict=True) if use]
    distances = {p.distance_m for p in fitted}
    if len(fitted) < MIN_POINTS or len(distances) < MIN_DISTANCES:
        left_out = len(points) - len(fitted)
        note = f"; {left_out} outside the common field of view left out" if left_out else ""
        raise CurveError(
            f"need at least {MIN_POINTS} usable points at {MIN_DISTANCES} or more distinct "
            f"distances, got {len(fitted)} at {len(distances)}{note}"
        )
    d = np.array([p.disparity_px for p in fitted])
    z = np.array([p.distance_m for p in fitted])
    a, b, covariance = _power_law(d, z, settings.gauss_newton_iterations)
    curve = DistanceCurve(
        a=a,
        b=b,
        a_sigma=a * math.sqrt(covariance[0, 0]),
        b_sigma=math.sqrt(covariance[1, 1]),
        rmse_m=math.nan,
        rmse_percent=math.nan,
        max_error_percent=math.nan,
        points=(),
    )
    results = tuple(
        FittedPoint(p, reasons, use, curve.distance(p.disparity_px))
        for p, reasons, use in zip(points, outside, used, strict=True)
    )
    residuals = np.array([r.residual_m for r in results if r.used])
    errors = np.array([r.error_percent for r in results if r.used])
    return DistanceCurve(
        a=a,
        b=b,
        a_sigma=curve.a_sigma,
        b_sigma=curve.b_sigma,
        rmse_m=float(np.sqrt(np.mean(residuals**2))),
        rmse_percent=float(np.sqrt(np.mean(errors**2))),
        max_error_percent=float(np.max(np.abs(errors))),
        points=results,
        include_outside=include_outside,
        settings=settings,
        provenance=dict(provenance or {}),
        medium=_medium(medium),
        verge_steps=verge_steps,
    )


@dataclass(frozen=True)
class ManifestRow:
    """One row of a curve manifest.

    Attributes:
        row: data row number, 1 = the first row after the header.
        left: left image path (resolved against the manifest's folder).
        right: right image path.
        left_text: the left path as written in the manifest.
        distance_m: known distance, metres.
    """

    row: int
    left: Path
    right: Path
    left_text: str
    distance_m: float

    @property
    def label(self) -> str:
        """How messages name the row, e.g. "row 3 (left/0003.png)"."""
        return f"row {self.row} ({self.left_text})"


def read_manifest(path: str | Path) -> list[ManifestRow]:
    """Read and check a curve manifest: header ``left,right,distance_m``, paths relative to it.

    Every image file must exist and every distance be a finite positive number of metres.

    Raises:
        CurveError: unreadable file, missing column, empty, a bad distance or a missing image;
            the message names the manifest and the row.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise CurveError(f"cannot read manifest {path}: {reason}") from None
    reader = csv.DictReader(text.splitlines())
    header = [name.strip() for name in reader.fieldnames or []]
    missing = [c for c in MANIFEST_COLUMNS if c not in header]
    if missing:
        raise CurveError(
            f"{path}: the header must have the columns {','.join(MANIFEST_COLUMNS)} "
            f"(missing {', '.join(missing)})"
        )
    reader.fieldnames = header
    rows: list[ManifestRow] = []
    folder = path.parent
    for k, record in enumerate(reader, start=1):
        values = {c: (record.get(c) or "").strip() for c in MANIFEST_COLUMNS}
        if not any(values.values()):
            continue  # a blank line
        where = f"{path} row {k}"
        for column in ("left", "right"):
            if not values[column]:
                raise CurveError(f"{where}: no {column} image")
            if not (folder / values[column]).is_file():
                raise CurveError(f"{where}: no such {column} image {values[column]}")
        try:
            distance = float(values["distance_m"])
        except ValueError:
            distance = math.nan
            if not values["distance_m"]:
                raise CurveError(f"{where}: no distance_m") from None
        if not (math.isfinite(distance) and distance > 0):
            raise CurveError(
                f"{where}: distance_m must be a positive number of metres, got "
                f"{values['distance_m']!r}"
            )
        rows.append(
            ManifestRow(
                k, folder / values["left"], folder / values["right"], values["left"], distance
            )
        )
    if not rows:
        raise CurveError(f"{path}: no rows after the header")
    return rows


def read_image(path: str | Path) -> tuple[np.ndarray, str]:
    """An image file as (h, w, 3) uint8 BGR (greyscale files too) and its content hash.

    Raises:
        CurveError: the file cannot be read or decoded.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CurveError(f"cannot read image {path}: {exc.strerror or exc}") from None
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise CurveError(f"cannot decode image {path} (corrupt or not an image)")
    return image, hashlib.sha256(data).hexdigest()


def measure_manifest(
    rows: Sequence[ManifestRow],
    background_left: np.ndarray,
    background_right: np.ndarray,
    *,
    settings: SpotSettings = SpotSettings(),
) -> tuple[list[CurvePoint], dict[str, list[str]]]:
    """Locate the target in every manifest row's pair.

    Args:
        rows: the manifest (``read_manifest``).
        background_left: (h, w, 3) left image of the scene without the target.
        background_right: (h, w, 3) right image of the scene without the target.
        settings: how the target is found.

    Returns:
        The points (labelled by row), and each row's label -> [left sha256, right sha256].

    Raises:
        CurveError: an image cannot be read, differs in size from its background, or shows no
            target; the message names the row and the side.
    """
    points: list[CurvePoint] = []
    hashes: dict[str, list[str]] = {}
    for row in rows:
        spots = []
        digests = []
        for side, path, background in (
            ("left", row.left, background_left),
            ("right", row.right, background_right),
        ):
            try:
                image, digest = read_image(path)
                spots.append(locate_target(image, background, settings=settings))
            except CurveError as exc:
                raise CurveError(f"{row.label}: {side} image: {exc}") from None
            digests.append(digest)
        points.append(CurvePoint(row.label, row.distance_m, spots[0], spots[1]))
        hashes[row.label] = digests
    return points, hashes
