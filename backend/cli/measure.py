"""``vergecal measure``: range to a pixel of a raw stereo pair, or a cylinder (a pipe) fitted to
the points of a region of it (thin shell over ``backend.stereo``).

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
DEFAULT_RADIUS = "0.01,0.5"


def add_parser(commands: Any) -> None:
    """Add ``measure`` to the top-level sub-parser action ``commands``."""
    measure = commands.add_parser(
        "measure",
        help="stereo range to a pixel of the left image, with its uncertainty, or a cylinder "
        "fitted to a region",
        description="--pixel X,Y: range to that pixel. --region X0,Y0,X1,Y1 --fit cylinder: a "
        "RANSAC cylinder (pipe) fit to the stereo points of that region: axis, radius, distance "
        "from the left camera centre to the axis.",
    )
    measure.add_argument("--calib", required=True, help="stereo calibration JSON")
    measure.add_argument("--left", required=True, help="raw left image")
    measure.add_argument("--right", required=True, help="raw right image")
    target = measure.add_mutually_exclusive_group(required=True)
    target.add_argument("--pixel", help="X,Y pixel of the raw left image (origin: top-left pixel)")
    target.add_argument(
        "--region", help="X0,Y0,X1,Y1 box of the raw left image, pixels (inclusive); with --fit"
    )
    measure.add_argument(
        "--fit", choices=["cylinder"], help="the shape to fit to the region's points"
    )
    measure.add_argument(
        "--threshold",
        type=float,
        metavar="M",
        help="cylinder inlier threshold, metres (default: 0.5 px of disparity at its depth)",
    )
    measure.add_argument(
        "--radius",
        default=DEFAULT_RADIUS,
        metavar="MIN,MAX",
        help=f"cylinder radius bounds, metres (default {DEFAULT_RADIUS})",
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


def _region(text: str) -> tuple[float, float, float, float]:
    try:
        x0, y0, x1, y1 = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(
            f"--region must be X0,Y0,X1,Y1 in pixels, e.g. 440,60,500,420, got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise CliError(f"--region must be finite numbers, got {text!r}")
    if not (x0 < x1 and y0 < y1):
        raise CliError(f"--region must satisfy X0 < X1 and Y0 < Y1, got {text!r}")
    return x0, y0, x1, y1


def run_measure(args: argparse.Namespace) -> int:
    """Load the calibration and the pair, measure the pixel or fit the region, print the result."""
    z_min, z_max = _pair(args.range, "--range", "MIN,MAX in metres, e.g. 0.5,10")
    if not 0.0 < z_min < z_max:
        raise CliError(f"--range must satisfy 0 < MIN < MAX, got {args.range!r}")
    if args.region is not None:
        return _run_region(args, (z_min, z_max))
    if args.fit is not None:
        raise CliError("--fit needs --region X0,Y0,X1,Y1 (a pixel has nothing to fit)")
    x, y = _pair(args.pixel, "--pixel", "X,Y in pixels, e.g. 640,480")
    if args.window < 1 or args.window % 2 == 0:
        raise CliError(f"--window must be an odd number of pixels >= 1, got {args.window}")

    from backend.stereo import MeasurementError, measure_pixel

    model, left, right = _load(args)
    try:
        result = measure_pixel(model, left, right, x, y, window=args.window, range_m=(z_min, z_max))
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


def _run_region(args: argparse.Namespace, range_m: tuple[float, float]) -> int:
    """``--region X0,Y0,X1,Y1 --fit cylinder``: the cylinder fitted to the region's points."""
    region = _region(args.region)
    if args.fit is None:
        raise CliError("--region needs --fit cylinder (the shape to fit to its points)")
    r_min, r_max = _pair(args.radius, "--radius", "MIN,MAX in metres, e.g. 0.01,0.5")
    if not 0.0 < r_min < r_max:
        raise CliError(f"--radius must satisfy 0 < MIN < MAX, got {args.radius!r}")
    threshold = args.threshold
    if threshold is not None and not (math.isfinite(threshold) and threshold > 0.0):
        raise CliError(f"--threshold must be a positive number of metres, got {threshold:g}")

    from backend.stereo import MeasurementError
    from backend.stereo.cylinder import CylinderFitError, CylinderSettings, fit_cylinder_in_region

    model, left, right = _load(args)
    settings = CylinderSettings(radius_min_m=r_min, radius_max_m=r_max)
    try:
        result = fit_cylinder_in_region(
            model, left, right, region, range_m=range_m, threshold_m=threshold, settings=settings
        )
    except (CylinderFitError, MeasurementError) as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    fit = result.fit
    point = ", ".join(f"{v:.4f}" for v in fit.axis_point_m)
    direction = ", ".join(f"{v:+.4f}" for v in fit.axis_direction)
    print(
        f"cylinder in region {args.region}: axis distance {fit.axis_distance_m:.4f} m "
        f"+- {fit.axis_distance_sigma_m:.4f} m, radius {fit.radius_m:.4f} m "
        f"+- {fit.radius_sigma_m:.4f} m, axis point ({point}) m, direction ({direction}), "
        f"visible {fit.extent_m[0]:+.3f} .. {fit.extent_m[1]:+.3f} m along it; "
        f"{fit.inlier_count} of {fit.point_count} points ({100 * fit.inlier_ratio:.1f} %) within "
        f"{1000 * fit.threshold_m:.1f} mm, rms {1000 * fit.rms_residual_m:.1f} mm"
    )
    return 0


def _load(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """The calibration model and the raw left and right images (BGR), or a ``CliError``."""
    import cv2
    import numpy as np

    from backend.stereo import CalibrationFileError, load_stereo_calibration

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
    return model, images[0], images[1]
