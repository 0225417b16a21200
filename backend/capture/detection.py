"""Corner detection of one live pair, fast enough to answer a grab: a downscaled check first.

A live image without a board is the common case while the operator moves it, so the board is
first looked for with ``CALIB_CB_FAST_CHECK`` on an image at most ``QUICK_SIDE`` pixels on its
longer side; only when that finds it in both images are the corners searched and refined at full
size (``backend.calibration.detect.find_corners``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.detect import find_corners

QUICK_SIDE = 640
"""Longer side of the image of the quick check, pixels."""

_QUICK_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK


@dataclass(frozen=True)
class PairCorners:
    """The board found in one live pair.

    Attributes:
        left, right: (N, 2) float64 pixels in OpenCV detection order, or None (not found).
        image_size: (width, height) of each image, pixels.
    """

    left: np.ndarray | None
    right: np.ndarray | None
    image_size: tuple[int, int]

    @property
    def both(self) -> bool:
        """The whole board was found in both images."""
        return self.left is not None and self.right is not None


def gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey of an (H, W, 3) BGR or (H, W) grey uint8 image."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def quick_check(gray_image: np.ndarray, board: ChessBoard) -> bool:
    """Whether the board shows in a downscaled copy of ``gray_image`` ((H, W) uint8)."""
    scale = QUICK_SIDE / max(gray_image.shape)
    small = gray_image
    if scale < 1.0:
        small = cv2.resize(gray_image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    found, _ = cv2.findChessboardCorners(small, board.pattern_size, flags=_QUICK_FLAGS)
    return bool(found)


def detect_pair(left: np.ndarray, right: np.ndarray, board: ChessBoard) -> PairCorners:
    """Find the board in each image of a live pair (quick check, then full-size refined corners).

    Args:
        left, right: (H, W, 3) BGR or (H, W) grey uint8 images of one pair.
        board: the chessboard.
    """
    grays = (gray(left), gray(right))
    height, width = grays[0].shape
    corners = [find_corners(g, board) if quick_check(g, board) else None for g in grays]
    return PairCorners(corners[0], corners[1], (width, height))
