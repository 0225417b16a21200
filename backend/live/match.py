"""Matching stage: the disparity search range of the calibration in use, and SGBM or BM.

The range follows from the rectified focal length and baseline and the working depths, as in
``backend.stereo.disparity_search`` (``d = f B / Z``); the settings may override it. A range
whose disparities would not fit in the image is narrowed (from the near end) with a warning
rather than refused, so the live view keeps running while an operator tunes it.

SGBM is ``backend.stereo.compute_disparity`` (both images padded on the left so every column
gets a disparity, unless ``full_width`` is off); BM runs on grey images without the pad, so its
first ``min + num`` columns stay invalid.
"""

from __future__ import annotations

import cv2
import numpy as np

from backend.live.settings import MatcherSettings
from backend.stereo.disparity import (
    DISPARITY_ALIGN,
    DisparitySearch,
    compute_disparity,
    disparity_search,
)


def search_range(
    focal_px: float, baseline_m: float, width: int, settings: MatcherSettings
) -> tuple[DisparitySearch, tuple[str, ...]]:
    """The disparity interval to search, and a warning if it had to be narrowed.

    Args:
        focal_px: rectified focal length, pixels.
        baseline_m: rectified baseline, metres.
        width: image width, pixels.
        settings: the working range and the overrides.

    Raises:
        ValueError: not even 16 disparities fit in the image.
    """
    base = disparity_search(focal_px, baseline_m, settings.range_m)
    low = base.min_disparity if settings.min_disparity is None else settings.min_disparity
    num = base.num_disparities if settings.num_disparities is None else settings.num_disparities
    warnings: tuple[str, ...] = ()
    if low + num > width:
        fit = DISPARITY_ALIGN * ((width - max(low, 0)) // DISPARITY_ALIGN)
        if fit < DISPARITY_ALIGN:
            raise ValueError(
                f"the disparity search from {low} px does not fit in a {width} px wide image"
            )
        warnings = (
            f"disparity search narrowed from {num} to {fit} px (the image is {width} px wide): "
            "the nearest depths are not matched",
        )
        num = fit
    return DisparitySearch(min_disparity=low, num_disparities=num), warnings


def match(
    left: np.ndarray, right: np.ndarray, search: DisparitySearch, settings: MatcherSettings
) -> np.ndarray:
    """Disparity of a rectified pair.

    Args:
        left: (h, w) or (h, w, 3) uint8 rectified left image.
        right: the rectified right image, same shape.
        search: the interval to search.
        settings: the matcher.

    Returns:
        (h, w) float32 disparity of the left image, pixels, NaN where there is none.
    """
    if settings.algorithm == "sgbm":
        return compute_disparity(
            left, right, search=search, settings=settings.sgbm(), pad=settings.full_width
        )
    grey = [cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) if i.ndim == 3 else i for i in (left, right)]
    bm = cv2.StereoBM.create(numDisparities=search.num_disparities, blockSize=settings.block_size)
    bm.setMinDisparity(search.min_disparity)
    bm.setUniquenessRatio(settings.uniqueness_ratio)
    bm.setSpeckleWindowSize(settings.speckle_window_px)
    bm.setSpeckleRange(settings.speckle_range_px)
    bm.setDisp12MaxDiff(settings.disp12_max_diff_px)
    bm.setPreFilterCap(settings.pre_filter_cap)
    raw = bm.compute(grey[0], grey[1])
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < search.min_disparity * 16] = np.nan
    return disparity
