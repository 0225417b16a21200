"""The stereo calibration document: validation and normalisation of the calibration JSON object.

The document is the JSON object ``vergecal calibrate stereo|underwater --out`` writes:
``kind: "stereo"``, ``model: "pinhole"`` or ``"refractive"``, ``medium`` ("air" or "water"),
``image_size`` [w, h] pixels, ``left`` and ``right`` (each ``K`` 3x3 pixels, ``dist`` 5, 8, 12 or
14 coefficients in OpenCV order, ``rms_px``; a refractive model adds ``port`` {distance_m,
thickness_m, n_glass, n_water}), ``R`` 3x3 and ``T`` (3) metres with ``X_right = R X_left + T``.
Every other field (metrics, provenance, ...) is kept as it is.

The rules are those of ``backend.stereo.calib_file`` (the same files are accepted and refused),
so a document that passes here loads in ``vergecal measure``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

MEDIA = ("air", "water")
MODELS = ("pinhole", "refractive")
DIST_LENGTHS = (5, 8, 12, 14)
FORMAT_VERSION = 1
ROTATION_ATOL = 1e-6
"""Tolerance on ``R R^T - I`` for a matrix to count as a rotation (as ``calib_file``)."""

PORT_LIMITS = {
    "distance_m": (0.0, 1.0),
    "thickness_m": (0.0, 0.2),
    "n_glass": (1.0, 4.0),
    "n_water": (1.0, 2.0),
}
"""Accepted (inclusive lower, exclusive upper) bounds of the port fields, to catch unit mistakes."""

CORE_KEYS = ("kind", "model", "format_version", "medium", "image_size", "left", "right", "R", "T")
CAMERA_KEYS = ("K", "dist", "rms_px", "port")


class CalibrationError(ValueError):
    """A calibration document is malformed or inconsistent; the message names the field."""


@dataclass(frozen=True)
class CameraParameters:
    """One camera of a stereo calibration.

    Attributes:
        K: (3, 3) float64 camera matrix, pixels.
        dist: (N,) float64 distortion coefficients, OpenCV order (k1, k2, p1, p2, k3, ...).
        rms_px: reprojection RMS of the camera's own calibration, pixels.
        port: the flat port {distance_m, thickness_m, n_glass, n_water} of a refractive model,
            else None.
    """

    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    port: dict[str, float] | None = None


@dataclass(frozen=True)
class StereoParameters:
    """The numbers of a stereo calibration document, as arrays.

    Attributes:
        image_size: (width, height) pixels of both cameras.
        medium: "air" or "water".
        model: "pinhole" or "refractive".
        left: left camera.
        right: right camera.
        R_right_left: (3, 3) rotation, maps left-camera coordinates to right-camera coordinates.
        T_right_left: (3,) translation, metres: ``X_right = R_right_left @ X_left + T_right_left``.
        rms_px: RMS reprojection error of the stereo solve, pixels, or None when not known.
    """

    image_size: tuple[int, int]
    medium: str
    model: str
    left: CameraParameters
    right: CameraParameters
    R_right_left: np.ndarray
    T_right_left: np.ndarray
    rms_px: float | None = None

    @property
    def baseline_m(self) -> float:
        """Distance between the optical centres, metres (``|T|``)."""
        return float(np.linalg.norm(self.T_right_left))

    def camera(self, side: str) -> CameraParameters:
        """The "left" or "right" camera."""
        return self.left if side == "left" else self.right


def normalize_calibration(data: Any) -> dict[str, Any]:
    """Validate a stereo calibration document and return its normalised copy.

    Normalised: numbers as floats (``image_size`` as ints), matrices as nested lists, the core
    keys first in a fixed order (``kind, model, format_version, medium, image_size, left, right,
    R, T, baseline_m``) and the other fields after them, sorted by name; ``baseline_m`` is
    recomputed from ``T`` and ``format_version`` is set when missing. The input is not changed.

    Args:
        data: the decoded JSON object.

    Returns:
        A new dict; normalising it again gives an equal dict.

    Raises:
        CalibrationError: naming the first bad field.
    """
    params = stereo_parameters(data)
    extra = {k: copy.deepcopy(v) for k, v in data.items() if k not in (*CORE_KEYS, "baseline_m")}
    extra_cameras = {
        side: {k: copy.deepcopy(v) for k, v in data[side].items() if k not in CAMERA_KEYS}
        for side in ("left", "right")
    }
    if params.model == "pinhole":  # a port on a pinhole camera is ignored, as calib_file does
        for side in ("left", "right"):
            if "port" in data[side]:
                extra_cameras[side]["port"] = copy.deepcopy(data[side]["port"])
    doc = stereo_document(
        params,
        format_version=data.get("format_version", FORMAT_VERSION),
        extra=extra,
        extra_cameras=extra_cameras,
    )
    return doc


METHODS = ("chessboard", "scale", "maris", "refractive", "verged_prediction", "imported")
"""What ``calibration_method`` says of a stereo document."""


def calibration_method(doc: Any) -> str | None:
    """How a stereo calibration document was made, from its own fields (None: not a stereo one).

    ``underwater.method`` ("scale", "maris", "refractive": ``vergecal calibrate underwater``);
    ``"verged_prediction"`` for a verged model's prediction (``verged_positions``);
    ``"imported"`` for a file of another program (``imported.format`` other than json);
    ``"chessboard"`` otherwise (``vergecal calibrate stereo``, or a document that does not say).
    """
    if not isinstance(doc, dict) or doc.get("kind") != "stereo":
        return None
    underwater = doc.get("underwater")
    if isinstance(underwater, dict) and underwater.get("method") in METHODS:
        return str(underwater["method"])
    if "verged_positions" in doc:
        return "verged_prediction"
    imported = doc.get("imported")
    if isinstance(imported, dict) and imported.get("format") not in (None, "json"):
        return "imported"
    return "chessboard"


def stereo_document(
    params: StereoParameters,
    *,
    format_version: Any = FORMAT_VERSION,
    extra: dict[str, Any] | None = None,
    extra_cameras: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The normalised document of ``params`` (see ``normalize_calibration``).

    Args:
        params: the numbers (not validated again: build them with ``stereo_parameters`` or
            validate the result with ``normalize_calibration``).
        format_version: the document's ``format_version``.
        extra: other top-level fields; ``rms_px`` here wins over ``params.rms_px``.
        extra_cameras: other fields per camera ("left"/"right" -> fields).
    """
    extra = dict(extra or {})
    if params.rms_px is not None:
        extra.setdefault("rms_px", params.rms_px)
    cameras = {}
    for side in ("left", "right"):
        camera = params.camera(side)
        entry: dict[str, Any] = {
            "K": camera.K.tolist(),
            "dist": camera.dist.tolist(),
            "rms_px": camera.rms_px,
        }
        if camera.port is not None:
            entry["port"] = dict(camera.port)
        side_extra = (extra_cameras or {}).get(side, {})
        entry.update({k: side_extra[k] for k in sorted(side_extra)})
        cameras[side] = entry
    return {
        "kind": "stereo",
        "model": params.model,
        "format_version": format_version,
        "medium": params.medium,
        "image_size": list(params.image_size),
        **cameras,
        "R": params.R_right_left.tolist(),
        "T": params.T_right_left.tolist(),
        "baseline_m": params.baseline_m,
        **{k: extra[k] for k in sorted(extra)},
    }


def stereo_parameters(data: Any) -> StereoParameters:
    """Validate a stereo calibration document and return its numbers as arrays.

    Raises:
        CalibrationError: naming the first bad field.
    """
    if not isinstance(data, dict):
        raise CalibrationError("the top level must be a JSON object")
    kind = field(data, "kind")
    if kind != "stereo":
        raise CalibrationError(
            f"field 'kind' is {kind!r}: not a stereo calibration (a 'stereo' one is needed)"
        )
    model = field(data, "model")
    if model not in MODELS:
        raise CalibrationError(
            f"field 'model' is {model!r}: stereo calibrations are {' or '.join(MODELS)}"
        )
    medium = field(data, "medium")
    if medium not in MEDIA:
        raise CalibrationError(f"field 'medium' must be one of {', '.join(MEDIA)}, got {medium!r}")
    if model == "refractive" and medium != "water":
        raise CalibrationError("a 'refractive' calibration is for water: 'medium' must be water")
    rms = data.get("rms_px")
    stereo_rms = number(rms, "rms_px") if _is_number(rms) else None
    return StereoParameters(
        image_size=image_size(field(data, "image_size"), "image_size"),
        medium=medium,
        model=model,
        left=_camera(field(data, "left"), "left", refractive=model == "refractive"),
        right=_camera(field(data, "right"), "right", refractive=model == "refractive"),
        R_right_left=rotation(field(data, "R"), "R"),
        T_right_left=translation(field(data, "T"), "T"),
        rms_px=stereo_rms,
    )


def field(data: dict[str, Any], name: str, prefix: str = "") -> Any:
    """``data[name]``, or a ``CalibrationError`` naming ``prefix + name`` when it is missing."""
    if name not in data:
        raise CalibrationError(f"field '{prefix}{name}' is missing")
    return data[name]


def numbers(value: Any, name: str, length: int | None = None) -> np.ndarray:
    """A flat list of finite numbers (booleans refused), of ``length`` when given.

    Returns:
        (N,) float64 array.

    Raises:
        CalibrationError: naming the field ``name``.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    expected = f"a list of {length} numbers" if length else "a list of numbers"
    if not isinstance(value, list | tuple) or (length is not None and len(value) != length):
        raise CalibrationError(f"field '{name}' must be {expected}")
    for v in value:
        if not _is_number(v):
            raise CalibrationError(f"field '{name}' must be {expected} (finite), got {v!r}")
    return np.array([float(v) for v in value], dtype=np.float64)


def number(value: Any, name: str) -> float:
    """One finite number (booleans refused)."""
    if not _is_number(value):
        raise CalibrationError(f"field '{name}' must be a finite number, got {value!r}")
    return float(value)


def matrix(value: Any, name: str, shape: tuple[int, int]) -> np.ndarray:
    """A nested list of finite numbers of ``shape`` (rows, cols); returns a float64 array."""
    rows, cols = shape
    if isinstance(value, np.ndarray):
        value = value.tolist()
    expected = f"a {rows}x{cols} nested list of numbers"
    if not isinstance(value, list | tuple) or len(value) != rows:
        raise CalibrationError(f"field '{name}' must be {expected}")
    out = np.empty(shape, dtype=np.float64)
    for i, row in enumerate(value):
        if not isinstance(row, list | tuple) or len(row) != cols:
            raise CalibrationError(f"field '{name}' must be {expected}")
        for j, v in enumerate(row):
            if not _is_number(v):
                raise CalibrationError(f"field '{name}' must be {expected} (finite), got {v!r}")
            out[i, j] = float(v)
    return out


def image_size(value: Any, name: str) -> tuple[int, int]:
    """[width, height]: two positive integers (integral floats accepted)."""
    size = numbers(value, name, 2)
    if any(v < 1 or v != int(v) for v in size):
        raise CalibrationError(f"field '{name}' must be two positive integers, got {size.tolist()}")
    return int(size[0]), int(size[1])


def camera_matrix(value: Any, name: str) -> np.ndarray:
    """A 3x3 camera matrix: positive focal lengths, ``K[1][0] = 0``, last row 0 0 1."""
    K = matrix(value, name, (3, 3))
    check_camera_matrix(K, name)
    return K


def check_camera_matrix(K: np.ndarray, name: str) -> None:
    """Refuse a (3, 3) array that is not a camera matrix (see ``camera_matrix``)."""
    if not (K[0, 0] > 0 and K[1, 1] > 0 and K[1, 0] == 0 and K[2].tolist() == [0.0, 0.0, 1.0]):
        raise CalibrationError(
            f"field '{name}' must be a camera matrix (positive focal lengths, last row 0 0 1)"
        )


def distortion(value: Any, name: str) -> np.ndarray:
    """5, 8, 12 or 14 distortion coefficients in OpenCV order; returns (N,) float64."""
    dist = numbers(value, name)
    if len(dist) not in DIST_LENGTHS:
        raise CalibrationError(
            f"field '{name}' must hold 5, 8, 12 or 14 coefficients (OpenCV order), got {len(dist)}"
        )
    return dist


def rotation(value: Any, name: str) -> np.ndarray:
    """A 3x3 rotation matrix (orthonormal within 1e-6, det +1); returns (3, 3) float64."""
    R = matrix(value, name, (3, 3))
    check_rotation(R, name)
    return R


def check_rotation(R: np.ndarray, name: str) -> None:
    """Refuse a (3, 3) array that is not a rotation (orthonormal within 1e-6, det +1)."""
    if not np.allclose(R @ R.T, np.eye(3), atol=ROTATION_ATOL) or np.linalg.det(R) < 0:
        raise CalibrationError(f"field '{name}' must be a rotation matrix (orthonormal, det +1)")


def translation(value: Any, name: str) -> np.ndarray:
    """A non-zero translation (the baseline), 3 numbers; returns (3,) float64 metres."""
    T = numbers(value, name, 3)
    check_translation(T, name)
    return T


def check_translation(T: np.ndarray, name: str) -> None:
    """Refuse a zero (3,) translation: a stereo pair needs a baseline."""
    if not float(np.linalg.norm(T)) > 0.0:
        raise CalibrationError(f"field '{name}' must be a non-zero translation (the baseline)")


def _camera(data: Any, side: str, *, refractive: bool) -> CameraParameters:
    if not isinstance(data, dict):
        raise CalibrationError(f"field '{side}' must be an object with K, dist, rms_px")
    K = camera_matrix(field(data, "K", f"{side}."), f"{side}.K")
    dist = distortion(field(data, "dist", f"{side}."), f"{side}.dist")
    rms = number(field(data, "rms_px", f"{side}."), f"{side}.rms_px")
    if rms < 0:
        raise CalibrationError(f"field '{side}.rms_px' must be >= 0, got {rms}")
    port = _port(field(data, "port", f"{side}."), f"{side}.port") if refractive else None
    return CameraParameters(K=K, dist=dist, rms_px=rms, port=port)


def _port(data: Any, name: str) -> dict[str, float]:
    if not isinstance(data, dict):
        raise CalibrationError(f"field '{name}' must be an object with {', '.join(PORT_LIMITS)}")
    values = {}
    for key, (lo, hi) in PORT_LIMITS.items():
        value = number(field(data, key, f"{name}."), f"{name}.{key}")
        if not lo <= value < hi:
            raise CalibrationError(f"field '{name}.{key}' must be in [{lo}, {hi}), got {value}")
        values[key] = value
    return values


def _is_number(value: Any) -> bool:
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float | np.integer | np.floating)
        and math.isfinite(value)
    )
