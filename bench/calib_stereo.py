"""Benchmark: chessboard stereo calibration of 30 pairs at 1292x964, detection included.

vergecal's pipeline (``detect_pairs`` + ``calibrate_stereo``: threaded detection with a fast check,
outlier rejection, rectification, coverage, uncertainty) against a plain-OpenCV baseline on the
same images, measured in the same run (findChessboardCorners + cornerSubPix one image after the
other, calibrateCamera x2, stereoCalibrate with fixed intrinsics), then the re-solve from the
corner cache. The pairs are simulated chessboard views (``hw.sim.capture``, full size, one sample
per pixel to keep the set-up short) rendered once into a temporary folder.

    .venv/bin/python bench/calib_stereo.py [--pairs 30] [--dir DIR] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from backend.calibration import (
    ChessBoard,
    CornerCache,
    cached_folder,
    calibrate_stereo,
    detect_folder,
)
from hw.cameras import find_pairs
from hw.sim import capture

BOARD = ChessBoard(9, 6, 0.034)


def plain_opencv(pairs: list[tuple[str, Path, Path]]) -> tuple[float, float]:
    """The reference procedure, one image after the other; returns (stereo RMS, baseline)."""
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.001)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    obj, left, right = [], [], []
    size = (0, 0)
    for _, lp, rp in pairs:
        found = []
        for path in (lp, rp):
            gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            size = (gray.shape[1], gray.shape[0])
            ok, corners = cv2.findChessboardCorners(gray, BOARD.pattern_size, flags=flags)
            if ok:
                corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
            found.append(corners if ok else None)
        if found[0] is not None and found[1] is not None:
            obj.append(BOARD.object_points())
            left.append(found[0])
            right.append(found[1])
    _, K1, d1, _, _ = cv2.calibrateCamera(obj, left, size, np.eye(3), np.zeros(5))
    _, K2, d2, _, _ = cv2.calibrateCamera(obj, right, size, np.eye(3), np.zeros(5))
    result = cv2.stereoCalibrate(
        obj, left, right, K1, d1, K2, d2, size, flags=cv2.CALIB_FIX_INTRINSIC
    )
    return float(result[0]), float(np.linalg.norm(result[6]))


def best_of(repeat: int, fn):  # type: ignore[no-untyped-def]
    """(fastest wall time in seconds, last result) over ``repeat`` runs."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("--dir", help="use (or render once into) this pairs folder")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each, best time counts")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.dir or Path(tmp) / "pairs")
        if not (folder / "truth.json").is_file():
            start = time.perf_counter()
            capture(folder, pairs=args.pairs, medium="air", seed=7, supersample=1)
            print(f"rendered {args.pairs} pairs in {time.perf_counter() - start:.1f} s")
        pairs = find_pairs(folder)
        gray = cv2.imread(str(pairs[0][1]), cv2.IMREAD_GRAYSCALE)
        print(
            f"{len(pairs)} pairs at {gray.shape[1]}x{gray.shape[0]}, {cv2.getNumThreads()} "
            "OpenCV threads"
        )

        t_plain, (rms_plain, b_plain) = best_of(args.repeat, lambda: plain_opencv(pairs))

        def ours(cache_dir: Path | None = None):  # type: ignore[no-untyped-def]
            cache = CornerCache(cache_dir) if cache_dir else None
            run = detect_folder(folder, pairs, BOARD, cache=cache)
            return calibrate_stereo(run.pairs, BOARD)

        t_ours, calib = best_of(args.repeat, ours)
        cache_dir = Path(tmp) / "cache"
        ours(cache_dir)  # fill the cache
        t_hashed, _ = best_of(args.repeat, lambda: ours(cache_dir))
        t_cached, cached = best_of(
            args.repeat,
            lambda: calibrate_stereo(
                cached_folder(folder, BOARD, CornerCache(cache_dir)).pairs, BOARD
            ),
        )
        print(
            f"plain OpenCV      {t_plain:7.2f} s  stereo RMS {rms_plain:.4f} px, "
            f"baseline {b_plain:.5f} m"
        )
        print(
            f"vergecal          {t_ours:7.2f} s  stereo RMS {calib.rms_px:.4f} px, "
            f"baseline {calib.baseline:.5f} m, rejected {list(calib.views_rejected)}"
        )
        print(f"ratio plain / vergecal: {t_plain / t_ours:.2f}x")
        print(f"re-solve, cache by image hash (reads the files, decodes none): {t_hashed:.2f} s")
        print(
            f"re-solve from the cache manifest (opens no image):            {t_cached:.2f} s "
            f"(RMS {cached.rms_px:.4f} px)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
