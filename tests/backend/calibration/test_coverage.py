"""Coverage of the image by board views (ROS calibrator parameters)."""

from __future__ import annotations

import numpy as np
import pytest

from backend.calibration import ChessBoard
from backend.calibration.coverage import coverage, view_parameters

BOARD = ChessBoard(3, 2, 1.0)


def _grid(x0: float, y0: float, step: float) -> np.ndarray:
    return np.array([[x0 + i * step, y0 + j * step] for j in range(2) for i in range(3)], float)


def test_view_parameters_of_a_centred_fronto_parallel_board() -> None:
    x, y, size, skew = view_parameters(_grid(270, 215, 50), BOARD, (640, 480))
    assert (x, y) == pytest.approx((0.5, 0.5), abs=0.01)
    assert size == pytest.approx(np.sqrt(100 * 50 / (640 * 480)))
    assert skew == pytest.approx(0.0)


def test_one_view_covers_nothing_and_says_so() -> None:
    cov = coverage([_grid(270, 190, 50)], BOARD, (640, 480))
    assert (cov.x, cov.y, cov.skew) == (0.0, 0.0, 0.0)
    assert cov.low == ("x", "y", "size", "skew")


def test_corners_of_the_image_cover_x_and_y() -> None:
    views = [_grid(x, y, 50) for x in (0, 540) for y in (0, 430)]
    cov = coverage(views, BOARD, (640, 480))
    assert cov.x == 1.0 and cov.y == 1.0 and "x" not in cov.low and "y" not in cov.low
