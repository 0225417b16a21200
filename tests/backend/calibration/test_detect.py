"""Corner detection and the corner cache: detect once, solve many times."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.calibration import (
    ChessBoard,
    CornerCache,
    DetectionError,
    DetectionSettings,
    cached_folder,
    calibrate_stereo,
    detect_folder,
    detect_pairs,
    find_corners,
)
from backend.calibration.detect import find_half_size
from hw.cameras import find_pairs
from tests.backend.calibration.conftest import OPENCV_BOARD


@pytest.fixture
def pairs_copy(opencv_pairs: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "pairs"
    folder.mkdir()
    for path in opencv_pairs.glob("*.jpg"):
        shutil.copy(path, folder / path.name)
    return folder


def test_corners_found_and_refined(opencv_pairs: Path) -> None:
    gray = cv2.imread(str(opencv_pairs / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    corners = find_corners(gray, OPENCV_BOARD)
    assert corners is not None and corners.shape == (54, 2) and corners.dtype == np.float64
    assert find_corners(gray, ChessBoard(7, 7, 1.0)) is None
    assert find_corners(np.full((480, 640), 128, np.uint8), OPENCV_BOARD) is None


def test_half_size_search_maps_back_to_full_size_pixels(opencv_pairs: Path) -> None:
    gray = cv2.imread(str(opencv_pairs / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    big = cv2.resize(gray, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC)
    refined = find_corners(big, OPENCV_BOARD, settings=DetectionSettings(subpix_window=10))
    coarse = find_half_size(big, OPENCV_BOARD, cv2.CALIB_CB_ADAPTIVE_THRESH)
    assert refined is not None and coarse is not None
    assert np.median(np.linalg.norm(coarse - refined, axis=1)) < 1.0  # pixels of the big image


def test_second_solve_reads_no_image(pairs_copy: Path, tmp_path: Path) -> None:
    cache = CornerCache(tmp_path / "cache")
    first = detect_folder(pairs_copy, find_pairs(pairs_copy), OPENCV_BOARD, cache=cache)
    assert first.images_read == 26 and first.cache_hits == 0
    again = detect_folder(pairs_copy, find_pairs(pairs_copy), OPENCV_BOARD, cache=cache)
    assert again.images_read == 0 and again.cache_hits == 26
    for path in pairs_copy.glob("*.jpg"):  # the images are gone: the cache must do
        path.unlink()
    cached = cached_folder(pairs_copy, OPENCV_BOARD, cache)
    a = calibrate_stereo(first.pairs, OPENCV_BOARD)
    b = calibrate_stereo(cached.pairs, OPENCV_BOARD)
    assert b.to_json() == a.to_json()


def test_cache_key_includes_the_settings(pairs_copy: Path, tmp_path: Path) -> None:
    cache = CornerCache(tmp_path / "cache")
    pairs = find_pairs(pairs_copy)
    detect_folder(pairs_copy, pairs, OPENCV_BOARD, cache=cache)
    other = detect_pairs(
        pairs, OPENCV_BOARD, settings=DetectionSettings(subpix_window=11), cache=cache
    )
    assert other.images_read == 26
    with pytest.raises(FileNotFoundError):
        cached_folder(pairs_copy, ChessBoard(9, 6, 2.0), cache)


def test_changed_image_is_detected_again(pairs_copy: Path, tmp_path: Path) -> None:
    cache = CornerCache(tmp_path / "cache")
    detect_folder(pairs_copy, find_pairs(pairs_copy), OPENCV_BOARD, cache=cache)
    gray = cv2.imread(str(pairs_copy / "left03.jpg"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(pairs_copy / "left03.jpg"), np.fliplr(gray))
    again = detect_folder(pairs_copy, find_pairs(pairs_copy), OPENCV_BOARD, cache=cache)
    assert again.images_read == 1


def test_corrupt_image_names_the_file(pairs_copy: Path) -> None:
    (pairs_copy / "left05.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(DetectionError, match=r"left05\.jpg"):
        detect_pairs(find_pairs(pairs_copy), OPENCV_BOARD)
