"""``vergecal calibrate stereo``: chessboard stereo calibration (thin shell over
``backend.calibration``). Arguments are parsed before numpy and OpenCV are imported.
"""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path
from typing import Any

from backend.cli import calibrate_curve, calibrate_underwater
from backend.cli.errors import CliError, board_size, square_size, subpix_window
from backend.cli.inputs import detect, pair_listing
from backend.cli.outputs import emit, run_record


def add_parser(commands: Any) -> None:
    """Add ``calibrate`` and its sub-commands to the top-level sub-parser action ``commands``."""
    calibrate = commands.add_parser(
        "calibrate",
        help="calibrate the rig: chessboard stereo, verged model, underwater, distance curve",
    )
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
        "--medium",
        choices=["air", "water"],
        default="air",
        help="what the views were taken in (default air)",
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
    stereo.add_argument(
        "--fix-k3",
        action="store_true",
        help="hold the third radial distortion term at 0 (few views, or none near the corners)",
    )
    stereo.set_defaults(run=run_stereo)
    _add_verged(actions)
    calibrate_curve.add_parser(actions)
    calibrate_underwater.add_parser(actions)


def _add_verged(actions: Any) -> None:
    verged = actions.add_parser(
        "verged",
        help="fit the quadratic verged-extrinsics model, or predict a calibration from it",
        description="Fit: --intrinsics CALIB.json --position STEPS=DIR (3 or more) --board "
        "--square. Predict: --model MODEL.json --predict STEPS.",
    )
    # "-3=DIR" is a value, not an option (argparse only takes "-3" for a negative number)
    verged._negative_number_matcher = re.compile(r"^-\d+(=.*)?$|^-\d*\.\d+$")
    verged.add_argument(
        "--intrinsics", metavar="CALIB.json", help="stereo calibration whose intrinsics are kept"
    )
    verged.add_argument(
        "--position",
        action="append",
        default=[],
        metavar="STEPS=DIR",
        help="verge position (steps) and its chessboard pairs folder; repeat, 3 or more",
    )
    verged.add_argument(
        "--board", help="inner corners COLSxROWS, e.g. 9x6 (default: the intrinsics' board)"
    )
    verged.add_argument("--square", type=float, help="square size, metres (with --board)")
    verged.add_argument("--window", type=int, default=5, help="cornerSubPix window (default 5)")
    verged.add_argument("--cache", help="corner cache folder")
    verged.add_argument("--model", metavar="MODEL.json", help="a verged model to predict from")
    verged.add_argument("--predict", type=float, metavar="STEPS", help="verge position to predict")
    verged.add_argument(
        "--allow-extrapolation",
        action="store_true",
        help="predict outside the calibrated positions (the result says it was extrapolated)",
    )
    verged.add_argument("--out", help="write the model (or predicted calibration) JSON here")
    verged.add_argument("--json", action="store_true", help="print the result as one JSON object")
    verged.set_defaults(run=run_verged)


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
    square_size(args.square)
    subpix_window(args.window)
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise CliError(f"--out: no such folder {Path(args.out).resolve().parent}")

    pairs = pair_listing(args.dir)
    air = _read_calibration(args.air) if args.air else None

    from backend.calibration import (
        CalibrationError,
        ChessBoard,
        SolveSettings,
        calibrate_stereo,
        water_air_focal_ratio,
    )

    board = ChessBoard(cols, rows, args.square)
    run = detect(args.dir, pairs, board, window=args.window, cache_dir=args.cache)
    provenance = {
        "input_folder": str(Path(args.dir).resolve()),
        "image_sha256": {p.name: [p.left.image_sha256, p.right.image_sha256] for p in run.pairs},
        "detection": {"subpix_window": args.window, "cache": args.cache},
        **run_record(),
    }
    try:
        result = calibrate_stereo(
            run.pairs,
            board,
            medium=args.medium,
            settings=SolveSettings.for_views(
                fix_k3=args.fix_k3, reject_outliers=not args.no_reject
            ),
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
    if emit(args, result.to_json(), result.to_dict()):
        from backend.calibration.quality import stereo_warnings

        _print_summary(result, args.out)
        for line in stereo_warnings(result.to_dict(), run.pairs, board, active_baseline_m=None):
            print(f"warning: {line}")
    return 0


def _print_summary(result: Any, out: str | None) -> None:
    rejected = ", ".join(f"{r.name} ({r.rms_px:.2f} px)" for r in result.rejections) or "none"
    print(
        f"{result.medium}: {len(result.views_used)} views, stereo RMS {result.rms_px:.3f} px "
        f"(left {result.left.rms_px:.3f}, right {result.right.rms_px:.3f}), baseline "
        f"{result.baseline:.4f} m, epipolar RMS {result.epipolar_rms_px:.3f} px "
        f"(mean |dy| {result.epipolar_mean_abs_px:.3f}); rejected: {rejected}"
    )
    held = result.provenance.get("solve", {}).get("fixed_intrinsics", [])
    if held:
        print(f"held at 0 (not fitted): {', '.join(held)}")
    if result.views_without_board:
        print(f"board not found in both images of: {', '.join(result.views_without_board)}")
    for side, cov in result.coverage.items():
        low = f" (too little spread in {', '.join(cov.low)}: add such poses)" if cov.low else ""
        print(
            f"coverage {side}: x {cov.x:.2f} y {cov.y:.2f} size {cov.size:.2f} "
            f"skew {cov.skew:.2f}{low}"
        )
    errors = ", ".join(
        f"{r.distance:g} m: {1000 * r.sigma:.3g} mm ({r.percent:.2f} %)"
        for r in result.uncertainty.range_error
    )
    print(f"expected range error (1 sigma): {errors}")
    if result.water_air_focal_ratio is not None:
        print(f"water/air focal ratio {result.water_air_focal_ratio:.4f}")
    if out:
        print(f"wrote {out}")


def _positions(values: list[str]) -> list[tuple[int, str]]:
    """``STEPS=DIR`` arguments -> (steps, folder), at least 3 distinct positions."""
    from backend.calibration.verged import MIN_POSITIONS

    out: list[tuple[int, str]] = []
    for value in values:
        steps, sep, folder = value.partition("=")
        try:
            n = int(steps)
        except ValueError:
            n = None
        if not sep or not folder or n is None:
            raise CliError(f"--position must be STEPS=DIR with integer STEPS, got {value!r}")
        if any(n == s for s, _ in out):
            raise CliError(f"--position: verge position {n} given more than once")
        out.append((n, folder))
    if len(out) < MIN_POSITIONS:
        raise CliError(
            f"need --position at {MIN_POSITIONS} or more verge positions, got {len(out)}"
        )
    return out


def run_verged(args: argparse.Namespace) -> int:
    """Fit the verged model (``--position``...) or predict a calibration (``--model``)."""
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise CliError(f"--out: no such folder {Path(args.out).resolve().parent}")
    if args.model is not None:
        if args.position or args.intrinsics:
            raise CliError("--model predicts; it does not take --position or --intrinsics")
        if args.predict is None:
            raise CliError("--model needs --predict STEPS")
        return _predict_verged(args)
    if args.predict is not None:
        raise CliError("--predict needs --model MODEL.json")
    if args.intrinsics is None:
        raise CliError("fitting needs --intrinsics CALIB.json (or --model to predict)")
    if (args.board is None) != (args.square is None):
        raise CliError("give --board and --square together (or neither: the intrinsics' board)")
    return _fit_verged(args)


def _fit_verged(args: argparse.Namespace) -> int:
    positions = _positions(args.position)
    if args.board is not None:
        cols, rows = board_size(args.board)
        square_size(args.square)
    subpix_window(args.window)
    intrinsics = _read_calibration(args.intrinsics)
    listings = [(steps, folder, pair_listing(folder)) for steps, folder in positions]

    from backend.calibration import CalibrationError, ChessBoard, calibrate_stereo
    from backend.calibration.verged import VergedError, fit_verged

    board = intrinsics.board if args.board is None else ChessBoard(cols, rows, args.square)
    calibrations = []
    for steps, folder, pairs in listings:
        run = detect(folder, pairs, board, window=args.window, cache_dir=args.cache)
        sizes = {p.left.image_size for p in run.pairs if p.usable}
        if sizes and sizes != {intrinsics.image_size}:
            raise CliError(
                f"{folder}: images of {sorted(sizes)[0]} but --intrinsics is for "
                f"{tuple(intrinsics.image_size)}"
            )
        try:
            calib = calibrate_stereo(
                run.pairs,
                board,
                medium=intrinsics.medium,
                intrinsics=(intrinsics.left, intrinsics.right),
            )
        except CalibrationError as exc:
            raise CliError(f"position {steps} ({folder}): {exc}") from exc
        calibrations.append((steps, calib))
    provenance = {
        "intrinsics": str(Path(args.intrinsics).resolve()),
        "positions": [
            {
                "verge_steps": steps,
                "input_folder": str(Path(folder).resolve()),
                "views_used": len(c.views_used),
                "views_rejected": list(c.views_rejected),
                "rms_px": c.rms_px,
            }
            for (steps, folder), (_, c) in zip(positions, calibrations, strict=True)
        ],
        "detection": {"subpix_window": args.window, "cache": args.cache},
        **run_record(),
    }
    try:
        model = fit_verged(calibrations, provenance=provenance)
    except VergedError as exc:
        raise CliError(str(exc)) from exc
    if emit(args, model.to_json(), model.to_dict()):
        _print_model(model, args.out)
    return 0


def _print_model(model: Any, out: str | None) -> None:
    data = model.to_dict()
    rms = data["fit_residual_rms"]
    print(
        f"verged model over positions {list(model.positions)}: fit residual RMS "
        + ", ".join(f"{k} {v:.3f}" for k, v in rms.items())
    )
    for fold in data["cross_validation"]:
        ranges = ", ".join(
            f"{r['distance_m']:g} m {r['percent']:.1f}%" for r in fold["range_error"]
        )
        flag = " (extrapolated)" if fold["extrapolated"] else ""
        print(
            f"left out {fold['verge_steps']}{flag}: yaw {fold['yaw_deg']:+.3f} deg, pitch "
            f"{fold['pitch_deg']:+.3f}, roll {fold['roll_deg']:+.3f}, baseline "
            f"{fold['baseline_mm']:+.2f} mm; range error {ranges}"
        )
    if out:
        print(f"wrote {out}")


def _predict_verged(args: argparse.Namespace) -> int:
    from backend.calibration.verged import VergedError, VergedModel, predicted_calibration

    try:
        model = VergedModel.from_json(Path(args.model).read_text(encoding="utf-8"))
    except OSError as exc:
        raise CliError(f"cannot read {args.model}: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise CliError(f"{args.model}: {exc}") from exc
    if not math.isfinite(args.predict):
        raise CliError(f"--predict must be a finite number of steps, got {args.predict}")
    try:
        data = predicted_calibration(
            model,
            args.predict,
            allow_extrapolation=args.allow_extrapolation,
            provenance={"verged_model": str(Path(args.model).resolve()), **run_record()},
        )
    except VergedError as exc:
        raise CliError(f"{exc}; pass --allow-extrapolation to predict there anyway") from exc
    text = json.dumps(data, indent=2, allow_nan=False)
    if not emit(args, text, data):
        return 0
    print(
        f"{data['provenance']['method']}: baseline {data['baseline_m']:.4f}, "
        f"T {[round(v, 5) for v in data['T']]}"
    )
    if args.out:
        print(f"wrote {args.out}")
    return 0
