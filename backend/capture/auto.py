"""When the ``auto`` mode of a capture session keeps a pair: the board is steady and adds coverage.

As ROS's calibrator does (``is_slow_moving`` and ``is_good_sample``): the board is **steady** when
no corner moved more than ``STEADY_PX`` pixels since the previous pair, in either image; a view
**adds coverage** when its (x, y, size, skew) parameters (``backend.calibration.coverage``) differ
from those of every kept view by more than ``NOVELTY`` (sum of absolute differences, left image).

A manual grab keeps any whole board, but not a **repeated pose**: one whose parameters are within
``REPEAT`` of a kept pair's in both images (``repeated_pose``; ``backend.calibration.quality``,
where the stereo job counts the distinct poses it was given by the same measure). Repeated poses
add nothing to the solve but weight, and a session of them alone gives a draft with a small RMS
and a meaningless stereo geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.quality import pose_distance, same_pose
from backend.capture.detection import PairCorners

STEADY_PX = 2.0
"""Largest corner motion between two pairs of a steady board, pixels."""

NOVELTY = 0.2
"""Smallest parameter distance of a new view from every kept one (ROS's threshold)."""


def _moved_px(before: np.ndarray | None, after: np.ndarray | None) -> float:
    if before is None or after is None or before.shape != after.shape:
        return float("inf")
    return float(np.max(np.linalg.norm(after - before, axis=1)))


def auto_reason(
    previous: PairCorners | None,
    current: PairCorners,
    kept_left: Sequence[np.ndarray],
    board: ChessBoard,
) -> str:
    """Why the auto mode does not keep ``current`` ("" = keep it).

    Args:
        previous: the detection of the pair before, or None.
        current: this pair's detection.
        kept_left: (N, 2) float64 pixel corners of the kept views, left image.
        board: the chessboard.
    """
    if not current.both:
        return not_whole(current, board)
    if previous is None or previous.image_size != current.image_size:
        return "board steadiness not known yet: waiting for the next pair"
    moved = max(_moved_px(previous.left, current.left), _moved_px(previous.right, current.right))
    if math.isinf(moved):
        return "board not steady: it was not whole in the previous pair"
    if moved > STEADY_PX:
        return f"board not steady: moved {moved:.0f} px since the previous pair (<= {STEADY_PX:g})"
    assert current.left is not None
    for corners in kept_left:
        if pose_distance(current.left, corners, board, current.image_size) <= NOVELTY:
            return "no new coverage: the view is like a kept one (move or tilt the board)"
    return ""


def repeated_pose(
    current: PairCorners, kept: Sequence[PairCorners], board: ChessBoard
) -> int | None:
    """The index in ``kept`` of a pair whose board pose ``current`` repeats (within ``REPEAT`` in
    both images), or None. Pairs without the whole board, or of another image size, repeat none."""
    if not current.both:
        return None
    assert current.left is not None and current.right is not None
    size = current.image_size
    for index, other in enumerate(kept):
        if other.left is None or other.right is None or other.image_size != size:
            continue
        if same_pose((current.left, current.right), (other.left, other.right), board, size):
            return index
    return None


def not_whole(corners: PairCorners, board: ChessBoard) -> str:
    """Why a detection is not a usable pair ("" when the whole board shows in both images)."""
    missing = [s for s, c in (("left", corners.left), ("right", corners.right)) if c is None]
    if not missing:
        return ""
    return f"the {board.cols}x{board.rows} board is not whole in the {' and '.join(missing)} image"
