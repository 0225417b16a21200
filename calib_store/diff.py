"""Differences between two calibration documents: parameters, metrics, and the range they imply.

Two stereo documents (``kind: "stereo"``, fields ``left``/``right`` with ``K`` and ``dist``, ``R``
and ``T`` with ``X_right = R X_left + T``, metres) are compared parameter by parameter: fx, fy, cx,
cy and each distortion coefficient per camera (pixels, unitless), the angles of ``R`` as yaw,
pitch, roll in degrees with ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)`` (and the angle of the relative
rotation ``R_b @ R_a.T``), ``T`` and the baseline ``|T|`` in millimetres. Any other kind is
compared leaf by leaf over its numeric fields.

What the difference means, ``range_changes``: a point on the left optical axis at depth Z, seen
with version A (taken as the truth), is read back by version B. In the simple parallel-camera model
the raw disparity is ``d = f_A B_A / Z - f_A yaw_A`` (pixels; small angles), and B reads
``Z_B = f_B B_B / (d + f_B yaw_B)``, so a yaw difference ``dyaw`` gives about ``-(Z^2/B) dyaw``
and a baseline or focal change gives ``Z (f_B B_B)/(f_A B_A) - Z``. ``f`` is the left camera's
fx, ``B`` the baseline; principal points, distortion, pitch and roll do not enter this model.

Two distance curves (``kind: "distance_curve"``, ``z = a d^b``) compare ``a`` and ``b``, and their
range change is exact: the disparity ``d = (Z / a_A)^(1 / b_A)`` that A maps to Z is read by B as
``a_B d^b_B``. Two verged models compare their polynomial ``coefficients`` (no range change: that
needs a verge position). Documents of different kinds are not compared.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from calib_store.db import StoreError

DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty")
"""OpenCV's order of distortion coefficients."""

RANGE_DISTANCES_M = (1.0, 2.0, 3.0)


@dataclass(frozen=True)
class Change:
    """One compared value: ``a`` and ``b`` (None where a side lacks it), ``delta = b - a``."""

    name: str
    a: float | None
    b: float | None
    delta: float | None
    unit: str


@dataclass(frozen=True)
class RangeChange:
    """The depth version B reads for a point on the axis at ``distance_m`` under version A.

    Attributes:
        distance_m: true depth Z (metres).
        z_b_m: depth read by B (metres).
        change_m: ``z_b_m - distance_m``.
        percent: ``100 * change_m / distance_m``.
    """

    distance_m: float
    z_b_m: float
    change_m: float
    percent: float


@dataclass(frozen=True)
class VersionDiff:
    """Parameters, metrics and range changes from A to B (``to_dict`` for JSON)."""

    parameters: tuple[Change, ...]
    metrics: tuple[Change, ...]
    range_changes: tuple[RangeChange, ...]
    warnings: tuple[str, ...] = ()
    """Why the range changes mislead (different media, a refractive model), one line each."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON object: ``warnings``, ``parameters``, ``metrics``, ``range_changes`` lists."""
        return {
            "warnings": list(self.warnings),
            "parameters": [asdict(c) for c in self.parameters],
            "metrics": [asdict(c) for c in self.metrics],
            "range_changes": [asdict(c) for c in self.range_changes],
        }


def diff_versions(
    doc_a: dict[str, Any],
    doc_b: dict[str, Any],
    metrics_a: dict[str, Any] | None = None,
    metrics_b: dict[str, Any] | None = None,
    *,
    distances_m: Sequence[float] = RANGE_DISTANCES_M,
    rigs: tuple[str, str] | None = None,
    verge_steps: tuple[Any, Any] | None = None,
) -> VersionDiff:
    """Compare two calibration documents and their metrics (A is the reference).

    Args:
        doc_a: parameters of version A.
        doc_b: parameters of version B.
        metrics_a: metrics of A (numeric leaves compared).
        metrics_b: metrics of B.
        distances_m: depths for the range changes (stereo only), metres.
        rigs: the rigs of A and B (a warning when they differ).
        verge_steps: the verge positions of A and B (stereo and curves: a warning when both
            are recorded and differ).

    Raises:
        StoreError: documents of different kinds, or a stereo document that lacks K, R or T, or a
            curve whose a, b are not finite numbers (a != 0, b != 0).
    """
    kinds = doc_a.get("kind"), doc_b.get("kind")
    if kinds[0] != kinds[1]:
        raise StoreError(f"cannot compare a {kinds[0]} document with a {kinds[1]} one")
    warnings: tuple[str, ...] = ()
    ranges: tuple[RangeChange, ...] = ()
    if _is_stereo(doc_a) and _is_stereo(doc_b):
        parameters = tuple(stereo_parameter_changes(doc_a, doc_b))
        ranges = tuple(range_changes(doc_a, doc_b, distances_m))
        warnings = range_warnings(doc_a, doc_b)
    elif kinds[0] == "distance_curve":
        parameters = tuple(_leaf_changes(_pick(doc_a, CURVE_FIELDS), _pick(doc_b, CURVE_FIELDS)))
        ranges = tuple(curve_range_changes(doc_a, doc_b, distances_m))
        warnings = _medium_warning(doc_a, doc_b)
    elif kinds[0] == "verged_model":
        parameters = tuple(_leaf_changes(_pick(doc_a, VERGED_FIELDS), _pick(doc_b, VERGED_FIELDS)))
    else:
        parameters = tuple(_leaf_changes(doc_a, doc_b))
    warnings += size_warning(doc_a, doc_b)
    if rigs is not None and rigs[0] != rigs[1]:
        warnings += (f"A is of rig {rigs[0]!r}, B of rig {rigs[1]!r}",)
    if (
        kinds[0] in ("stereo", "distance_curve")
        and verge_steps is not None
        and None not in verge_steps
        and verge_steps[0] != verge_steps[1]
    ):
        warnings += (
            f"A holds at verge position {verge_steps[0]}, B at {verge_steps[1]}: "
            "the difference includes the verge",
        )
    return VersionDiff(
        parameters=parameters,
        metrics=tuple(_leaf_changes(metrics_a or {}, metrics_b or {})),
        range_changes=ranges,
        warnings=warnings,
    )


def range_warnings(doc_a: dict[str, Any], doc_b: dict[str, Any]) -> tuple[str, ...]:
    """Why the range changes of two stereo documents mislead, one line each (none: they don't).

    The range model compares pinhole cameras in one medium: versions of different media (air vs
    water) differ by the refraction, not by a calibration error, and a refractive model's ``K`` is
    the in-air one (the flat port is left out of the model).
    """
    warnings = list(_medium_warning(doc_a, doc_b))
    refractive = [name for name, doc in (("A", doc_a), ("B", doc_b)) if _is_refractive(doc)]
    if len(refractive) == 1:
        warnings.append(
            f"{refractive[0]} is refractive: its K is the in-air one, "
            "the range model here ignores the port"
        )
    elif refractive:
        warnings.append(
            "A and B are refractive: their K is the in-air one, "
            "the range model here ignores the port"
        )
    return tuple(warnings)


def size_warning(doc_a: dict[str, Any], doc_b: dict[str, Any]) -> tuple[str, ...]:
    """A warning when both documents say their ``image_size`` [w, h] and the sizes differ.

    K and the distortion are in pixels of the calibration's images: versions for other image
    sizes (another camera, or another resolution of it) compare different cameras.
    """
    sizes = doc_a.get("image_size"), doc_b.get("image_size")
    if None in sizes or sizes[0] == sizes[1]:
        return ()
    a, b = (_size_text(size) for size in sizes)
    return (
        f"A is for {a} images, B for {b}: other cameras or resolutions, "
        "the pixel parameters and ranges do not compare",
    )


def _size_text(size: Any) -> str:
    if isinstance(size, list | tuple) and len(size) == 2:
        return f"{size[0]}x{size[1]}"
    return str(size)


def _medium_warning(doc_a: dict[str, Any], doc_b: dict[str, Any]) -> tuple[str, ...]:
    if doc_a.get("medium") == doc_b.get("medium"):
        return ()
    return (
        f"A is {doc_a.get('medium')}, B is {doc_b.get('medium')}: "
        "the range change compares different media",
    )


CURVE_FIELDS = ("a", "b")
VERGED_FIELDS = ("coefficients",)


def _pick(doc: dict[str, Any], names: Sequence[str]) -> dict[str, Any]:
    return {name: doc.get(name) for name in names}


def curve_range_changes(
    doc_a: dict[str, Any], doc_b: dict[str, Any], distances_m: Sequence[float]
) -> Iterator[RangeChange]:
    """The distance curve B gives for the disparity that curve A maps to each of ``distances_m``."""
    (a_a, b_a), (a_b, b_b) = (_power_law(doc, side) for doc, side in ((doc_a, "A"), (doc_b, "B")))
    for z in distances_m:
        disparity_px = (z / a_a) ** (1.0 / b_a)
        z_b = a_b * disparity_px**b_b
        yield RangeChange(distance_m=z, z_b_m=z_b, change_m=z_b - z, percent=100.0 * (z_b - z) / z)


def _power_law(doc: dict[str, Any], side: str) -> tuple[float, float]:
    """(a, b) of a curve document (a > 0, b != 0)."""
    a, b = (_array(doc.get(name), (), f"{side}.{name}") for name in CURVE_FIELDS)
    if not (a > 0 and b != 0):
        raise StoreError(
            f"curve {side} has a = {float(a):g}, b = {float(b):g}: needs a > 0, b != 0"
        )
    return float(a), float(b)


def ypr_deg(R: np.ndarray) -> tuple[float, float, float]:
    """Yaw, pitch, roll (degrees) of a rotation ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)``."""
    yaw = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
    pitch = math.atan2(R[2, 1], R[2, 2])
    roll = math.atan2(R[1, 0], R[0, 0])
    return math.degrees(yaw) + 0.0, math.degrees(pitch) + 0.0, math.degrees(roll) + 0.0


def rotation_angle_deg(R: np.ndarray) -> float:
    """The angle (degrees, 0..180) of the rotation ``R``, accurate near 0.

    ``atan2(|axial part|, cos part)``: ``arccos`` of the trace loses half the digits near 0
    (an identity that is off by 1e-16 reads 1e-6 degrees).
    """
    axial = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.degrees(math.atan2(float(np.linalg.norm(axial)) / 2.0, (np.trace(R) - 1.0) / 2.0))


def stereo_parameter_changes(doc_a: dict[str, Any], doc_b: dict[str, Any]) -> Iterator[Change]:
    """Changes of the intrinsics per camera, then R (degrees), T and the baseline (millimetres)."""
    for side in ("left", "right"):
        Ka, Kb = _camera_matrix(doc_a, side), _camera_matrix(doc_b, side)
        for name, (i, j) in (("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))):
            yield _change(f"{side}.{name}", Ka[i, j], Kb[i, j], "px")
        da, db = _dist(doc_a, side), _dist(doc_b, side)
        for k in range(max(len(da), len(db))):
            yield _change(
                f"{side}.dist.{DIST_NAMES[k] if k < len(DIST_NAMES) else k}",
                da[k] if k < len(da) else None,
                db[k] if k < len(db) else None,
                "",
            )
    Ra, Rb = _rotation(doc_a), _rotation(doc_b)
    for name, a, b in zip(("yaw", "pitch", "roll"), ypr_deg(Ra), ypr_deg(Rb), strict=True):
        yield _change(f"R.{name}_deg", a, b, "deg")
    yield Change("R.relative_angle_deg", None, None, rotation_angle_deg(Rb @ Ra.T), "deg")
    Ta, Tb = _translation(doc_a) * 1000.0, _translation(doc_b) * 1000.0
    for k, axis in enumerate("xyz"):
        yield _change(f"T.{axis}_mm", Ta[k], Tb[k], "mm")
    yield _change("baseline_mm", float(np.linalg.norm(Ta)), float(np.linalg.norm(Tb)), "mm")


def range_changes(
    doc_a: dict[str, Any], doc_b: dict[str, Any], distances_m: Sequence[float]
) -> Iterator[RangeChange]:
    """The depth B reads for on-axis points at ``distances_m`` under A (see the module doc)."""
    f_a = float(_camera_matrix(doc_a, "left")[0, 0])
    f_b = float(_camera_matrix(doc_b, "left")[0, 0])
    B_a, B_b = (
        float(np.linalg.norm(_translation(doc_a))),
        float(np.linalg.norm(_translation(doc_b))),
    )
    yaw_a, yaw_b = (math.radians(ypr_deg(_rotation(d))[0]) for d in (doc_a, doc_b))
    for z in distances_m:
        disparity = f_a * B_a / z - f_a * yaw_a
        denominator = disparity + f_b * yaw_b
        z_b = f_b * B_b / denominator if denominator > 0 else math.inf
        yield RangeChange(distance_m=z, z_b_m=z_b, change_m=z_b - z, percent=100.0 * (z_b - z) / z)


def _is_refractive(doc: dict[str, Any]) -> bool:
    return doc.get("model") == "refractive"


def _is_stereo(doc: dict[str, Any]) -> bool:
    return doc.get("kind") == "stereo" and all(k in doc for k in ("left", "right", "R", "T"))


def _array(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise StoreError(f"field {name!r} is not numeric") from None
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise StoreError(f"field {name!r} must be finite numbers of shape {shape}")
    return array


def _camera_matrix(doc: dict[str, Any], side: str) -> np.ndarray:
    camera = doc.get(side)
    return _array(camera.get("K") if isinstance(camera, dict) else None, (3, 3), f"{side}.K")


def _dist(doc: dict[str, Any], side: str) -> list[float]:
    camera = doc.get(side)
    values = camera.get("dist", []) if isinstance(camera, dict) else []
    return [float(v) for v in _array(values, (len(values),), f"{side}.dist")]


def _rotation(doc: dict[str, Any]) -> np.ndarray:
    return _array(doc.get("R"), (3, 3), "R")


def _translation(doc: dict[str, Any]) -> np.ndarray:
    return _array(doc.get("T"), (3,), "T").reshape(3)


def _change(name: str, a: float | None, b: float | None, unit: str) -> Change:
    a = None if a is None else float(a)
    b = None if b is None else float(b)
    return Change(name, a, b, None if a is None or b is None else b - a, unit)


UNIT_SUFFIXES = (
    ("_px", "px"),
    ("_percent", "%"),
    ("_mm", "mm"),
    ("_m", "m"),
    ("_deg", "deg"),
    ("_rad", "rad"),
)
"""A field's unit from its name's ending (``rms_px``: pixels)."""


def unit_of(name: str) -> str:
    """The unit a field's dotted name says (its last part's suffix, ``UNIT_SUFFIXES``), or ""."""
    last = name.rsplit(".", 1)[-1]
    if last.isdigit() and "." in name:  # a list item: the list's name says the unit
        last = name.rsplit(".", 2)[-2]
    return next(
        (unit for suffix, unit in UNIT_SUFFIXES if last.endswith(suffix) or last == suffix[1:]),
        "",
    )


def _leaf_changes(a: Any, b: Any) -> Iterator[Change]:
    """Numeric leaves of two JSON values, by dotted path (list items by index), sorted by path."""
    leaves_a, leaves_b = dict(_leaves(a, "")), dict(_leaves(b, ""))
    for name in sorted(set(leaves_a) | set(leaves_b)):
        va, vb = leaves_a.get(name), leaves_b.get(name)
        if va != vb or va is None:
            yield _change(name, va, vb, unit_of(name))


SHOWN_TOLERANCE = 1e-9
"""A change is worth showing when ``|delta|`` exceeds this, both absolute and relative."""


def is_significant(change: Change, *, tolerance: float = SHOWN_TOLERANCE) -> bool:
    """True when the change is more than rounding: ``|delta|`` above ``tolerance`` both absolute
    and relative to the larger of ``|a|``, ``|b|``; a value only one side has always is."""
    if change.delta is None:
        return True
    scale = max(abs(change.a or 0.0), abs(change.b or 0.0))
    return abs(change.delta) > tolerance and abs(change.delta) > tolerance * scale


def _leaves(value: Any, prefix: str) -> Iterator[tuple[str, float]]:
    if isinstance(value, bool):
        return
    if isinstance(value, int | float):
        if math.isfinite(value):
            yield prefix, float(value)
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _leaves(item, f"{prefix}.{index}" if prefix else str(index))
