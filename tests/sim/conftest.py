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
    """OpenCV corners of a BGR image, refined with ``cornerSubPix``: (N, 2) pixels or None."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(gray, pattern)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), SUBPIX_CRITERIA)
    return corners.reshape(-1, 2).astype(np.float64)


def true_corners_mount(sim: SimRig) -> np.ndarray:
    """(N, 3) board corners of the current view in the mount frame, metres (from the truth)."""
    truth = sim.truth()
    T_left_board = np.eye(4)
    T_left_board[:3, :3] = truth["R_left_board"]
    T_left_board[:3, 3] = truth["T_left_board"]
    T_mount_board = invert(sim.T_cam_mount("left")) @ T_left_board
    return apply(T_mount_board, sim.board.corners())


def corner_errors(detected: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """(N,) pixel distances, taking OpenCV's ordering or its 180-degree reversal, whichever fits."""
    forward = np.linalg.norm(detected - expected, axis=1)
    backward = np.linalg.norm(detected[::-1] - expected, axis=1)
    return forward if forward.mean() <= backward.mean() else backward


@pytest.fixture
def detector() -> Detector:
    return detect
