"""ROS ``camera_info`` YAML, one file per camera, as the ``camera_calibration`` tools write them.

Export to PATH makes PATH a folder holding ``left.yaml`` and ``right.yaml`` (the names the ROS
stereo calibrator uses in its archive). Each file has ``image_width``, ``image_height``,
``camera_name`` (``vergecal_<medium>_<side>``, so the medium survives), ``camera_matrix``,
``distortion_model`` ("plumb_bob" for 5 coefficients, "rational_polynomial" for 8),
``distortion_coefficients``, ``rectification_matrix`` and ``projection_matrix`` (``R1 P1`` /
``R2 P2`` of ``cv2.stereoRectify`` with ``CALIB_ZERO_DISPARITY``, ``alpha = 1``).

The stereo extrinsics are not in the files: import rebuilds them from the rectification. The
rectified frames of both cameras have the same orientation (``X_rect_left = R1 X_left``,
``X_rect_right = R2 X_right``) and differ by the translation ``t = K'^-1 P2[:, 3]`` (``t =
(P2[0, 3] / fx', 0, 0)`` for a horizontal pair, ``P2[0, 3] = -fx' B``), so ``X_rect_right =
X_rect_left + t`` gives ``R = R2^T R1`` and ``T = R2^T t``. The per-camera and stereo RMS are lost.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from calib_store.calibration import (
    CalibrationError,
    CameraParameters,
    StereoParameters,
    check_camera_matrix,
    check_rotation,
    check_translation,
    image_size,
    matrix,
    numbers,
)
from calib_store.formats.common import (
    FormatError,
    about,
    check_projection,
    dump_yaml,
    load_yaml,
    make_temp_folder,
    mapping,
    projection_translation,
    read_text,
    rectification,
    require_pinhole,
    resolve_medium,
    trimmed_distortion,
    write_text_atomic,
)

SIDES = ("left", "right")
FILES = {side: f"{side}.yaml" for side in SIDES}
DISTORTION_MODELS = {5: "plumb_bob", 8: "rational_polynomial"}
CAMERA_NAME = re.compile(r"^vergecal_(?P<medium>[a-z]+)_(?P<side>left|right)$")
ORIGIN_ATOL = 1e-9
"""Largest |P1[:, 3]| accepted: the left rectified camera is the origin of the rectified frame."""


def export(params: StereoParameters, path: Path) -> None:
    """Write ``path/left.yaml`` and ``path/right.yaml``.

    A new folder is written beside ``path`` and renamed into place, so it appears with both files
    or not at all; in an existing folder each file is replaced atomically.
    """
    require_pinhole(params, "ros", path)
    if path.exists() and not path.is_dir():
        raise FormatError(
            f"cannot export to {path}: the ros format writes a folder, and a file is there"
        )
    texts = {side: dump_yaml(_camera_info(params, side, path)) for side in SIDES}
    if path.is_dir():
        for side, text in texts.items():
            write_text_atomic(path / FILES[side], text)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_folder(path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        for side, text in texts.items():
            write_text_atomic(tmp / FILES[side], text)
        os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _camera_info(params: StereoParameters, side: str, path: Path) -> dict[str, Any]:
    camera = params.camera(side)
    keep = 5 if len(camera.dist) == 5 else 8
    model = "ros's plumb_bob model" if keep == 5 else "ros's rational_polynomial model"
    dist = trimmed_distortion(camera.dist, keep, model, f"{side}.dist", path)
    R1, R2, P1, P2, _Q = rectification(params)
    R_rect, P = (R1, P1) if side == "left" else (R2, P2)
    width, height = params.image_size
    return {
        "image_width": width,
        "image_height": height,
        "camera_name": f"vergecal_{params.medium}_{side}",
        "camera_matrix": _matrix_node(camera.K),
        "distortion_model": DISTORTION_MODELS[keep],
        "distortion_coefficients": _matrix_node(dist.reshape(1, -1)),
        "rectification_matrix": _matrix_node(R_rect),
        "projection_matrix": _matrix_node(P),
    }


def _matrix_node(value: np.ndarray) -> dict[str, Any]:
    rows, cols = value.shape
    return {"rows": rows, "cols": cols, "data": [float(v) for v in value.ravel()]}


def folder(path: Path) -> Path:
    """The export folder of ``path``: itself, or the folder of a ``left.yaml``/``right.yaml``."""
    return path.parent if path.name in FILES.values() else path


def sniff(path: Path) -> bool:
    """Whether ``path`` is a folder of ROS files, or one of its two files."""
    base = folder(path)
    return base.is_dir() and all((base / name).is_file() for name in FILES.values())


def load(path: Path, *, medium: str | None = None) -> tuple[StereoParameters, list[str]]:
    """Read and validate ``path/left.yaml`` and ``path/right.yaml``.

    Args:
        path: the folder (or one of its two files).
        medium: the medium when the camera names do not say ("air" if None).

    Returns:
        The numbers, and the document fields the files did not hold (set to defaults).

    Raises:
        FormatError: naming the file and the field.
    """
    base = folder(path)
    if not base.is_dir():
        raise FormatError(f"{path}: the ros format is a folder with {' and '.join(FILES.values())}")
    cameras = {side: _read_camera(base / FILES[side], side) for side in SIDES}
    left, right = cameras["left"], cameras["right"]
    right_file = base / FILES["right"]
    if left["size"] != right["size"]:
        raise FormatError(
            f"{right_file}: fields 'image_width', 'image_height' are {list(right['size'])}, "
            f"the left camera's are {list(left['size'])}: both cameras must have one image size"
        )
    with about(base / FILES["left"]):
        if np.abs(left["P"][:, 3]).max() > ORIGIN_ATOL:
            raise CalibrationError(
                "field 'projection_matrix' must have a zero last column for the left camera"
            )
    with about(right_file):
        t_rect = projection_translation(right["P"])
        check_translation(t_rect, "projection_matrix")
    R = right["R_rect"].T @ left["R_rect"]
    T = right["R_rect"].T @ t_rect
    mediums = {side: cameras[side]["medium"] for side in SIDES}
    with about(base / FILES["left"]):
        found, held = resolve_medium(mediums["left"], medium, "camera_name")
    if mediums["right"] != mediums["left"]:
        raise FormatError(
            f"{right_file}: field 'camera_name' says medium {mediums['right']!r}, the left "
            f"camera's says {mediums['left']!r}"
        )
    params = StereoParameters(
        image_size=left["size"],
        medium=found,
        model="pinhole",
        left=CameraParameters(K=left["K"], dist=left["dist"], rms_px=0.0),
        right=CameraParameters(K=right["K"], dist=right["dist"], rms_px=0.0),
        R_right_left=R,
        T_right_left=T,
    )
    missing = ["left.rms_px", "right.rms_px", "rms_px"] + ([] if held else ["medium"])
    return params, missing


def _read_camera(path: Path, side: str) -> dict[str, Any]:
    data = mapping(load_yaml(read_text(path), path), path)
    with about(path):
        size = image_size(
            [_field(data, "image_width"), _field(data, "image_height")], "image_width"
        )
        K = _matrix_field(data, "camera_matrix", (3, 3))
        check_camera_matrix(K, "camera_matrix")
        model = _field(data, "distortion_model")
        lengths = {name: n for n, name in DISTORTION_MODELS.items()}
        if not isinstance(model, str) or model not in lengths:
            raise CalibrationError(
                f"field 'distortion_model' is {model!r}: vergecal reads "
                f"{' or '.join(DISTORTION_MODELS.values())} (OpenCV's pinhole distortion)"
            )
        dist = _matrix_field(data, "distortion_coefficients", (1, lengths[model])).ravel()
        R_rect = _matrix_field(data, "rectification_matrix", (3, 3))
        check_rotation(R_rect, "rectification_matrix")
        P = _matrix_field(data, "projection_matrix", (3, 4))
        check_projection(P, "projection_matrix")
        name = data.get("camera_name")
        match = CAMERA_NAME.match(name) if isinstance(name, str) else None
        if match and match["side"] != side:
            raise CalibrationError(f"field 'camera_name' is {name!r} in the {side} camera's file")
    return {
        "size": size,
        "K": K,
        "dist": dist,
        "R_rect": R_rect,
        "P": P,
        "medium": match["medium"] if match else None,
    }


def _field(data: dict[str, Any], name: str) -> Any:
    if name not in data:
        raise CalibrationError(f"field '{name}' is missing")
    return data[name]


def _matrix_field(data: dict[str, Any], name: str, shape: tuple[int, int]) -> np.ndarray:
    """A ``{rows, cols, data}`` field of ``shape``."""
    node = _field(data, name)
    rows, cols = shape
    if not isinstance(node, dict) or node.get("rows") != rows or node.get("cols") != cols:
        raise CalibrationError(
            f"field '{name}' must be a {{rows: {rows}, cols: {cols}, data}} matrix"
        )
    values = numbers(node.get("data"), f"{name}.data", rows * cols)
    return matrix(values.reshape(shape), name, shape)
