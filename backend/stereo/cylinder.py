"""RANSAC fit of a 7-parameter cylinder (axis point, axis direction, radius) to a point cloud.

Pipes are found in stereo point clouds this way (ARCHITECTURE.md). The fit:

1. **Normals** by local PCA (open3d ``estimate_normals``, the ``normal_neighbours`` nearest points)
   unless the caller gives them.
2. **Minimal samples**: two points with their normals fix a cylinder. The axis direction is
   ``a = n1 x n2`` (both normals are perpendicular to the axis); the two normal lines, seen along
   ``a``, cross on the axis (the midpoint of their closest points is an axis point ``c``); the
   radius is the mean distance of the two points from that axis. Pairs with near-parallel normals
   (a plane, or two points on one generatrix) are skipped, as are radii outside the bounds.
3. **Scoring** (MSAC): a point is an inlier when its distance to the surface,
   ``| |(p - c) x a| - r |``, is under ``threshold_m`` and (optionally) its normal lies within
   ``normal_angle_deg`` of the radial direction; the cost is ``sum(min(e^2, t^2))`` with outliers
   at ``t^2``. Hypotheses are drawn in batches until the usual adaptive bound for the best inlier
   share is met (``confidence``), but no fewer than ``min_iterations`` (stereo normals are noisy,
   so an all-inlier sample is not always a good one; stopping at the bound once let a 0.27 m
   cylinder win with a 20 mm threshold) and no more than ``max_iterations``.
4. **Refinement**: Levenberg-Marquardt in numpy on the inliers' surface distances, over the 5
   degrees of freedom of the 7 parameters (two angles of the direction, the axis point's two
   coordinates across the axis, the radius), alternated with re-selecting the inliers until the
   set is stable. The formal 1-sigma of the radius and of the camera-to-axis distance come from
   the Gauss-Newton covariance (residual variance x ``(J^T J)^-1``); stereo points are correlated
   (neighbouring pixels share matching windows), so they are lower bounds.
5. **A pipe, not a strip**: the inliers must cover ``min_arc_deg`` of the circumference (a flat
   face fits a wide cylinder over a few degrees).

``fit_cylinder_in_region`` runs it on the stereo points of a region of a raw pair, with the inlier
threshold derived from the calibration (0.5 px of disparity at the cylinder's depth).

The cloud is in any frame whose origin is the camera centre (the left camera frame for stereo):
the reported axis point is the axis's point closest to the origin, and ``axis_distance_m`` its
distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import open3d as o3d

from backend.stereo.disparity import DisparitySearch, SgbmSettings, rectified_disparity
from backend.stereo.measure import DEFAULT_RANGE_M, MeasurementError
from backend.stereo.model import StereoModel
from backend.stereo.rectify import Rectification
from backend.stereo.sensitivity import dz_ddisparity
from backend.stereo.triangulate import points_from_disparity

BATCH = 32
"""Hypotheses scored together (memory: BATCH x points x 3 float64)."""

MIN_NORMAL_SINE = math.sin(math.radians(5.0))
"""Two sampled normals closer than 5 degrees to parallel do not define an axis."""

REFINE_ROUNDS = 5
"""Re-selections of the inliers around the refined cylinder (the set is usually stable after 2)."""


class CylinderFitError(ValueError):
    """Too few points, or no cylinder within the settings was found in the cloud."""


@dataclass(frozen=True)
class CylinderSettings:
    """What counts as a cylinder and how hard to look for it (lengths in metres).

    Attributes:
        threshold_m: largest distance of an inlier from the cylinder's surface, metres.
        radius_min_m: smallest radius accepted, metres.
        radius_max_m: largest radius accepted, metres.
        normal_neighbours: neighbours of the local PCA that estimates each normal.
        normal_angle_deg: largest angle between an inlier's normal and the radial direction,
            degrees, or None to judge inliers by distance only (very noisy normals).
        min_iterations: fewest hypotheses drawn (the adaptive bound trusts every all-inlier
            sample, which noisy stereo normals do not deserve).
        max_iterations: most hypotheses drawn.
        confidence: probability of having drawn one all-inlier sample that ends the search early.
        max_points: points scored per hypothesis (a random subset of a larger cloud; the
            refinement uses every point).
        min_points: fewest finite points accepted.
        min_inliers: fewest inliers a cylinder needs.
        min_inlier_ratio: smallest share of the points that must be inliers.
        min_arc_deg: smallest arc of the circumference the inliers must cover, degrees (a
            flat strip fits a wide cylinder over a few degrees: that is not a pipe).
        refine_iterations: most Levenberg-Marquardt iterations per refinement round.
    """

    threshold_m: float = 0.005
    radius_min_m: float = 0.01
    radius_max_m: float = 0.5
    normal_neighbours: int = 30
    normal_angle_deg: float | None = 60.0
    min_iterations: int = 256
    max_iterations: int = 2000
    confidence: float = 0.999
    max_points: int = 20000
    min_points: int = 30
    min_inliers: int = 30
    min_inlier_ratio: float = 0.05
    min_arc_deg: float = 45.0
    refine_iterations: int = 50

    def __post_init__(self) -> None:
        if not self.threshold_m > 0.0:
            raise ValueError(f"threshold_m must be > 0, got {self.threshold_m}")
        if not 0.0 < self.radius_min_m < self.radius_max_m:
            raise ValueError(
                f"radius bounds must satisfy 0 < min < max, got "
                f"{self.radius_min_m}, {self.radius_max_m}"
            )
        if self.normal_neighbours < 3:
            raise ValueError(f"normal_neighbours must be >= 3, got {self.normal_neighbours}")
        if self.normal_angle_deg is not None and not 0.0 < self.normal_angle_deg <= 90.0:
            raise ValueError(f"normal_angle_deg must be in (0, 90], got {self.normal_angle_deg}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence}")
        if not 1 <= self.min_iterations <= self.max_iterations:
            raise ValueError(
                f"iterations must satisfy 1 <= min <= max, got "
                f"{self.min_iterations}, {self.max_iterations}"
            )
        if self.max_points < 2 or self.min_points < 6 or self.min_inliers < 6:
            raise ValueError("max_points >= 2, min_points >= 6 and min_inliers >= 6 needed")
        if not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise ValueError(f"min_inlier_ratio must be in [0, 1], got {self.min_inlier_ratio}")
        if not 0.0 <= self.min_arc_deg <= 360.0:
            raise ValueError(f"min_arc_deg must be in [0, 360], got {self.min_arc_deg}")


@dataclass(frozen=True)
class CylinderFit:
    """A cylinder found in a point cloud (the cloud's frame, origin at the camera centre).

    Attributes:
        axis_point_m: (x, y, z) the point of the axis closest to the camera centre, metres.
        axis_direction: (x, y, z) unit direction of the axis (its largest component positive).
        radius_m: radius, metres.
        radius_sigma_m: formal 1-sigma of the radius (a lower bound for correlated points).
        axis_distance_m: distance from the camera centre to the axis, metres.
        axis_distance_sigma_m: formal 1-sigma of ``axis_distance_m``.
        extent_m: (min, max) positions of the inliers along the axis from ``axis_point_m``,
            metres (the visible part of the cylinder).
        inlier_count: points within the threshold (and normal angle) of the refined cylinder.
        threshold_m: the inlier threshold used, metres.
        arc_deg: arc of the circumference the inliers cover (1st to 99th percentile of their
            angles about the axis), degrees; a camera sees at most about 180.
        point_count: finite points given.
        rms_residual_m: RMS distance of the inliers from the refined surface, metres.
        iterations: hypotheses drawn.
    """

    axis_point_m: tuple[float, float, float]
    axis_direction: tuple[float, float, float]
    radius_m: float
    radius_sigma_m: float
    axis_distance_m: float
    axis_distance_sigma_m: float
    extent_m: tuple[float, float]
    inlier_count: int
    threshold_m: float
    arc_deg: float
    point_count: int
    rms_residual_m: float
    iterations: int

    @property
    def inlier_ratio(self) -> float:
        """Share of the points that are inliers."""
        return self.inlier_count / self.point_count

    @property
    def visible_length_m(self) -> float:
        """Length of the axis the inliers cover, metres."""
        return self.extent_m[1] - self.extent_m[0]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``measure --fit cylinder --json``)."""
        return {
            "axis_point_m": list(self.axis_point_m),
            "axis_direction": list(self.axis_direction),
            "radius_m": self.radius_m,
            "radius_sigma_m": self.radius_sigma_m,
            "axis_distance_m": self.axis_distance_m,
            "axis_distance_sigma_m": self.axis_distance_sigma_m,
            "extent_m": list(self.extent_m),
            "visible_length_m": self.visible_length_m,
            "inlier_count": self.inlier_count,
            "threshold_m": self.threshold_m,
            "arc_deg": self.arc_deg,
            "point_count": self.point_count,
            "inlier_ratio": self.inlier_ratio,
            "rms_residual_m": self.rms_residual_m,
            "iterations": self.iterations,
        }


@dataclass(frozen=True)
class _Cylinder:
    """Working form: axis point ``c`` (3,), unit direction ``a`` (3,), radius ``r``."""

    c: np.ndarray
    a: np.ndarray
    r: float


def estimate_normals(points: np.ndarray, *, neighbours: int) -> np.ndarray:
    """Unit normals by PCA of each point's ``neighbours`` nearest points (open3d), unoriented.

    Args:
        points: (N, 3) float64 points, metres.
        neighbours: points of each local PCA, the point itself included.

    Returns:
        (N, 3) float64 unit normals (the sign is arbitrary; the fit does not use it).
    """
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbours))
    return np.asarray(cloud.normals, dtype=np.float64)


def fit_cylinder(
    points: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    settings: CylinderSettings | None = None,
    rng: np.random.Generator | None = None,
) -> CylinderFit:
    """Find the cylinder with the most support in a point cloud (RANSAC, then least squares).

    Args:
        points: (N, 3) float64 points, metres, in a frame with the camera centre at the origin
            (the left camera frame for stereo); rows with a NaN or infinity are dropped.
        normals: (N, 3) unit normals of the points (any sign), or None to estimate them.
        settings: thresholds and bounds (default ``CylinderSettings()``).
        rng: random generator of the samples (default: seeded with 0, so a fit is repeatable).

    Returns:
        The refined cylinder.

    Raises:
        CylinderFitError: fewer than ``min_points`` finite points, or no cylinder with at least
            ``min_inliers`` inliers and ``min_inlier_ratio`` of the points within the radius
            bounds.
        ValueError: arrays of the wrong shape.
    """
    settings = settings or CylinderSettings()
    rng = rng if rng is not None else np.random.default_rng(0)
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array, got shape {P.shape}")
    if normals is not None:
        N = np.asarray(normals, dtype=np.float64)
        if N.shape != P.shape:
            raise ValueError(f"normals must have the points' shape {P.shape}, got {N.shape}")
    keep = np.all(np.isfinite(P), axis=1)
    if normals is not None:
        keep &= np.all(np.isfinite(N), axis=1)
    P = P[keep]
    if len(P) < settings.min_points:
        raise CylinderFitError(
            f"only {len(P)} finite points, a cylinder fit needs at least {settings.min_points}"
        )
    if normals is None:
        N = estimate_normals(P, neighbours=min(settings.normal_neighbours, len(P)))
    else:
        N = N[keep]
    length = np.linalg.norm(N, axis=1, keepdims=True)
    N = N / np.where(length > 0.0, length, 1.0)  # a zero normal never agrees with a radius

    best, iterations = _ransac(P, N, settings, rng)
    if best is None:
        raise CylinderFitError(
            f"no cylinder with a radius of {settings.radius_min_m:g}-{settings.radius_max_m:g} m "
            f"found in {len(P)} points (no usable sample)"
        )
    cylinder, inliers, cov = _refine(P, N, best, settings)
    count = int(inliers.sum())
    ratio = count / len(P)
    if count < settings.min_inliers or ratio < settings.min_inlier_ratio:
        raise CylinderFitError(
            f"no cylinder found: the best has {count} inliers ({100 * ratio:.1f} % of {len(P)} "
            f"points) within {1000 * settings.threshold_m:g} mm; at least {settings.min_inliers} "
            f"and {100 * settings.min_inlier_ratio:g} % are needed"
        )
    if not settings.radius_min_m <= cylinder.r <= settings.radius_max_m:
        raise CylinderFitError(
            f"no cylinder found: the refined radius {cylinder.r:.4f} m is outside the bounds "
            f"{settings.radius_min_m:g}-{settings.radius_max_m:g} m"
        )
    fit = _report(P[inliers], cylinder, cov, len(P), iterations, settings.threshold_m)
    if fit.arc_deg < settings.min_arc_deg:
        raise CylinderFitError(
            f"no cylinder found: the best (radius {cylinder.r:.4f} m) covers only "
            f"{fit.arc_deg:.0f} deg of its circumference, at least {settings.min_arc_deg:g} are "
            f"needed (a flat strip, not a pipe)"
        )
    return fit


def _ransac(
    P: np.ndarray, N: np.ndarray, settings: CylinderSettings, rng: np.random.Generator
) -> tuple[_Cylinder | None, int]:
    """The best-scoring hypothesis (MSAC) and the number drawn."""
    scored = (
        rng.choice(len(P), settings.max_points, replace=False)
        if len(P) > settings.max_points
        else None
    )
    Ps, Ns = (P, N) if scored is None else (P[scored], N[scored])
    best: _Cylinder | None = None
    best_cost = math.inf
    needed = settings.max_iterations
    drawn = 0
    log_miss = math.log(1.0 - settings.confidence)
    while drawn < min(max(needed, settings.min_iterations), settings.max_iterations):
        i = rng.integers(0, len(P), size=BATCH)
        j = rng.integers(0, len(P), size=BATCH)
        drawn += BATCH
        c, a, r = _from_two_points(P[i], N[i], P[j], N[j])
        ok = (r >= settings.radius_min_m) & (r <= settings.radius_max_m)
        if not ok.any():
            continue
        c, a, r = c[ok], a[ok], r[ok]
        residual, agree = _batch_residuals(Ps, Ns, c, a, r)
        inlier = _inlier_mask(residual, agree, settings)
        t2 = settings.threshold_m**2
        cost = np.where(inlier, residual**2, t2).sum(axis=0)
        k = int(np.argmin(cost))
        if cost[k] < best_cost:
            best_cost = float(cost[k])
            best = _Cylinder(c[k], a[k], float(r[k]))
            share = float(inlier[:, k].mean())
            miss = 1.0 - share * share
            needed = math.ceil(log_miss / math.log(miss)) if 0.0 < miss < 1.0 else drawn
    return best, drawn


def _from_two_points(
    p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, 3) axis points, (B, 3) unit directions and (B,) radii from B pairs of oriented points.

    Degenerate pairs (near-parallel normals) get a NaN radius.
    """
    a = np.cross(n1, n2)
    sine = np.linalg.norm(a, axis=1)
    good = sine > MIN_NORMAL_SINE
    a = a / np.where(good, sine, 1.0)[:, None]
    # closest points of the lines p1 + t n1 and p2 + u n2 (unit normals, b = cos of their angle)
    w0 = p1 - p2
    b = np.einsum("ij,ij->i", n1, n2)
    d = np.einsum("ij,ij->i", n1, w0)
    e = np.einsum("ij,ij->i", n2, w0)
    denom = np.where(good, 1.0 - b * b, 1.0)
    t = (b * e - d) / denom
    u = (e - b * d) / denom
    c = 0.5 * (p1 + t[:, None] * n1 + p2 + u[:, None] * n2)
    r1 = np.linalg.norm(np.cross(p1 - c, a), axis=1)
    r2 = np.linalg.norm(np.cross(p2 - c, a), axis=1)
    r = np.where(good, 0.5 * (r1 + r2), np.nan)
    return c, a, r


def _batch_residuals(
    P: np.ndarray, N: np.ndarray, c: np.ndarray, a: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(M, B) surface distances and ``|cos|`` normal vs radial for M points and B cylinders.

    With ``v = p - c``: ``|w|^2 = |v|^2 - (v . a)^2`` and ``w . n = v . n - (v . a)(a . n)``,
    expanded into matrix products (no (B, M, 3) temporaries).
    """
    along = P @ a.T - np.einsum("ij,ij->i", c, a)  # (M, B) v . a
    vv = np.einsum("ij,ij->i", P, P)[:, None] - 2.0 * (P @ c.T) + np.einsum("ij,ij->i", c, c)
    rho = np.sqrt(np.maximum(vv - along * along, 0.0))
    vn = np.einsum("ij,ij->i", P, N)[:, None] - N @ c.T
    wn = vn - along * (N @ a.T)
    with np.errstate(invalid="ignore", divide="ignore"):
        agree = np.abs(wn) / rho
    return np.abs(rho - r), np.nan_to_num(agree)


def _residuals(
    P: np.ndarray, N: np.ndarray, c: np.ndarray, a: np.ndarray, r: float
) -> tuple[np.ndarray, np.ndarray]:
    """(M,) surface distances ``| |(p - c) x a| - r |`` and ``|cos|`` of normal vs radial."""
    v = P - c
    w = v - (v @ a)[:, None] * a
    rho = np.linalg.norm(w, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        agree = np.abs(np.einsum("ij,ij->i", w, N)) / rho
    return np.abs(rho - r), np.nan_to_num(agree)


def _inlier_mask(residual: np.ndarray, agree: np.ndarray, settings: CylinderSettings) -> np.ndarray:
    inlier = residual < settings.threshold_m
    if settings.normal_angle_deg is not None:
        inlier &= agree >= math.cos(math.radians(settings.normal_angle_deg))
    return inlier


def _inliers(
    P: np.ndarray, N: np.ndarray, cyl: _Cylinder, settings: CylinderSettings
) -> np.ndarray:
    residual, agree = _residuals(P, N, cyl.c, cyl.a, cyl.r)
    return _inlier_mask(residual, agree, settings)


def _refine(
    P: np.ndarray, N: np.ndarray, start: _Cylinder, settings: CylinderSettings
) -> tuple[_Cylinder, np.ndarray, np.ndarray]:
    """Alternate LM on the inliers and re-selection; the cylinder, inlier mask, 5x5 covariance."""
    cyl = start
    inliers = _inliers(P, N, cyl, settings)
    cov = np.full((5, 5), np.nan)
    for _ in range(REFINE_ROUNDS):
        if inliers.sum() < 6:
            break
        cyl, cov = _levenberg_marquardt(P[inliers], cyl, settings.refine_iterations)
        again = _inliers(P, N, cyl, settings)
        if np.array_equal(again, inliers):
            break
        inliers = again
    return cyl, inliers, cov


def _tangent_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors that complete the unit vector ``a`` to an orthonormal basis."""
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def _closest_to_origin(c: np.ndarray, a: np.ndarray) -> np.ndarray:
    return c - float(c @ a) * a


def _surface_jacobian(
    P: np.ndarray, cyl: _Cylinder
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Signed residuals (M,), their (M, 5) Jacobian and the tangent basis used.

    The 5 parameters: the direction tilted by ``e1``, ``e2`` (radians), the axis point moved along
    ``e1``, ``e2`` (metres), the radius (metres).
    """
    e1, e2 = _tangent_basis(cyl.a)
    v = P - cyl.c
    along = v @ cyl.a
    w = v - along[:, None] * cyl.a
    rho = np.linalg.norm(w, axis=1)
    u = w / np.maximum(rho, 1e-12)[:, None]
    u1, u2 = u @ e1, u @ e2
    J = np.column_stack([-along * u1, -along * u2, -u1, -u2, -np.ones(len(P))])
    return rho - cyl.r, J, (e1, e2)


def _levenberg_marquardt(
    P: np.ndarray, start: _Cylinder, iterations: int
) -> tuple[_Cylinder, np.ndarray]:
    """Least-squares cylinder through ``P`` (M, 3); returns it and the 5x5 parameter covariance."""
    cyl = _Cylinder(_closest_to_origin(start.c, start.a), start.a, start.r)
    e, J, basis = _surface_jacobian(P, cyl)
    cost = float(e @ e)
    lam = 1e-3
    for _ in range(iterations):
        H = J.T @ J
        g = J.T @ e
        try:
            step = np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), -g)
        except np.linalg.LinAlgError:
            break
        e1, e2 = basis
        a = cyl.a + step[0] * e1 + step[1] * e2
        a /= np.linalg.norm(a)
        c = cyl.c + step[2] * e1 + step[3] * e2
        trial = _Cylinder(_closest_to_origin(c, a), a, cyl.r + float(step[4]))
        e_t, J_t, basis_t = _surface_jacobian(P, trial)
        cost_t = float(e_t @ e_t)
        if cost_t < cost:
            converged = cost - cost_t < 1e-12 * max(cost, 1e-30)
            cyl, e, J, basis, cost = trial, e_t, J_t, basis_t, cost_t
            lam = max(lam / 10.0, 1e-12)
            if converged or np.abs(step).max() < 1e-12:
                break
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    dof = max(len(P) - 5, 1)
    try:
        cov = np.linalg.inv(J.T @ J) * (cost / dof)
    except np.linalg.LinAlgError:
        cov = np.full((5, 5), np.nan)
    return cyl, cov


def _report(
    inliers: np.ndarray,
    cyl: _Cylinder,
    cov: np.ndarray,
    point_count: int,
    iterations: int,
    threshold_m: float,
) -> CylinderFit:
    a = cyl.a if cyl.a[int(np.argmax(np.abs(cyl.a)))] > 0 else -cyl.a
    q = _closest_to_origin(cyl.c, a)
    distance = float(np.linalg.norm(q))
    # the axis point sits closest to the origin (c . a = 0), so only the cross-axis moves of the
    # point change the distance: gradient (0, 0, q.e1, q.e2, 0) / |q| in the LM parameters
    e1, e2 = _tangent_basis(cyl.a)
    grad = np.array([0.0, 0.0, q @ e1, q @ e2, 0.0]) / max(distance, 1e-12)
    along = (inliers - q) @ a
    w = inliers - q - along[:, None] * a
    residual = np.linalg.norm(w, axis=1) - cyl.r
    return CylinderFit(
        axis_point_m=(float(q[0]), float(q[1]), float(q[2])),
        axis_direction=(float(a[0]), float(a[1]), float(a[2])),
        radius_m=cyl.r,
        radius_sigma_m=float(math.sqrt(max(cov[4, 4], 0.0))),
        axis_distance_m=distance,
        axis_distance_sigma_m=float(math.sqrt(max(grad @ cov @ grad, 0.0))),
        extent_m=(float(along.min()), float(along.max())),
        inlier_count=len(inliers),
        threshold_m=threshold_m,
        arc_deg=_arc_deg(w, e1, e2),
        point_count=point_count,
        rms_residual_m=float(np.sqrt(np.mean(residual**2))),
        iterations=iterations,
    )


def _arc_deg(w: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> float:
    """Arc covered by (M, 3) radial vectors ``w`` (perpendicular to the axis), degrees.

    The angles about the axis are centred on their circular mean; the arc runs from their 1st to
    their 99th percentile (a few stray inliers do not widen it).
    """
    theta = np.arctan2(w @ e2, w @ e1)
    mean = math.atan2(float(np.sin(theta).mean()), float(np.cos(theta).mean()))
    centred = np.mod(theta - mean + math.pi, 2.0 * math.pi) - math.pi
    low, high = np.percentile(centred, [1.0, 99.0])
    return math.degrees(float(high - low))


THRESHOLD_DISPARITY_PX = 0.5
"""Default inlier threshold of a stereo cloud: the depth change of 0.5 px of disparity (twice the
0.25 px matching floor of ``backend.stereo.measure``) at the cylinder's depth."""

MIN_THRESHOLD_M = 0.001

RETHRESHOLD_RATIO = 1.25
"""Refit when the threshold at the found cylinder's depth differs more than this from the first."""


@dataclass(frozen=True)
class RegionCylinderFit:
    """A cylinder fitted to the stereo points of a region of the raw left image.

    Attributes:
        fit: the cylinder, in the left camera frame.
        region: (x0, y0, x1, y1) the region of the raw left image, pixels (inclusive).
        search: the disparity interval searched.
        threshold_derived: whether the inlier threshold came from the calibration (0.5 px of
            disparity at the cylinder's depth) rather than from the caller.
    """

    fit: CylinderFit
    region: tuple[float, float, float, float]
    search: DisparitySearch
    threshold_derived: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``measure --region ... --fit cylinder --json``)."""
        return {
            **self.fit.to_dict(),
            "region": list(self.region),
            "threshold_derived": self.threshold_derived,
            "min_disparity": self.search.min_disparity,
            "num_disparities": self.search.num_disparities,
        }


def fit_cylinder_in_region(
    model: StereoModel,
    left: np.ndarray,
    right: np.ndarray,
    region: tuple[float, float, float, float],
    *,
    range_m: tuple[float, float] = DEFAULT_RANGE_M,
    threshold_m: float | None = None,
    settings: CylinderSettings | None = None,
    sgbm: SgbmSettings | None = None,
    rng: np.random.Generator | None = None,
) -> RegionCylinderFit:
    """Fit a cylinder (a pipe) to the stereo points of a region of a raw stereo pair.

    The pair is rectified, matched (SGBM, search range from the calibration and ``range_m``),
    the points whose raw left pixel lies in the region are triangulated
    (``backend.stereo.triangulate``, pinhole or refractive) and ``fit_cylinder`` runs on them.

    Args:
        model: the stereo calibration.
        left: (h, w) or (h, w, 3) uint8 raw left image of the model's image size.
        right: the raw right image, same shape.
        region: (x0, y0, x1, y1) raw left-image pixels, inclusive, inside the image.
        range_m: (Z_min, Z_max) working depths, metres; sets the disparity search range.
        threshold_m: inlier threshold, metres; None derives it from the calibration: the depth
            change of 0.5 px of disparity at the median depth of the points, then again at the
            found cylinder's depth if that differs by more than 25 %.
        settings: the other fit settings (default ``CylinderSettings()``); their ``threshold_m``
            is replaced by the one above.
        sgbm: SGBM settings (default ``SgbmSettings()``).
        rng: random generator of the samples (default seeded with 0).

    Returns:
        The fit with the region and the disparity search it used.

    Raises:
        CylinderFitError: a region that is empty or not inside the image, too few points in it,
            or no cylinder found.
        MeasurementError: images of the wrong size, a bad working range or a pair that cannot be
            rectified.
        ValueError: a threshold that is not positive.
    """
    x0, y0, x1, y1 = (float(v) for v in region)
    width, height = model.image_size
    where = f"region {x0:g},{y0:g},{x1:g},{y1:g}"
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)) or not (x0 < x1 and y0 < y1):
        raise CylinderFitError(f"{where}: it must be X0,Y0,X1,Y1 with X0 < X1 and Y0 < Y1")
    if not (-0.5 <= x0 and -0.5 <= y0 and x1 <= width - 0.5 and y1 <= height - 0.5):
        raise CylinderFitError(f"{where}: not inside the {width}x{height} image")
    base = settings or CylinderSettings()
    if threshold_m is not None:
        base = replace(base, threshold_m=threshold_m)
    try:
        matched = rectified_disparity(model, left, right, range_m=range_m, settings=sgbm)
    except ValueError as exc:
        raise MeasurementError(str(exc)) from None
    rect, disparity, search = matched.rect, matched.disparity, matched.search
    points = points_from_disparity(model, disparity, region=(x0, y0, x1, y1)).points_m
    try:
        if threshold_m is not None:
            fit = fit_cylinder(points, settings=base, rng=rng)
        else:
            z = float(np.median(points[:, 2])) if len(points) else 1.0
            fit = fit_cylinder(points, settings=_at_depth(base, z, rect), rng=rng)
            again = _at_depth(base, fit.axis_distance_m - fit.radius_m, rect)
            ratio = again.threshold_m / fit.threshold_m
            if not 1.0 / RETHRESHOLD_RATIO <= ratio <= RETHRESHOLD_RATIO:
                fit = fit_cylinder(points, settings=again, rng=rng)
    except CylinderFitError as exc:
        raise CylinderFitError(f"{where}: {exc}") from None
    return RegionCylinderFit(fit, (x0, y0, x1, y1), search, threshold_m is None)


def _at_depth(settings: CylinderSettings, z_m: float, rect: Rectification) -> CylinderSettings:
    """``settings`` with the threshold of ``THRESHOLD_DISPARITY_PX`` of disparity at ``z_m``."""
    per_px = abs(dz_ddisparity(z_m, rect.focal_px, rect.baseline_m))
    threshold = max(THRESHOLD_DISPARITY_PX * per_px, MIN_THRESHOLD_M)
    return replace(settings, threshold_m=threshold)
