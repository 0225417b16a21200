"""Read and write stereo calibration JSON files (``calibrate stereo|underwater --out``).

The file holds at least ``kind: "stereo"``, ``model: "pinhole"`` or ``"refractive"``, ``medium``,
``image_size`` [w, h], ``left`` and ``right`` (each ``K`` 3x3, ``dist`` 5+ in OpenCV order,
``rms_px``), ``R`` (3x3) and ``T`` (3) with ``X_right = R X_left + T``; lengths in metres. A
refractive model (medium "water") adds to each camera ``port``: ``distance_m``, ``thickness_m``,
``n_glass``, ``n_water``, and its ``K`` and ``dist`` are the in-air intrinsics. Every field is
validated and a bad one is named in one ``CalibrationFileError`` message. The rules are the store's
(``calib_store.calibration``), so a file ``measure`` reads is one the store imports, and back.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from backend.stereo.model import CameraIntrinsics, FlatPort, Matrix, StereoModel
from calib_store.calibration import (
    CalibrationError,
    CameraParameters,
    StereoParameters,
    stereo_document,
    stereo_parameters,
)


class CalibrationFileError(CalibrationError):
    """The calibration file is missing, unreadable, malformed, or not a stereo calibration."""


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
    try:
        params = stereo_parameters(data)
    except CalibrationError as exc:
        raise CalibrationFileError(str(exc)) from None
    return StereoModel(
        image_size=params.image_size,
        left=_camera(params.left),
        right=_camera(params.right),
        R_right_left=_tuples(params.R_right_left),
        T_right_left=(
            float(params.T_right_left[0]),
            float(params.T_right_left[1]),
            float(params.T_right_left[2]),
        ),
        medium=params.medium,
    )


def stereo_model_to_dict(model: StereoModel) -> dict[str, Any]:
    """The JSON object of a stereo model, in the layout ``stereo_model_from_dict`` reads."""
    cameras = []
    for camera in (model.left, model.right):
        port = camera.port
        cameras.append(
            CameraParameters(
                K=camera.K_array,
                dist=camera.dist_array,
                rms_px=camera.rms_px,
                port=None
                if port is None
                else {
                    "distance_m": port.distance_m,
                    "thickness_m": port.thickness_m,
                    "n_glass": port.n_glass,
                    "n_water": port.n_water,
                },
            )
        )
    return stereo_document(
        StereoParameters(
            image_size=model.image_size,
            medium=model.medium,
            model="refractive" if model.refractive else "pinhole",
            left=cameras[0],
            right=cameras[1],
            R_right_left=np.array(model.R_right_left, dtype=np.float64),
            T_right_left=np.array(model.T_right_left, dtype=np.float64),
        )
    )


def _tuples(matrix: np.ndarray) -> Matrix:
    return tuple(tuple(float(v) for v in row) for row in matrix)


def _camera(params: CameraParameters) -> CameraIntrinsics:
    port = None if params.port is None else FlatPort(**params.port)
    return CameraIntrinsics(
        K=_tuples(params.K),
        dist=tuple(float(v) for v in params.dist),
        rms_px=float(params.rms_px),
        port=port,
    )
