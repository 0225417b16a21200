"""The chessboard target: inner-corner grid and its 3D points in the board frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChessBoard:
    """A chessboard counted by inner corners, as OpenCV counts it.

    Attributes:
        cols: inner corners along a row (x of the board frame).
        rows: inner corners along a column (y of the board frame).
        square: side of a square, in the length unit of every output (metres normally).
    """

    cols: int
    rows: int
    square: float

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise ValueError(
                f"a board needs at least 2x2 inner corners, got {self.cols}x{self.rows}"
            )
        if not self.square > 0:
            raise ValueError(f"the square size must be positive, got {self.square}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows), the ``patternSize`` of ``cv2.findChessboardCorners``."""
        return (self.cols, self.rows)

    @property
    def corner_count(self) -> int:
        """Number of inner corners."""
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """(N, 3) float32 corner positions in the board frame, in units of ``square``.

        Origin at the first inner corner, x along a row, y down the columns, z = 0; the order is
        OpenCV's detection order (row by row).
        """
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2)
        points = np.zeros((self.corner_count, 3), np.float32)
        points[:, :2] = grid * self.square
        return points

    def to_dict(self) -> dict[str, float | int]:
        """``{"cols", "rows", "square_m"}`` as in the calibration JSON file."""
        return {"cols": self.cols, "rows": self.rows, "square_m": self.square}
