"""Kalibr camchain YAML (``cam0`` left, ``cam1`` right).

Each camera: ``camera_model: pinhole``, ``intrinsics: [fu, fv, pu, pv]``, ``distortion_model:
radtan``, ``distortion_coeffs: [k1, k2, r1, r2]``, ``resolution: [w, h]``; ``cam1.T_cn_cnm1`` is
the 4x4 transform from cam0 to cam1 coordinates, ``[R T; 0 0 0 1]`` with ``X_right = R X_left + T``.

Kalibr's pinhole has no skew and radtan has no k3 (nor k4..k6, thin prism, tilt): a calibration
with a non-zero one is refused on export rather than silently changed. The medium and the RMS
values have no place in the file and are lost (import sets the medium from its argument, "air" by
default). Numbers are written with ``repr`` and come back exactly.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from calib_store.calibration import (
    CalibrationError,
    CameraParameters,
    StereoParameters,
    check_rotation,
    check_translation,
    image_size,
    matrix,
    numbers,
)
from calib_store.formats.common import (
    FormatError,
    about,
    dump_yaml,
    load_yaml,
    mapping,
    padded_distortion,
    read_text,
    require_pinhole,
    resolve_medium,
    trimmed_distortion,
    write_text_atomic,
)

CAMERAS = {"left": "cam0", "right": "cam1"}
RADTAN_COEFFICIENTS = 4


def to_text(params: StereoParameters, path: Path) -> str:
    """The camchain YAML text of a pinhole calibration (``path`` only names it in errors)."""
    require_pinhole(params, "kalibr", path)
    chain: dict[str, Any] = {}
    for side, cam in CAMERAS.items():
        camera = params.camera(side)
        K = camera.K
        if K[0, 1] != 0.0:
            raise FormatError(
                f"cannot export to {path}: field '{side}.K' has a skew K[0][1] = {K[0, 1]!r} and "
                "Kalibr's pinhole intrinsics [fu, fv, pu, pv] have none"
            )
        dist = trimmed_distortion(
            camera.dist, RADTAN_COEFFICIENTS, "kalibr's radtan model", f"{side}.dist", path
        )
        entry: dict[str, Any] = {}
        if side == "right":
            T_right_left = np.eye(4)
            T_right_left[:3, :3] = params.R_right_left
            T_right_left[:3, 3] = params.T_right_left
            entry["T_cn_cnm1"] = [[float(v) for v in row] for row in T_right_left]
            entry["cam_overlaps"] = [0]
        else:
            entry["cam_overlaps"] = [1]
        entry.update(
            {
                "camera_model": "pinhole",
                "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
                "distortion_model": "radtan",
                "distortion_coeffs": [float(v) for v in dist],
                "resolution": list(params.image_size),
                "rostopic": f"/{cam}/image_raw",
            }
        )
        chain[cam] = entry
    return dump_yaml(chain)


def export(params: StereoParameters, path: Path) -> None:
    """Write the camchain to ``path`` (one YAML file, atomically)."""
    write_text_atomic(path, to_text(params, path))


def sniff(data: Any) -> bool:
    """Whether parsed YAML looks like a camchain."""
    return isinstance(data, dict) and "cam0" in data


def load(path: Path, *, medium: str | None = None) -> tuple[StereoParameters, list[str]]:
    """Read and validate a camchain.

    Args:
        path: the YAML file.
        medium: the medium of the calibration ("air" if None): the file does not say.

    Returns:
        The numbers, and the document fields the file did not hold (set to defaults).

    Raises:
        FormatError: naming the file and the field.
    """
    data = mapping(load_yaml(read_text(path), path), path)
    with about(path):
        return _parameters(data, medium)


def _parameters(data: dict[str, Any], medium: str | None) -> tuple[StereoParameters, list[str]]:
    cams = [k for k in data if isinstance(k, str) and re.fullmatch(r"cam[0-9]+", k)]
    extra = sorted(k for k in cams if k not in CAMERAS.values())
    if extra:
        raise CalibrationError(
            f"field '{extra[0]}': the camchain holds more than two cameras; a stereo pair is "
            "cam0 (left) and cam1 (right)"
        )
    cameras = {}
    sizes = {}
    for side, cam in CAMERAS.items():
        entry = data.get(cam)
        if entry is None:
            raise CalibrationError(f"field '{cam}' is missing")
        if not isinstance(entry, dict):
            raise CalibrationError(f"field '{cam}' must be a mapping")
        cameras[side], sizes[side] = _camera(entry, cam)
    if sizes["left"] != sizes["right"]:
        raise CalibrationError(
            f"field 'cam1.resolution' is {list(sizes['right'])}, cam0's is "
            f"{list(sizes['left'])}: both cameras must have one image size"
        )
    cam1 = data["cam1"]
    if "T_cn_cnm1" not in cam1:
        raise CalibrationError("field 'cam1.T_cn_cnm1' is missing")
    T_right_left = matrix(cam1["T_cn_cnm1"], "cam1.T_cn_cnm1", (4, 4))
    if T_right_left[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
        raise CalibrationError("field 'cam1.T_cn_cnm1' must have the last row 0 0 0 1")
    check_rotation(T_right_left[:3, :3], "cam1.T_cn_cnm1 (rotation part)")
    check_translation(T_right_left[:3, 3], "cam1.T_cn_cnm1 (translation part)")
    found, _held = resolve_medium(None, medium, "medium")
    params = StereoParameters(
        image_size=sizes["left"],
        medium=found,
        model="pinhole",
        left=cameras["left"],
        right=cameras["right"],
        R_right_left=T_right_left[:3, :3],
        T_right_left=T_right_left[:3, 3],
    )
    return params, ["medium", "left.rms_px", "right.rms_px", "rms_px"]


def _camera(entry: dict[str, Any], cam: str) -> tuple[CameraParameters, tuple[int, int]]:
    for key, expected in (("camera_model", "pinhole"), ("distortion_model", "radtan")):
        if key not in entry:
            raise CalibrationError(f"field '{cam}.{key}' is missing")
        if entry[key] != expected:
            raise CalibrationError(
                f"field '{cam}.{key}' is {entry[key]!r}: vergecal reads {expected} only"
            )
    for key in ("intrinsics", "distortion_coeffs", "resolution"):
        if key not in entry:
            raise CalibrationError(f"field '{cam}.{key}' is missing")
    fu, fv, pu, pv = numbers(entry["intrinsics"], f"{cam}.intrinsics", 4)
    if not (fu > 0 and fv > 0):
        raise CalibrationError(f"field '{cam}.intrinsics' must have positive focal lengths fu, fv")
    dist = numbers(entry["distortion_coeffs"], f"{cam}.distortion_coeffs", RADTAN_COEFFICIENTS)
    size = image_size(entry["resolution"], f"{cam}.resolution")
    K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
    return CameraParameters(K=K, dist=padded_distortion(dist), rms_px=0.0), size
