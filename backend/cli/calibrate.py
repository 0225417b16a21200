"""``vergecal calibrate stereo``: chessboard stereo calibration (thin shell over
``backend.calibration``). Arguments are parsed before numpy and OpenCV are imported.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

from backend.cli.errors import CliError, board_size


def add_parser(commands: Any) -> None:
    """Add ``calibrate`` and its sub-commands to the top-level sub-parser action ``commands``."""
    calibrate = commands.add_parser("calibrate", help="calibrate the rig from chessboard views")
    actions = calibrate.add_subparsers(dest="calibrate_command", metavar="CALIBRATE_COMMAND")
    actions.required = True
    stereo = actions.add_parser(
        "stereo", help="intrinsics, extrinsics, rectification and metrics from chessboard pairs"
    )
    stereo.add_argument(
        "dir", metavar="DIR", help="pairs folder (left/ + right/, or leftNN/rightNN)"
    )
    stereo.add_argument("--board", required=True, help="inner corners COLSxROWS, e.g. 9x6")
    stereo.add_argument(
        "--square", type=float, required=True, help="square size, metres (every output length)"
    )
    stereo.add_argument(
        "--medium", choices=["air", "water"], default="air", help="what the views were taken in"
    )
    stereo.add_argument("--out", help="write the calibration JSON file here (atomically)")
    stereo.add_argument("--json", action="store_true", help="print the result as one JSON object")
    stereo.add_argument("--cache", help="corner cache folder (detect once, solve many times)")
    stereo.add_argument(
        "--window", type=int, default=5, help="cornerSubPix window (half side, px; default 5)"
    )
    stereo.add_argument(
        "--air", metavar="CALIB.json", help="an air calibration of the same rig: report water/air"
    )
    stereo.add_argument(
        "--no-reject", action="store_true", help="keep every view (no automatic outlier rejection)"
    )
    stereo.set_defaults(run=run_stereo)


def _code_version() -> str:
    """The installed vergecal version plus the git commit of the checkout, if there is one."""
    try:
        version = metadata.version("vergecal")
    except metadata.PackageNotFoundError:
        version = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{commit}"


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _read_calibration(path: str) -> Any:
    from backend.calibration import StereoCalibration

    try:
        return StereoCalibration.from_json(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise CliError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise CliError(f"{path}: {exc}") from exc


def run_stereo(args: argparse.Namespace) -> int:
    """Detect, solve, report and (with ``--out``) write a stereo calibration."""
    cols, rows = board_size(args.board)
    if not args.square > 0:
        raise CliError(f"--square must be a positive length in metres, got {args.square}")
    if args.window < 1:
        raise CliError(f"--window must be at least 1, got {args.window}")
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise CliError(f"--out: no such folder {Path(args.out).resolve().parent}")

    from hw.cameras.pairs import scan_pairs

    try:
        listing = scan_pairs(args.dir)
    except (FileNotFoundError, NotADirectoryError) as exc:
        raise CliError(str(exc)) from exc
    if listing.unmatched:
        names = ", ".join(str(p.relative_to(args.dir)) for p in listing.unmatched[:5])
        more = f" and {len(listing.unmatched) - 5} more" if len(listing.unmatched) > 5 else ""
        raise CliError(f"{args.dir}: images without a partner of the same name: {names}{more}")
    if not listing.pairs:
        raise CliError(f"{args.dir}: no image pairs (left/NAME + right/NAME, or leftNN + rightNN)")
    air = _read_calibration(args.air) if args.air else None

    from backend.calibration import (
        CalibrationError,
        ChessBoard,
        CornerCache,
        DetectionError,
        DetectionSettings,
        SolveSettings,
        calibrate_stereo,
        detect_folder,
        water_air_focal_ratio,
    )

    board = ChessBoard(cols, rows, args.square)
    cache = CornerCache(args.cache) if args.cache else None
    try:
        run = detect_folder(
            args.dir,
            listing.pairs,
            board,
            settings=DetectionSettings(subpix_window=args.window),
            cache=cache,
        )
    except DetectionError as exc:
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"corner cache {args.cache}: {exc.strerror or exc}") from exc
    provenance = {
        "input_folder": str(Path(args.dir).resolve()),
        "image_sha256": {p.name: [p.left.image_sha256, p.right.image_sha256] for p in run.pairs},
        "detection": {"subpix_window": args.window, "cache": args.cache},
        "code_version": _code_version(),
        "argv": ["vergecal", *sys.argv[1:]],
        "created_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    try:
        result = calibrate_stereo(
            run.pairs,
            board,
            medium=args.medium,
            settings=SolveSettings(reject_outliers=not args.no_reject),
            provenance=provenance,
        )
        if air is not None:
            import dataclasses

            ratio = water_air_focal_ratio(result, air)
            result = dataclasses.replace(result, water_air_focal_ratio=ratio.mean)
    except CalibrationError as exc:
        raise CliError(f"{args.dir}: {exc}") from exc
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    if args.out:
        _write_atomic(Path(args.out), result.to_json() + "\n")
    if args.json:
        print(json.dumps(result.to_dict(), allow_nan=False))
        return 0
    _print_summary(result, args.out)
    return 0


def _print_summary(result: Any, out: str | None) -> None:
    rejected = ", ".join(f"{r.name} ({r.rms_px:.2f} px)" for r in result.rejections) or "none"
    print(
        f"{result.medium}: {len(result.views_used)} views, stereo RMS {result.rms_px:.3f} px "
        f"(left {result.left.rms_px:.3f}, right {result.right.rms_px:.3f}), baseline "
        f"{result.baseline:.4f}, epipolar RMS {result.epipolar_rms_px:.3f} px "
        f"(mean |dy| {result.epipolar_mean_abs_px:.3f}); rejected: {rejected}"
    )
    if result.views_without_board:
        print(f"board not found in both images of: {', '.join(result.views_without_board)}")
    for side, cov in result.coverage.items():
        low = f" (low: {', '.join(cov.low)})" if cov.low else ""
        print(
            f"coverage {side}: x {cov.x:.2f} y {cov.y:.2f} size {cov.size:.2f} "
            f"skew {cov.skew:.2f}{low}"
        )
    errors = ", ".join(
        f"{r.distance:g}: {r.sigma:.3g} ({r.percent:.2f}%)" for r in result.uncertainty.range_error
    )
    print(f"expected range error (1 sigma) at distance: {errors}")
    if result.water_air_focal_ratio is not None:
        print(f"water/air focal ratio {result.water_air_focal_ratio:.4f}")
    if out:
        print(f"wrote {out}")
