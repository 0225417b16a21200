"""Four ways to an underwater calibration, compared on the simulated rig (accuracy, not speed).

One rig state (verge 0, one seed, so the mount's slop is the same in every capture): chessboard
views in air and in water, pipes on a seabed in water, and the tank scene in water with its truth.
The in-air chessboard calibration is made fit for water four ways:

- chessboard: a plain pinhole calibration of the in-water chessboard views;
- scale: the in-air calibration with the focal lengths x n_water;
- maris: scale, then MARIS's dK1, dK2 refinement on the pipe pairs (with the simulator's masks);
- refractive: in-air intrinsics kept, flat-port rays, port distance fitted on the water views.

Each is measured at the tank scene's objects (1.125, 2.125, 2.675, 3.125 m), at the centre of the
image and near its top or bottom edge (``backend.calibration.accuracy``), and the table is printed
as Markdown (``docs/calibration.md`` holds the one measured at full size).

    .venv/bin/python bench/underwater_compare.py [--scale 1.0] [--views 20] [--pipes 5]
        [--seed 0] [--dir DIR] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from backend.calibration import ChessBoard, calibrate_stereo, detect_folder
from backend.calibration.accuracy import RangeCheck, check_ranges
from backend.calibration.refractive import calibrate_refractive
from backend.calibration.underwater import MarisSettings, refine_maris, scale_to_water
from backend.stereo import StereoModel, stereo_model_from_dict
from hw.cameras import find_pairs
from hw.sim import capture

BOARD = ChessBoard(9, 6, 0.034)
METHODS = ("chessboard", "scale", "maris", "refractive")


def render(folder: Path, *, scale: float, views: int, pipes: int, seed: int) -> None:
    """The four captures of one rig state (skipped when already there)."""
    jobs = {
        "air": dict(target="chessboard", pairs=views, medium="air"),
        "water": dict(target="chessboard", pairs=views, medium="water"),
        "pipes": dict(target="pipes", pairs=pipes, medium="water"),
        "tank": dict(target="scene", pairs=1, medium="water"),
    }
    for name, job in jobs.items():
        if (folder / name / "truth.json").exists():
            continue
        start = time.perf_counter()
        capture(folder / name, seed=seed, image_scale=scale, **job)  # type: ignore[arg-type]
        print(f"rendered {name}: {time.perf_counter() - start:.1f} s", file=sys.stderr)


def model_of(calibration: Any) -> StereoModel:
    """The ``StereoModel`` of a ``StereoCalibration`` (through its JSON layout)."""
    return stereo_model_from_dict(calibration.to_dict())


def calibrations(folder: Path) -> tuple[dict[str, StereoModel], dict[str, Any]]:
    """The four water models and what each method reported."""
    detections = {}
    for name in ("air", "water"):
        pairs = find_pairs(folder / name)
        detections[name] = detect_folder(folder / name, pairs, BOARD).pairs
    air = calibrate_stereo(detections["air"], BOARD, medium="air")
    water = calibrate_stereo(detections["water"], BOARD, medium="water")
    air_model = model_of(air)
    scaled = scale_to_water(air_model)
    pipe_pairs = []
    truth = json.loads((folder / "pipes" / "truth.json").read_text())
    for view in truth["views"]:
        images = [cv2.imread(str(folder / "pipes" / view[s])) for s in ("left", "right")]
        labels = cv2.imread(str(folder / "pipes" / view["mask"]), cv2.IMREAD_UNCHANGED)
        pipe_pairs.append((images[0], images[1], labels))
    start = time.perf_counter()
    maris = refine_maris(scaled, pipe_pairs, settings=MarisSettings())
    maris_s = time.perf_counter() - start
    start = time.perf_counter()
    refractive = calibrate_refractive(air_model, detections["water"], BOARD)
    refractive_s = time.perf_counter() - start
    models = {
        "chessboard": model_of(water),
        "scale": scaled,
        "maris": maris.model,
        "refractive": refractive.model,
    }
    notes = {
        "air_rms_px": air.rms_px,
        "water_rms_px": water.rms_px,
        "maris": {
            "dk1": maris.dk1,
            "dk2": maris.dk2,
            "on_boundary": maris.on_boundary,
            "seconds": maris_s,
        },
        "refractive": {**refractive.to_dict(), "seconds": refractive_s},
    }
    return models, notes


def table(results: dict[str, list[RangeCheck]]) -> str:
    """Markdown: one row per test point, the range error of each method in percent."""
    first = results[METHODS[0]]
    lines = [
        "| object | true range (m) | where | " + " | ".join(METHODS) + " |",
        "|---|---|---|" + "---|" * len(METHODS),
    ]
    for k, check in enumerate(first):
        cells = []
        for method in METHODS:
            error = results[method][k].error_percent
            cells.append("failed" if error is None else f"{error:+.2f} %")
        lines.append(
            f"| {check.name} | {check.true_range_m:.3f} | {check.where} | "
            + " | ".join(cells)
            + " |"
        )
    worst = []
    for method in METHODS:
        errors = [abs(c.error_percent) for c in results[method] if c.error_percent is not None]
        failed = sum(c.error_percent is None for c in results[method])
        worst.append(f"{max(errors):.2f} %" + (f" ({failed} failed)" if failed else ""))
    lines.append("| **worst \\|error\\|** | | | " + " | ".join(worst) + " |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="render scale (1 = 1292x964)")
    parser.add_argument("--views", type=int, default=20, help="chessboard views per medium")
    parser.add_argument("--pipes", type=int, default=5, help="pipe pairs for maris")
    parser.add_argument("--seed", type=int, default=0, help="rig and scene seed")
    parser.add_argument("--dir", type=Path, help="keep the renders here (reused when present)")
    parser.add_argument("--json", type=Path, help="write every check and note here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.dir or Path(tmp)
        render(folder, scale=args.scale, views=args.views, pipes=args.pipes, seed=args.seed)
        models, notes = calibrations(folder)
        truth = json.loads((folder / "tank" / "truth.json").read_text())
        view = truth["views"][0]
        left, right = (cv2.imread(str(folder / "tank" / view[s])) for s in ("left", "right"))
        results = {m: check_ranges(models[m], left, right, truth) for m in METHODS}
    print(table(results))
    print(json.dumps(notes, default=float), file=sys.stderr)
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "notes": notes,
                    "checks": {m: [c.__dict__ for c in results[m]] for m in METHODS},
                },
                indent=2,
                default=lambda v: float(v) if isinstance(v, np.floating) else str(v),
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
