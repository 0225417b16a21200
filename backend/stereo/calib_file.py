"""Read and write stereo calibration JSON files (``calibrate stereo|underwater --out``).

The file holds at least ``kind: "stereo"``, ``model: "pinhole"`` or ``"refractive"``, ``medium``,
``image_size`` [w, h], ``left`` and ``right`` (each ``K`` 3x3, ``dist`` 5+ in OpenCV order,
``rms_px``), ``R`` (3x3) and ``T`` (3) with ``X_right = R X_left + T``; lengths in metres. A
refractive model (medium "water") adds to each camera ``port``: ``distance_m``, ``thickness_m``,
``n_glass``, ``n_water``, and its ``K`` and ``dist`` are the in-air intrinsics. Every field is
validated and a bad one is named in one ``CalibrationFileError`` message.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from backend.stereo.model import CameraIntrinsics, FlatPort, Matrix, StereoModel

MEDIA = ("air", "water")
MODELS = ("pinhole", "refractive")


class CalibrationFileError(ValueError):
    """The calibration file is missing, unreadable, malformed, or not a pinhole stereo one."""


def load_stereo_calibration(path: str | Path) -> StereoModel:
    """Read and validate a pinhole stereo calibration file.

    Args:
        path: the calibration JSON file.

    Returns:
        The stereo model it describes.

    Raises:
        CalibrationFileError: one message naming the file and the first bad field.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CalibrationFileError(f"calibration file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationFileError(f"cannot read calibration file {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(f"calibration file {path} is not valid JSON: {exc}") from None
    try:
        return stereo_model_from_dict(data)
    except CalibrationFileError as exc:
        raise CalibrationFileError(f"calibration file {path}: {exc}") from None


def stereo_model_from_dict(data: Any) -> StereoModel:
    """Validate the JSON object of a calibration file and build the model (see the module doc).

    Raises:
        CalibrationFileError: naming the first bad field.
    """
    if not isinstance(data, dict):
        raise CalibrationFileError("the top level must be a JSON object")
    kind = _field(data, "kind")
    if kind != "stereo":
        raise CalibrationFileError(
            f"field 'kind' is {kind!r}: not a stereo calibration (a 'stereo' one is needed)"
        )
    model = _field(data, "model")
    if model not in MODELS:
        raise CalibrationFileError(
            f"field 'model' is {model!r}: stereo calibrations are {' or '.join(MODELS)}"
        )
    medium = _field(data, "medium")
    if medium not in MEDIA:
        raise CalibrationFileError(
            f"field 'medium' must be one of {', '.join(MEDIA)}, got {medium!r}"
        )
    if model == "refractive" and medium != "water":
        raise CalibrationFileError(
            "a 'refractive' calibration is for water: 'medium' must be water"
        )
    size = _numbers(_field(data, "image_size"), "image_size", (2,))
    if any(v < 1 or v != int(v) for v in size):
        raise CalibrationFileError(f"field 'image_size' must be two positive integers, got {size}")
    width, height = int(size[0]), int(size[1])
    R = _matrix(_field(data, "R"), "R")
    if not np.allclose(np.array(R) @ np.array(R).T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CalibrationFileError("field 'R' must be a rotation matrix (orthonormal, det +1)")
    T = _numbers(_field(data, "T"), "T", (3,))
    if math.hypot(*T) <= 0.0:
        raise CalibrationFileError("field 'T' must be a non-zero translation (the baseline)")
    return StereoModel(
        image_size=(width, height),
        left=_camera(_field(data, "left"), "left", refractive=model == "refractive"),
        right=_camera(_field(data, "right"), "right", refractive=model == "refractive"),
        R_right_left=R,
        T_right_left=(T[0], T[1], T[2]),
        medium=medium,
    )


def _field(data: dict[str, Any], name: str, prefix: str = "") -> Any:
    if name not in data:
        raise CalibrationFileError(f"field '{prefix}{name}' is missing")
    return data[name]


def stereo_model_to_dict(model: StereoModel) -> dict[str, Any]:
    """The JSON object of a stereo model, in the layout ``stereo_model_from_dict`` reads."""
    cameras = {}
    for side, camera in (("left", model.left), ("right", model.right)):
        entry: dict[str, Any] = {
            "K": [list(row) for row in camera.K],
            "dist": list(camera.dist),
            "rms_px": camera.rms_px,
        }
        if camera.port is not None:
            entry["port"] = {
                "distance_m": camera.port.distance_m,
                "thickness_m": camera.port.thickness_m,
                "n_glass": camera.port.n_glass,
                "n_water": camera.port.n_water,
            }
        cameras[side] = entry
    return {
        "kind": "stereo",
        "model": "refractive" if model.refractive else "pinhole",
        "medium": model.medium,
        "image_size": list(model.image_size),
        **cameras,
        "R": [list(row) for row in model.R_right_left],
        "T": list(model.T_right_left),
        "baseline_m": model.baseline_m,
    }


def _camera(data: Any, side: str, *, refractive: bool = False) -> CameraIntrinsics:
    if not isinstance(data, dict):
        raise CalibrationFileError(f"field '{side}' must be an object with K, dist, rms_px")
    K = _matrix(_field(data, "K", f"{side}."), f"{side}.K")
    if not (K[0][0] > 0 and K[1][1] > 0 and K[1][0] == 0 and K[2] == (0.0, 0.0, 1.0)):
        raise CalibrationFileError(
            f"field '{side}.K' must be a camera matrix (positive focal lengths, last row 0 0 1)"
        )
    dist = _numbers(_field(data, "dist", f"{side}."), f"{side}.dist", None)
    if len(dist) not in (5, 8, 12, 14):
        raise CalibrationFileError(
            f"field '{side}.dist' must hold 5, 8, 12 or 14 coefficients (OpenCV order), "
            f"got {len(dist)}"
        )
    rms = _numbers([_field(data, "rms_px", f"{side}.")], f"{side}.rms_px", (1,))[0]
    if rms < 0:
        raise CalibrationFileError(f"field '{side}.rms_px' must be >= 0, got {rms}")
    port = _port(_field(data, "port", f"{side}."), f"{side}.port") if refractive else None
    return CameraIntrinsics(K=K, dist=dist, rms_px=rms, port=port)


PORT_LIMITS = {
    "distance_m": (0.0, 1.0),
    "thickness_m": (0.0, 0.2),
    "n_glass": (1.0, 4.0),
    "n_water": (1.0, 2.0),
}
"""Accepted (inclusive lower, exclusive upper) bounds of the port fields, to catch unit mistakes."""


def _port(data: Any, name: str) -> FlatPort:
    if not isinstance(data, dict):
        raise CalibrationFileError(
            f"field '{name}' must be an object with {', '.join(PORT_LIMITS)}"
        )
    values = {}
    for key, (lo, hi) in PORT_LIMITS.items():
        value = _numbers([_field(data, key, f"{name}.")], f"{name}.{key}", (1,))[0]
        if not lo <= value < hi:
            raise CalibrationFileError(f"field '{name}.{key}' must be in [{lo}, {hi}), got {value}")
        values[key] = value
    return FlatPort(**values)


def _matrix(value: Any, name: str) -> Matrix:
    rows = value if isinstance(value, list) else None
    if rows is None or len(rows) != 3:
        raise CalibrationFileError(f"field '{name}' must be a 3x3 nested list of numbers")
    return tuple(_numbers(row, name, (3,), what="a 3x3 nested list of numbers") for row in rows)


def _numbers(
    value: Any, name: str, shape: tuple[int] | None, *, what: str | None = None
) -> tuple[float, ...]:
    """A flat list of finite numbers (booleans refused), of length ``shape[0]`` when given."""
    expected = what or (f"a list of {shape[0]} numbers" if shape else "a list of numbers")
    if not isinstance(value, list) or (shape is not None and len(value) != shape[0]):
        raise CalibrationFileError(f"field '{name}' must be {expected}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise CalibrationFileError(f"field '{name}' must be {expected} (finite), got {v!r}")
    return tuple(float(v) for v in value)
