"""Export and import of stereo calibration documents: OpenCV YAML, ROS camera_info, Kalibr, JSON.

    export_calibration(doc, "opencv", Path("rig.yml"))
    doc = import_calibration(Path("rig.yml"))          # the format is guessed from the content

``doc`` is the calibration JSON object (``calib_store.calibration``). An import validates the
whole file before it returns a normalised document; anything wrong raises one ``FormatError``
(a ``ValueError``) naming the file and the field, never a partial document. Fields a format cannot
hold are set to defaults (RMS 0.0, medium "air" or the ``medium`` argument) and listed in the
document's ``imported.not_in_file``. See ``docs/store.md`` "Formats".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from calib_store.calibration import (
    CalibrationError,
    normalize_calibration,
    stereo_document,
    stereo_parameters,
)
from calib_store.formats import json_format, kalibr, opencv, ros
from calib_store.formats.common import FORMATS, FormatError, about, load_yaml, read_text

__all__ = ["FORMATS", "FormatError", "export_calibration", "guess_format", "import_calibration"]


def export_calibration(doc: dict[str, Any], fmt: str, path: str | Path) -> None:
    """Write a stereo calibration document in a format.

    Args:
        doc: the calibration JSON object (validated here).
        fmt: "opencv", "ros", "kalibr" or "json".
        path: the file to write; for "ros" the folder that gets ``left.yaml`` and ``right.yaml``.

    Raises:
        FormatError: an invalid document, an unknown format, or a calibration the format cannot
            hold (a refractive model outside json, a coefficient the format has no place for).
    """
    path = Path(path)
    _check_format(fmt)
    try:
        normalised = normalize_calibration(doc)
    except CalibrationError as exc:
        raise FormatError(f"cannot export to {path}: the document is invalid: {exc}") from None
    if fmt == "json":
        json_format.export(normalised, path)
        return
    params = stereo_parameters(normalised)
    {"opencv": opencv.export, "ros": ros.export, "kalibr": kalibr.export}[fmt](params, path)


def import_calibration(
    path: str | Path, fmt: str | None = None, *, medium: str | None = None
) -> dict[str, Any]:
    """Read a calibration file, validate it completely, and return its normalised document.

    Args:
        path: the file (for "ros" the folder with ``left.yaml`` and ``right.yaml``, or one of them).
        fmt: "opencv", "ros", "kalibr" or "json"; None guesses it from the content.
        medium: "air" or "water" for formats that do not record it (kalibr, foreign opencv/ros
            files); a file that records another medium is refused. None: the file's, else "air".

    Returns:
        The stereo calibration document (``kind: "stereo"``, ``model: "pinhole"`` except json).

    Raises:
        FormatError: one message naming the file and the field.
    """
    path = Path(path)
    fmt = fmt or guess_format(path)
    _check_format(fmt)
    if medium is not None and medium not in ("air", "water"):
        raise FormatError(f"{path}: the medium must be air or water, got {medium!r}")
    if fmt == "json":
        doc = json_format.load(path)
        if medium is not None and doc["medium"] != medium:
            raise FormatError(
                f"{path}: field 'medium' says {doc['medium']!r} but {medium!r} was asked for"
            )
        return doc
    loader = {"opencv": opencv.load, "ros": ros.load, "kalibr": kalibr.load}[fmt]
    params, missing = loader(path, medium=medium)
    imported: dict[str, Any] = {"format": fmt}
    if missing:
        imported["not_in_file"] = missing
    with about(path):
        return normalize_calibration(stereo_document(params, extra={"imported": imported}))


def guess_format(path: str | Path) -> str:
    """The format of a file from its content (a folder of ROS files is "ros").

    Raises:
        FormatError: the file cannot be read or matches none of the formats.
    """
    path = Path(path)
    if ros.sniff(path):
        return "ros"
    if path.is_dir():
        raise FormatError(
            f"{path}: a folder, but not a ros export (it needs {' and '.join(ros.FILES.values())})"
        )
    text = read_text(path)
    if opencv.sniff(text):
        return "opencv"
    if json_format.sniff(text):
        return "json"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = load_yaml(text, path)  # raises the FormatError with the line
    if kalibr.sniff(data):
        return "kalibr"
    if isinstance(data, dict) and "camera_matrix" in data:
        raise FormatError(
            f"{path}: a ROS camera_info file of one camera: import the folder holding "
            f"{' and '.join(ros.FILES.values())}"
        )
    raise FormatError(f"{path}: not a calibration in any known format ({', '.join(FORMATS)})")


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise FormatError(f"unknown format {fmt!r}: one of {', '.join(FORMATS)}")
