"""How sure a stereo calibration is: parameter standard deviations and the expected range error.

Intrinsics: the standard deviations ``cv2.calibrateCameraExtended`` estimates from the Jacobian at
the solution. Extrinsics (T, baseline, yaw / pitch / roll of R): each view's own
relative pose (``cv2.solvePnP`` in each camera with the calibrated intrinsics), then a seeded
bootstrap over views of their mean, so the scatter between views, not just the pixel noise, is
measured (it does not include the intrinsics' own uncertainty, whose focal term is counted apart).

Range error (1 sigma) at distance Z for parallel cameras with baseline B and focal f (pixels),
propagated in quadrature from the terms of ARCHITECTURE.md: baseline dZ = Z/B dB, focal dZ = Z/f df
(from Z = f B / d), yaw dZ = (Z^2 / B) dphi.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from backend.stereo.sensitivity import dz_dbaseline, dz_dfocal, dz_dyaw

INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
RANGE_DISTANCES = (0.5, 1.0, 2.0, 3.0, 5.0)
METHOD = (
    "intrinsics: calibrateCameraExtended stdDeviations; extrinsics: seeded bootstrap over views "
    "of the per-view relative poses (solvePnP per camera, calibrated intrinsics fixed)"
)


def rotation_angles(R: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) radians of ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)`` (ARCHITECTURE.md)."""
    yaw = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    pitch = math.atan2(float(R[2, 1]), float(R[2, 2]))
    roll = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return yaw, pitch, roll


@dataclass(frozen=True)
class RangeError:
    """Expected 1-sigma range error at one distance (lengths in the board's unit).

    Attributes:
        distance: Z.
        sigma: total, the three terms in quadrature.
        percent: 100 sigma / Z.
        from_baseline, from_focal, from_yaw: the terms.
    """

    distance: float
    sigma: float
    percent: float
    from_baseline: float
    from_focal: float
    from_yaw: float


@dataclass(frozen=True)
class Uncertainty:
    """Standard deviations of the parameters and what they mean for range.

    Attributes:
        left_std, right_std: intrinsic name (``INTRINSIC_NAMES``) -> standard deviation (pixels
            for fx, fy, cx, cy; unitless for distortion).
        T_std: (3,) standard deviation of T, board unit.
        baseline_std: of |T|, board unit.
        yaw_std, pitch_std, roll_std: of the angles of R, radians.
        method: how these were obtained.
        resamples: bootstrap resamples (0: no extrinsic estimate).
        seed: bootstrap seed.
        range_error: one entry per distance.
    """

    left_std: dict[str, float]
    right_std: dict[str, float]
    T_std: tuple[float, float, float]
    baseline_std: float
    yaw_std: float
    pitch_std: float
    roll_std: float
    method: str
    resamples: int
    seed: int
    range_error: tuple[RangeError, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``_m`` lengths are in the board's unit, angles also in degrees)."""
        return {
            "method": self.method,
            "resamples": self.resamples,
            "seed": self.seed,
            "left_std": self.left_std,
            "right_std": self.right_std,
            "T_std_m": list(self.T_std),
            "baseline_std_m": self.baseline_std,
            "yaw_std_rad": self.yaw_std,
            "pitch_std_rad": self.pitch_std,
            "roll_std_rad": self.roll_std,
            "yaw_std_deg": math.degrees(self.yaw_std),
            "range_error": [
                {
                    "distance_m": r.distance,
                    "sigma_m": r.sigma,
                    "percent": r.percent,
                    "from_baseline_m": r.from_baseline,
                    "from_focal_m": r.from_focal,
                    "from_yaw_m": r.from_yaw,
                }
                for r in self.range_error
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Uncertainty:
        """Inverse of ``to_dict``."""
        t = [float(v) for v in data["T_std_m"]]
        return cls(
            left_std={str(k): float(v) for k, v in data["left_std"].items()},
            right_std={str(k): float(v) for k, v in data["right_std"].items()},
            T_std=(t[0], t[1], t[2]),
            baseline_std=float(data["baseline_std_m"]),
            yaw_std=float(data["yaw_std_rad"]),
            pitch_std=float(data["pitch_std_rad"]),
            roll_std=float(data["roll_std_rad"]),
            method=str(data["method"]),
            resamples=int(data["resamples"]),
            seed=int(data["seed"]),
            range_error=tuple(
                RangeError(
                    float(r["distance_m"]),
                    float(r["sigma_m"]),
                    float(r["percent"]),
                    float(r["from_baseline_m"]),
                    float(r["from_focal_m"]),
                    float(r["from_yaw_m"]),
                )
                for r in data["range_error"]
            ),
        )


def intrinsic_std(std_deviations: np.ndarray) -> dict[str, float]:
    """Name -> value of the first nine ``stdDeviationsIntrinsics`` (``calibrateCameraExtended``)."""
    values = np.asarray(std_deviations, np.float64).ravel()
    return {name: float(v) for name, v in zip(INTRINSIC_NAMES, values, strict=False)}


def range_errors(
    baseline: float,
    baseline_std: float,
    focal_px: float,
    focal_std_px: float,
    yaw_std: float,
    *,
    distances: Sequence[float] = RANGE_DISTANCES,
) -> tuple[RangeError, ...]:
    """Expected 1-sigma range error at each distance (parallel-camera sensitivity formulas).

    Args:
        baseline: B, board unit.
        baseline_std: its standard deviation.
        focal_px: f, pixels.
        focal_std_px: its standard deviation.
        yaw_std: standard deviation of the relative yaw, radians.
        distances: the distances Z, board unit.
    """
    out = []
    for z in distances:
        from_b = abs(dz_dbaseline(z, baseline)) * baseline_std
        from_f = abs(dz_dfocal(z, focal_px)) * focal_std_px
        from_yaw = abs(dz_dyaw(z, baseline)) * yaw_std
        sigma = math.sqrt(from_b**2 + from_f**2 + from_yaw**2)
        out.append(RangeError(float(z), sigma, 100.0 * sigma / z, from_b, from_f, from_yaw))
    return tuple(out)


@dataclass(frozen=True)
class ExtrinsicScatter:
    """Bootstrap standard deviations of T (3,), |T| and the (yaw, pitch, roll) of R."""

    T_std: tuple[float, float, float]
    baseline_std: float
    angle_std: tuple[float, float, float]


def per_view_extrinsics(
    object_points: np.ndarray,
    left_points: Sequence[np.ndarray],
    right_points: Sequence[np.ndarray],
    left: tuple[np.ndarray, np.ndarray],
    right: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """The relative pose seen by each view alone (``cv2.solvePnP`` per camera, intrinsics fixed).

    Args:
        object_points: (N, 3) float32 board points.
        left_points, right_points: per view (N, 2) float32 pixels.
        left, right: (K, dist) of each camera.

    Returns:
        (V, 3) T_right_left per view and (V, 3) (yaw, pitch, roll) radians of R_right_left per view.
    """
    Ts, angles = [], []
    for pl, pr in zip(left_points, right_points, strict=True):
        _, rvec_l, t_l = cv2.solvePnP(object_points, pl, left[0], left[1])
        _, rvec_r, t_r = cv2.solvePnP(object_points, pr, right[0], right[1])
        R = cv2.Rodrigues(rvec_r)[0] @ cv2.Rodrigues(rvec_l)[0].T
        Ts.append(t_r.ravel() - R @ t_l.ravel())
        angles.append(rotation_angles(R))
    return np.array(Ts), np.array(angles)


def bootstrap_extrinsics(
    object_points: np.ndarray,
    left_points: Sequence[np.ndarray],
    right_points: Sequence[np.ndarray],
    left: tuple[np.ndarray, np.ndarray],
    right: tuple[np.ndarray, np.ndarray],
    *,
    resamples: int = 500,
    seed: int = 0,
) -> ExtrinsicScatter:
    """Standard error of the stereo extrinsics: a bootstrap over views of the per-view poses.

    Each view gives its own relative pose (``per_view_extrinsics``); the views are resampled with
    replacement and the poses averaged; the standard deviation of the averages over the resamples
    is the standard error of an estimate that uses all views (the joint stereo solve is such an
    estimate, weighted by corners instead of views).

    Args:
        object_points: (N, 3) float32 board points.
        left_points, right_points: per view (N, 2) float32 pixels.
        left, right: (K, dist) of each camera at the solution.
        resamples: number of bootstrap resamples (>= 2).
        seed: random seed (the same seed gives the same answer).
    """
    T_views, a_views = per_view_extrinsics(object_points, left_points, right_points, left, right)
    rng = np.random.default_rng(seed)
    n = len(T_views)
    pick = rng.integers(0, n, (resamples, n))
    T_mean = T_views[pick].mean(axis=1)
    a_mean = a_views[pick].mean(axis=1)
    t_std = T_mean.std(axis=0, ddof=1)
    a_std = a_mean.std(axis=0, ddof=1)
    return ExtrinsicScatter(
        (float(t_std[0]), float(t_std[1]), float(t_std[2])),
        float(np.linalg.norm(T_mean, axis=1).std(ddof=1)),
        (float(a_std[0]), float(a_std[1]), float(a_std[2])),
    )
