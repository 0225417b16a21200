"""A rectified pair to judge a calibration by eye and by one number, before it is activated.

The raw pair is rectified with the model's maps (``backend.stereo.rectify``), the two images are
put side by side with horizontal lines across both (a point must sit on the same row in each),
and, when a chessboard is given, its corners are found in the two *rectified* images and their
rows compared: the row difference of matched corners is what a good calibration makes small
(a few tenths of a pixel), measured on the very image shown.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.detect import find_corners
from backend.stereo.model import StereoModel
from backend.stereo.rectify import check_pair_size, rectification, rectify_pair

LINE_COLOUR = (0, 255, 255)
"""BGR of the epipolar lines (yellow)."""

CORNER_COLOUR = (0, 200, 0)
"""BGR of the corners found in the rectified images (green)."""

MIN_INSIDE = 0.05
"""Smallest share of a rectified image's pixels that come from inside the raw image (below it
the preview would be a black or smeared image, and is refused instead)."""


@dataclass(frozen=True)
class RowAgreement:
    """How well the rows of matched chessboard corners agree after rectification.

    Attributes:
        rms_px: RMS of ``y_left - y_right`` over the corners, pixels.
        max_px: the largest ``|y_left - y_right|``, pixels.
        corners: the number of corners compared.
    """

    rms_px: float
    max_px: float
    corners: int


@dataclass(frozen=True, eq=False)
class RectifiedPreview:
    """The side-by-side rectified pair and, if the board was found in both, the row agreement.

    Attributes:
        image: (h, 2 w, 3) uint8 BGR, left then right, lines and corners drawn.
        rows: the row agreement, or None when the board is not seen whole in both images.
    """

    image: np.ndarray
    rows: RowAgreement | None


def row_agreement(left: np.ndarray, right: np.ndarray) -> RowAgreement:
    """Compare the rows of matched corners, (N, 2) pixels each, in detection order.

    OpenCV may order one board's corners from the opposite end; the reversed order is taken when
    it agrees better (a rectified pair never turns the board over).
    """
    dy = left[:, 1] - right[:, 1]
    flipped = left[:, 1] - right[::-1, 1]
    if np.sum(flipped**2) < np.sum(dy**2):
        dy = flipped
    return RowAgreement(
        rms_px=float(np.sqrt(np.mean(dy**2))),
        max_px=float(np.max(np.abs(dy))),
        corners=int(dy.size),
    )


def rectified_preview(
    model: StereoModel,
    left: np.ndarray,
    right: np.ndarray,
    *,
    board: ChessBoard | None = None,
    lines: int = 16,
) -> RectifiedPreview:
    """Rectify a raw pair, side by side with horizontal lines; the corners' rows if a board.

    Args:
        model: the stereo model (its image size is the raw images').
        left: (h, w) or (h, w, 3) uint8 raw left image.
        right: the raw right image, same shape.
        board: the chessboard the pair shows, or None (no row agreement then).
        lines: horizontal lines drawn across both images, evenly spaced.

    Returns:
        The preview.

    Raises:
        ValueError: the images are not the model's size, not a horizontal pair, or the model
            maps less than ``MIN_INSIDE`` of a rectified image from inside the raw one (an
            extreme distortion).
    """
    check_pair_size(model, left, right)
    w, h = model.image_size
    _check_maps(model)
    rect_left, rect_right = rectify_pair(model, _bgr(left), _bgr(right))
    rows = None
    found: list[np.ndarray] = []
    if board is not None:
        for image in (rect_left, rect_right):
            corners = find_corners(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), board)
            if corners is not None:
                found.append(corners)
        if len(found) == 2:
            rows = row_agreement(found[0], found[1])
    out = np.ascontiguousarray(np.hstack([rect_left, rect_right]))
    thick = max(1, w // 640)
    if len(found) == 2:
        for offset, corners in ((0, found[0]), (w, found[1])):
            for x, y in corners:
                centre = (round(x + offset), round(y))
                cv2.circle(out, centre, 2 * thick + 1, CORNER_COLOUR, thick, cv2.LINE_AA)
    for k in range(lines):
        y = round((k + 0.5) * h / lines)
        cv2.line(out, (0, y), (2 * w - 1, y), LINE_COLOUR, thick, cv2.LINE_AA)
    cv2.line(out, (w, 0), (w, h - 1), (0, 0, 0), max(2, thick))
    return RectifiedPreview(out, rows)


def _check_maps(model: StereoModel) -> None:
    """Refuse a model whose remap tables take less than ``MIN_INSIDE`` from the raw images."""
    w, h = model.image_size
    rect = rectification(model)
    for side, (mx, my) in (("left", rect.map_left), ("right", rect.map_right)):
        inside = float(np.mean((mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)))
        if not inside >= MIN_INSIDE:
            dist = [round(float(v), 3) for v in getattr(model, side).dist_array.ravel()]
            raise ValueError(
                f"the calibration maps {inside:.0%} of the rectified {side} image from inside "
                f"the raw one (its distortion {dist} does not describe a lens)"
            )


def _bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image
