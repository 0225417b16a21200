"""The rectified preview against the simulator's truth: the true model makes the chessboard
corners' rows agree to a fraction of a pixel in the rectified pair; a pitch error of 0.3 degrees
between the cameras (a bad calibration) shows as rows several pixels apart."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from backend.calibration.board import ChessBoard
from backend.calibration.preview import rectified_preview, row_agreement
from backend.stereo import stereo_model_from_dict
from hw.sim import capture


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, np.ndarray, np.ndarray]:
    """The truth and the first pair of two half-size chessboard pairs in air."""
    folder = tmp_path_factory.mktemp("preview")
    capture(folder, seed=1, image_scale=0.5, supersample=1, pairs=2, medium="air")
    truth = json.loads((folder / "truth.json").read_text())
    view = truth["views"][0]
    return truth, cv2.imread(str(folder / view["left"])), cv2.imread(str(folder / view["right"]))


def _model(truth: dict, pitch_deg: float = 0.0):
    a = np.radians(pitch_deg)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    return stereo_model_from_dict(
        {
            "kind": "stereo",
            "model": "pinhole",
            "medium": "air",
            "image_size": truth["left"]["image_size"],
            "left": {**truth["left"], "rms_px": 0.0},
            "right": {**truth["right"], "rms_px": 0.0},
            "R": (Rx @ np.array(truth["R"])).tolist(),
            "T": truth["T"],
        }
    )


def test_the_true_model_makes_the_rows_agree(scene: tuple[dict, np.ndarray, np.ndarray]) -> None:
    truth, left, right = scene
    board = ChessBoard(truth["board"]["cols"], truth["board"]["rows"], truth["board"]["square_m"])
    good = rectified_preview(_model(truth), left, right, board=board)
    w, h = truth["left"]["image_size"]
    assert good.image.shape == (h, 2 * w, 3) and good.image.dtype == np.uint8
    assert good.rows is not None and good.rows.corners == 54
    assert good.rows.rms_px < 0.3, good.rows
    bad = rectified_preview(_model(truth, pitch_deg=0.3), left, right, board=board)
    assert bad.rows is not None and bad.rows.rms_px > 2.0, bad.rows
    # no board: the image, no number; a wrong size is refused
    assert rectified_preview(_model(truth), left, right).rows is None
    with pytest.raises(ValueError, match="the left image is 323x241 px"):
        rectified_preview(_model(truth), left[::2, ::2], right, board=board)


def test_row_agreement_takes_the_reversed_corner_order() -> None:
    left = np.array([[10.0, 1.0], [20.0, 2.0], [30.0, 3.0]])
    right = np.array([[25.0, 3.5], [15.0, 2.0], [5.0, 1.0]])
    rows = row_agreement(left, right)
    assert rows.corners == 3
    assert rows.max_px == pytest.approx(0.5)
    assert rows.rms_px == pytest.approx(np.sqrt(0.25 / 3))
