"""Matching for ``maris``, done once: raw pixel correspondences of every pair, per cloud.

Each pair is rectified with the input model and matched (``rectified_disparity``); its labels are
looked up through the rectification maps, the matches inside them are thinned to a regular
lattice, gross mismatches are dropped (a robust disparity plane per cloud), and the kept
rectified matches are mapped back to exact raw pixels in both images. The candidates of the
search then only undistort and triangulate these pixels (``backend.calibration.underwater``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from backend.calibration.maris_settings import MarisSettings, UnderwaterError
from backend.stereo.disparity import rectified_disparity
from backend.stereo.model import CameraIntrinsics, StereoModel
from backend.stereo.rectify import rectification

log = logging.getLogger(__name__)

OUTLIER_TRIALS = 200
OUTLIER_SIGMAS = 4.0
OUTLIER_FLOOR_PX = 2.0

Pair = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]
"""(left, right, labels): raw uint8 images and an (h, w) label image (or None: one cloud)."""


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
