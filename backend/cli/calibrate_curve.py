"""``vergecal calibrate curve``: the distance curve z = a * d^b of a single target (thin shell over
``backend.calibration.curve``). Arguments are parsed before numpy and OpenCV are imported.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from backend.cli.errors import CliError
from backend.cli.outputs import emit, run_record


def add_parser(actions: Any) -> None:
    """Add ``curve`` to the ``calibrate`` sub-parser action ``actions``."""
    curve = actions.add_parser(
        "curve",
        help="fit the distance curve z = a * d^b of a single target at known distances",
        description="Background subtraction and centre of mass of one target in each raw image, "
        "disparity d = x_L - x_R, then z = a * d^b fitted to the manifest's distances. Points "
        "outside the common field of view are warned about and left out of the fit.",
    )
    curve.add_argument(
        "--manifest",
        required=True,
        metavar="POINTS.csv",
        help="CSV with the header left,right,distance_m (image paths relative to it, metres)",
    )
    curve.add_argument(
        "--background-left", required=True, metavar="L", help="left image without the target"
    )
    curve.add_argument(
        "--background-right", required=True, metavar="R", help="right image without the target"
    )
    curve.add_argument("--out", metavar="CURVE.json", help="write the curve JSON file here")
    curve.add_argument("--json", action="store_true", help="print the result as one JSON object")
    curve.add_argument(
        "--medium",
        choices=("air", "water"),
        default="water",
        help="the medium the targets were in, recorded in the curve (default water)",
    )
    curve.add_argument(
        "--verge-steps",
        type=int,
        metavar="S",
        help="the verge position of the pairs, recorded in the curve (default: not recorded)",
    )
    curve.add_argument(
        "--include-outside",
        action="store_true",
        help="fit the points outside the common field of view too (still warned about)",
    )
    curve.set_defaults(run=run_curve)


def run_curve(args: argparse.Namespace) -> int:
    """Locate the target in every pair, fit the curve, warn, report and (``--out``) write it."""
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise CliError(f"--out: no such folder {Path(args.out).resolve().parent}")

    import dataclasses

    from backend.calibration.curve import (
        CurveError,
        SpotSettings,
        fit_curve,
        measure_manifest,
        read_image,
        read_manifest,
    )

    try:
        rows = read_manifest(args.manifest)
        backgrounds = {}
        for side, path in (("left", args.background_left), ("right", args.background_right)):
            try:
                backgrounds[side] = read_image(path)
            except CurveError as exc:
                raise CurveError(f"--background-{side}: {exc}") from None
        spot_settings = SpotSettings()
        points, hashes = measure_manifest(
            rows, backgrounds["left"][0], backgrounds["right"][0], settings=spot_settings
        )
    except CurveError as exc:
        raise CliError(str(exc)) from None
    provenance = {
        "manifest": str(Path(args.manifest).resolve()),
        "background_sha256": {side: bg[1] for side, bg in backgrounds.items()},
        "image_sha256": hashes,
        "spot_settings": dataclasses.asdict(spot_settings),
        **run_record(),
    }
    try:
        curve = fit_curve(
            points,
            include_outside=args.include_outside,
            provenance=provenance,
            medium=args.medium,
            verge_steps=args.verge_steps,
        )
    except CurveError as exc:
        outside = not args.include_outside and any(p.outside_reasons() for p in points)
        raise CliError(f"{exc}{' (--include-outside fits those too)' if outside else ''}") from None
    for fitted in curve.outside_points:
        fate = "fitted anyway (--include-outside)" if fitted.used else "left out of the fit"
        print(
            f"vergecal: warning: {fitted.point.label}, {fitted.point.distance_m:g} m: outside "
            f"the common field of view ({'; '.join(fitted.outside)}): {fate}",
            file=sys.stderr,
        )
    if emit(args, curve.to_json(), curve.to_dict()):
        _print_curve(curve, args.out)
    return 0


def _print_curve(curve: Any, out: str | None) -> None:
    """a, b, the RMSE and the per-point table."""
    used = [p for p in curve.points if p.used]
    print(
        f"z = a * d^b: a = {curve.a:.6g} +- {curve.a_sigma:.2g}, b = {curve.b:.5f} +- "
        f"{curve.b_sigma:.2g} (z in m, d = x_L - x_R in px of the raw images)"
    )
    where = "" if curve.verge_steps is None else f" at verge position {curve.verge_steps}"
    print(f"valid in {curve.medium}{where} only")
    outside = curve.outside_rmse_percent
    left_out = sum(1 for p in curve.points if not p.used)
    note = f"; {left_out} outside the common field of view left out" if left_out else ""
    if outside is not None:
        note += f" (their RMS error {outside:.2f} %)"
    print(
        f"fit on {len(used)} points: RMSE {curve.rmse_m:.4f} m ({curve.rmse_percent:.2f} %), "
        f"max {curve.max_error_percent:.2f} %{note}"
    )
    print(
        f"{'point':<28} {'distance_m':>10} {'disparity_px':>12} {'predicted_m':>11} {'error_%':>8}"
    )
    for p in curve.points:
        predicted = f"{p.predicted_m:11.4f}" if math.isfinite(p.predicted_m) else f"{'-':>11}"
        error = f"{p.error_percent:+8.2f}" if math.isfinite(p.predicted_m) else f"{'-':>8}"
        flag = "" if not p.outside else ("  outside (fitted)" if p.used else "  outside")
        print(
            f"{p.point.label:<28} {p.point.distance_m:10.3f} {p.point.disparity_px:12.2f} "
            f"{predicted} {error}{flag}"
        )
    if out:
        print(f"wrote {out}")
