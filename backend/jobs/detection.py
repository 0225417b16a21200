"""Chessboard detection inside a job: pair by pair into a corner cache, with progress per pair.

The same code and settings as the CLI's (``detect_pairs``, ``DetectionSettings`` with the
cornerSubPix window), one pair at a time so that the job's stage says how far it is.
"""

from __future__ import annotations

from pathlib import Path

from backend.calibration import CornerCache, DetectionSettings, PairDetection, detect_pairs
from backend.calibration.board import ChessBoard
from backend.jobs.inputs import JobError, Progress
from hw.cameras.pairs import scan_pairs


def detect_folder_pairs(
    folder: Path,
    board: ChessBoard,
    *,
    cache_dir: Path,
    subpix_window: int,
    progress: Progress,
    span: tuple[float, float],
    label: str = "",
) -> list[PairDetection]:
    """Detect the board in every pair of a pairs folder, caching the corners in ``cache_dir``.

    Args:
        folder: the pairs folder.
        board: the chessboard.
        cache_dir: the corner cache folder (``corners/<image sha256>-<settings key>.json``).
        subpix_window: ``cornerSubPix`` half window, pixels.
        progress: the job's progress.
        span: (start, end) fractions of the whole job this detection covers.
        label: put before the stage's ``detect K/N`` (``"S=-2 "``).

    Returns:
        One detection per pair, in the folder's order.

    Raises:
        JobError: the folder holds no pairs.
        DetectionError: an unreadable image (the engine's message).
    """
    pairs = scan_pairs(folder).pairs
    if not pairs:
        raise JobError(f"{label.strip() or 'the dataset'}: no image pairs")
    settings = DetectionSettings(subpix_window=subpix_window)
    cache = CornerCache(cache_dir)
    start, end = span
    detections: list[PairDetection] = []
    for k, pair in enumerate(pairs):
        progress(f"{label}detect {k + 1}/{len(pairs)}", start + (end - start) * k / len(pairs))
        detections.extend(detect_pairs([pair], board, settings=settings, cache=cache).pairs)
    return detections


def corner_files(cache_dir: Path, *, under: str = "corners/") -> dict[str, Path]:
    """The corner cache's files for a dataset: ``corners/<image sha256>-<settings key>.json``."""
    return {f"{under}{p.name}": p for p in sorted(cache_dir.glob("*.json"))}
