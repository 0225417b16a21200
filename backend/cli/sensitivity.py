"""``vergecal sensitivity``: how a calibration's errors turn into range errors, and the verge
position to use for a target distance (thin shell over ``backend.stereo.sensitivity``).

Arguments are parsed and checked before numpy and OpenCV are imported.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from backend.cli.errors import CliError

DEFAULT_DISTANCES = "0.5,1,2,3,5"


def add_parser(commands: Any) -> None:
    """Add ``sensitivity`` to the top-level sub-parser action ``commands``."""
    parser = commands.add_parser(
        "sensitivity",
        help="range error per baseline / yaw / disparity error, and the best verge position",
        description="Depth sensitivities dZ/dB, dZ/dyaw, dZ/dd of a calibration at given "
        "distances (signs: the calibration's value minus the rig's true one); with --errors and "
        "--target-distance, the verge position with the smallest measured range error there.",
    )
    parser.add_argument("--calib", required=True, help="stereo calibration JSON")
    parser.add_argument(
        "--distances",
        default=DEFAULT_DISTANCES,
        help=f"comma-separated depths, metres (default {DEFAULT_DISTANCES})",
    )
    parser.add_argument(
        "--errors",
        metavar="TABLE.csv",
        help="measured range errors: CSV with columns verge_steps,distance_m,range_error_percent",
    )
    parser.add_argument(
        "--target-distance",
        type=float,
        metavar="Z",
        help="distance to recommend a verge position for, metres (with --errors)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.set_defaults(run=run_sensitivity)


MAX_DISTANCE_M = 1000.0
"""Farthest distance accepted: beyond it a stereo rig has nothing to say."""


def _distances(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise CliError(
            f"--distances must be comma-separated metres, e.g. {DEFAULT_DISTANCES}, got {text!r}"
        ) from None
    for z in values:
        if not (math.isfinite(z) and 0.0 < z <= MAX_DISTANCE_M):
            raise CliError(
                f"--distances must all be positive numbers of metres, at most "
                f"{MAX_DISTANCE_M:g}, got {text!r}"
            )
    return sorted(set(values))


def run_sensitivity(args: argparse.Namespace) -> int:
    """Load the calibration (and the error table), print the sensitivities (and the position)."""
    distances = _distances(args.distances)
    if (args.errors is None) != (args.target_distance is None):
        raise CliError("--errors and --target-distance go together: give both or neither")
    target = args.target_distance
    if target is not None and not (math.isfinite(target) and target > 0.0):
        raise CliError(f"--target-distance must be a positive number of metres, got {target:g}")

    from backend.stereo import CalibrationFileError, load_stereo_calibration
    from backend.stereo.sensitivity import (
        ErrorTableError,
        RecommendationError,
        SensitivityError,
        load_error_table,
        recommend_verge,
        sensitivity,
    )

    try:
        model = load_stereo_calibration(args.calib)
    except CalibrationFileError as exc:
        raise CliError(str(exc)) from None
    try:
        table = sensitivity(model, distances)
    except SensitivityError as exc:
        raise CliError(f"--calib {args.calib}: {exc}") from None
    recommendation = None
    if args.errors is not None:
        try:
            recommendation = recommend_verge(load_error_table(args.errors), target)
        except (ErrorTableError, RecommendationError) as exc:
            raise CliError(str(exc)) from None

    if args.json:
        out = table.to_dict()
        if recommendation is not None:
            out["recommendation"] = recommendation.to_dict()
        print(json.dumps(out))
        return 0
    print(
        f"rectified f {table.focal_px:.1f} px, B {table.baseline_m:.4f} m ({table.medium}); "
        "signs: calibration value minus the rig's true value"
    )
    print(
        f"{'Z m':>6} {'dZ/dB m/cm':>11} {'dZ/dyaw m/deg':>14} "
        f"{'1 px disparity':>20} {'1 mm baseline':>20} {'0.1 deg yaw':>20}"
    )
    for row in table.rows:
        cells = [
            f"{1000 * e:+8.2f} mm {row.percent(e):+6.2f} %"
            for e in (row.from_disparity_m, row.from_baseline_m, row.from_yaw_m)
        ]
        print(
            f"{row.distance_m:6.2f} {row.dz_db_per_cm:11.4f} {row.dz_dyaw_per_deg:14.4f} "
            + " ".join(f"{c:>20}" for c in cells)
        )
    if recommendation is not None:
        best, second = recommendation.best, recommendation.runner_up
        used = ", ".join(f"{r.distance_m:g} m: {r.range_error_percent:+g} %" for r in best.rows)
        line = (
            f"recommended verge position at {recommendation.distance_m:g} m: "
            f"{best.verge_steps} steps, expected range error {best.error_percent:+.2f} % ({used})"
        )
        if second is not None:
            line += f"; runner-up {second.verge_steps} steps ({second.error_percent:+.2f} %)"
        print(line)
        for steps, why in recommendation.refused:
            print(f"  verge {steps} left out: {why}")
    return 0
