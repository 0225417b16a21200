"""Chessboard stereo calibration: per-camera intrinsics, stereo extrinsics, rectification, metrics.

The reference procedure: each camera's intrinsics by Zhang's method (``cv2.calibrateCamera``),
then ``cv2.stereoCalibrate`` with those intrinsics fixed, then ``cv2.stereoRectify``. Outlier views
(a stereo per-view RMS, left and right corners together, above
``max(factor x median, floor)``) are left out one at a
time, worst first, and the solve repeated; every rejection is reported by name.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from backend.calibration.board import ChessBoard
from backend.calibration.coverage import coverage
from backend.calibration.detect import PairDetection
from backend.calibration.result import (
    MEDIA,
    CameraModel,
    Rectification,
    Rejection,
    StereoCalibration,
)
from backend.calibration.uncertainty import (
    METHOD,
    CameraFit,
    Uncertainty,
    fixed_intrinsics,
    free_intrinsics,
    intrinsic_std,
    propagate,
    range_errors,
)

log = logging.getLogger(__name__)

MIN_VIEWS = 3


class CalibrationError(ValueError):
    """The views cannot give a calibration (too few usable views, a board never found...)."""


@dataclass(frozen=True)
class SolveSettings:
    """How the solve runs.

    Attributes:
        reject_outliers: leave out outlier views automatically.
        outlier_factor: a view is an outlier above ``outlier_factor`` x the median per-view RMS...
        outlier_floor_px: ...and above this absolute floor, pixels.
        camera_flags: ``cv2.calibrateCamera`` flags (0: fx, fy, c, k1, k2, p1, p2, k3).
        uncertainty: propagate the corner noise to the extrinsics and the range table (False:
            only the intrinsics' standard deviations, the rest 0).
        range_distances: distances of the range-error table, board unit.
    """

    reject_outliers: bool = True
    outlier_factor: float = 3.0
    outlier_floor_px: float = 0.5
    camera_flags: int = 0
    uncertainty: bool = True
    range_distances: tuple[float, ...] = field(default=(0.5, 1.0, 2.0, 3.0, 5.0))

    @classmethod
    def for_views(cls, *, fix_k3: bool = False, reject_outliers: bool = True) -> SolveSettings:
        """The settings of ``vergecal calibrate stereo`` and the stereo job: ``fix_k3`` holds
        the third radial term at 0 (``CALIB_FIX_K3``: few views, or views that keep the board
        away from the image corners, fit a wild k3 that bends the rectified edges)."""
        return cls(reject_outliers=reject_outliers, camera_flags=cv2.CALIB_FIX_K3 if fix_k3 else 0)

    def record(self) -> dict[str, Any]:
        """The solve's settings for a result's provenance (``"solve"``): the intrinsics held
        fixed by name (``"k3"`` for ``fix_k3``), outlier rejection, the raw flags."""
        return {
            "fixed_intrinsics": fixed_intrinsics(self.camera_flags),
            "reject_outliers": self.reject_outliers,
            "camera_flags": self.camera_flags,
        }


_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-7)


@dataclass(frozen=True, eq=False)
class _Solve:
    names: list[str]
    left: CameraModel
    right: CameraModel
    left_std: np.ndarray
    right_std: np.ndarray
    left_fit: CameraFit
    right_fit: CameraFit
    R: np.ndarray
    T: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    rms_px: float
    per_view_left: np.ndarray
    per_view_right: np.ndarray
    per_view_stereo: np.ndarray


def _calibrate_camera(
    obj: list[np.ndarray], img: list[np.ndarray], size: tuple[int, int], flags: int
) -> tuple[CameraModel, np.ndarray, np.ndarray, CameraFit]:
    rms, K, dist, rvecs, tvecs, std, _, per_view = cv2.calibrateCameraExtended(
        obj, img, size, np.eye(3), np.zeros(5), flags=flags, criteria=_CRITERIA
    )
    dist = dist.ravel()
    fit = CameraFit(
        K,
        dist,
        np.reshape(rvecs, (-1, 3)),
        np.reshape(tvecs, (-1, 3)),
        free_intrinsics(flags, len(dist)),
    )
    return CameraModel(K, dist, float(rms)), std.ravel(), per_view.ravel(), fit


def _fixed_camera(
    obj: list[np.ndarray], img: list[np.ndarray], model: CameraModel
) -> tuple[CameraModel, np.ndarray, np.ndarray, CameraFit]:
    """Given intrinsics: per-view RMS of each view's own pose (``solvePnP``), no std."""
    per_view = []
    for o, i in zip(obj, img, strict=True):
        _, rvec, tvec = cv2.solvePnP(o, i, model.K, model.dist)
        projected = cv2.projectPoints(o, rvec, tvec, model.K, model.dist)[0].reshape(-1, 2)
        per_view.append(np.sqrt(np.mean(np.sum((projected - i.reshape(-1, 2)) ** 2, axis=1))))
    values = np.array(per_view)
    rms = float(np.sqrt(np.mean(values**2)))
    fit = CameraFit(model.K, model.dist, np.zeros((0, 3)), np.zeros((0, 3)), ())
    return CameraModel(model.K, model.dist, rms), np.zeros(9), values, fit


def _solve(
    views: Sequence[PairDetection],
    board: ChessBoard,
    size: tuple[int, int],
    flags: int,
    intrinsics: tuple[CameraModel, CameraModel] | None = None,
) -> _Solve:
    obj = [board.object_points()] * len(views)
    img_l = [v.left.corners.astype(np.float32) for v in views]  # type: ignore[union-attr]
    img_r = [v.right.corners.astype(np.float32) for v in views]  # type: ignore[union-attr]
    if intrinsics is None:
        left, left_std, pv_l, fit_l = _calibrate_camera(obj, img_l, size, flags)
        right, right_std, pv_r, fit_r = _calibrate_camera(obj, img_r, size, flags)
    else:
        left, left_std, pv_l, fit_l = _fixed_camera(obj, img_l, intrinsics[0])
        right, right_std, pv_r, fit_r = _fixed_camera(obj, img_r, intrinsics[1])
    result = cv2.stereoCalibrateExtended(
        obj,
        img_l,
        img_r,
        left.K.copy(),
        left.dist.copy(),
        right.K.copy(),
        right.dist.copy(),
        size,
        np.eye(3),
        np.zeros((3, 1)),
        flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=_CRITERIA,
    )
    rms, R, T, per_view = float(result[0]), result[5], result[6].ravel(), result[-1]
    stereo = np.sqrt((per_view[:, 0] ** 2 + per_view[:, 1] ** 2) / 2.0)
    return _Solve(
        [v.name for v in views],
        left,
        right,
        left_std,
        right_std,
        fit_l,
        fit_r,
        R,
        T,
        np.reshape(result[9], (-1, 3)),
        np.reshape(result[10], (-1, 3)),
        rms,
        pv_l,
        pv_r,
        stereo,
    )


def _worst_outlier(solve: _Solve, settings: SolveSettings) -> Rejection | None:
    """The view with the largest per-view RMS above its threshold, or None."""
    values = solve.per_view_stereo
    threshold = max(settings.outlier_factor * float(np.median(values)), settings.outlier_floor_px)
    k = int(np.argmax(values))
    return Rejection(solve.names[k], float(values[k]), threshold) if values[k] > threshold else None


def _epipolar(
    views: Sequence[PairDetection], solve: _Solve, rect: Rectification
) -> tuple[float, float]:
    """(RMS, mean |dy|) of the vertical offset of matched corners after rectification, pixels."""
    dy = []
    for v in views:
        pl = cv2.undistortPoints(
            v.left.corners.reshape(-1, 1, 2),  # type: ignore[union-attr]
            solve.left.K,
            solve.left.dist,
            R=rect.R1,
            P=rect.P1,
        )
        pr = cv2.undistortPoints(
            v.right.corners.reshape(-1, 1, 2),  # type: ignore[union-attr]
            solve.right.K,
            solve.right.dist,
            R=rect.R2,
            P=rect.P2,
        )
        dy.append(pl[:, 0, 1] - pr[:, 0, 1])
    d = np.concatenate(dy)
    return float(np.sqrt(np.mean(d**2))), float(np.mean(np.abs(d)))


def calibrate_stereo(
    pairs: Sequence[PairDetection],
    board: ChessBoard,
    *,
    medium: str = "air",
    settings: SolveSettings = SolveSettings(),
    provenance: dict[str, Any] | None = None,
    intrinsics: tuple[CameraModel, CameraModel] | None = None,
) -> StereoCalibration:
    """Calibrate a stereo pair from chessboard detections.

    Args:
        pairs: detections of every pair (pairs where a camera missed the board are reported in
            ``views_without_board`` and left out).
        board: the chessboard; every length of the result is in the unit of ``board.square``.
        medium: "air" or "water", recorded with the result.
        settings: outlier rejection, flags and uncertainty settings.
        provenance: free-form record of the inputs, stored with the result.
        intrinsics: (left, right) intrinsics to keep fixed (e.g. from another calibration), so
            only the extrinsics are solved; None calibrates each camera from these views.

    Returns:
        The calibration, with ``X_right = R_right_left @ X_left + T_right_left``.

    Raises:
        CalibrationError: no board found, or fewer than 3 usable views (after rejection).
        ValueError: an unknown medium.
    """
    if medium not in MEDIA:
        raise ValueError(f"medium must be one of {', '.join(MEDIA)}, got {medium!r}")
    usable = [p for p in pairs if p.usable]
    missing = tuple(p.name for p in pairs if not p.usable)
    if not usable:
        raise CalibrationError(f"the {board.cols}x{board.rows} board was found in no pair")
    if len(usable) < MIN_VIEWS:
        raise CalibrationError(
            f"only {len(usable)} pair(s) show the whole board in both cameras, need {MIN_VIEWS}"
        )
    size = usable[0].left.image_size
    solve = _solve(usable, board, size, settings.camera_flags, intrinsics)
    rejections: list[Rejection] = []
    while settings.reject_outliers:
        worst = _worst_outlier(solve, settings)
        if worst is None:
            break
        if len(usable) - 1 < MIN_VIEWS:
            raise CalibrationError(
                f"too few usable views: rejecting outlier {worst.name} "
                f"({worst.rms_px:.3f} px) would leave {len(usable) - 1}, need {MIN_VIEWS}"
            )
        log.info("rejecting %s: %.3f px > %.3f px", worst.name, worst.rms_px, worst.threshold_px)
        rejections.append(worst)
        usable = [p for p in usable if p.name != worst.name]
        solve = _solve(usable, board, size, settings.camera_flags, intrinsics)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        solve.left.K,
        solve.left.dist,
        solve.right.K,
        solve.right.dist,
        size,
        solve.R,
        solve.T,
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=-1,
    )
    rect = Rectification(R1, R2, P1, P2, Q)
    epi_rms, epi_mean = _epipolar(usable, solve, rect)
    uncertainty = _uncertainty(usable, board, solve, settings, size)
    names = solve.names
    return StereoCalibration(
        image_size=(int(size[0]), int(size[1])),
        medium=medium,
        board=board,
        left=solve.left,
        right=solve.right,
        R_right_left=solve.R,
        T_right_left=solve.T,
        rms_px=solve.rms_px,
        epipolar_rms_px=epi_rms,
        epipolar_mean_abs_px=epi_mean,
        per_view_rms_px=_named(names, solve.per_view_stereo),
        per_view_rms_left_px=_named(names, solve.per_view_left),
        per_view_rms_right_px=_named(names, solve.per_view_right),
        rejections=tuple(rejections),
        views_without_board=missing,
        coverage={
            "left": coverage([p.left.corners for p in usable], board, size),  # type: ignore[misc]
            "right": coverage([p.right.corners for p in usable], board, size),  # type: ignore[misc]
        },
        rectification=rect,
        uncertainty=uncertainty,
        provenance={
            **(provenance or {}),
            "solve": {**settings.record(), "intrinsics_given": intrinsics is not None},
        },
    )


def _named(names: list[str], values: np.ndarray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


def _uncertainty(
    views: Sequence[PairDetection],
    board: ChessBoard,
    solve: _Solve,
    settings: SolveSettings,
    size: tuple[int, int],
) -> Uncertainty:
    """Standard deviations and the range table (``uncertainty.propagate``; where a distance's
    test point is outside either image, its row is the parallel-camera formula in quadrature)."""
    left_std, right_std = intrinsic_std(solve.left_std), intrinsic_std(solve.right_std)
    focal = float(solve.left.K[0, 0])
    baseline = float(np.linalg.norm(solve.T))
    distances = settings.range_distances
    if not settings.uncertainty:
        zero = (0.0, 0.0, 0.0)
        return Uncertainty(
            left_std=left_std,
            right_std=right_std,
            T_std=zero,
            baseline_std=0.0,
            yaw_std=0.0,
            pitch_std=0.0,
            roll_std=0.0,
            method="intrinsics: calibrateCameraExtended stdDeviations only",
            resamples=0,
            seed=0,
            range_error=range_errors(
                baseline, 0.0, focal, left_std.get("fx", 0.0), 0.0, distances=distances
            ),
        )
    p = propagate(
        board.object_points(),
        [v.left.corners for v in views],  # type: ignore[misc]
        [v.right.corners for v in views],  # type: ignore[misc]
        solve.left_fit,
        solve.right_fit,
        solve.R,
        solve.T,
        solve.rvecs,
        solve.tvecs,
        size,
        distances=distances,
    )
    terms = range_errors(
        baseline,
        p.baseline_std,
        focal,
        left_std.get("fx", 0.0),
        p.angle_std[0],
        distances=distances,
    )
    return Uncertainty(
        left_std=left_std,
        right_std=right_std,
        T_std=p.T_std,
        baseline_std=p.baseline_std,
        yaw_std=p.angle_std[0],
        pitch_std=p.angle_std[1],
        roll_std=p.angle_std[2],
        method=METHOD,
        resamples=0,
        seed=0,
        range_error=tuple(
            r
            if sigma is None
            else dataclasses.replace(r, sigma=sigma, percent=100 * sigma / r.distance)
            for r, sigma in zip(terms, p.range_sigma, strict=True)
        ),
    )
