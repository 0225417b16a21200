"""Disparity: the search range from the calibration, SGBM on Middlebury, border columns kept."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.stereo import DisparitySearch, SgbmSettings, compute_disparity, disparity_search
from tests.backend.stereo.helpers import read_image

MIDDLEBURY_SEARCH = DisparitySearch(min_disparity=0, num_disparities=32)


@pytest.mark.parametrize(
    ("focal_px", "baseline_m", "range_m"),
    [(782.54, 0.28987, (0.5, 10.0)), (1625.07, 0.29, (0.5, 10.0)), (800.0, 0.11, (1.0, 3.0))],
)
def test_search_range_follows_calibration(
    focal_px: float, baseline_m: float, range_m: tuple[float, float]
) -> None:
    search = disparity_search(focal_px, baseline_m, range_m)
    fb = focal_px * baseline_m
    assert search.min_disparity == math.floor(fb / range_m[1])
    assert search.num_disparities % 16 == 0
    assert search.max_disparity >= math.ceil(fb / range_m[0])
    assert search.max_disparity - 16 < math.ceil(fb / range_m[0])  # the smallest multiple of 16


def test_search_range_example() -> None:
    # f B = 200 px m: 0.5 m -> 400 px, 10 m -> 20 px; 381 disparities round up to 384
    search = disparity_search(1000.0, 0.2, (0.5, 10.0))
    assert search == DisparitySearch(min_disparity=20, num_disparities=384)
    assert search.max_disparity == 403


def test_search_range_refuses_bad_range() -> None:
    with pytest.raises(ValueError, match="0 < min < max"):
        disparity_search(1000.0, 0.2, (2.0, 1.0))
    with pytest.raises(ValueError, match="0 < min < max"):
        disparity_search(1000.0, 0.2, (0.0, 1.0))


def _middlebury(
    shared_data: Path, name: str, left: str, right: str, gt: str, scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    folder = shared_data / "middlebury" / name
    images = [read_image(folder / f) for f in (left, right)]
    truth = read_image(folder / gt, cv2.IMREAD_UNCHANGED).astype(np.float64) / scale
    return images[0], images[1], truth


def bad_pixel_rate(disparity: np.ndarray, truth: np.ndarray, known: np.ndarray) -> float:
    """Share of known pixels whose disparity is off by more than 1 px (no disparity counts bad)."""
    good = np.abs(disparity - truth) <= 1.0  # NaN compares False: a missing disparity is bad
    return float(1.0 - good[known].mean())


def test_middlebury_tsukuba(shared_data: Path) -> None:
    left, right, truth = _middlebury(shared_data, "tsukuba", "im3.png", "im4.png", "disp3.pgm", 16)
    known = truth > 0
    border = 18  # disp3.pgm leaves an 18 px border unknown
    known[:border], known[-border:], known[:, :border], known[:, -border:] = (False,) * 4
    disparity = compute_disparity(left, right, search=MIDDLEBURY_SEARCH)
    rate = bad_pixel_rate(disparity, truth, known)
    print(f"tsukuba bad pixels (>1 px or none): {100 * rate:.1f} %")  # measured 8.1 %
    assert rate < 0.10


def test_middlebury_venus(shared_data: Path) -> None:
    left, right, truth = _middlebury(shared_data, "venus", "im2.png", "im6.png", "disp2.pgm", 8)
    known = truth > 0
    # 2.6 % of the known pixels lie left of the right image (x - d < 0): refused, so counted bad
    seen = known & (np.arange(truth.shape[1])[None, :] - truth >= 0)
    disparity = compute_disparity(left, right, search=MIDDLEBURY_SEARCH)
    rate, rate_seen = (bad_pixel_rate(disparity, truth, mask) for mask in (known, seen))
    print(f"venus bad pixels: {100 * rate:.1f} % of known, {100 * rate_seen:.1f} % of seen")
    assert rate < 0.075  # measured 6.3 %
    assert rate_seen < 0.05  # measured 4.0 %


def test_left_border_columns_get_disparities(shared_data: Path) -> None:
    """Without the pad SGBM leaves min + num columns empty; with it they are matched."""
    left, right, truth = _middlebury(shared_data, "venus", "im2.png", "im6.png", "disp2.pgm", 8)
    search = DisparitySearch(min_disparity=0, num_disparities=64)  # 64 columns at stake
    disparity = compute_disparity(left, right, search=search)
    strip = (slice(None), slice(30, 64))  # right camera sees these (true disparity <= 20 px)
    known = truth[strip] > 0
    good = np.abs(disparity[strip] - truth[strip]) <= 1.0
    assert good[known].mean() > 0.8
    settings = SgbmSettings()
    p1, p2 = settings.penalties(3)
    plain = cv2.StereoSGBM.create(0, 64, settings.block_size, P1=p1, P2=p2).compute(left, right)
    assert (plain[strip] < 0).all()  # what the padding fixes
    columns = np.arange(disparity.shape[1])
    assert not (columns[None, :] - disparity < -0.5).any()  # no match left of the right image


def test_settings_validate() -> None:
    with pytest.raises(ValueError, match="odd"):
        SgbmSettings(block_size=4)
    with pytest.raises(ValueError, match="mode"):
        SgbmSettings(mode="fast")
    assert SgbmSettings(block_size=5).penalties(3) == (600, 2400)
