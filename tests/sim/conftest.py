"""Shared helpers of the simulator tests: chessboard detection and true corner projections."""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import pytest

from hw.sim import SimRig
from hw.sim.geometry import apply, invert

SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)

Detector = Callable[[np.ndarray, tuple[int, int]], "np.ndarray | None"]


def detect(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Chessboard corners of a BGR image in the board's own order, or None when not found.

    ``findChessboardCorners`` + ``cornerSubPix``, then ``board_order``: corner ``k`` is the board
    corner ``(k % cols, k // cols)`` of the contract (origin at the first inner corner, next to the
    black corner square), so a test can compare with the truth without any reordering.

    Returns:
        (cols * rows, 2) float64 pixels, or None.
    """
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(gray, pattern)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), SUBPIX_CRITERIA)
    return board_order(gray, corners.reshape(-1, 2).astype(np.float64), pattern)


def board_order(gray: np.ndarray, corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Put OpenCV's corners (its order, or the 180-degree reversal of it) in the board's order.

    The printed pattern decides, not the truth: on a board of odd x even inner corners (9x6: 10x7
    squares) the corner square before the first inner corner is black and the one after the last
    inner corner is white, so the darker of the two outer squares at the ends of OpenCV's list
    marks corner (0, 0).

    Args:
        gray: (h, w) uint8 image.
        corners: (cols * rows, 2) float64 pixels, OpenCV's row-major order.
        pattern: (cols, rows) inner corners; exactly one of them odd.

    Returns:
        (cols * rows, 2) float64 pixels, corner ``(i, j)`` at row ``j * cols + i``.
    """
    cols, rows = pattern
    assert (cols + rows) % 2 == 1, "only an odd x even board has a printed orientation"
    grid = corners.reshape(rows, cols, 2)

    def outer_square(g: np.ndarray) -> float:
        """Grey level at the centre of the square diagonally before ``g[0, 0]``."""
        centre = g[0, 0] - 0.5 * (g[0, 1] - g[0, 0]) - 0.5 * (g[1, 0] - g[0, 0])
        u, v = np.rint(centre).astype(int)
        return float(np.median(gray[v - 1 : v + 2, u - 1 : u + 2]))

    first, last = outer_square(grid), outer_square(grid[::-1, ::-1])
    assert abs(first - last) > 40, f"outer squares {first:.0f} and {last:.0f} DN: no orientation"
    return corners if first < last else corners[::-1].copy()


def true_corners_mount(sim: SimRig) -> np.ndarray:
    """(N, 3) board corners of the current view in the mount frame, metres (from the truth)."""
    truth = sim.truth()
    T_left_board = np.eye(4)
    T_left_board[:3, :3] = truth["R_left_board"]
    T_left_board[:3, 3] = truth["T_left_board"]
    T_mount_board = invert(sim.T_cam_mount("left")) @ T_left_board
    return apply(T_mount_board, sim.board.corners())


def corner_errors(detected: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """(N,) pixel distances between corners in the board's order (``detect``) and the truth's."""
    return np.linalg.norm(detected - expected, axis=1)


@pytest.fixture
def detector() -> Detector:
    return detect
