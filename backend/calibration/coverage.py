"""Coverage of the image by the board views: the X / Y / size / skew spread of ROS's calibrator.

Per view (``camera_calibration.calibrator.get_parameters``): x and y of the board's centre as a
fraction of the free image width/height, size = sqrt(board area / image area), skew from the angle
at the top-right outer corner. Per parameter the progress is (max - min) over the views divided by
the range ROS asks for (x 0.7, y 0.7, size 0.4, skew 0.5; for size and skew the minimum is taken as
0), clipped to 1. A parameter below 1 is "low": ROS's calibrator would still ask for such views.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from backend.calibration.board import ChessBoard

PARAMETERS = ("x", "y", "size", "skew")
RANGES = (0.7, 0.7, 0.4, 0.5)


@dataclass(frozen=True)
class Coverage:
    """Coverage of one camera's image, each value 0..1 (1 = the whole range ROS asks for).

    Attributes:
        x, y, size, skew: progress of each parameter.
        low: names of the parameters below 1.
    """

    x: float
    y: float
    size: float
    skew: float
    low: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {
            "x": self.x,
            "y": self.y,
            "size": self.size,
            "skew": self.skew,
            "low": list(self.low),
        }


def _angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    ab, cb = a - b, c - b
    cos = float(np.dot(ab, cb) / (np.linalg.norm(ab) * np.linalg.norm(cb)))
    return math.acos(max(-1.0, min(1.0, cos)))


def view_parameters(
    corners: np.ndarray, board: ChessBoard, image_size: tuple[int, int]
) -> tuple[float, float, float, float]:
    """(x, y, size, skew) of one view, each 0..1, as ROS computes them.

    Args:
        corners: (N, 2) float64 pixels in detection order.
        board: the chessboard.
        image_size: (width, height), pixels.
    """
    width, height = image_size
    up_left, up_right = corners[0], corners[board.cols - 1]
    down_right, down_left = corners[-1], corners[-board.cols]
    a, b, c = up_right - up_left, down_right - up_right, down_left - down_right
    p, q = b + c, a + b
    area = abs(p[0] * q[1] - p[1] * q[0]) / 2.0
    skew = min(1.0, 2.0 * abs(math.pi / 2.0 - _angle(up_left, up_right, down_right)))
    border = math.sqrt(area)
    mean_x, mean_y = corners.mean(axis=0)
    p_x = min(1.0, max(0.0, (mean_x - border / 2) / (width - border)))
    p_y = min(1.0, max(0.0, (mean_y - border / 2) / (height - border)))
    return (p_x, p_y, math.sqrt(area / (width * height)), skew)


def coverage(
    views: Sequence[np.ndarray], board: ChessBoard, image_size: tuple[int, int]
) -> Coverage:
    """Coverage of the image by ``views`` ((N, 2) float64 pixel corners each) of one camera."""
    params = np.array([view_parameters(c, board, image_size) for c in views])
    lows = params.min(axis=0)
    lows[2:] = 0.0
    progress = [
        float(min((hi - lo) / r, 1.0))
        for lo, hi, r in zip(lows, params.max(axis=0), RANGES, strict=True)
    ]
    low = tuple(name for name, value in zip(PARAMETERS, progress, strict=True) if value < 1.0)
    return Coverage(x=progress[0], y=progress[1], size=progress[2], skew=progress[3], low=low)
