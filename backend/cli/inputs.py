"""What the calibration commands read: pairs folders and their chessboard detections."""

from __future__ import annotations

from typing import Any

from backend.cli.errors import CliError


def pair_listing(folder: str) -> Any:
    """The matched pairs of a pairs folder (``hw.cameras.pairs.scan_pairs``), or a CliError."""
    from hw.cameras.pairs import scan_pairs

    try:
        listing = scan_pairs(folder)
    except (FileNotFoundError, NotADirectoryError) as exc:
        raise CliError(str(exc)) from exc
    if listing.unmatched:
        names = ", ".join(str(p.relative_to(folder)) for p in listing.unmatched[:5])
        more = f" and {len(listing.unmatched) - 5} more" if len(listing.unmatched) > 5 else ""
        raise CliError(f"{folder}: images without a partner of the same name: {names}{more}")
    if not listing.pairs:
        raise CliError(f"{folder}: no image pairs (left/NAME + right/NAME, or leftNN + rightNN)")
    return listing.pairs


def detect(folder: str, pairs: Any, board: Any, *, window: int, cache_dir: str | None) -> Any:
    """Chessboard detections of ``pairs`` (``detect_folder``), or a CliError."""
    from backend.calibration import CornerCache, DetectionError, DetectionSettings, detect_folder

    cache = CornerCache(cache_dir) if cache_dir else None
    try:
        return detect_folder(
            folder, pairs, board, settings=DetectionSettings(subpix_window=window), cache=cache
        )
    except DetectionError as exc:
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"corner cache {cache_dir}: {exc.strerror or exc}") from exc
