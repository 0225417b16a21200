"""``vergecal calibrate underwater``: an in-air calibration made fit for water (thin shell over
``backend.calibration.underwater`` and ``backend.calibration.refractive``).

``scale`` needs only the air calibration; ``maris`` needs pipe pairs (``--pairs DIR`` with
``left/``, ``right/`` and, optionally, per-pair label images ``masks/NAME.png``, or one ``--mask``
for every pair); ``refractive`` needs in-water chessboard pairs. The output is a stereo
calibration file (``medium: "water"``) that ``vergecal measure`` reads.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from backend.cli.errors import CliError, board_size, square_size, subpix_window
from backend.cli.inputs import detect, pair_listing
from backend.cli.outputs import emit, run_record

METHODS = ("scale", "maris", "refractive")


def add_parser(actions: Any) -> None:
    """Add ``underwater`` to the ``calibrate`` sub-parsers ``actions``."""
    underwater = actions.add_parser(
        "underwater",
        help="make an in-air calibration fit for water: scale, maris or refractive (flat port)",
        description="scale: focal length x n_water. maris: scale, then the dK1, dK2 distortion "
        "correction that makes straight pipes straight (--pairs: pipe pairs, masks/NAME.png or "
        "--mask). refractive: exact rays through the flat ports, the port distance fitted from "
        "in-water chessboard pairs (--pairs, --board, --square).",
    )
    underwater.add_argument(
        "--air", required=True, metavar="CALIB.json", help="the in-air stereo calibration"
    )
    underwater.add_argument("--method", required=True, choices=METHODS, help="how")
    underwater.add_argument("--pairs", metavar="DIR", help="pairs folder (maris, refractive)")
    underwater.add_argument(
        "--mask", metavar="MASK.png", help="maris: label image of the left view for every pair"
    )
    underwater.add_argument(
        "--n-water", type=float, default=1.333, help="refractive index of the water (1.333)"
    )
    underwater.add_argument("--out", help="write the water calibration JSON here (atomically)")
    underwater.add_argument("--json", action="store_true", help="print the result as JSON")
    maris = underwater.add_argument_group("maris")
    maris.add_argument(
        "--search", choices=["fast", "exhaustive"], default="fast", help="grid search (fast)"
    )
    maris.add_argument(
        "--dk-max", type=float, default=0.3, help="upper end of the dK1, dK2 search (0.3)"
    )
    maris.add_argument("--dk-step", type=float, default=0.006, help="grid step (0.006)")
    maris.add_argument(
        "--range", metavar="MIN,MAX", default="1,6", help="working depths of the pipes, m (1,6)"
    )
    refractive = underwater.add_argument_group("refractive")
    refractive.add_argument("--board", help="inner corners COLSxROWS (default: the air board)")
    refractive.add_argument("--square", type=float, help="square size, metres (with --board)")
    refractive.add_argument(
        "--port-thickness", type=float, default=0.008, help="glass thickness, m (0.008)"
    )
    refractive.add_argument(
        "--n-glass", type=float, default=1.49, help="refractive index of the glass (1.49)"
    )
    refractive.add_argument(
        "--port-distance",
        type=float,
        default=0.03,
        help="start value of the port distance, m (0.03)",
    )
    refractive.add_argument(
        "--port-from",
        metavar="CALIB.json",
        help="take the ports of this refractive calibration instead of fitting them (no --pairs): "
        "for another verge position of the same cameras, e.g. a verged model's prediction",
    )
    refractive.add_argument("--window", type=int, default=5, help="cornerSubPix window (5)")
    refractive.add_argument("--cache", help="corner cache folder")
    underwater.set_defaults(run=run_underwater)


def run_underwater(args: argparse.Namespace) -> int:
    """Check the arguments, run the method, report and (with ``--out``) write the calibration."""
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise CliError(f"--out: no such folder {Path(args.out).resolve().parent}")
    if not 1.0 < args.n_water < 2.0:
        raise CliError(f"--n-water must be in (1, 2), got {args.n_water}")
    if args.method == "scale" and (args.pairs or args.mask):
        raise CliError("--method scale takes no --pairs or --mask")
    if args.port_from and (args.method != "refractive" or args.pairs):
        raise CliError("--port-from is for --method refractive, instead of --pairs")
    ignored = _options_ignored(args)
    if ignored:
        raise CliError(
            f"{', '.join(ignored)} {'does' if len(ignored) == 1 else 'do'} not apply to "
            f"--method {args.method}{' with --port-from' if args.port_from else ''}"
        )
    if args.method != "scale" and not (args.pairs or args.port_from):
        raise CliError(f"--method {args.method} needs --pairs DIR")
    if args.method != "maris" and args.mask:
        raise CliError("--mask is for --method maris")
    air, board = _read_air(args.air)

    from backend.calibration.underwater import scale_to_water

    if args.method == "scale":
        model = scale_to_water(air, n_water=args.n_water)  # n_water checked above
        details: dict[str, Any] = {"method": "scale", "n_water": args.n_water}
    elif args.method == "maris":
        model, details = _maris(args, air)
    else:
        model, details = _refractive(args, air, board)

    from backend.stereo import rectification, stereo_model_to_dict

    # maris logs its own warning when the minimum lies on the search range's edge
    data = {
        **stereo_model_to_dict(model),
        "underwater": details,
        "provenance": {
            "air_calibration": str(Path(args.air).resolve()),
            **({"pairs_folder": str(Path(args.pairs).resolve())} if args.pairs else {}),
            **run_record(),
        },
    }
    if emit(args, json.dumps(data, indent=2, allow_nan=False), data):
        rect = rectification(model)
        print(
            f"{args.method}: water calibration, {model.image_size[0]}x{model.image_size[1]}, "
            f"rectified focal {rect.focal_px:.1f} px, baseline {rect.baseline_m:.4f} m"
        )
        for line in _summary(details):
            print(line)
        if args.out:
            print(f"wrote {args.out}")
    return 0


MARIS_OPTIONS = {"search": "fast", "dk_max": 0.3, "dk_step": 0.006, "range": "1,6"}
REFRACTIVE_OPTIONS = {
    "board": None,
    "square": None,
    "port_thickness": 0.008,
    "n_glass": 1.49,
    "port_distance": 0.03,
    "window": 5,
    "cache": None,
}


def _options_ignored(args: argparse.Namespace) -> list[str]:
    """The method-specific options given a non-default value that the chosen method would ignore."""
    unused = dict(MARIS_OPTIONS) if args.method != "maris" else {}
    if args.method != "refractive" or args.port_from:
        unused.update(REFRACTIVE_OPTIONS)
    if args.port_from:
        unused["n_water"] = 1.333  # the ports carry their own water index
    return [
        "--" + name.replace("_", "-")
        for name, default in unused.items()
        if getattr(args, name) != default
    ]


def _read_air(path: str) -> tuple[Any, Any]:
    """The in-air pinhole model of ``--air`` and its chessboard (None if the file has none)."""
    from backend.calibration import ChessBoard
    from backend.stereo import CalibrationFileError, load_stereo_calibration

    try:
        model = load_stereo_calibration(path)
    except CalibrationFileError as exc:
        raise CliError(f"--air: {exc}") from exc
    if model.medium != "air" or model.refractive:
        raise CliError(f"--air: {path} is a {model.medium} calibration; give an in-air one")
    board = None
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    spec = data.get("board") if isinstance(data, dict) else None
    if isinstance(spec, dict):
        try:
            board = ChessBoard(int(spec["cols"]), int(spec["rows"]), float(spec["square_m"]))
        except (KeyError, TypeError, ValueError):
            board = None
    return model, board


def _maris(args: argparse.Namespace, air: Any) -> tuple[Any, dict[str, Any]]:
    from backend.calibration.underwater import (
        MarisSettings,
        UnderwaterError,
        refine_maris,
        scale_to_water,
    )

    low, high = _range(args.range)
    try:
        settings = MarisSettings(
            dk1_range=(0.0, args.dk_max),
            dk2_range=(0.0, args.dk_max),
            step=args.dk_step,
            search=args.search,
            range_m=(low, high),
        )
    except UnderwaterError as exc:
        raise CliError(str(exc)) from exc
    pairs = _pipe_pairs(args.pairs, args.mask, air.image_size)
    try:
        result = refine_maris(scale_to_water(air, n_water=args.n_water), pairs, settings=settings)
    except UnderwaterError as exc:
        raise CliError(f"{args.pairs}: {exc}") from exc
    details = result.to_dict()
    details.pop("model", None)
    details["n_water"] = args.n_water
    return result.model, details


def _range(text: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"--range must be MIN,MAX in metres, got {text!r}") from None
    if not 0 < low < high:
        raise CliError(f"--range must be 0 < MIN < MAX, got {text!r}")
    return low, high


def _pipe_pairs(folder: str, mask: str | None, size: tuple[int, int]) -> list[Any]:
    """(left, right, labels) per pair: labels from ``--mask``, ``masks/NAME.png`` or None."""
    import cv2

    listing = pair_listing(folder)
    shared = _image(Path(mask), cv2.IMREAD_UNCHANGED, size, "--mask") if mask else None
    pairs = []
    for name, left_path, right_path in listing:
        left = _image(left_path, cv2.IMREAD_COLOR, size, "image")
        right = _image(right_path, cv2.IMREAD_COLOR, size, "image")
        labels = shared
        own = Path(folder) / "masks" / f"{name}.png"
        if labels is None and own.is_file():
            labels = _image(own, cv2.IMREAD_UNCHANGED, size, "mask")
        pairs.append((left, right, labels))
    return pairs


def _image(path: Path, flags: int, size: tuple[int, int], what: str) -> Any:
    import cv2

    image = cv2.imread(str(path), flags)
    if image is None:
        raise CliError(f"cannot read {what} {path} (missing, not an image, or corrupt)")
    if image.shape[1] != size[0] or image.shape[0] != size[1]:
        raise CliError(
            f"{what} {path} is {image.shape[1]}x{image.shape[0]}, the calibration is "
            f"{size[0]}x{size[1]}"
        )
    if what in ("mask", "--mask") and image.ndim != 2:
        raise CliError(f"{what} {path} must be a single-channel label image (0 = ignore)")
    return image


def _refractive(args: argparse.Namespace, air: Any, board: Any) -> tuple[Any, dict[str, Any]]:
    from backend.calibration import ChessBoard
    from backend.calibration.refractive import RefractiveError, calibrate_refractive, with_ports
    from backend.stereo import CalibrationFileError, FlatPort, load_stereo_calibration

    if args.port_from:
        try:
            model = with_ports(air, load_stereo_calibration(args.port_from))
        except CalibrationFileError as exc:
            raise CliError(f"--port-from: {exc}") from exc
        except RefractiveError as exc:
            raise CliError(f"--port-from {args.port_from}: {exc}") from exc
        return model, {
            "method": "refractive",
            "ports_from": str(Path(args.port_from).resolve()),
            "n_water": model.left.port.n_water if model.left.port else None,
        }

    if (args.board is None) != (args.square is None):
        raise CliError("give --board and --square together (or neither: the air board)")
    if args.board is not None:
        cols, rows = board_size(args.board)
        square_size(args.square)
        board = ChessBoard(cols, rows, args.square)
    if board is None:
        raise CliError(f"{args.air} names no chessboard: give --board and --square")
    if not 0 < args.port_thickness < 0.2 or not 1.0 <= args.n_glass < 4.0:
        raise CliError("--port-thickness must be in (0, 0.2) m and --n-glass in [1, 4)")
    if not 0 <= args.port_distance < 0.3:
        raise CliError(f"--port-distance must be in [0, 0.3) m, got {args.port_distance}")
    subpix_window(args.window)
    port = FlatPort(args.port_distance, args.port_thickness, args.n_glass, args.n_water)
    pairs = pair_listing(args.pairs)
    run = detect(args.pairs, pairs, board, window=args.window, cache_dir=args.cache)
    try:
        result = calibrate_refractive(air, run.pairs, board, port=port)
    except RefractiveError as exc:
        raise CliError(f"{args.pairs}: {exc}") from exc
    details = {
        "method": "refractive",
        "board": board.to_dict(),
        "port": {"thickness_m": port.thickness_m, "n_glass": port.n_glass},
        "n_water": args.n_water,
        **result.to_dict(),
    }
    return result.model, details


def _summary(details: dict[str, Any]) -> list[str]:
    """Human lines about the method's result."""
    method = details["method"]
    if method == "scale":
        return [f"focal lengths x {details['n_water']} (n_water), distortion kept"]
    if method == "maris":
        return [
            f"dK1 {details['dk1']:+.4f}, dK2 {details['dk2']:+.4f} ({details['refinement']}); "
            f"J {1000 * details['j_best_m']:.2f} mm (at 0, 0: {1000 * details['j_zero_m']:.2f} "
            f"mm); {details['evaluations']} of the grid's cells evaluated, "
            f"{details['pair_count']} pairs"
        ]
    if "ports_from" in details:
        return [f"ports taken from {details['ports_from']}"]
    lines = []
    for side in ("left", "right"):
        fit = details[side]
        pinhole = fit["pinhole_rms_px"]
        lines.append(
            f"{side} port distance {1000 * fit['distance_m']:.2f} +- "
            f"{1000 * fit['distance_sigma_m']:.2f} mm, reprojection {fit['rms_px']:.3f} px "
            f"(paraxial pinhole {'n/a' if pinhole is None else f'{pinhole:.3f}'} px)"
        )
    lines.append(
        f"{len(details['views_used'])} views; in-air extrinsics vs water views: "
        f"{details['stereo_residual_mm']:.2f} mm, {details['stereo_residual_deg']:.3f} deg"
    )
    return lines
