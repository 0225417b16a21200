"""OpenCV FileStorage YAML in the layout of OpenCV's stereo sample (``stereo_calib.cpp``).

One file holds the sample's ``intrinsics.yml`` (``M1 D1 M2 D2``) and ``extrinsics.yml`` (``R T R1
R2 P1 P2 Q``) nodes, plus ``image_width``, ``image_height`` and vergecal's ``medium``, ``rms_px``,
``rms_left_px``, ``rms_right_px``. ``R1 R2 P1 P2 Q`` come from ``cv2.stereoRectify`` with
``CALIB_ZERO_DISPARITY`` and ``alpha = 1`` (as ``backend.stereo.rectify`` for pinhole models).
FileStorage writes doubles with 17 significant digits, so every number comes back exactly.

The file is written by ``cv2.FileStorage`` and read back with PyYAML (``cv2.FileStorage`` only says
"Input file is invalid" for a bad file, PyYAML names the line), accepting what OpenCV writes.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from calib_store.calibration import (
    CalibrationError,
    CameraParameters,
    StereoParameters,
    check_camera_matrix,
    check_rotation,
    check_translation,
    distortion,
    image_size,
    number,
)
from calib_store.formats.common import (
    about,
    check_projection,
    load_yaml,
    mapping,
    padded_distortion,
    projection_translation,
    read_text,
    rectification,
    require_pinhole,
    resolve_medium,
    write_text_atomic,
)

CONSISTENCY_ATOL = 1e-6
"""Tolerance between R and R2^T R1, and between |T| and the rectified baseline (relative)."""


def to_text(params: StereoParameters, path: Path) -> str:
    """The FileStorage YAML text of a pinhole calibration (``path`` only names it in errors)."""
    require_pinhole(params, "opencv", path)
    K1, D1 = params.left.K, params.left.dist
    K2, D2 = params.right.K, params.right.dist
    R, T = params.R_right_left, params.T_right_left.reshape(3, 1)
    R1, R2, P1, P2, Q = rectification(params)
    flags = cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML
    fs = cv2.FileStorage("calibration.yml", flags)
    fs.write("image_width", params.image_size[0])
    fs.write("image_height", params.image_size[1])
    nodes = {"M1": K1, "D1": D1.reshape(1, -1), "M2": K2, "D2": D2.reshape(1, -1), "R": R, "T": T}
    nodes.update({"R1": R1, "R2": R2, "P1": P1, "P2": P2, "Q": Q})
    for name, value in nodes.items():
        fs.write(name, np.asarray(value, dtype=np.float64))
    fs.write("medium", params.medium)
    fs.write("rms_left_px", params.left.rms_px)
    fs.write("rms_right_px", params.right.rms_px)
    if params.rms_px is not None:
        fs.write("rms_px", params.rms_px)
    return str(fs.releaseAndGetString())


def export(params: StereoParameters, path: Path) -> None:
    """Write the calibration to ``path`` (one YAML file, atomically)."""
    write_text_atomic(path, to_text(params, path))


def sniff(text: str) -> bool:
    """Whether the text looks like OpenCV FileStorage YAML."""
    return text.lstrip().startswith("%YAML:") or "!!opencv-matrix" in text


def load(path: Path, *, medium: str | None = None) -> tuple[StereoParameters, list[str]]:
    """Read and validate a file.

    Args:
        path: the YAML file.
        medium: the medium when the file has no ``medium`` node ("air" if None).

    Returns:
        The numbers, and the document fields the file did not hold (set to defaults).

    Raises:
        FormatError: naming the file and the node.
    """
    text = read_text(path)
    data = mapping(load_yaml(_without_directive(text), path, loader=_OpenCVLoader), path)
    with about(path):
        return _parameters(data, medium)


def _parameters(data: dict[str, Any], medium: str | None) -> tuple[StereoParameters, list[str]]:
    size = image_size([_node(data, "image_width"), _node(data, "image_height")], "image_width")
    K1 = _matrix(data, "M1", (3, 3))
    K2 = _matrix(data, "M2", (3, 3))
    check_camera_matrix(K1, "M1")
    check_camera_matrix(K2, "M2")
    D1 = distortion(padded_distortion(_vector(data, "D1")).tolist(), "D1")
    D2 = distortion(padded_distortion(_vector(data, "D2")).tolist(), "D2")
    R = _matrix(data, "R", (3, 3))
    check_rotation(R, "R")
    T = _vector(data, "T", 3)
    check_translation(T, "T")
    _check_rectification(data, R, T)
    file_medium, held = resolve_medium(data.get("medium"), medium, "medium")
    missing = [] if held else ["medium"]
    rms: dict[str, float | None] = {}
    for key in ("rms_left_px", "rms_right_px", "rms_px"):
        if key in data:
            value = number(data[key], key)
            if value < 0:
                raise CalibrationError(f"node '{key}' must be >= 0, got {value}")
            rms[key] = value
        else:
            rms[key] = None
            missing.append(
                {"rms_left_px": "left.rms_px", "rms_right_px": "right.rms_px"}.get(key, "rms_px")
            )
    params = StereoParameters(
        image_size=size,
        medium=file_medium,
        model="pinhole",
        left=CameraParameters(K=K1, dist=D1, rms_px=rms["rms_left_px"] or 0.0),
        right=CameraParameters(K=K2, dist=D2, rms_px=rms["rms_right_px"] or 0.0),
        R_right_left=R,
        T_right_left=T,
        rms_px=rms["rms_px"],
    )
    return params, missing


def _check_rectification(data: dict[str, Any], R: np.ndarray, T: np.ndarray) -> None:
    """Validate the optional R1 R2 P1 P2 Q nodes, and that they agree with R and T."""
    shapes = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}
    present = {name: _matrix(data, name, shape) for name, shape in shapes.items() if name in data}
    for name in ("R1", "R2"):
        if name in present:
            check_rotation(present[name], name)
    for name in ("P1", "P2"):
        if name in present:
            check_projection(present[name], name)
    if "R1" in present and "R2" in present:
        if not np.allclose(present["R2"].T @ present["R1"], R, atol=CONSISTENCY_ATOL):
            raise CalibrationError("fields 'R1', 'R2' and 'R' disagree: R2^T R1 must equal R")
    if "P2" in present:
        baseline = float(np.linalg.norm(projection_translation(present["P2"])))
        if abs(baseline - float(np.linalg.norm(T))) > CONSISTENCY_ATOL * float(np.linalg.norm(T)):
            raise CalibrationError(
                f"fields 'P2' and 'T' disagree: the baseline of P2 is {baseline!r}, "
                f"|T| is {float(np.linalg.norm(T))!r}"
            )


def _node(data: dict[str, Any], name: str) -> Any:
    if name not in data:
        raise CalibrationError(f"node '{name}' is missing")
    return data[name]


def _matrix_node(data: dict[str, Any], name: str) -> _Matrix:
    value = _node(data, name)
    if not isinstance(value, _Matrix):
        raise CalibrationError(f"node '{name}' must be an !!opencv-matrix")
    if value.shape == (0, 0) or "data" not in value.node:
        raise CalibrationError(
            f"node '{name}' is an incomplete !!opencv-matrix: it needs rows, cols (positive "
            "integers), dt and data (is the file truncated?)"
        )
    return value


def _matrix(data: dict[str, Any], name: str, shape: tuple[int, int]) -> np.ndarray:
    value = _matrix_node(data, name)
    if value.shape != shape:
        raise CalibrationError(
            f"node '{name}' must be a {shape[0]}x{shape[1]} matrix, got "
            f"{value.shape[0]}x{value.shape[1]}"
        )
    return value.array(name)


def _vector(data: dict[str, Any], name: str, length: int | None = None) -> np.ndarray:
    value = _matrix_node(data, name)
    rows, cols = value.shape
    if min(rows, cols) != 1 or (length is not None and rows * cols != length):
        what = f"{length} values" if length else "values"
        raise CalibrationError(
            f"node '{name}' must be a row or column of {what}, got {rows}x{cols}"
        )
    return value.array(name).ravel()


class _Matrix:
    """An ``!!opencv-matrix`` node as parsed, checked when used (so errors name the node)."""

    def __init__(self, node: dict[Any, Any]) -> None:
        self.node = node
        rows, cols = node.get("rows"), node.get("cols")
        ok = all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (rows, cols))
        self.shape = (int(rows), int(cols)) if ok else (0, 0)  # type: ignore[arg-type]

    def array(self, name: str) -> np.ndarray:
        """(rows, cols) float64 values; refuses a node whose data does not match its size."""
        rows, cols = self.shape
        data = self.node.get("data")
        if not isinstance(data, list) or len(data) != rows * cols:
            raise CalibrationError(
                f"node '{name}' must hold rows x cols = {rows * cols} values in 'data'"
            )
        for v in data:
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise CalibrationError(f"node '{name}' must hold finite numbers, got {v!r}")
        return np.array(data, dtype=np.float64).reshape(rows, cols)


class _OpenCVLoader(yaml.SafeLoader):
    """PyYAML's safe loader plus ``!!opencv-matrix`` and YAML 1.2 floats (``1e-05``)."""


def _construct_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> _Matrix:
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, "an !!opencv-matrix must be a mapping", node.start_mark
        )
    return _Matrix(loader.construct_mapping(node, deep=True))


_OpenCVLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _construct_matrix)
_OpenCVLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _without_directive(text: str) -> str:
    """The text with OpenCV's ``%YAML:1.0`` line (not a YAML 1.1 directive) made a comment."""
    return "#" + text[1:] if text.startswith("%YAML:") else text
