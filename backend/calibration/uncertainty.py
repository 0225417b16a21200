"""How sure a stereo calibration is: parameter standard deviations and the expected range error.

Intrinsics: the standard deviations ``cv2.calibrateCameraExtended`` estimates from the Jacobian at
the solution. Extrinsics (T, baseline, yaw / pitch / roll of R) and the range error: the corner
noise propagated linearly through the whole two-stage solve (``propagate``: each camera's own
calibration, then R, T with those intrinsics fixed), so the intrinsics' errors are in the
extrinsics' (a principal point error of a few pixels moves the yaw by cx_error / f radians) and
the correlations are kept: the range error at depth Z is the standard deviation of the range of a
point at Z, half way between the cameras, triangulated through the uncertain calibration. The yaw
can be uncertain by degrees while the ranges are good to a percent (the yaw compensates the
principal points' error at the board's distances); the range is what users read.

``range_errors`` keeps the parallel-camera terms of ARCHITECTURE.md (baseline dZ = Z/B dB, focal
dZ = Z/f df, yaw dZ = (Z^2 / B) dphi), each from its own standard deviation; they ignore those
correlations (their quadrature overstates the range error, several times for few views), so a
``RangeError``'s ``sigma`` is the propagated figure and the terms are only a breakdown.

Checked against the simulator's truth (``bench/uncertainty_coverage.py``, 30 rendered sessions in
air): 60% of the yaw errors and 60-70% of the range errors at 1-3 m within 1 sigma, 90-93% within
2 sigma, for 6 and 15 views (honest: 68% and 95%). The bootstrap over views with the intrinsics
held fixed, used before, held 3-13% of the yaw errors and overstated the range error 1.5-5 times.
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
    "intrinsics: calibrateCameraExtended stdDeviations; extrinsics and range: the corner noise "
    "propagated linearly through both stages (intrinsics per camera, then R, T), correlations kept"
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
        sigma: total: propagated (``propagate``), or the three terms in quadrature where the test
            point is outside an image, without a propagation, and in documents made before it.
        percent: 100 sigma / Z.
        from_baseline, from_focal, from_yaw: the parallel-camera terms, each alone (they ignore
            the correlations between the parameters, so their quadrature can exceed sigma).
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
        resamples: bootstrap resamples of the earlier method (documents made before the
            propagation); 0 now.
        seed: bootstrap seed of the earlier method; 0 now.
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

    The three terms in quadrature treat the parameters as independent; ``propagate`` does not.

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


FIXED_BY_FLAG = (
    (cv2.CALIB_FIX_FOCAL_LENGTH, ("fx", "fy")),
    (cv2.CALIB_FIX_PRINCIPAL_POINT, ("cx", "cy")),
    (cv2.CALIB_ZERO_TANGENT_DIST, ("p1", "p2")),
    (cv2.CALIB_FIX_K1, ("k1",)),
    (cv2.CALIB_FIX_K2, ("k2",)),
    (cv2.CALIB_FIX_K3, ("k3",)),
)
"""``cv2.calibrateCamera`` flags that hold intrinsics (named as ``INTRINSIC_NAMES``) fixed."""


def fixed_intrinsics(flags: int) -> list[str]:
    """The intrinsics (``INTRINSIC_NAMES``) that ``cv2.calibrateCamera`` ``flags`` hold fixed,
    in ``FIXED_BY_FLAG``'s order: ``["k3"]`` for ``CALIB_FIX_K3``, [] for 0."""
    return [name for flag, names in FIXED_BY_FLAG if flags & flag for name in names]


def free_intrinsics(flags: int, dist_count: int = 5) -> tuple[int, ...]:
    """Indices into (fx, fy, cx, cy, dist...) of the intrinsics ``cv2.calibrateCamera`` fits.

    Flags other than those of ``FIXED_BY_FLAG`` leave everything free (``CALIB_FIX_ASPECT_RATIO``
    ties fx to fy: counting both as free slightly overstates the uncertainty).
    """
    fixed = set(fixed_intrinsics(flags))
    names = INTRINSIC_NAMES[: 4 + min(dist_count, 5)] + tuple(f"d{k}" for k in range(5, dist_count))
    return tuple(k for k, name in enumerate(names) if name not in fixed)


@dataclass(frozen=True)
class CameraFit:
    """One camera at the solution, as its calibration saw it.

    Attributes:
        K, dist: the intrinsics.
        rvecs, tvecs: (V, 3) board poses of the camera's own calibration (``calibrateCamera``);
            unused when ``free`` is empty.
        free: indices into (fx, fy, cx, cy, dist...) of the intrinsics fitted from these views
            (``free_intrinsics``); () when they were given and held fixed.
    """

    K: np.ndarray
    dist: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    free: tuple[int, ...]

    @property
    def intrinsics(self) -> np.ndarray:
        """(fx, fy, cx, cy, dist...), the order of ``free`` (no skew: OpenCV fits none)."""
        return np.concatenate([self.K[[0, 1, 0, 1], [0, 1, 2, 2]], np.ravel(self.dist)])


@dataclass(frozen=True)
class Propagated:
    """The linearised uncertainty of the two-stage solve (``propagate``).

    Attributes:
        sigma_px: corner noise, pixels per coordinate (RMS over both cameras).
        T_std: (3,) of T; baseline_std: of |T|; angle_std: of (yaw, pitch, roll) of R, radians.
        range_sigma: 1-sigma range error at each distance (the ``distances`` asked for); None
            where the test point is outside either image (nearer than the cameras' overlap).
    """

    sigma_px: float
    T_std: tuple[float, float, float]
    baseline_std: float
    angle_std: tuple[float, float, float]
    range_sigma: tuple[float | None, ...]


def range_test_points(R: np.ndarray, T: np.ndarray, distances: Sequence[float]) -> np.ndarray:
    """(len(distances), 3) left-frame points at depth Z half way between the optical centres."""
    mid = -0.5 * np.asarray(R, np.float64).T @ np.asarray(T, np.float64).ravel()
    return np.array([[mid[0], mid[1], float(z)] for z in distances])


def triangulate_midpoints(
    left: tuple[np.ndarray, np.ndarray],
    right: tuple[np.ndarray, np.ndarray],
    R: np.ndarray,
    T: np.ndarray,
    left_px: np.ndarray,
    right_px: np.ndarray,
) -> np.ndarray:
    """(N, 3) left-frame midpoints of the closest approach of the rays of raw pixels.

    Args:
        left, right: (K, dist) of each camera.
        R, T: ``X_right = R X_left + T``.
        left_px, right_px: (N, 2) raw pixels of the same points.
    """
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-14)
    rays = []
    for (K, dist), px in ((left, left_px), (right, right_px)):
        src = np.ascontiguousarray(px, np.float64).reshape(-1, 1, 2)
        xy = cv2.undistortPointsIter(src, K, dist, np.eye(3), np.eye(3), criteria).reshape(-1, 2)
        rays.append(np.column_stack([xy, np.ones(len(xy))]))
    R = np.asarray(R, np.float64)
    centre = -R.T @ np.asarray(T, np.float64).ravel()
    d_l, d_r = rays[0], rays[1] @ R  # the right rays in the left frame (R^T d)
    a, b, c = (d_l * d_l).sum(1), (d_l * d_r).sum(1), (d_r * d_r).sum(1)
    e, g = d_l @ centre, d_r @ centre
    den = a * c - b * b
    s = (c * e - b * g) / den
    t = (b * e - a * g) / den
    return np.asarray(0.5 * (s[:, None] * d_l + centre + t[:, None] * d_r))


def _project(
    points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, K: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(2N,) pixels (x0, y0, x1, ...) and their (2N, 10 + len(dist)) Jacobian: rvec, tvec, fx fy,
    cx cy, dist."""
    pixels, jac = cv2.projectPoints(points, rvec, tvec, K, dist)
    return pixels.reshape(-1), jac


def _solve_map(J: np.ndarray, rows: slice) -> np.ndarray:
    """Rows ``rows`` of (J^T J)^-1 J^T, the least-squares map from the data to the parameters
    (the columns scaled to unit norm first: they mix pixels and radians)."""
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    inverse = np.linalg.inv(Js.T @ Js)[rows]
    return np.asarray((inverse @ Js.T) / scale[rows, None])


def _camera_stage(
    object_points: np.ndarray, points: Sequence[np.ndarray], fit: CameraFit
) -> tuple[np.ndarray, float]:
    """This camera's own calibration linearised at its solution.

    Returns:
        (len(fit.free), 2NV) map from its corner noise to its fitted intrinsics' errors; the
        noise variance per coordinate from its residuals, pixels^2.
    """
    m, n_views = len(fit.free), len(points)
    blocks, ssr = [], 0.0
    for v in range(n_views):
        pixels, jac = _project(object_points, fit.rvecs[v], fit.tvecs[v], fit.K, fit.dist)
        ssr += float(np.sum((np.asarray(points[v], np.float64).reshape(-1) - pixels) ** 2))
        row = np.zeros((jac.shape[0], m + 6 * n_views))
        row[:, :m] = jac[:, 6:][:, list(fit.free)]
        row[:, m + 6 * v : m + 6 * v + 6] = jac[:, :6]
        blocks.append(row)
    J = np.vstack(blocks)
    return _solve_map(J, slice(0, m)), ssr / max(J.shape[0] - J.shape[1], 1)


def _stereo_stage(
    object_points: np.ndarray,
    left_points: Sequence[np.ndarray],
    right_points: Sequence[np.ndarray],
    left: CameraFit,
    right: CameraFit,
    rvec: np.ndarray,
    T: np.ndarray,
    rvecs: np.ndarray,
    tvecs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The stereo solve with the intrinsics fixed, linearised at its solution.

    Returns:
        (6, 4NV) map from the corner noise (left views then right views) to the errors of
        (rvec, T); (4NV, mL + mR) Jacobian of the corners on the free intrinsics; the residual
        sum of squares, pixels^2.
    """
    n_views, m_l, m_r = len(left_points), len(left.free), len(right.free)
    rows_l, rows_r, k_l, k_r, ssr = [], [], [], [], 0.0
    for v in range(n_views):
        observed_l = np.asarray(left_points[v], np.float64).reshape(-1)
        observed_r = np.asarray(right_points[v], np.float64).reshape(-1)
        pixels, jac = _project(object_points, rvecs[v], tvecs[v], left.K, left.dist)
        ssr += float(np.sum((observed_l - pixels) ** 2))
        row = np.zeros((jac.shape[0], 6 * n_views + 6))
        row[:, 6 * v : 6 * v + 6] = jac[:, :6]
        rows_l.append(row)
        k_l.append(jac[:, 6:][:, list(left.free)])
        r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2, dt3dr1, dt3dt1, dt3dr2, dt3dt2 = cv2.composeRT(
            rvecs[v], tvecs[v], rvec, T
        )
        pixels, jac = _project(object_points, r3, t3, right.K, right.dist)
        ssr += float(np.sum((observed_r - pixels) ** 2))
        d_r, d_t = jac[:, :3], jac[:, 3:6]
        row = np.zeros((jac.shape[0], 6 * n_views + 6))
        row[:, 6 * v : 6 * v + 3] = d_r @ dr3dr1 + d_t @ dt3dr1
        row[:, 6 * v + 3 : 6 * v + 6] = d_r @ dr3dt1 + d_t @ dt3dt1
        row[:, -6:-3] = d_r @ dr3dr2 + d_t @ dt3dr2
        row[:, -3:] = d_r @ dr3dt2 + d_t @ dt3dt2
        rows_r.append(row)
        k_r.append(jac[:, 6:][:, list(right.free)])
    J = np.vstack(rows_l + rows_r)
    n_l = sum(len(b) for b in k_l)
    J_k = np.zeros((J.shape[0], m_l + m_r))
    J_k[:n_l, :m_l] = np.vstack(k_l)
    J_k[n_l:, m_l:] = np.vstack(k_r)
    return _solve_map(J, slice(-6, None)), J_k, ssr


def _derived(
    q: np.ndarray,
    left: CameraFit,
    right: CameraFit,
    pixels: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """(yaw, pitch, roll, Tx, Ty, Tz, |T|, range at each test point) of parameters ``q``:
    the free intrinsics of the left and right camera, then (rvec, T)."""
    cams = []
    offset = 0
    for fit in (left, right):
        full = fit.intrinsics
        full[list(fit.free)] = q[offset : offset + len(fit.free)]
        offset += len(fit.free)
        K = np.array([[full[0], 0.0, full[2]], [0.0, full[1], full[3]], [0.0, 0.0, 1.0]])
        cams.append((K, full[4:]))
    R = cv2.Rodrigues(q[offset : offset + 3])[0]
    T = q[offset + 3 : offset + 6]
    points = triangulate_midpoints(cams[0], cams[1], R, T, pixels[0], pixels[1])
    return np.concatenate(
        [rotation_angles(R), T, [np.linalg.norm(T)], np.linalg.norm(points, axis=1)]
    )


def propagate(
    object_points: np.ndarray,
    left_points: Sequence[np.ndarray],
    right_points: Sequence[np.ndarray],
    left: CameraFit,
    right: CameraFit,
    R: np.ndarray,
    T: np.ndarray,
    rvecs: np.ndarray,
    tvecs: np.ndarray,
    image_size: tuple[int, int],
    *,
    distances: Sequence[float] = RANGE_DISTANCES,
) -> Propagated:
    """The uncertainty of the two-stage solve by linear propagation of the corner noise.

    The solve is each camera's own calibration (its intrinsics and board poses from its views),
    then the stereo solve of (R, T) and the left board poses with those intrinsics fixed. Both are
    least squares; linearised at the solution, the errors of the intrinsics and of (R, T) are
    linear maps of the corner noise (the stereo stage's map includes the intrinsics' errors it
    inherits), so their joint covariance follows from the corner noise: independent per
    coordinate, its variance per camera from that camera's own calibration residuals (the stereo
    residuals with the intrinsics fixed also hold the two calibrations' disagreement: 0.8 px
    against 0.27 px per camera for six views of 0.2 px noise), or from the stereo residuals
    when the intrinsics were given. The yaw, T and the range at each distance (a point at depth Z
    half way between the optical centres, projected with the calibration and triangulated again)
    are functions of those parameters: their standard deviations take the correlations into
    account (a principal point error moves the yaw but, traded off by it, hardly the range).

    Args:
        object_points: (N, 3) board points.
        left_points, right_points: per view (N, 2) pixels.
        left, right: each camera's fit.
        R, T: the stereo solution.
        rvecs, tvecs: (V, 3) left board poses of the stereo solve.
        image_size: (w, h) pixels.
        distances: depths of the range table, board unit.
    """
    obj = np.asarray(object_points, np.float64).reshape(-1, 3)
    rvecs, tvecs = (np.asarray(a, np.float64).reshape(-1, 3) for a in (rvecs, tvecs))
    rvec = cv2.Rodrigues(np.asarray(R, np.float64))[0].ravel()
    T = np.asarray(T, np.float64).ravel()
    B, J_k, ssr = _stereo_stage(obj, left_points, right_points, left, right, rvec, T, rvecs, tvecs)
    n_obs = J_k.shape[0]
    half = n_obs // 2
    m_l, m_r = len(left.free), len(right.free)
    A = np.zeros((m_l + m_r, n_obs))
    # the noise: each camera's own residuals where it was calibrated from these views (the stereo
    # residuals also hold the two calibrations' disagreement), else the stereo residuals
    variance = np.full(n_obs, ssr / max(n_obs - 6 * len(left_points) - 6, 1))
    if m_l:
        A[:m_l, :half], variance[:half] = _camera_stage(obj, left_points, left)
    if m_r:
        A[m_l:, half:], variance[half:] = _camera_stage(obj, right_points, right)
    M = np.vstack([A, B - B @ J_k @ A])
    cov = (M * variance) @ M.T
    q0 = np.concatenate([f.intrinsics[list(f.free)] for f in (left, right)] + [rvec, T])
    points = range_test_points(R, T, distances)
    pixels_l = cv2.projectPoints(points, np.zeros(3), np.zeros(3), left.K, left.dist)[0]
    pixels_r = cv2.projectPoints(points, rvec, T, right.K, right.dist)[0]
    inside = np.all([_in_image(p.reshape(-1, 2), image_size) for p in (pixels_l, pixels_r)], axis=0)
    inside &= points[:, 2] > 0
    pixels = (pixels_l.reshape(-1, 2)[inside], pixels_r.reshape(-1, 2)[inside])
    steps = np.maximum(np.abs(q0), 1.0) * 1e-6
    grad = np.empty((7 + int(inside.sum()), len(q0)))
    for i, h in enumerate(steps):
        up, down = q0.copy(), q0.copy()
        up[i] += h
        down[i] -= h
        grad[:, i] = (_derived(up, left, right, pixels) - _derived(down, left, right, pixels)) / (
            2 * h
        )
    std = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", grad, cov, grad), 0.0))
    ranges = iter(float(v) for v in std[7:])
    return Propagated(
        float(math.sqrt(np.mean(variance))),
        (float(std[3]), float(std[4]), float(std[5])),
        float(std[6]),
        (float(std[0]), float(std[1]), float(std[2])),
        tuple(next(ranges) if ok else None for ok in inside),
    )


def _in_image(pixels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(N,) bool: each (x, y) inside a (w, h) image."""
    w, h = size
    x, y = pixels[:, 0], pixels[:, 1]
    return np.asarray((x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1))
