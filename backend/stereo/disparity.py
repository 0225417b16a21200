"""Disparity of a rectified pair by semi-global block matching (OpenCV ``StereoSGBM``).

The search range follows from the calibration and the working range: a point at depth ``Z`` has
disparity ``d = f B / Z``, so ``[Z_min, Z_max]`` gives ``[f B / Z_max, f B / Z_min]``.

SGBM leaves the first ``min_disparity + num_disparities`` columns of the left image without a
disparity (their whole search window would fall off the right image), although a pixel there whose
true disparity is small is seen by both cameras. ``compute_disparity`` therefore pads both images
on the left by that many columns (edge pixels replicated) and crops the pad off the result, so every
column of the left image gets a disparity wherever the right camera sees the point. A match that
falls into the pad (``x - d < -0.5``: the right camera does not see the point) is removed.

``rectified_disparity`` is the whole step from a raw pair and its calibration: the image-size
check, the (cached) rectification, the search range of the working depths and SGBM; measurement,
the cylinder fit and maris's matching all start from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from backend.stereo.model import StereoModel
from backend.stereo.rectify import Rectification, check_pair_size, rectification, rectify_pair

DISPARITY_ALIGN = 16
"""SGBM needs the number of disparities to be a multiple of 16."""

MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
}


@dataclass(frozen=True)
class SgbmSettings:
    """Semi-global block matching settings (defaults suit textured scenes at 0.3-1.3 Mpx).

    Attributes:
        block_size: matched block side, pixels (odd, >= 1).
        uniqueness_ratio: percent by which the best cost must beat the second best.
        speckle_window_px: largest blob of pixels treated as a speckle and removed (0: off).
        speckle_range_px: largest disparity step inside one connected blob, pixels.
        disp12_max_diff_px: left-right consistency tolerance, pixels (< 0: off).
        pre_filter_cap: clip of the x-derivative prefilter.
        mode: "sgbm" (5 paths), "hh" (8 paths, more memory) or "3way" (faster).
    """

    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window_px: int = 100
    speckle_range_px: int = 2
    disp12_max_diff_px: int = 1
    pre_filter_cap: int = 63
    mode: str = "sgbm"

    def __post_init__(self) -> None:
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {self.block_size}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")

    def penalties(self, channels: int) -> tuple[int, int]:
        """SGBM smoothness penalties (P1, P2) from the block size: 8 and 32 x channels x block^2."""
        area = channels * self.block_size**2
        return 8 * area, 32 * area


@dataclass(frozen=True)
class DisparitySearch:
    """The disparity interval SGBM searches, pixels.

    Attributes:
        min_disparity: smallest disparity searched (``floor(f B / Z_max)``).
        num_disparities: number searched, a multiple of 16, covering ``ceil(f B / Z_min)``.
    """

    min_disparity: int
    num_disparities: int

    @property
    def max_disparity(self) -> int:
        """Largest disparity searched, pixels."""
        return self.min_disparity + self.num_disparities - 1


def disparity_search(
    focal_px: float, baseline_m: float, range_m: tuple[float, float] = (0.5, 10.0)
) -> DisparitySearch:
    """The SGBM search interval for depths ``range_m`` of a rectified pair.

    Args:
        focal_px: rectified focal length ``f``, pixels.
        baseline_m: rectified baseline ``B``, metres.
        range_m: (Z_min, Z_max) working depths, metres, 0 < Z_min < Z_max.

    Returns:
        ``min_disparity = floor(f B / Z_max)`` and the smallest multiple of 16 disparities that
        reaches ``ceil(f B / Z_min)``.
    """
    z_min, z_max = range_m
    if not 0.0 < z_min < z_max:
        raise ValueError(f"the working range must satisfy 0 < min < max, got {range_m}")
    fb = focal_px * baseline_m
    d_lo = math.floor(fb / z_max)
    d_hi = math.ceil(fb / z_min)
    count = d_hi - d_lo + 1
    num = DISPARITY_ALIGN * math.ceil(count / DISPARITY_ALIGN)
    return DisparitySearch(min_disparity=d_lo, num_disparities=num)


def compute_disparity(
    left: np.ndarray,
    right: np.ndarray,
    *,
    search: DisparitySearch,
    settings: SgbmSettings | None = None,
    pad: bool = True,
) -> np.ndarray:
    """SGBM disparity of a rectified pair, for every column of the left image.

    Args:
        left: (h, w) or (h, w, 3) uint8 rectified left image.
        right: the rectified right image, same shape.
        search: the disparity interval to search.
        settings: SGBM settings (default ``SgbmSettings()``).
        pad: pad the images on the left (the module doc) so every column gets a disparity;
            False: plain SGBM, faster, the first ``min + num`` columns get none.

    Returns:
        (h, w) float32 disparity of the left image, pixels (1/16 px steps), NaN where SGBM found
        none (occlusion, no texture, not unique, speckle) or where the match would lie left of the
        right image.
    """
    if left.shape != right.shape:
        raise ValueError(f"left and right differ in shape: {left.shape} vs {right.shape}")
    settings = settings or SgbmSettings()
    channels = 1 if left.ndim == 2 else left.shape[2]
    p1, p2 = settings.penalties(channels)
    matcher = cv2.StereoSGBM.create(
        minDisparity=search.min_disparity,
        numDisparities=search.num_disparities,
        blockSize=settings.block_size,
        P1=p1,
        P2=p2,
        disp12MaxDiff=settings.disp12_max_diff_px,
        preFilterCap=settings.pre_filter_cap,
        uniquenessRatio=settings.uniqueness_ratio,
        speckleWindowSize=settings.speckle_window_px,
        speckleRange=settings.speckle_range_px,
        mode=MODES[settings.mode],
    )
    width = max(search.min_disparity + search.num_disparities, 0) if pad else 0
    pad_left, pad_right = (
        cv2.copyMakeBorder(image, 0, 0, width, 0, cv2.BORDER_REPLICATE) for image in (left, right)
    )
    raw = matcher.compute(pad_left, pad_right)[:, width:]
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < search.min_disparity * 16] = np.nan
    columns = np.arange(disparity.shape[1], dtype=np.float32)
    disparity[columns[None, :] - disparity < -0.5] = np.nan  # matched into the pad: not seen
    return disparity


@dataclass(frozen=True, eq=False)
class RectifiedDisparity:
    """The disparity map of a raw pair, with the rectification and search it was matched with.

    Attributes:
        rect: the model's rectification (maps, projections, focal length, baseline).
        disparity: (h, w) float32 rectified disparity of the left image, pixels, NaN invalid.
        search: the disparity interval searched.
    """

    rect: Rectification
    disparity: np.ndarray
    search: DisparitySearch


def rectified_disparity(
    model: StereoModel,
    left: np.ndarray,
    right: np.ndarray,
    *,
    range_m: tuple[float, float],
    settings: SgbmSettings | None = None,
) -> RectifiedDisparity:
    """Rectify a raw pair with its calibration and match it (SGBM over the working range).

    Args:
        model: the stereo calibration (pinhole or refractive).
        left: (h, w) or (h, w, 3) uint8 raw left image of the model's image size.
        right: the raw right image, same shape.
        range_m: (Z_min, Z_max) working depths, metres; sets the disparity search range.
        settings: SGBM settings (default ``SgbmSettings()``).

    Returns:
        The rectification, the rectified disparity map and the search range.

    Raises:
        ValueError: an image of another size than the calibration's, a model that does not
            rectify to a horizontal pair, or a bad working range, e.g. one so near that its
            disparities would not fit in the image (one line each).
    """
    check_pair_size(model, left, right)
    width = model.image_size[0]
    rect = rectification(model)
    search = disparity_search(rect.focal_px, rect.baseline_m, range_m)
    if search.min_disparity + search.num_disparities > width:
        raise ValueError(
            f"the working range {range_m[0]:g}-{range_m[1]:g} m needs disparities up to "
            f"{search.min_disparity + search.num_disparities} px, more than the image's {width} "
            f"px: raise the minimum depth"
        )
    left_r, right_r = rectify_pair(model, left, right)
    disparity = compute_disparity(left_r, right_r, search=search, settings=settings)
    return RectifiedDisparity(rect=rect, disparity=disparity, search=search)
