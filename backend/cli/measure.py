"""``vergecal measure``: range to a pixel of a raw stereo pair (thin shell over ``backend.stereo``).

Arguments are parsed and checked before numpy and OpenCV are imported, so ``--help`` and argument
errors answer at once.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from backend.cli.errors import CliError

DEFAULT_RANGE = "0.5,10"
DEFAULT_WINDOW = 5


def add_parser(commands: Any) -> None:
    """Add ``measure`` to the top-level sub-parser action ``commands``."""
    measure = commands.add_parser(
        "measure", help="stereo range to a pixel of the left image, with its uncertainty"
    )
    measure.add_argument("--calib", required=True, help="pinhole stereo calibration JSON")
    measure.add_argument("--left", required=True, help="raw left image")
    measure.add_argument("--right", required=True, help="raw right image")
    measure.add_argument(
        "--pixel", required=True, help="X,Y pixel of the raw left image (origin: top-left pixel)"
    )
    measure.add_argument(
        "--range",
        default=DEFAULT_RANGE,
        help="MIN,MAX working depths, metres: they set the disparity search range "
        f"(default {DEFAULT_RANGE})",
    )
    measure.add_argument(
        "--window",
        type=int,
        default=DEFAULT_WINDOW,
        help=f"odd side of the disparity window around the pixel (default {DEFAULT_WINDOW})",
    )
    measure.add_argument("--json", action="store_true", help="print the result as one JSON object")
    measure.set_defaults(run=run_measure)


def _pair(text: str, option: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"{option} must be {what}, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise CliError(f"{option} must be finite numbers, got {text!r}")
    return a, b


def run_measure(args: argparse.Namespace) -> int:
    """Load the calibration and the pair, measure the pixel, print the result."""
    x, y = _pair(args.pixel, "--pixel", "X,Y in pixels, e.g. 640,480")
    z_min, z_max = _pair(args.range, "--range", "MIN,MAX in metres, e.g. 0.5,10")
    if not 0.0 < z_min < z_max:
        raise CliError(f"--range must satisfy 0 < MIN < MAX, got {args.range!r}")
    if args.window < 1 or args.window % 2 == 0:
        raise CliError(f"--window must be an odd number of pixels >= 1, got {args.window}")

    import cv2
    import numpy as np

    from backend.stereo import (
        CalibrationFileError,
        MeasurementError,
        load_stereo_calibration,
        measure_pixel,
    )

    try:
        model = load_stereo_calibration(args.calib)
    except CalibrationFileError as exc:
        raise CliError(str(exc)) from None
    images = []
    for option, path in (("--left", args.left), ("--right", args.right)):
        try:
            data = np.fromfile(path, dtype=np.uint8)
        except OSError as exc:
            raise CliError(f"{option}: cannot read {path}: {exc.strerror or exc}") from None
        # imdecode, unlike imread, says nothing on stderr about a file it cannot decode
        image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if image is None:
            raise CliError(f"{option}: {path} is not a readable image")
        images.append(image)
    try:
        result = measure_pixel(
            model, images[0], images[1], x, y, window=args.window, range_m=(z_min, z_max)
        )
    except MeasurementError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(
            f"pixel ({x:g}, {y:g}): range {result.range_m:.4f} m +- {result.range_sigma_m:.4f} m, "
            f"z {result.z_m:.4f} m, disparity {result.disparity_px:.2f} px "
            f"({result.valid_count} valid in {result.window}x{result.window})"
            + (", low support: doubtful" if result.low_support else "")
        )
    return 0
