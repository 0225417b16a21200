"""ROS camera_info holds no extrinsics: R = R2^T R1 and T = R2^T K'^-1 P2[:, 3] rebuild them.

Derivation: ``X_rect_left = R1 X_left`` and ``X_rect_right = R2 X_right``; the rectified frames are
parallel and ``X_rect_right = X_rect_left + t`` with ``P2 = K' [I | t]``. So ``R2 X_right = R1
X_left + t``, i.e. ``X_right = R2^T R1 X_left + R2^T t``.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from calib_store.formats import export_calibration, import_calibration


def with_pose(doc: dict[str, Any], rvec: list[float], T: list[float]) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    out["R"] = cv2.Rodrigues(np.array(rvec))[0].tolist()
    out["T"] = T
    return out


def matrix(node: dict[str, Any]) -> np.ndarray:
    return np.array(node["data"], dtype=np.float64).reshape(node["rows"], node["cols"])


POSES = {
    "parallel": ([0.0, 0.0, 0.0], [-0.29, 0.0, 0.0]),
    "verged 20 deg": ([0.0, math.radians(-20.0), 0.0], [-0.28, 0.002, 0.03]),
    "tilted and rolled": (
        [math.radians(1.0), math.radians(5.0), math.radians(-2.0)],
        [-0.11, 0.004, -0.01],
    ),
    "vertical pair": ([0.01, 0.0, 0.0], [0.002, -0.2, 0.001]),
}


@pytest.mark.parametrize("pose", POSES)
def test_extrinsics_come_back_from_the_rectification(pose, real_calibration, tmp_path) -> None:
    doc = with_pose(real_calibration, *POSES[pose])
    export_calibration(doc, "ros", tmp_path / "ros")
    back = import_calibration(tmp_path / "ros")
    np.testing.assert_allclose(back["R"], doc["R"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(back["T"], doc["T"], rtol=0, atol=1e-12)

    left = yaml.safe_load((tmp_path / "ros" / "left.yaml").read_text())
    right = yaml.safe_load((tmp_path / "ros" / "right.yaml").read_text())
    R1, R2 = matrix(left["rectification_matrix"]), matrix(right["rectification_matrix"])
    P1, P2 = matrix(left["projection_matrix"]), matrix(right["projection_matrix"])
    np.testing.assert_allclose(R2.T @ R1, doc["R"], atol=1e-12)
    assert np.abs(P1[:, 3]).max() == 0.0
    B = float(np.linalg.norm(doc["T"]))
    if pose == "vertical pair":  # OpenCV puts the baseline in P2[1, 3] = fy' Ty'
        assert P2[1, 3] == pytest.approx(math.copysign(P2[1, 1] * B, P2[1, 3]), rel=1e-12)
        assert P2[0, 3] == 0.0
    else:
        assert P2[0, 3] == pytest.approx(-P2[0, 0] * B, rel=1e-12)  # P2[0, 3] = -fx' B
        assert P2[1, 3] == 0.0


def test_a_hand_made_pair_is_read(tmp_path: Path) -> None:
    """Files written by hand (the ROS calibrator's layout, short numbers) give the pose back."""
    folder = tmp_path / "ros"
    folder.mkdir()
    f, B = 500.0, 0.12
    common = (
        "image_width: 640\nimage_height: 480\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500, 0, 320, 0, 500, 240, 0, 0, 1]\n"
        "distortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    )
    for side, tx in (("left", 0.0), ("right", -f * B)):
        (folder / f"{side}.yaml").write_text(
            f"{common}camera_name: narrow_stereo/{side}\nprojection_matrix:\n  rows: 3\n"
            f"  cols: 4\n  data: [500, 0, 320, {tx}, 0, 500, 240, 0, 0, 0, 1, 0]\n"
        )
    back = import_calibration(folder)
    assert back["R"] == np.eye(3).tolist()
    assert back["T"] == [-B, 0.0, 0.0]
    assert back["medium"] == "air"
    assert back["imported"]["not_in_file"] == ["left.rms_px", "right.rms_px", "rms_px", "medium"]
    assert import_calibration(folder, medium="water")["medium"] == "water"
