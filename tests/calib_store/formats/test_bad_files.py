"""Malformed or inconsistent files: one ``FormatError`` naming the file and the field."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from calib_store.formats import FormatError, export_calibration, import_calibration

GARBAGE = bytes(range(256)) * 4


def refused(path: Path, fmt: str | None, *words: str) -> str:
    """Import ``path``; assert one FormatError naming the file and holding ``words``."""
    with pytest.raises(FormatError) as info:
        import_calibration(path, fmt)
    message = str(info.value)
    assert isinstance(info.value, ValueError)
    assert message.startswith(str(path)), message
    assert "\n" not in message, message
    for word in words:
        assert word in message, message
    return message


@pytest.mark.parametrize("fmt", ["opencv", "ros", "kalibr", "json", None])
def test_empty_and_garbage_files(fmt, tmp_path: Path) -> None:
    for content, words in ((b"", ("empty",)), (b"  \n", ("empty",)), (GARBAGE, ("not a text",))):
        folder = tmp_path / "ros"
        folder.mkdir(exist_ok=True)
        for name in ("left.yaml", "right.yaml", "file.yml"):
            (folder / name).write_bytes(content)
        path = folder if fmt == "ros" else folder / "file.yml"
        target = folder / "left.yaml" if fmt == "ros" or (fmt is None and path == folder) else path
        message = refused(path, fmt, *words)
        assert str(target) in message or str(path) in message


def test_a_missing_file(tmp_path: Path) -> None:
    refused(tmp_path / "nothing.yml", "opencv", "does not exist")
    refused(tmp_path / "nothing.yml", None, "does not exist")


def exported(doc: dict[str, Any], fmt: str, tmp_path: Path) -> Path:
    path = tmp_path / {"opencv": "c.yml", "kalibr": "k.yaml", "json": "c.json", "ros": "ros"}[fmt]
    export_calibration(doc, fmt, path)
    return path


@pytest.mark.parametrize("fmt", ["opencv", "kalibr", "json"])
def test_truncated_files(fmt, no_k3_calibration, tmp_path: Path) -> None:
    path = exported(no_k3_calibration, fmt, tmp_path)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    message = refused(path, fmt)
    assert re.search(r"not valid (YAML|JSON) at line \d+|is missing", message), message


def test_a_truncated_ros_file(real_calibration, tmp_path: Path) -> None:
    folder = exported(real_calibration, "ros", tmp_path)
    text = (folder / "right.yaml").read_text()
    (folder / "right.yaml").write_text(text[: text.index("rectification_matrix")])
    refused(folder, "ros", "right.yaml", "'rectification_matrix' is missing")


def opencv_node(name: str, rows: int, cols: int, data: list[Any]) -> str:
    """An ``!!opencv-matrix`` node as OpenCV writes it."""
    values = ", ".join(str(v) for v in data)
    head = f"{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n"
    return f"{head}   data: [ {values} ]\n"


def replace_node(text: str, name: str, block: str) -> str:
    """``text`` with the top-level node ``name`` (and its indented lines) replaced by ``block``."""
    return re.sub(rf"(?m)^{name}:.*\n(?:[ ]+.*\n)*", lambda _m: block, text, count=1)


def node(name: str, rows: int, cols: int, data: list[Any]) -> Callable[[str], str]:
    return lambda t: replace_node(t, name, opencv_node(name, rows, cols, data))


def rename(old: str, new: str) -> Callable[[str], str]:
    return lambda t: re.sub(rf"(?m)^{old}:", f"{new}:", t)


def swap_r1_r2(text: str) -> str:
    return rename("Rx", "R2")(rename("R2", "R1")(rename("R1", "Rx")(text)))


NOT_A_ROTATION = [2.0, 0, 0, 0, 1, 0, 0, 0, 1]
OPENCV_EDITS: dict[str, tuple[Callable[[str], str], tuple[str, ...]]] = {
    "M1 3x2": (node("M1", 3, 2, [1.0] * 6), ("'M1'", "3x3")),
    "R not a rotation": (node("R", 3, 3, NOT_A_ROTATION), ("'R'", "rotation")),
    "missing M2": (rename("M2", "M9"), ("node 'M2' is missing",)),
    "data short": (node("T", 3, 1, [-3.3, 0.0]), ("'T'", "3 values")),
    "nan": (node("D1", 1, 5, [".Nan", 0, 0, 0, 0]), ("'D1'", "finite")),
    "zero baseline": (node("T", 3, 1, [0, 0, 0]), ("'T'", "non-zero")),
    "no size": (
        lambda t: replace_node(t, "M1", "M1: !!opencv-matrix\n   dt: d\n"),
        ("'M1'", "incomplete"),
    ),
    "R1 disagrees": (swap_r1_r2, ("'R1'", "'R'")),
    "image size": (
        lambda t: t.replace("image_width: 640", "image_width: -640"),
        ("'image_width'",),
    ),
    "medium": (lambda t: t.replace("medium: air", "medium: vacuum"), ("'medium'", "vacuum")),
    "not a mapping": (lambda t: "%YAML:1.0\n---\n- 1\n- 2\n", ("top level",)),
}


@pytest.mark.parametrize("edit", OPENCV_EDITS)
def test_bad_opencv_files(edit, no_k3_calibration, tmp_path: Path) -> None:
    path = exported(no_k3_calibration, "opencv", tmp_path)
    change, words = OPENCV_EDITS[edit]
    text = path.read_text()
    path.write_text(change(text))
    assert path.read_text() != text, "the edit did not apply"
    refused(path, "opencv", *words)
    refused(path, None, *words)


def test_the_opencv_sample_intrinsics_alone_are_refused(opencv_pairs: Path) -> None:
    """OpenCV's own ``intrinsics.yml`` (M1 D1 M2 D2, no extrinsics nor image size)."""
    refused(opencv_pairs / "intrinsics.yml", None, "node 'image_width' is missing")


Change = Callable[[Any], Any]


def edit_yaml(path: Path, change: Change) -> None:
    """Change the parsed YAML file and write it back."""
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def set_item(keys: str, value: Any) -> Change:
    """Set ``data[k1][k2]...`` (keys dotted; digits index lists)."""

    def change(data: Any) -> None:
        *parents, last = (int(k) if k.isdigit() else k for k in keys.split("."))
        for k in parents:
            data = data[k]
        data[last] = value

    return change


def delete(*keys: str) -> Change:
    def change(data: Any) -> None:
        for k in keys[:-1]:
            data = data[k]
        del data[keys[-1]]

    return change


ROWS_3X4 = [[1.5, 0.0, 0.0, -0.29], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
KALIBR_EDITS: dict[str, tuple[Change, tuple[str, ...]]] = {
    "3 intrinsics": (
        set_item("cam0.intrinsics", [500.0, 500.0, 320.0]),
        ("'cam0.intrinsics'", "4 numbers"),
    ),
    "not a rotation": (
        set_item("cam1.T_cn_cnm1", [*ROWS_3X4, [0, 0, 0, 1]]),
        ("rotation part", "rotation"),
    ),
    "no cam1": (delete("cam1"), ("'cam1' is missing",)),
    "no T_cn_cnm1": (delete("cam1", "T_cn_cnm1"), ("'cam1.T_cn_cnm1' is missing",)),
    "zero baseline": (
        set_item("cam1.T_cn_cnm1", np.eye(4).tolist()),
        ("translation part", "non-zero"),
    ),
    "3x4 transform": (set_item("cam1.T_cn_cnm1", ROWS_3X4), ("'cam1.T_cn_cnm1'", "4x4")),
    "sizes differ": (
        set_item("cam1.resolution", [800, 600]),
        ("'cam1.resolution'", "one image size"),
    ),
    "equidistant": (set_item("cam0.distortion_model", "equidistant"), ("'cam0.distortion_model'",)),
    "omni": (set_item("cam1.camera_model", "omni"), ("'cam1.camera_model'",)),
    "three cameras": (set_item("cam2", {"camera_model": "pinhole"}), ("'cam2'", "two cameras")),
    "negative focal": (set_item("cam0.intrinsics.0", -500.0), ("'cam0.intrinsics'", "positive")),
    "bad last row": (set_item("cam1.T_cn_cnm1.3", [0, 0, 1, 1]), ("'cam1.T_cn_cnm1'", "last row")),
    "string": (set_item("cam0.distortion_coeffs.1", "x"), ("'cam0.distortion_coeffs'", "'x'")),
}


@pytest.mark.parametrize("edit", KALIBR_EDITS)
def test_bad_kalibr_files(edit, no_k3_calibration, tmp_path: Path) -> None:
    path = exported(no_k3_calibration, "kalibr", tmp_path)
    change, words = KALIBR_EDITS[edit]
    edit_yaml(path, change)
    refused(path, "kalibr", *words)
    refused(path, None, *words)


ROS_EDITS: dict[str, tuple[str, Change, tuple[str, ...]]] = {
    "camera matrix 3x2": (
        "left",
        set_item("camera_matrix.cols", 2),
        ("'camera_matrix'", "rows: 3, cols: 3"),
    ),
    "not a rotation": (
        "right",
        set_item("rectification_matrix.data.0", 0.5),
        ("'rectification_matrix'", "rotation"),
    ),
    "no projection": ("right", delete("projection_matrix"), ("'projection_matrix' is missing",)),
    "sizes differ": ("right", set_item("image_width", 800), ("'image_width'", "one image size")),
    "fisheye": ("left", set_item("distortion_model", "equidistant"), ("'distortion_model'",)),
    "model a list": ("left", set_item("distortion_model", ["plumb_bob"]), ("'distortion_model'",)),
    "five for rational": (
        "left",
        set_item("distortion_model", "rational_polynomial"),
        ("'distortion_coefficients'",),
    ),
    "zero baseline": (
        "right",
        set_item("projection_matrix.data.3", 0.0),
        ("'projection_matrix'", "non-zero"),
    ),
    "left off the origin": (
        "left",
        set_item("projection_matrix.data.3", -10.0),
        ("'projection_matrix'", "zero last column"),
    ),
    "not a projection": (
        "left",
        set_item("projection_matrix.data.11", 1.0),
        ("'projection_matrix'", "0 0 1 0"),
    ),
    "media differ": (
        "right",
        set_item("camera_name", "vergecal_water_right"),
        ("'camera_name'", "medium"),
    ),
    "sides swapped": ("right", set_item("camera_name", "vergecal_air_left"), ("'camera_name'",)),
    "string in data": ("left", set_item("camera_matrix.data.0", "abc"), ("'camera_matrix.data'",)),
    "emptied": ("left", lambda d: d.clear(), ("'image_width' is missing",)),
}


@pytest.mark.parametrize("edit", ROS_EDITS)
def test_bad_ros_files(edit, real_calibration, tmp_path: Path) -> None:
    folder = exported(real_calibration, "ros", tmp_path)
    side, change, words = ROS_EDITS[edit]
    edit_yaml(folder / f"{side}.yaml", change)
    refused(folder, "ros", f"{side}.yaml", *words)
    refused(folder, None, f"{side}.yaml", *words)


def test_a_ros_folder_missing_a_camera(real_calibration, tmp_path: Path) -> None:
    folder = exported(real_calibration, "ros", tmp_path)
    (folder / "right.yaml").unlink()
    refused(folder, "ros", "right.yaml", "does not exist")
    refused(folder, None, "not a ros export")
    refused(folder / "left.yaml", None, "camera_info file of one camera")


def test_bad_json_files(real_calibration, tmp_path: Path) -> None:
    path = exported(real_calibration, "json", tmp_path)
    text = path.read_text()
    path.write_text(text.replace('"R": [', '"R": [[1.0, 0.0], ', 1))
    refused(path, None, "field 'R'", "3x3")
    path.write_text(text.replace('"kind": "stereo"', '"kind": "verged_model"'))
    refused(path, "json", "field 'kind'")
    path.write_text("[1, 2]")
    refused(path, "json", "top level")


def test_an_unknown_format_and_an_unknown_file(tmp_path: Path) -> None:
    path = tmp_path / "x.yaml"
    path.write_text("a: 1\n")
    refused(path, None, "not a calibration in any known format")
    with pytest.raises(FormatError, match="unknown format 'xml'"):
        import_calibration(path, "xml")
    path.write_text("a: [1, 2\n")
    refused(path, None, "not valid YAML at line")
