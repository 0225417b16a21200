"""A real stereo calibration exported to each format and imported back.

Precision: json, opencv (FileStorage writes 17 significant digits) and kalibr (``repr``) give the
numbers back exactly; ros gives K and dist exactly and R, T rebuilt from R1, R2, P2 to ~1e-14.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from calib_store.calibration import normalize_calibration
from calib_store.formats import FORMATS, export_calibration, guess_format, import_calibration

CORE = ("kind", "model", "medium", "image_size", "R", "T", "baseline_m")
TARGETS = {"opencv": "stereo.yml", "ros": "ros", "kalibr": "camchain.yaml", "json": "stereo.json"}


def core(doc: dict[str, Any]) -> dict[str, Any]:
    """The numbers every format holds (not the RMS, which ros and kalibr lose)."""
    cameras = {s: {k: doc[s][k] for k in ("K", "dist")} for s in ("left", "right")}
    return {**{k: doc[k] for k in CORE}, **cameras}


def test_json_is_lossless_and_byte_stable(real_calibration, tmp_path: Path) -> None:
    export_calibration(real_calibration, "json", tmp_path / "a.json")
    back = import_calibration(tmp_path / "a.json")
    assert back == normalize_calibration(real_calibration)  # every field, exactly
    assert back["provenance"] == real_calibration["provenance"]
    export_calibration(back, "json", tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    text = (tmp_path / "a.json").read_text()
    assert text.startswith('{\n  "kind": "stereo",\n  "model": "pinhole",')
    assert '    "dist": [-0.28' in text  # a list of numbers on one line


def test_json_keeps_a_refractive_model(refractive_calibration, tmp_path: Path) -> None:
    export_calibration(refractive_calibration, "json", tmp_path / "w.json")
    back = import_calibration(tmp_path / "w.json")
    assert back == normalize_calibration(refractive_calibration)
    assert back["left"]["port"]["n_glass"] == 1.49


@pytest.mark.parametrize("fmt", ["opencv", "kalibr"])
def test_exact_formats_give_the_same_numbers(fmt, no_k3_calibration, tmp_path: Path) -> None:
    path = tmp_path / TARGETS[fmt]
    export_calibration(no_k3_calibration, fmt, path)
    back = import_calibration(path)
    assert core(back) == core(normalize_calibration(no_k3_calibration))  # exactly
    assert back["imported"]["format"] == fmt


def test_opencv_keeps_medium_and_rms(real_calibration, tmp_path: Path) -> None:
    real_calibration["medium"] = "water"
    export_calibration(real_calibration, "opencv", tmp_path / "c.yml")
    back = import_calibration(tmp_path / "c.yml")
    assert back["medium"] == "water"
    assert back["rms_px"] == real_calibration["rms_px"]
    assert back["left"]["rms_px"] == real_calibration["left"]["rms_px"]
    assert back["left"]["dist"] == real_calibration["left"]["dist"]  # k3 kept
    assert "not_in_file" not in back["imported"]


def test_opencv_yaml_loads_in_cv2_filestorage(real_calibration, tmp_path: Path) -> None:
    path = tmp_path / "stereo.yml"
    export_calibration(real_calibration, "opencv", path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    assert np.array_equal(fs.getNode("M1").mat(), np.array(real_calibration["left"]["K"]))
    assert np.array_equal(fs.getNode("M2").mat(), np.array(real_calibration["right"]["K"]))
    assert np.array_equal(fs.getNode("D1").mat().ravel(), real_calibration["left"]["dist"])
    assert np.array_equal(fs.getNode("R").mat(), np.array(real_calibration["R"]))
    assert np.array_equal(fs.getNode("T").mat().ravel(), real_calibration["T"])
    assert int(fs.getNode("image_width").real()) == 640
    assert int(fs.getNode("image_height").real()) == 480
    assert fs.getNode("medium").string() == "air"
    K1, K2 = (np.array(real_calibration[s]["K"]) for s in ("left", "right"))
    D1, D2 = (np.array(real_calibration[s]["dist"]) for s in ("left", "right"))
    expected = cv2.stereoRectify(
        K1, D1, K2, D2, (640, 480), np.array(real_calibration["R"]),
        np.array(real_calibration["T"]), flags=cv2.CALIB_ZERO_DISPARITY, alpha=1.0,
    )  # fmt: skip
    for name, value in zip(("R1", "R2", "P1", "P2", "Q"), expected[:5], strict=True):
        assert np.array_equal(fs.getNode(name).mat(), value), name
    fs.release()


def test_ros_round_trip(real_calibration, tmp_path: Path) -> None:
    export_calibration(real_calibration, "ros", tmp_path / "ros")
    assert sorted(p.name for p in (tmp_path / "ros").iterdir()) == ["left.yaml", "right.yaml"]
    back = import_calibration(tmp_path / "ros")
    source = normalize_calibration(real_calibration)
    for side in ("left", "right"):
        assert back[side]["K"] == source[side]["K"]
        assert back[side]["dist"] == source[side]["dist"]
        assert back[side]["rms_px"] == 0.0  # lost
    assert back["medium"] == "air"  # kept in camera_name
    np.testing.assert_allclose(back["R"], source["R"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(back["T"], source["T"], rtol=0, atol=1e-13 * source["baseline_m"])
    assert back["imported"] == {
        "format": "ros",
        "not_in_file": ["left.rms_px", "right.rms_px", "rms_px"],
    }
    assert import_calibration(tmp_path / "ros" / "right.yaml") == back  # a file names its folder


def test_ros_files_are_camera_info(real_calibration, tmp_path: Path) -> None:
    real_calibration["medium"] = "water"
    export_calibration(real_calibration, "ros", tmp_path / "ros")
    left = yaml.safe_load((tmp_path / "ros" / "left.yaml").read_text())
    right = yaml.safe_load((tmp_path / "ros" / "right.yaml").read_text())
    assert list(left) == [
        "image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
        "distortion_coefficients", "rectification_matrix", "projection_matrix",
    ]  # fmt: skip
    assert left["camera_name"] == "vergecal_water_left"
    assert right["distortion_model"] == "plumb_bob"
    assert right["camera_matrix"]["data"] == [
        v for row in real_calibration["right"]["K"] for v in row
    ]
    assert import_calibration(tmp_path / "ros")["medium"] == "water"


def test_ros_eight_coefficients_are_rational_polynomial(real_calibration, tmp_path) -> None:
    real_calibration["left"]["dist"] += [0.01, -0.002, 0.0003]
    real_calibration["right"]["dist"] += [0.0] * 9  # 14, the tail all zero: written as 8
    export_calibration(real_calibration, "ros", tmp_path / "ros")
    left = yaml.safe_load((tmp_path / "ros" / "left.yaml").read_text())
    assert left["distortion_model"] == "rational_polynomial"
    assert left["distortion_coefficients"]["cols"] == 8
    back = import_calibration(tmp_path / "ros")
    assert back["left"]["dist"] == real_calibration["left"]["dist"]
    assert back["right"]["dist"] == real_calibration["right"]["dist"][:8]


def test_kalibr_transform_maps_cam0_to_cam1(no_k3_calibration, tmp_path: Path) -> None:
    export_calibration(no_k3_calibration, "kalibr", tmp_path / "camchain.yaml")
    chain = yaml.safe_load((tmp_path / "camchain.yaml").read_text())
    T_cam1_cam0 = np.array(chain["cam1"]["T_cn_cnm1"])
    R, T = np.array(no_k3_calibration["R"]), np.array(no_k3_calibration["T"])
    assert np.array_equal(T_cam1_cam0[:3, :3], R) and np.array_equal(T_cam1_cam0[:3, 3], T)
    assert T_cam1_cam0[3].tolist() == [0.0, 0.0, 0.0, 1.0]
    X_left = np.array([0.3, -0.2, 2.0])
    np.testing.assert_allclose((T_cam1_cam0 @ [*X_left, 1.0])[:3], R @ X_left + T, atol=1e-12)
    K = no_k3_calibration["left"]["K"]
    assert chain["cam0"]["intrinsics"] == [K[0][0], K[1][1], K[0][2], K[1][2]]
    assert chain["cam0"]["distortion_coeffs"] == no_k3_calibration["left"]["dist"][:4]
    assert chain["cam0"]["resolution"] == [640, 480]
    assert chain["cam0"]["camera_model"] == "pinhole"
    assert chain["cam1"]["distortion_model"] == "radtan"


def test_kalibr_medium_comes_from_the_caller(no_k3_calibration, tmp_path: Path) -> None:
    export_calibration(no_k3_calibration, "kalibr", tmp_path / "camchain.yaml")
    assert import_calibration(tmp_path / "camchain.yaml")["medium"] == "air"
    back = import_calibration(tmp_path / "camchain.yaml", medium="water")
    assert back["medium"] == "water"
    assert back["imported"]["not_in_file"][0] == "medium"


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_format_is_guessed_from_the_content(fmt, no_k3_calibration, tmp_path: Path) -> None:
    path = tmp_path / "exported.data"  # no telling extension
    if fmt == "ros":
        path = tmp_path / "ros"
    export_calibration(no_k3_calibration, fmt, path)
    assert guess_format(path) == fmt
    assert core(import_calibration(path, fmt)) == core(import_calibration(path))


def test_export_leaves_no_temporary_files(real_calibration, tmp_path: Path) -> None:
    doc = copy.deepcopy(real_calibration)
    for fmt in ("opencv", "json", "ros"):
        export_calibration(doc, fmt, tmp_path / TARGETS[fmt])
        export_calibration(doc, fmt, tmp_path / TARGETS[fmt])  # overwrite
    names = sorted(p.name for p in tmp_path.rglob("*"))
    assert names == ["left.yaml", "right.yaml", "ros", "stereo.json", "stereo.yml"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_an_imported_document_loads_in_measure(fmt, no_k3_calibration, tmp_path: Path) -> None:
    """What an import returns is a calibration file ``vergecal measure`` accepts."""
    from backend.stereo.calib_file import stereo_model_from_dict

    path = tmp_path / TARGETS[fmt]
    export_calibration(no_k3_calibration, fmt, path)
    model = stereo_model_from_dict(import_calibration(path))
    assert model.baseline_m == pytest.approx(no_k3_calibration["baseline_m"], rel=1e-14)


def test_a_byte_order_mark_is_accepted(real_calibration, tmp_path: Path) -> None:
    path = tmp_path / "c.yml"
    export_calibration(real_calibration, "opencv", path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert import_calibration(path)["T"] == real_calibration["T"]
