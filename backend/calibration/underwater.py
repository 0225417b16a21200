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

The parts live in ``maris_settings`` (``MarisSettings``, ``UnderwaterError``), ``maris_match``
(matching once) and ``maris_math`` (undistortion, triangulation, planes, grid search); their
public names are importable from here too.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.calibration.maris_match import Correspondences, Pair, match_pairs
from backend.calibration.maris_math import (
    DISTORTION_TERMS,
    padded_distortion,
    plane_distances,
    refine_cell,
    triangulate_midpoint,
    undistort_points,
    valley_search,
)
from backend.calibration.maris_settings import SEARCHES, MarisSettings, UnderwaterError
from backend.stereo.calib_file import stereo_model_to_dict
from backend.stereo.model import CameraIntrinsics, StereoModel

__all__ = [
    "DISTORTION_TERMS",
    "N_WATER",
    "REFINEMENTS",
    "SEARCHES",
    "Correspondences",
    "MarisResult",
    "MarisSettings",
    "Pair",
    "UnderwaterError",
    "corrected_model",
    "match_pairs",
    "plane_distances",
    "refine_maris",
    "scale_to_water",
    "triangulate_midpoint",
    "undistort_points",
]

log = logging.getLogger(__name__)

N_WATER = 1.333
REFINEMENTS = ("paraboloid", "not_convex", "worse_than_cell")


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


def refine_maris(
    model: StereoModel,
    pairs: Sequence[Pair],
    *,
    settings: MarisSettings | None = None,
    progress: Callable[[str, float], None] | None = None,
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
        progress: called as ``progress(stage, fraction)`` with the stage ("match", "search",
            "refine") and the fraction (0-1) of the search done: at each stage's start and, in
            the search, whenever another percent of the grid's columns (fast) or cells
            (exhaustive) is reached. Nothing else changes.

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
        padded_distortion(camera.dist)
    report = progress or (lambda stage, fraction: None)
    report("match", 0.0)
    start = time.perf_counter()
    matches = match_pairs(model, pairs, settings=settings)
    seconds = {"match": time.perf_counter() - start}

    objective = _Objective(model, matches, settings)
    dk1_axis, dk2_axis = settings.axes()
    grid = np.full((len(dk1_axis), len(dk2_axis)), np.nan)
    reported = [-1]

    def cell(i: int, j: int) -> float:
        if math.isnan(grid[i, j]):
            grid[i, j] = objective(float(dk1_axis[i]), float(dk2_axis[j]))
            if settings.search == "exhaustive":
                done = (i * grid.shape[1] + j + 1) / grid.size
            else:
                done = (j + 1) / grid.shape[1]
            if int(100 * done) > reported[0]:
                reported[0] = int(100 * done)
                report("search", done)
        return float(grid[i, j])

    report("search", 0.0)
    start = time.perf_counter()
    if settings.search == "exhaustive":
        for i in range(len(dk1_axis)):
            for j in range(len(dk2_axis)):
                cell(i, j)
    else:
        valley_search(cell, grid, settings.coarse_stride)
    best = np.unravel_index(np.nanargmin(grid), grid.shape)
    bi, bj = int(best[0]), int(best[1])
    seconds["search"] = time.perf_counter() - start

    report("refine", 1.0)
    start = time.perf_counter()
    dk1, dk2, refinement, j_best = refine_cell(cell, objective, grid, (bi, bj), settings)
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


def _index_of(axis: np.ndarray, value: float) -> int | None:
    """The index of the grid value equal to ``value`` (within 1e-9), or None."""
    hits = np.flatnonzero(np.abs(axis - value) < 1e-9)
    return int(hits[0]) if len(hits) else None


def _matrix(K: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in K)
