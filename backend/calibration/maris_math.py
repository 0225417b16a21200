"""The math of ``maris``: undistortion, midpoint triangulation, PCA planes, the grid search.

``undistort_points`` inverts OpenCV's distortion model for many points at once (Newton's method),
``triangulate_midpoint`` intersects the two cameras' rays, ``plane_distances`` gives each cloud's
bend (mean distance to its PCA plane), ``valley_search`` walks J's valley over the grid and
``refine_cell`` fits the paraboloid around the best cell. ``backend.calibration.underwater``
puts them together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from backend.calibration.maris_settings import MarisSettings, UnderwaterError
from backend.stereo.triangulate import closest_point_midpoints

DISTORTION_TERMS = 12
"""k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4: the OpenCV terms the undistortion handles."""


def undistort_points(
    pixels: np.ndarray,
    K: np.ndarray,
    dist: Sequence[float] | np.ndarray,
    *,
    max_iterations: int = 100,
    tolerance: float = 1e-12,
) -> np.ndarray:
    """Raw pixels to undistorted normalized coordinates (OpenCV's distortion model, vectorised).

    Newton's method on ``distort(x) = x_d`` with the analytic 2x2 Jacobian of every point, from
    ``x = x_d``, until no coordinate moves more than ``tolerance`` (quadratic convergence: 3-5
    iterations where OpenCV's fixed-point iteration needs 15-25 for the same 1e-12). A radial-only
    distortion (k1, k2, k3) takes a 1-D Newton iteration on each point's radial scale instead.

    Args:
        pixels: (N, 2) float64 raw pixels.
        K: (3, 3) camera matrix, pixels.
        dist: distortion in OpenCV order, up to 12 terms (k1, k2, p1, p2, k3, k4, k5, k6, s1..s4).
        max_iterations: cap on the iterations.
        tolerance: convergence threshold on the normalized coordinates.

    Returns:
        (N, 2) float64 undistorted normalized coordinates (x / z, y / z).
    """
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = padded_distortion(dist)
    fx, skew, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    y_d = (pixels[:, 1] - cy) / fy
    x_d = (pixels[:, 0] - cx - skew * y_d) / fx
    if p1 == p2 == k4 == k5 == k6 == s1 == s2 == s3 == s4 == 0.0:
        scale = _radial_scale(x_d * x_d + y_d * y_d, k1, k2, k3, max_iterations, tolerance)
        return np.stack([x_d * scale, y_d * scale], axis=1)
    x, y = x_d.copy(), y_d.copy()
    for _ in range(max_iterations):
        r2 = x * x + y * y
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
        radial = num / den
        dradial = 2.0 * (dnum * den - num * dden) / (den * den)  # d radial / d x = this * x
        prism_x = s1 + 2.0 * s2 * r2
        prism_y = s3 + 2.0 * s4 * r2
        fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + r2 * (s1 + s2 * r2) - x_d
        fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + r2 * (s3 + s4 * r2) - y_d
        a = radial + dradial * x * x + 2.0 * p1 * y + 6.0 * p2 * x + 2.0 * prism_x * x
        b = dradial * x * y + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * prism_x * y
        c = dradial * x * y + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * prism_y * x
        d = radial + dradial * y * y + 6.0 * p1 * y + 2.0 * p2 * x + 2.0 * prism_y * y
        det = a * d - b * c
        step_x = (d * fx_ - b * fy_) / det
        step_y = (a * fy_ - c * fx_) / det
        x -= step_x
        y -= step_y
        moved = max(np.max(np.abs(step_x), initial=0.0), np.max(np.abs(step_y), initial=0.0))
        if not moved > tolerance:  # converged (or NaN: a distortion that does not invert)
            break
    return np.stack([x, y], axis=1)


def _radial_scale(
    rd2: np.ndarray, k1: float, k2: float, k3: float, max_iterations: int, tolerance: float
) -> np.ndarray:
    """Radial-only distortion: ``s`` with ``s (1 + k1 s^2 rd2 + k2 s^4 rd2^2 + k3 s^6 rd2^3) = 1``.

    Newton's method on the scale ``s = r / r_d`` of every point (1-D: a quarter of the 2-D
    iteration's work), from ``s = 1``.
    """
    a, b, c = k1 * rd2, k2 * rd2 * rd2, k3 * rd2 * rd2 * rd2
    rd = np.sqrt(rd2)
    s = np.ones_like(rd2)
    for _ in range(max_iterations):
        s2 = s * s
        f = s * (1.0 + s2 * (a + s2 * (b + s2 * c))) - 1.0
        df = 1.0 + s2 * (3.0 * a + s2 * (5.0 * b + s2 * 7.0 * c))
        step = f / df
        s -= step
        if not np.max(np.abs(step) * rd, initial=0.0) > tolerance:  # how far a point moved
            break
    return s


def padded_distortion(dist: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """The 12 OpenCV terms the undistortion handles, zero-padded."""
    values = [float(v) for v in dist]
    if len(values) > DISTORTION_TERMS and any(v != 0.0 for v in values[DISTORTION_TERMS:]):
        raise UnderwaterError("tilted-sensor distortion (tau_x, tau_y) is not supported by maris")
    if len(values) < 4:
        raise UnderwaterError(f"distortion needs at least 4 terms, got {len(values)}")
    values = values[:DISTORTION_TERMS] + [0.0] * (DISTORTION_TERMS - len(values))
    return tuple(values)


def triangulate_midpoint(
    xy_left: np.ndarray, xy_right: np.ndarray, R_right_left: np.ndarray, T_right_left: np.ndarray
) -> np.ndarray:
    """Midpoints of the closest approach of matched rays, left camera frame.

    Args:
        xy_left: (N, 2) undistorted normalized coordinates in the left camera.
        xy_right: (N, 2) the same in the right camera.
        R_right_left: (3, 3) maps left-camera coordinates to right-camera coordinates.
        T_right_left: (3,) metres: ``X_right = R_right_left @ X_left + T_right_left``.

    Returns:
        (N, 3) float64 points in the left camera frame, metres (NaN for parallel rays).
    """
    d1 = np.column_stack([xy_left, np.ones(len(xy_left))])
    d2 = np.column_stack([xy_right, np.ones(len(xy_right))]) @ R_right_left  # R^T d, row-wise
    centre = -R_right_left.T @ T_right_left  # the right camera centre in the left frame
    return closest_point_midpoints(np.zeros(3), d1, centre, d2)


def plane_distances(points: np.ndarray, cloud: np.ndarray, clouds: int) -> np.ndarray:
    """Mean absolute distance of each cloud's points to its PCA plane, metres.

    Args:
        points: (N, 3) float64 points, metres.
        cloud: (N,) int cloud index of each point, 0 .. clouds - 1.
        clouds: number of clouds.

    Returns:
        (clouds,) float64 mean |n . (p - c)| per cloud (``c`` the centroid, ``n`` the covariance
        eigenvector of the smallest eigenvalue); NaN for a cloud without points.
    """
    count = np.bincount(cloud, minlength=clouds).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        centroid = np.stack(
            [np.bincount(cloud, points[:, k], minlength=clouds) / count for k in range(3)], axis=1
        )
        centred = points - centroid[cloud]
        covariance = np.empty((clouds, 3, 3))
        for r in range(3):
            for s in range(r, 3):
                value = np.bincount(cloud, centred[:, r] * centred[:, s], minlength=clouds)
                covariance[:, r, s] = covariance[:, s, r] = value / count
    _, vectors = np.linalg.eigh(np.nan_to_num(covariance))
    normal = vectors[:, :, 0]  # eigh sorts the eigenvalues ascending
    distance = np.abs(np.einsum("ij,ij->i", centred, normal[cloud]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.bincount(cloud, distance, minlength=clouds) / count


def valley_search(cell: Callable[[int, int], float], grid: np.ndarray, stride: int) -> None:
    """Evaluate the grid along J's valley; ``grid`` holds every value evaluated (NaN elsewhere).

    k2 acts on r^4 and k1 on r^2, so J is steep across dK1 and nearly flat along a valley that
    runs across the dK2 columns (and, on a grid, its column minima form a saw-tooth with many
    local minima: no 2-D descent finds the grid's best cell reliably). So every dK2 column gets
    its own 1-D minimum over dK1: the first column from every ``stride``-th cell and a window of
    +-``stride`` around the best of them; each next column from a window of +-2 cells around the
    previous column's minimum, extended while its minimum lies on a window edge inside the grid.
    The grid's best cell is then the exhaustive search's whenever J is unimodal in dK1 along
    each column (it is, steeply, for real pipes).
    """
    n1, n2 = grid.shape
    coarse = sorted(set(range(0, n1, stride)) | {n1 - 1})
    for i in coarse:
        cell(i, 0)
    start = int(coarse[int(np.nanargmin(grid[coarse, 0]))])
    best = column_minimum(cell, grid, 0, start, stride)
    for j in range(1, n2):
        best = column_minimum(cell, grid, j, best, 2)


def column_minimum(
    cell: Callable[[int, int], float], grid: np.ndarray, j: int, start: int, radius: int
) -> int:
    """The row of column ``j``'s minimum: a window of +-``radius`` rows around ``start``, extended
    (by ``radius`` rows at a time) while its minimum lies on an edge that is not the grid's."""
    n1 = grid.shape[0]
    lo, hi = max(start - radius, 0), min(start + radius, n1 - 1)
    while True:
        for i in range(lo, hi + 1):
            cell(i, j)
        best = lo + int(np.argmin(grid[lo : hi + 1, j]))
        if best == lo and lo > 0:
            lo = max(lo - radius, 0)
        elif best == hi and hi < n1 - 1:
            hi = min(hi + radius, n1 - 1)
        else:
            return best


def refine_cell(
    cell: Callable[[int, int], float],
    objective: Callable[[float, float], float],
    grid: np.ndarray,
    best: tuple[int, int],
    settings: MarisSettings,
) -> tuple[float, float, str, float]:
    """Second stage: the least-squares paraboloid over the cells around ``best``.

    The neighbourhood is ``paraboloid_cells`` square, shifted inside the grid when ``best`` is on
    its edge; its missing cells are evaluated. A convex paraboloid's minimum, clamped to the
    neighbourhood, is evaluated and kept unless J there is above the best cell's.

    Returns:
        (dk1, dk2, refinement, J there).
    """
    n1, n2 = grid.shape
    half = settings.paraboloid_cells // 2
    i0 = min(max(best[0] - half, 0), max(n1 - settings.paraboloid_cells, 0))
    j0 = min(max(best[1] - half, 0), max(n2 - settings.paraboloid_cells, 0))
    rows = range(i0, min(i0 + settings.paraboloid_cells, n1))
    cols = range(j0, min(j0 + settings.paraboloid_cells, n2))
    dk1_axis, dk2_axis = settings.axes()
    cell_dk = float(dk1_axis[best[0]]), float(dk2_axis[best[1]])
    j_cell = cell(*best)
    u, v, values = [], [], []
    for i in rows:
        for j in cols:
            u.append(i - best[0])
            v.append(j - best[1])
            values.append(cell(i, j))
    if len(values) < 6:  # a grid too small for a paraboloid
        return (*cell_dk, "not_convex", j_cell)
    uu, vv = np.array(u, dtype=np.float64), np.array(v, dtype=np.float64)
    design = np.column_stack([np.ones_like(uu), uu, vv, uu * uu, uu * vv, vv * vv])
    coeffs, *_ = np.linalg.lstsq(design, np.array(values), rcond=None)
    _, gu, gv, a, b, c = coeffs
    hessian = np.array([[2 * a, b], [b, 2 * c]])
    if not (hessian[0, 0] > 0 and np.linalg.det(hessian) > 0):
        return (*cell_dk, "not_convex", j_cell)
    su, sv = np.linalg.solve(hessian, -np.array([gu, gv]))
    su = float(np.clip(su, min(u), max(u)))
    sv = float(np.clip(sv, min(v), max(v)))
    dk1 = cell_dk[0] + su * settings.step
    dk2 = cell_dk[1] + sv * settings.step
    j_refined = objective(dk1, dk2)
    if not j_refined <= j_cell:
        return (*cell_dk, "worse_than_cell", j_cell)
    return dk1, dk2, "paraboloid", j_refined
