"""Quality checks of a stereo calibration: what a small RMS does not say.

A stereo solve of views that repeat one board pose reaches a small reprojection RMS (0.25 px on
the new user's six grabs of one pose) while its geometry means nothing (epipolar error 183 px, T
along y, a distortion term of 1236). ``stereo_warnings`` says so in one line per finding, for the
version's ``metrics.warnings``; ``live_refusal`` is the one finding that makes the version
useless: the live pipeline's rectification refuses it (``backend.stereo.rectify``).

The checks and their limits (docs/jobs.md):

- **distinct poses**: fewer than ``MIN_DISTINCT_POSES`` board poses among the views used, two views
  being one pose when their (x, y, size, skew) coverage parameters are within ``REPEAT`` in both
  images (``pose_distance``, the capture sessions' measure);
- **epipolar RMS** above ``EPIPOLAR_MAX_PX``: matched corners do not sit on one row after
  rectification (a good calibration: a few tenths of a pixel; OpenCV's sample 0.18 px);
- **the right camera not to the right** of the left one (the live pipeline's condition: the
  rectified baseline along -x);
- **a distortion coefficient** beyond ``DISTORTION_MAX`` in absolute value (the rig's 6 mm lenses
  and OpenCV's sample: below 0.3);
- **the baseline** more than ``BASELINE_CHANGE`` off the rig's active stereo version in the
  same medium (verging moves the optical centres a little, not by a quarter).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.coverage import view_parameters
from backend.calibration.detect import PairDetection
from backend.stereo.calib_file import CalibrationFileError, stereo_model_from_dict
from backend.stereo.rectify import rectification

REPEAT = 0.02
"""Largest parameter distance (sum of absolute differences of (x, y, size, skew), in each image)
of a repeated pose. Measured on the simulated rig at half size: the same pose rendered again
0.0001-0.0006, the two closest of 11 random poses 0.13 (left) and 0.10 (right); 0.02 is 30 times
the first and 5 times below the second (about 2 % of the image's free width of board motion)."""

MIN_DISTINCT_POSES = 3
"""Fewest distinct board poses of a calibration without a warning (Zhang's method needs three)."""

EPIPOLAR_MAX_PX = 2.0
"""Largest epipolar RMS without a warning, pixels."""

DISTORTION_MAX = 5.0
"""Largest absolute distortion coefficient without a warning."""

DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")
"""OpenCV's order of the distortion coefficients."""

BASELINE_CHANGE = 0.25
"""Largest relative change of the baseline from the rig's active stereo version."""


def _distortion_name(index: int) -> str:
    return DISTORTION_NAMES[index] if index < len(DISTORTION_NAMES) else f"d{index}"


def wild_distortion(document: Mapping[str, object]) -> dict[str, list[str]]:
    """Per camera (``"left"``, ``"right"``) the names of the distortion coefficients beyond
    ``DISTORTION_MAX`` in absolute value (OpenCV's order: k1, k2, p1, p2, k3), [] when none.

    The stereo job stores their union as ``metrics.wild_distortion``: the wizard offers k3 held at
    0 when it holds ``"k3"``, whichever term is the largest.
    """
    out: dict[str, list[str]] = {}
    for side in ("left", "right"):
        dist = [float(v) for v in document[side]["dist"]]  # type: ignore[index]
        out[side] = [_distortion_name(k) for k, v in enumerate(dist) if abs(v) > DISTORTION_MAX]
    return out


def pose_distance(
    a: np.ndarray, b: np.ndarray, board: ChessBoard, image_size: tuple[int, int]
) -> float:
    """Sum of absolute differences of the (x, y, size, skew) parameters of two views, (N, 2) px."""
    first = np.array(view_parameters(a, board, image_size))
    second = np.array(view_parameters(b, board, image_size))
    return float(np.abs(first - second).sum())


def same_pose(
    a: tuple[np.ndarray, np.ndarray],
    b: tuple[np.ndarray, np.ndarray],
    board: ChessBoard,
    image_size: tuple[int, int],
) -> bool:
    """Whether two pairs' (left, right) corners show one board pose (within ``REPEAT`` in both)."""
    return all(pose_distance(x, y, board, image_size) <= REPEAT for x, y in zip(a, b, strict=True))


def distinct_poses(pairs: Sequence[PairDetection], board: ChessBoard) -> int:
    """The number of distinct board poses among the usable pairs (each unlike all before it)."""
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for pair in pairs:
        left, right = pair.left.corners, pair.right.corners
        if left is None or right is None:
            continue
        size = pair.left.image_size
        if not any(same_pose((left, right), pose, board, size) for pose in poses):
            poses.append((left, right))
    return len(poses)


def _vector(values: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in values) + ")"


def live_refusal(document: dict[str, object]) -> str:
    """Why the live pipeline would refuse the calibration document ("" when it takes it)."""
    try:
        rectification(stereo_model_from_dict(document))
    except (ValueError, CalibrationFileError):
        T = [float(v) for v in document["T"]]  # type: ignore[attr-defined]
        return (
            f"the right camera is not to the right of the left one: T = {_vector(T)} m "
            "(the live pipeline refuses it)"
        )
    return ""


def stereo_warnings(
    document: dict[str, object],
    pairs: Sequence[PairDetection],
    board: ChessBoard,
    *,
    active_baseline_m: float | None = None,
) -> list[str]:
    """One line per quality problem of a stereo calibration (empty when it looks sound).

    Args:
        document: the calibration JSON object (``StereoCalibration.to_dict()``).
        pairs: the detections of the views it was solved from (unusable ones are skipped).
        board: the chessboard.
        active_baseline_m: the baseline of the rig's active stereo version, or None.
    """
    warnings: list[str] = []
    used = set(document.get("views_used_names", []))  # type: ignore[call-overload]
    views = [p for p in pairs if not used or p.name in used]
    distinct = distinct_poses(views, board)
    if distinct < MIN_DISTINCT_POSES:
        warnings.append(
            f"only {distinct} distinct board pose(s) in {len(views)} views (>= "
            f"{MIN_DISTINCT_POSES} needed): repeated poses do not pin down the calibration"
        )
    epipolar = float(document["epipolar_rms_px"])  # type: ignore[arg-type]
    if epipolar > EPIPOLAR_MAX_PX:
        warnings.append(
            f"epipolar RMS {epipolar:.3g} px (> {EPIPOLAR_MAX_PX:g} px): the views do not pin "
            "down the stereo geometry (repeated poses?)"
        )
    refusal = live_refusal(document)
    if refusal:
        warnings.append(refusal)
    wild = wild_distortion(document)
    for side in ("left", "right"):
        dist = [float(v) for v in document[side]["dist"]]  # type: ignore[index]
        worst = max(range(len(dist)), key=lambda i: abs(dist[i]))
        if wild[side]:
            name = _distortion_name(worst)
            advice = (
                "calibrate again with k3 held at 0, or add views with the board in the corners"
                if "k3" in wild[side]
                else "add views with the board near the image's edges and corners"
            )
            warnings.append(
                f"the {side} camera's distortion {name} = {dist[worst]:.4g} (|{name}| > "
                f"{DISTORTION_MAX:g}): the views do not pin down its lens; {advice}"
            )
    baseline = float(document["baseline_m"])  # type: ignore[arg-type]
    if active_baseline_m and abs(baseline / active_baseline_m - 1.0) > BASELINE_CHANGE:
        warnings.append(
            f"baseline {baseline:.3f} m is far from the rig's active calibration's "
            f"{active_baseline_m:.3f} m (more than {BASELINE_CHANGE:.0%} off)"
        )
    return warnings
