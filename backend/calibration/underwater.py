"""From an in-air calibration to an underwater one: ``scale`` and MARIS's two-stage ``maris``.

``scale_to_water`` multiplies the in-air focal lengths by the water's refractive index (a flat port
magnifies the image by about n). ``refine_maris`` then corrects the radial distortion as the MARIS
rig did: it adds ``(dK1, dK2)`` to ``k1`` and ``k2`` of both cameras, chosen on a grid (default
[0, 0.3] x [0, 0.3], step 0.006) to make the point clouds of straight pipes least bent, then
refined below the grid step by a least-squares paraboloid around the best cell.

Objective (metres): ``J(dK1, dK2) = sum over pairs and clouds of mean |n . (p - c)|``, the mean
absolute distance of a cloud's points ``p`` to the cloud's own PCA plane (centroid ``c``, normal
``n`` the covariance eigenvector of the smallest eigenvalue). The mean (not the sum) over a cloud's
points makes ``J`` independent of how many points a cloud has (its image size, the point cap, the
lattice), so each pipe counts once, and ``J / clouds`` reads as a bend in metres.

Speed without changing the answer: the correction moves rays, not correspondences, so the pairs
are matched once (rectified with the input model, SGBM with the calibrated search range, matched
rectified pixels mapped back to raw pixels in both images, kept inside the labels, thinned to a
regular lattice of at most ``max_points_per_pair``, gross mismatches dropped); each candidate only
undistorts those raw pixels with its own distortion (vectorised Newton iteration) and
triangulates them (midpoint of the two rays). The fast search then follows J's valley over the
same grid (a 1-D minimum over dK1 in each dK2 column, started from the previous column's: about
300 of the 2,601 cells); the exhaustive search evaluates every cell of the same objective
(``bench/maris.py`` compares them).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from backend.stereo.calib_file import stereo_model_to_dict
from backend.stereo.disparity import SgbmSettings, rectified_disparity
from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.rectify import rectification
from backend.stereo.triangulate import closest_point_midpoints

log = logging.getLogger(__name__)

N_WATER = 1.333
SEARCHES = ("fast", "exhaustive")
REFINEMENTS = ("paraboloid", "not_convex", "worse_than_cell")
DISTORTION_TERMS = 12
"""k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4: the OpenCV terms the undistortion handles."""

OUTLIER_TRIALS = 200
OUTLIER_SIGMAS = 4.0
OUTLIER_FLOOR_PX = 2.0

Pair = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]
"""(left, right, labels): raw uint8 images and an (h, w) label image (or None: one cloud)."""


class UnderwaterError(ValueError):
    """The in-air to underwater conversion cannot run on this input (named pair, bad settings)."""


def scale_to_water(model: StereoModel, *, n_water: float = N_WATER) -> StereoModel:
    """The in-air model with both cameras' fx, fy multiplied by ``n_water`` (medium "water").

    The principal points, distortion and extrinsics are kept: a flat port in front of a camera
    magnifies the paraxial image by about the refractive index of the water.

    Args:
        model: the in-air stereo model.
        n_water: refractive index of the water (> 1).

    Returns:
        The scaled model, medium "water".
    """
    if not 1.0 < n_water < 2.0:
        raise UnderwaterError(f"n_water must be within (1, 2), got {n_water}")

    def scaled(camera: CameraIntrinsics) -> CameraIntrinsics:
        K = camera.K_array
        K[0, 0] *= n_water
        K[1, 1] *= n_water
        return dataclasses.replace(camera, K=_matrix(K))

    return dataclasses.replace(
        model, left=scaled(model.left), right=scaled(model.right), medium="water"
    )


@dataclass(frozen=True)
class MarisSettings:
    """Settings of ``refine_maris``.

    Attributes:
        dk1_range: (min, max) of the dK1 grid, a whole number of steps apart.
        dk2_range: (min, max) of the dK2 grid.
        step: grid step of both (0.006: 51 x 51 = 2,601 cells over [0, 0.3]).
        search: "fast" (along J's valley: a 1-D minimum over dK1 per dK2 column, each started
            from the previous column's; ``_valley_search``) or "exhaustive" (every cell).
        coarse_stride: cells between the fast search's first samples of the first column.
        paraboloid_cells: side of the neighbourhood the paraboloid is fitted on (3 or 5).
        max_points_per_pair: cap on the correspondences of a pair (a regular lattice of the
            rectified pixels thins them).
        min_cloud_points: clouds with fewer correspondences are left out.
        reject_outliers: drop gross mismatches once, before the search (``_planar_inliers``:
            disparities far from a robust plane through each cloud's).
        erode_px: labels are eroded by this many pixels first (SGBM's disparities are least
            reliable on an object's outline).
        range_m: (Z_min, Z_max) depths of the pipes, metres: the SGBM search range (a narrower
            range than ``measure``'s 0.5-10 m: 528 instead of 1,200 disparities at full size).
        sgbm: the SGBM settings.
        max_iterations: cap on the undistortion's Newton iterations.
        tolerance: undistortion stops when no normalized coordinate moves more than this.
        near_fraction: cells whose J is within this fraction of ``J(0, 0) - J_best`` above the
            minimum count as "near the minimum" (``MarisResult.near_dk1``, ``near_dk2``).
    """

    dk1_range: tuple[float, float] = (0.0, 0.3)
    dk2_range: tuple[float, float] = (0.0, 0.3)
    step: float = 0.006
    search: str = "fast"
    coarse_stride: int = 8
    paraboloid_cells: int = 3
    max_points_per_pair: int = 10_000
    min_cloud_points: int = 50
    reject_outliers: bool = True
    erode_px: int = 2
    range_m: tuple[float, float] = (1.0, 6.0)
    sgbm: SgbmSettings = dataclasses.field(default_factory=SgbmSettings)
    max_iterations: int = 100
    tolerance: float = 1e-12
    near_fraction: float = 0.01

    def __post_init__(self) -> None:
        if self.search not in SEARCHES:
            raise UnderwaterError(f"search must be one of {', '.join(SEARCHES)}: {self.search!r}")
        if not self.step > 0:
            raise UnderwaterError(f"step must be > 0, got {self.step}")
        for name in ("dk1_range", "dk2_range"):
            lo, hi = getattr(self, name)
            cells = (hi - lo) / self.step
            if not hi > lo or abs(cells - round(cells)) > 1e-6:
                raise UnderwaterError(
                    f"{name} {(lo, hi)} must rise by a whole number of steps of {self.step}"
                )
        if self.coarse_stride < 1:
            raise UnderwaterError(f"coarse_stride must be >= 1, got {self.coarse_stride}")
        if self.paraboloid_cells not in (3, 5):
            raise UnderwaterError(f"paraboloid_cells must be 3 or 5, got {self.paraboloid_cells}")
        if self.max_points_per_pair < 10 or self.min_cloud_points < 4:
            raise UnderwaterError("max_points_per_pair must be >= 10, min_cloud_points >= 4")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's dK1 and dK2 values, both ends included."""
        lo1, hi1 = self.dk1_range
        lo2, hi2 = self.dk2_range
        return (
            lo1 + self.step * np.arange(round((hi1 - lo1) / self.step) + 1),
            lo2 + self.step * np.arange(round((hi2 - lo2) / self.step) + 1),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        out = dataclasses.asdict(self)
        out["sgbm"] = dataclasses.asdict(self.sgbm)
        return out


@dataclass(frozen=True)
class MarisResult:
    """The outcome of ``refine_maris``.

    Attributes:
        model: the corrected model (k1 += dk1, k2 += dk2 in both cameras, medium "water").
        dk1: refined correction of k1 (paraboloid minimum, or the best cell).
        dk2: refined correction of k2.
        best_cell: (i, j) grid indices of the best evaluated cell (dK1 axis, dK2 axis).
        best_cell_dk: (dK1, dK2) of that cell.
        j_best_m: J at the refined (dk1, dk2), metres.
        j_best_cell_m: J at the best cell, metres.
        j_zero_m: J at (0, 0): the input model's bend, metres.
        refinement: "paraboloid" (its minimum used), "not_convex" or "worse_than_cell" (the cell
            kept).
        dk1_axis: (n1,) grid values of dK1.
        dk2_axis: (n2,) grid values of dK2.
        grid_m: (n1, n2) J of every evaluated cell, metres, NaN where not evaluated.
        evaluations: objective evaluations done (grid cells and off-grid points).
        search: "fast" or "exhaustive".
        points_per_pair: correspondences used in each pair.
        clouds_per_pair: clouds used in each pair.
        pair_count: number of pairs.
        on_boundary: the best cell lies on an edge of the search range (widen it there).
        boundary: the edges it lies on ("dk1_min", "dk1_max", "dk2_min", "dk2_max").
        near_dk1: (min, max) dK1 of the evaluated cells near the minimum (J within
            ``near_fraction`` of the improvement J(0, 0) - J_best above it): how well the pairs
            pin dK1 down.
        near_dk2: the same for dK2 (along J's flat valley often the whole range).
        seconds: wall time per stage ("match", "search", "refine"), seconds.
        settings: the settings used.
    """

    model: StereoModel
    dk1: float
    dk2: float
    best_cell: tuple[int, int]
    best_cell_dk: tuple[float, float]
    j_best_m: float
    j_best_cell_m: float
    j_zero_m: float
    refinement: str
    dk1_axis: np.ndarray
    dk2_axis: np.ndarray
    grid_m: np.ndarray
    evaluations: int
    search: str
    points_per_pair: tuple[int, ...]
    clouds_per_pair: tuple[int, ...]
    pair_count: int
    on_boundary: bool
    boundary: tuple[str, ...]
    near_dk1: tuple[float, float]
    near_dk2: tuple[float, float]
    seconds: dict[str, float]
    settings: MarisSettings

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (NaN cells of the grid as null)."""
        grid = [[None if math.isnan(v) else float(v) for v in row] for row in self.grid_m]
        return {
            "method": "maris",
            "dk1": self.dk1,
            "dk2": self.dk2,
            "best_cell": list(self.best_cell),
            "best_cell_dk": list(self.best_cell_dk),
            "j_best_m": self.j_best_m,
            "j_best_cell_m": self.j_best_cell_m,
            "j_zero_m": self.j_zero_m,
            "refinement": self.refinement,
            "grid": {
                "dk1": self.dk1_axis.tolist(),
                "dk2": self.dk2_axis.tolist(),
                "j_m": grid,
            },
            "evaluations": self.evaluations,
            "search": self.search,
            "points_per_pair": list(self.points_per_pair),
            "clouds_per_pair": list(self.clouds_per_pair),
            "pair_count": self.pair_count,
            "on_boundary": self.on_boundary,
            "boundary": list(self.boundary),
            "near_dk1": list(self.near_dk1),
            "near_dk2": list(self.near_dk2),
            "seconds": dict(self.seconds),
            "settings": self.settings.to_dict(),
            "model": stereo_model_to_dict(self.model),
        }


@dataclass(frozen=True)
class Correspondences:
    """Matched raw pixels of all pairs, found once, and the cloud each belongs to.

    Attributes:
        left_px: (N, 2) float64 raw left-image pixels.
        right_px: (N, 2) float64 raw right-image pixels of the same points.
        cloud: (N,) int64 cloud index over all pairs (0 .. clouds - 1).
        clouds: number of clouds.
        points_per_pair: correspondences per pair.
        clouds_per_pair: clouds per pair.
    """

    left_px: np.ndarray
    right_px: np.ndarray
    cloud: np.ndarray
    clouds: int
    points_per_pair: tuple[int, ...]
    clouds_per_pair: tuple[int, ...]


def refine_maris(
    model: StereoModel, pairs: Sequence[Pair], *, settings: MarisSettings | None = None
) -> MarisResult:
    """MARIS's two-stage distortion refinement of an underwater pinhole model from pipe pairs.

    Args:
        model: the model to correct, usually ``scale_to_water(in_air)``; it also rectifies the
            pairs for matching.
        pairs: (left, right, labels) per stereo pair: raw (h, w) or (h, w, 3) uint8 images of the
            model's size, and an (h, w) integer label image of the left image (0 = ignore, k =
            cloud k; a label image with a single non-zero value is a binary mask, one cloud per
            8-connected component) or None (the whole image is one cloud).
        settings: grid, search and matching settings (default ``MarisSettings()``).

    Returns:
        The corrected model, the correction, the grid of J values evaluated and the timings.

    Raises:
        UnderwaterError: no pairs, an image of the wrong size, a pair without valid
            correspondences inside its labels (the message names the pair index), or a model
            whose distortion the undistortion does not handle.
    """
    settings = settings or MarisSettings()
    if len(pairs) == 0:
        raise UnderwaterError("maris needs at least one stereo pair of pipes")
    if getattr(model.left, "port", None) is not None:
        raise UnderwaterError("maris corrects a pinhole model, not a refractive (flat-port) one")
    if model.medium != "water":
        log.warning("refining a model made for %s (usually scale_to_water first)", model.medium)
    for camera in (model.left, model.right):
        _padded_distortion(camera.dist)
    start = time.perf_counter()
    matches = match_pairs(model, pairs, settings=settings)
    seconds = {"match": time.perf_counter() - start}

    objective = _Objective(model, matches, settings)
    dk1_axis, dk2_axis = settings.axes()
    grid = np.full((len(dk1_axis), len(dk2_axis)), np.nan)

    def cell(i: int, j: int) -> float:
        if math.isnan(grid[i, j]):
            grid[i, j] = objective(float(dk1_axis[i]), float(dk2_axis[j]))
        return float(grid[i, j])

    start = time.perf_counter()
    if settings.search == "exhaustive":
        for i in range(len(dk1_axis)):
            for j in range(len(dk2_axis)):
                cell(i, j)
    else:
        _valley_search(cell, grid, settings.coarse_stride)
    best = np.unravel_index(np.nanargmin(grid), grid.shape)
    bi, bj = int(best[0]), int(best[1])
    seconds["search"] = time.perf_counter() - start

    start = time.perf_counter()
    dk1, dk2, refinement, j_best = _refine_cell(cell, objective, grid, (bi, bj), settings)
    zero = _index_of(dk1_axis, 0.0), _index_of(dk2_axis, 0.0)
    if zero[0] is not None and zero[1] is not None:
        j_zero = cell(zero[0], zero[1])
    else:
        j_zero = objective(0.0, 0.0)
    seconds["refine"] = time.perf_counter() - start

    boundary = tuple(
        name
        for name, hit in (
            ("dk1_min", bi == 0),
            ("dk1_max", bi == len(dk1_axis) - 1),
            ("dk2_min", bj == 0),
            ("dk2_max", bj == len(dk2_axis) - 1),
        )
        if hit
    )
    if boundary:
        log.warning(
            "maris: the minimum lies on the search range's edge (%s): widen the range there",
            ", ".join(boundary),
        )
    with np.errstate(invalid="ignore"):  # NaN cells (not evaluated) are not near
        near = grid <= j_best + settings.near_fraction * max(j_zero - j_best, 0.0)
    near[bi, bj] = True
    rows, cols = np.nonzero(near)
    for array in (dk1_axis, dk2_axis, grid):
        array.setflags(write=False)
    return MarisResult(
        model=corrected_model(model, dk1, dk2),
        dk1=dk1,
        dk2=dk2,
        best_cell=(bi, bj),
        best_cell_dk=(float(dk1_axis[bi]), float(dk2_axis[bj])),
        j_best_m=j_best,
        j_best_cell_m=float(grid[bi, bj]),
        j_zero_m=j_zero,
        refinement=refinement,
        dk1_axis=dk1_axis,
        dk2_axis=dk2_axis,
        grid_m=grid,
        evaluations=objective.evaluations,
        search=settings.search,
        points_per_pair=matches.points_per_pair,
        clouds_per_pair=matches.clouds_per_pair,
        pair_count=len(pairs),
        on_boundary=bool(boundary),
        boundary=boundary,
        near_dk1=(float(dk1_axis[rows.min()]), float(dk1_axis[rows.max()])),
        near_dk2=(float(dk2_axis[cols.min()]), float(dk2_axis[cols.max()])),
        seconds=seconds,
        settings=settings,
    )


def corrected_model(model: StereoModel, dk1: float, dk2: float) -> StereoModel:
    """``model`` with ``dk1`` added to k1 and ``dk2`` to k2 of both cameras, medium "water"."""

    def corrected(camera: CameraIntrinsics) -> CameraIntrinsics:
        dist = list(camera.dist)
        dist[0] += dk1
        dist[1] += dk2
        return dataclasses.replace(camera, dist=tuple(float(v) for v in dist))

    return dataclasses.replace(
        model, left=corrected(model.left), right=corrected(model.right), medium="water"
    )


def match_pairs(
    model: StereoModel, pairs: Sequence[Pair], *, settings: MarisSettings
) -> Correspondences:
    """Match every pair once: raw pixel correspondences inside the labels, per cloud.

    Args:
        model: the model that rectifies the pairs (and whose search range SGBM uses).
        pairs: (left, right, labels) per pair, as ``refine_maris`` takes them.
        settings: ``range_m``, ``sgbm``, ``erode_px``, ``max_points_per_pair``,
            ``reject_outliers`` and ``min_cloud_points`` apply.

    Returns:
        The raw pixel pairs of all pairs, concatenated, with their cloud indices.

    Raises:
        UnderwaterError: an image of the wrong size or shape, a pair without a cloud of at
            least ``settings.min_cloud_points`` correspondences (naming the pair index), or a
            model that does not rectify to a horizontal pair.
    """
    try:
        rect = rectification(model)
    except ValueError as exc:
        raise UnderwaterError(f"cannot rectify the model: {exc}") from None
    lefts, rights, clouds = [], [], []
    points_per_pair, clouds_per_pair = [], []
    offset = 0
    for index, (left, right, labels) in enumerate(pairs):
        label_image = _cloud_labels(index, left, right, labels, model.image_size, settings)
        disparity = rectified_disparity(
            model, left, right, range_m=settings.range_m, settings=settings.sgbm
        ).disparity
        rect_labels = _rectified_labels(label_image, rect.map_left)
        ys, xs = np.nonzero(np.isfinite(disparity) & (rect_labels > 0))
        d = disparity[ys, xs].astype(np.float64)
        x, y = xs.astype(np.float64), ys.astype(np.float64)
        label = rect_labels[ys, xs]
        keep = _lattice(xs, ys, label > 0, settings.max_points_per_pair)
        if settings.reject_outliers:
            keep &= _planar_inliers(x, y, d, label, keep, seed=index)
        ids, counts = np.unique(label[keep], return_counts=True)
        good = ids[counts >= settings.min_cloud_points]
        keep &= np.isin(label, good)
        if len(good) == 0:
            raise UnderwaterError(
                f"pair {index}: no cloud of {settings.min_cloud_points} or more valid "
                "correspondences inside its mask (no texture, or a mask that misses the pipes?)"
            )
        remap = np.zeros(int(label.max()) + 1, dtype=np.int64)
        remap[good] = offset + np.arange(len(good))
        lefts.append(_raw_pixels(x[keep], y[keep], rect.P1, rect.R1, model.left))
        rights.append(_raw_pixels(x[keep] - d[keep], y[keep], rect.P2, rect.R2, model.right))
        clouds.append(remap[label[keep]])
        offset += len(good)
        points_per_pair.append(int(np.count_nonzero(keep)))
        clouds_per_pair.append(len(good))
        log.info("pair %d: %d correspondences in %d clouds", index, points_per_pair[-1], len(good))
    return Correspondences(
        left_px=np.concatenate(lefts),
        right_px=np.concatenate(rights),
        cloud=np.concatenate(clouds),
        clouds=offset,
        points_per_pair=tuple(points_per_pair),
        clouds_per_pair=tuple(clouds_per_pair),
    )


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
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = _padded_distortion(dist)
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


class _Objective:
    """J(dK1, dK2) over fixed correspondences: undistort, triangulate, PCA planes; counts calls."""

    def __init__(
        self, model: StereoModel, matches: Correspondences, settings: MarisSettings
    ) -> None:
        self._model = model
        self._matches = matches
        self._settings = settings
        self._R = np.array(model.R_right_left, dtype=np.float64)
        self._T = np.array(model.T_right_left, dtype=np.float64)
        self.evaluations = 0

    def __call__(self, dk1: float, dk2: float) -> float:
        self.evaluations += 1
        xy = []
        for camera, pixels in (
            (self._model.left, self._matches.left_px),
            (self._model.right, self._matches.right_px),
        ):
            dist = np.array(camera.dist, dtype=np.float64)
            dist[0] += dk1
            dist[1] += dk2
            xy.append(
                undistort_points(
                    pixels,
                    camera.K_array,
                    dist,
                    max_iterations=self._settings.max_iterations,
                    tolerance=self._settings.tolerance,
                )
            )
        points = triangulate_midpoint(xy[0], xy[1], self._R, self._T)
        bend = plane_distances(points, self._matches.cloud, self._matches.clouds)
        value = float(np.sum(bend))
        return value if math.isfinite(value) else math.inf


def _valley_search(cell: Callable[[int, int], float], grid: np.ndarray, stride: int) -> None:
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
    best = _column_minimum(cell, grid, 0, start, stride)
    for j in range(1, n2):
        best = _column_minimum(cell, grid, j, best, 2)


def _column_minimum(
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


def _refine_cell(
    cell: Callable[[int, int], float],
    objective: _Objective,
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


def _cloud_labels(
    index: int,
    left: np.ndarray,
    right: np.ndarray,
    labels: np.ndarray | None,
    size: tuple[int, int],
    settings: MarisSettings,
) -> np.ndarray:
    """Validate pair ``index`` and give its (h, w) int64 cloud labels (eroded, 0 = ignore)."""
    w, h = size
    for name, image in (("left", left), ("right", right)):
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim not in (2, 3) or image.shape[:2] != (h, w):
            raise UnderwaterError(
                f"pair {index}: the {name} image must be {w}x{h} uint8 (the calibration's size), "
                f"got {image.dtype} {'x'.join(map(str, image.shape))}"
            )
        if image.ndim == 3 and image.shape[2] != 3:
            raise UnderwaterError(f"pair {index}: the {name} image must be grey or BGR")
    if np.asarray(left).shape != np.asarray(right).shape:
        raise UnderwaterError(f"pair {index}: left and right images differ in shape")
    out: np.ndarray
    if labels is None:
        out = np.ones((h, w), dtype=np.int64)
    else:
        labels = np.asarray(labels)
        if labels.shape != (h, w) or not (
            np.issubdtype(labels.dtype, np.integer) or labels.dtype == bool
        ):
            raise UnderwaterError(
                f"pair {index}: the labels must be an {w}x{h} integer image, got {labels.dtype} "
                f"{'x'.join(map(str, labels.shape))}"
            )
        if labels.size and labels.min() < 0:
            raise UnderwaterError(f"pair {index}: labels must be >= 0")
        values = np.unique(labels[labels > 0])
        if len(values) == 1:  # a binary mask: one cloud per connected component
            _, components = cv2.connectedComponents((labels > 0).astype(np.uint8), connectivity=8)
            out = components.astype(np.int64)
        else:
            out = labels.astype(np.int64)
    if settings.erode_px > 0:
        kernel = np.ones((2 * settings.erode_px + 1,) * 2, dtype=np.uint8)
        eroded = np.zeros_like(out)
        for value in np.unique(out[out > 0]):
            inside = cv2.erode((out == value).astype(np.uint8), kernel) > 0
            eroded[inside] = value
        out = eroded
    return out


def _rectified_labels(labels: np.ndarray, maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(h, w) int64 label of the raw pixel nearest to each rectified pixel (0 outside the image)."""
    h, w = labels.shape
    u = np.rint(maps[0]).astype(np.int64)
    v = np.rint(maps[1]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.zeros(maps[0].shape, dtype=np.int64)
    out[inside] = labels[v[inside], u[inside]]
    return out


def _raw_pixels(
    x: np.ndarray, y: np.ndarray, P: np.ndarray, R_rect_cam: np.ndarray, camera: CameraIntrinsics
) -> np.ndarray:
    """(N, 2) raw pixels of rectified pixels ``(x, y)`` (projection ``P``, rotation ``R``)."""
    rays = np.column_stack([(x - P[0, 2]) / P[0, 0], (y - P[1, 2]) / P[1, 1], np.ones(len(x))])
    rays_cam = rays @ R_rect_cam  # R^T ray, row-wise: from the rectified frame to the camera's
    pixels, _ = cv2.projectPoints(
        rays_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K_array, camera.dist_array
    )
    return pixels.reshape(-1, 2).astype(np.float64)


def _lattice(xs: np.ndarray, ys: np.ndarray, keep: np.ndarray, cap: int) -> np.ndarray:
    """``keep`` thinned to a regular lattice of rectified pixels (stride s) of at most ``cap``."""
    stride = max(1, math.isqrt(max(int(np.count_nonzero(keep)) // cap, 0)))
    while True:
        thinned = keep & (xs % stride == 0) & (ys % stride == 0)
        if np.count_nonzero(thinned) <= cap:
            return thinned
        stride += 1


def _planar_inliers(
    x: np.ndarray,
    y: np.ndarray,
    d: np.ndarray,
    label: np.ndarray,
    keep: np.ndarray,
    *,
    seed: int,
) -> np.ndarray:
    """Drop gross mismatches: per cloud, disparities far from a robust plane ``d = a x + b y + c``.

    In a rectified pinhole pair a plane in space has an affine disparity, so the near-planar
    surface of a pipe does too, up to its bulge (a few pixels); SGBM's gross errors (e.g. where
    the right camera does not see the point, next to the image border) lie tens of pixels off.
    The plane is the least-median-of-squares one of ``OUTLIER_TRIALS`` random triplets, refitted
    on its inliers; a point is kept within ``max(OUTLIER_SIGMAS * 1.4826 * MAD, OUTLIER_FLOOR_PX)``
    of it. Done once, with the input model's matching, so every candidate sees the same points.

    Returns:
        (N,) bool: ``keep`` without the outliers.
    """
    rng = np.random.default_rng(seed)
    out = keep.copy()
    for value in np.unique(label[keep]):
        rows = np.flatnonzero(keep & (label == value))
        if len(rows) < 3:
            continue
        design = np.column_stack([x[rows], y[rows], np.ones(len(rows))])
        target = d[rows]
        best, best_median = None, np.inf
        for _ in range(OUTLIER_TRIALS):
            pick = rng.choice(len(rows), 3, replace=False)
            try:
                coeffs = np.linalg.solve(design[pick], target[pick])
            except np.linalg.LinAlgError:
                continue
            median = float(np.median(np.abs(design @ coeffs - target)))
            if median < best_median:
                best, best_median = coeffs, median
        if best is None:
            continue
        for _ in range(2):  # refit on the inliers, then the final threshold from their spread
            residual = design @ best - target
            limit = max(
                OUTLIER_SIGMAS * 1.4826 * float(np.median(np.abs(residual))), OUTLIER_FLOOR_PX
            )
            inliers = np.abs(residual) <= limit
            best, *_ = np.linalg.lstsq(design[inliers], target[inliers], rcond=None)
        residual = design @ best - target
        median = float(np.median(np.abs(residual)))
        out[rows] = np.abs(residual) <= max(OUTLIER_SIGMAS * 1.4826 * median, OUTLIER_FLOOR_PX)
    return out


def _padded_distortion(dist: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """The 12 OpenCV terms the undistortion handles, zero-padded."""
    values = [float(v) for v in dist]
    if len(values) > DISTORTION_TERMS and any(v != 0.0 for v in values[DISTORTION_TERMS:]):
        raise UnderwaterError("tilted-sensor distortion (tau_x, tau_y) is not supported by maris")
    if len(values) < 4:
        raise UnderwaterError(f"distortion needs at least 4 terms, got {len(values)}")
    values = values[:DISTORTION_TERMS] + [0.0] * (DISTORTION_TERMS - len(values))
    return tuple(values)


def _index_of(axis: np.ndarray, value: float) -> int | None:
    """The index of the grid value equal to ``value`` (within 1e-9), or None."""
    hits = np.flatnonzero(np.abs(axis - value) < 1e-9)
    return int(hits[0]) if len(hits) else None


def _matrix(K: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in K)
