"""The quality checks of a stereo calibration: repeated poses of the simulated rig, OpenCV's sample.

The new user's first calibration came from six grabs of one board pose (the simulated source
without ``view_every``), the second from pairs of identical poses (``view_every=3``): both gave a
green RMS. Here the same sources are rendered at half size, the pairs written as a capture session
writes them, and the checks must speak; OpenCV's real sample must pass them all.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.calibration import PairDetection, StereoCalibration, calibrate_stereo
from backend.calibration.board import ChessBoard
from backend.calibration.quality import (
    BASELINE_CHANGE,
    distinct_poses,
    live_refusal,
    stereo_warnings,
    wild_distortion,
)
from backend.capture.detection import detect_pair
from backend.capture.session import KeptPair, dataset_files
from hw.cameras import open_source
from tests.backend.calibration.conftest import OPENCV_BOARD, detect

SIM_BOARD = ChessBoard(9, 6, 0.034)
"""The simulated source's board."""


def _session_folder(url: str, pairs: int, folder: Path) -> Path:
    """``pairs`` pairs of the source ``url`` written as a finished capture session writes them."""
    kept = []
    with open_source(url) as source:
        for _ in range(pairs):
            pair = source.read(timeout=60)
            kept.append(KeptPair(pair, detect_pair(pair.left, pair.right, SIM_BOARD)))
    for name, data in dataset_files(kept).items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    return folder


def _solved(folder: Path) -> tuple[list[PairDetection], dict[str, Any]]:
    detections = detect(folder, SIM_BOARD)
    return detections, calibrate_stereo(detections, SIM_BOARD).to_dict()


@pytest.fixture(scope="module")
def opencv(opencv_detections: list[PairDetection]) -> StereoCalibration:
    return calibrate_stereo(opencv_detections, OPENCV_BOARD)


def test_six_grabs_of_one_pose_are_one_pose_and_say_so(tmp_path: Path) -> None:
    url = "sim://?target=chessboard&medium=air&scale=0.5"  # the board never moves
    detections, document = _solved(_session_folder(url, 6, tmp_path))
    assert len(detections) == 6 and distinct_poses(detections, SIM_BOARD) == 1
    assert document["rms_px"] < 0.5  # what looked green
    warnings = stereo_warnings(document, detections, SIM_BOARD)
    assert warnings[0] == (
        "only 1 distinct board pose(s) in 6 views (>= 3 needed): repeated poses do not pin down "
        "the calibration"
    )


def test_pairs_of_identical_poses_are_two_poses_and_an_extreme_lens(tmp_path: Path) -> None:
    url = "sim://?target=chessboard&medium=air&scale=0.5&view_every=3"  # poses 1, 1, 1, 2, 2, 2
    detections, document = _solved(_session_folder(url, 6, tmp_path))
    assert distinct_poses(detections, SIM_BOARD) == 2
    warnings = stereo_warnings(document, detections, SIM_BOARD)
    assert warnings[0].startswith("only 2 distinct board pose(s) in 6 views")
    assert any("distortion k3 = " in w and "(|k3| > 5)" in w for w in warnings), warnings


def test_opencvs_sample_has_no_warnings(
    opencv: StereoCalibration, opencv_detections: list[PairDetection]
) -> None:
    document = opencv.to_dict()
    assert distinct_poses(opencv_detections, OPENCV_BOARD) == 13
    assert stereo_warnings(document, opencv_detections, OPENCV_BOARD) == []
    assert live_refusal(document) == ""
    same_rig = opencv.baseline * (1 + BASELINE_CHANGE / 2)
    assert (
        stereo_warnings(document, opencv_detections, OPENCV_BOARD, active_baseline_m=same_rig) == []
    )


def test_each_check_has_its_line(
    opencv: StereoCalibration, opencv_detections: list[PairDetection]
) -> None:
    good = opencv.to_dict()
    bad = copy.deepcopy(good)
    bad["T"] = [-v for v in good["T"]]  # the cameras plugged in the other way round
    bad["epipolar_rms_px"] = 183.0
    bad["right"]["dist"][4] = 1236.0
    lines = stereo_warnings(bad, opencv_detections, OPENCV_BOARD, active_baseline_m=1.0)
    T = ", ".join(f"{v:.3f}" for v in bad["T"])
    assert lines == [
        "epipolar RMS 183 px (> 2 px): the views do not pin down the stereo geometry "
        "(repeated poses?)",
        f"the right camera is not to the right of the left one: T = ({T}) m (the live pipeline "
        "refuses it)",
        "the right camera's distortion k3 = 1236 (|k3| > 5): the views do not pin down its lens; "
        "calibrate again with k3 held at 0, or add views with the board in the corners",
        f"baseline {opencv.baseline:.3f} m is far from the rig's active calibration's 1.000 m "
        "(more than 25% off)",
    ]
    assert live_refusal(bad) == lines[1]
    vertical = copy.deepcopy(good)
    vertical["T"] = [0.069, -0.339, 0.030]  # the new user's first draft: T along y
    assert live_refusal(vertical).startswith("the right camera is not to the right")
    assert np.isclose(opencv.baseline, np.linalg.norm(good["T"]))


def test_the_distortion_advice_names_the_term(
    opencv: StereoCalibration, opencv_detections: list[PairDetection]
) -> None:
    wild = opencv.to_dict()
    wild["left"]["dist"][0] = -7.5  # k1: holding k3 would not help, more views would
    (line,) = stereo_warnings(wild, opencv_detections, OPENCV_BOARD, active_baseline_m=None)
    assert line == (
        "the left camera's distortion k1 = -7.5 (|k1| > 5): the views do not pin down its lens; "
        "add views with the board near the image's edges and corners"
    )


def test_wild_distortion_names_every_wild_term_and_k3_gets_its_advice(
    opencv: StereoCalibration, opencv_detections: list[PairDetection]
) -> None:
    assert wild_distortion(opencv.to_dict()) == {"left": [], "right": []}
    wild = opencv.to_dict()
    wild["right"]["dist"][1] = 40.0  # k2 the largest, k3 wild too (few views: often both)
    wild["right"]["dist"][4] = -12.0
    assert wild_distortion(wild) == {"left": [], "right": ["k2", "k3"]}
    (line,) = stereo_warnings(wild, opencv_detections, OPENCV_BOARD, active_baseline_m=None)
    assert line.startswith("the right camera's distortion k2 = 40 (|k2| > 5)")
    assert line.endswith(
        "calibrate again with k3 held at 0, or add views with the board in the corners"
    )
