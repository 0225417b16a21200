"""Chessboard corner detection with sub-pixel refinement, and the per-image corner cache.

Detect once, solve many times: every image's corners are stored in a cache folder under a key made
of the image's content hash, the board and the refinement settings, and each folder's list of pairs
is stored as a manifest, so a later solve (other flags, a view left out) needs no image at all
(``cached_folder``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from backend.calibration.board import ChessBoard

log = logging.getLogger(__name__)

CACHE_FORMAT = 1


class DetectionError(ValueError):
    """An image cannot be read or decoded, or the pairs disagree in size; names the file."""


@dataclass(frozen=True)
class DetectionSettings:
    """How corners are found and refined.

    Attributes:
        subpix_window: ``winSize`` of ``cv2.cornerSubPix`` (half side, pixels; 5 = the shared data
            reference).
        subpix_iterations: refinement iteration limit.
        subpix_eps: refinement stop when a corner moves less than this, pixels.
        downscale_above: images whose longer side exceeds this (pixels) are also tried at half size
            when the full-size search fails; the corners found are scaled back and refined at full
            size.
    """

    subpix_window: int = 5
    subpix_iterations: int = 30
    subpix_eps: float = 0.001
    downscale_above: int = 1000

    def key(self, board: ChessBoard) -> str:
        """Short hash of these settings, the board and the cache format (part of a cache key)."""
        text = json.dumps([CACHE_FORMAT, asdict(self), board.to_dict()], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Detection:
    """The corners found in one image.

    Attributes:
        name: the pair name the image belongs to.
        image_size: (width, height), pixels.
        corners: (N, 2) float64 pixels in OpenCV detection order, or None if no board was found.
        image_sha256: hex content hash of the image file.
    """

    name: str
    image_size: tuple[int, int]
    corners: np.ndarray | None
    image_sha256: str = ""


@dataclass(frozen=True)
class PairDetection:
    """Left and right detections of one pair (same name)."""

    name: str
    left: Detection
    right: Detection

    @property
    def usable(self) -> bool:
        """Both cameras saw the whole board."""
        return self.left.corners is not None and self.right.corners is not None


def _find(gray: np.ndarray, board: ChessBoard, flags: int) -> np.ndarray | None:
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
    return corners.reshape(-1, 2).astype(np.float32) if found else None


def find_half_size(gray: np.ndarray, board: ChessBoard, flags: int) -> np.ndarray | None:
    """Search the half-size image; (N, 2) float32 full-size pixels (unrefined) or None.

    Pixel centres: a half-size pixel x covers full-size pixels 2x and 2x + 1, so x_full = 2 x + 0.5.
    """
    small = cv2.resize(gray, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    found = _find(small, board, flags)
    return None if found is None else (found * 2.0 + 0.5).astype(np.float32)


def find_corners(
    gray: np.ndarray, board: ChessBoard, *, settings: DetectionSettings = DetectionSettings()
) -> np.ndarray | None:
    """Find and refine the inner corners of ``board`` in one grey image.

    Args:
        gray: (H, W) uint8 image.
        board: the chessboard.
        settings: detection and refinement settings.

    Returns:
        (N, 2) float64 pixels, or None if the whole board is not found.
    """
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    corners = _find(gray, board, flags | cv2.CALIB_CB_FAST_CHECK)
    if corners is None and max(gray.shape) > settings.downscale_above:
        corners = find_half_size(gray, board, flags | cv2.CALIB_CB_FAST_CHECK)
    if corners is None:
        corners = _find(gray, board, flags)  # the fast check can refuse a hard view
    if corners is None:
        return None
    window = (settings.subpix_window, settings.subpix_window)
    criteria = (
        cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT,
        settings.subpix_iterations,
        settings.subpix_eps,
    )
    refined = cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2), window, (-1, -1), criteria)
    return refined.reshape(-1, 2).astype(np.float64)


def _write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            json.dump(data, stream)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class CornerCache:
    """Corners per image in a folder: ``<sha256>-<settings key>.json``, plus folder manifests.

    Args:
        folder: the cache folder (created on first write).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)

    def _path(self, sha256: str, key: str) -> Path:
        return self.folder / f"{sha256}-{key}.json"

    def get(self, sha256: str, key: str, name: str) -> Detection | None:
        """The cached detection of an image, renamed to ``name``, or None if absent/unreadable."""
        try:
            data = json.loads(self._path(sha256, key).read_text(encoding="utf-8"))
            corners = data["corners"]
            return Detection(
                name=name,
                image_size=(int(data["image_size"][0]), int(data["image_size"][1])),
                corners=None if corners is None else np.asarray(corners, np.float64),
                image_sha256=sha256,
            )
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            return None

    def put(self, key: str, detection: Detection) -> None:
        """Store one detection under its image hash and ``key``."""
        corners = None if detection.corners is None else detection.corners.tolist()
        data = {"image_size": list(detection.image_size), "corners": corners}
        _write_json_atomic(self._path(detection.image_sha256, key), data)

    def _manifest_path(self, folder: Path, key: str) -> Path:
        digest = hashlib.sha256(str(folder.resolve()).encode()).hexdigest()[:16]
        return self.folder / "folders" / f"{digest}-{key}.json"

    def save_manifest(self, folder: Path, key: str, pairs: Sequence[PairDetection]) -> None:
        """Record which images (by hash) make up the pairs of ``folder``."""
        rows = [[p.name, p.left.image_sha256, p.right.image_sha256] for p in pairs]
        _write_json_atomic(self._manifest_path(folder, key), {"folder": str(folder), "pairs": rows})

    def load_manifest(self, folder: Path, key: str) -> list[tuple[str, str, str]]:
        """(name, left sha256, right sha256) of the last detection of ``folder``.

        Raises:
            FileNotFoundError: the folder was never detected with these settings.
        """
        path = self._manifest_path(folder, key)
        data = json.loads(path.read_text(encoding="utf-8"))
        return [(str(n), str(left), str(right)) for n, left, right in data["pairs"]]


@dataclass(frozen=True)
class DetectionRun:
    """The detections of a pairs folder.

    Attributes:
        pairs: one ``PairDetection`` per pair, in natural name order.
        images_read: images decoded and searched (cache misses).
        cache_hits: images whose corners came from the cache.
    """

    pairs: list[PairDetection]
    images_read: int
    cache_hits: int


def _sha256(path: Path) -> tuple[str, bytes]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DetectionError(f"cannot read image {path}: {exc.strerror or exc}") from None
    return hashlib.sha256(data).hexdigest(), data


def _detect_file(
    name: str,
    path: Path,
    board: ChessBoard,
    settings: DetectionSettings,
    cache: CornerCache | None,
) -> tuple[Detection, bool]:
    """(detection, from cache) of one image file."""
    sha256, data = _sha256(path)
    key = settings.key(board)
    if cache is not None:
        hit = cache.get(sha256, key, name)
        if hit is not None:
            return hit, True
    gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if gray is None:
        raise DetectionError(f"cannot decode image {path} (corrupt or not an image)")
    corners = find_corners(gray, board, settings=settings)
    detection = Detection(name, (gray.shape[1], gray.shape[0]), corners, sha256)
    if cache is not None:
        cache.put(key, detection)
    return detection, False


def detect_pairs(
    pairs: Sequence[tuple[str, Path, Path]],
    board: ChessBoard,
    *,
    settings: DetectionSettings = DetectionSettings(),
    cache: CornerCache | None = None,
    workers: int | None = None,
) -> DetectionRun:
    """Detect the board in every image of ``pairs`` (cached images are not decoded).

    Args:
        pairs: (name, left path, right path), e.g. from ``hw.cameras.find_pairs``.
        board: the chessboard.
        settings: detection and refinement settings.
        cache: corner cache, or None.
        workers: detection threads (default: the CPU count; OpenCV releases the GIL).

    Raises:
        DetectionError: an image is unreadable or corrupt, or image sizes differ.
    """
    jobs = [(name, path) for name, left, right in pairs for path in (left, right)]

    def one(job: tuple[str, Path]) -> tuple[Detection, bool]:
        return _detect_file(job[0], job[1], board, settings, cache)

    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        results = list(pool.map(one, jobs))
    sizes = {det.image_size for det, _ in results}
    if len(sizes) > 1:
        raise DetectionError(
            "images differ in size: " + ", ".join(f"{w}x{h}" for w, h in sorted(sizes))
        )
    detections = [
        PairDetection(name, results[2 * k][0], results[2 * k + 1][0])
        for k, (name, _, _) in enumerate(pairs)
    ]
    hits = sum(hit for _, hit in results)
    log.debug("detected %d images (%d from the cache)", len(results), hits)
    return DetectionRun(detections, len(results) - hits, hits)


def detect_folder(
    folder: str | Path,
    pairs: Sequence[tuple[str, Path, Path]],
    board: ChessBoard,
    *,
    settings: DetectionSettings = DetectionSettings(),
    cache: CornerCache | None = None,
) -> DetectionRun:
    """``detect_pairs`` plus a manifest of ``folder`` in the cache, for ``cached_folder``."""
    run = detect_pairs(pairs, board, settings=settings, cache=cache)
    if cache is not None:
        cache.save_manifest(Path(folder), settings.key(board), run.pairs)
    return run


def cached_folder(
    folder: str | Path,
    board: ChessBoard,
    cache: CornerCache,
    *,
    settings: DetectionSettings = DetectionSettings(),
) -> DetectionRun:
    """The detections of a folder from the cache alone: no image is opened.

    Raises:
        FileNotFoundError: the folder was not detected with these settings, or an entry is gone.
    """
    key = settings.key(board)
    detections = []
    for name, left_sha, right_sha in cache.load_manifest(Path(folder), key):
        left, right = cache.get(left_sha, key, name), cache.get(right_sha, key, name)
        if left is None or right is None:
            raise FileNotFoundError(f"corner cache {cache.folder}: pair {name} is missing")
        detections.append(PairDetection(name, left, right))
    return DetectionRun(detections, 0, 2 * len(detections))
