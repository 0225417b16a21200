"""Benchmark: the ``maris`` refinement of 5 pipe pairs at 1292x964, fast vs exhaustive search.

vergecal's ``refine_maris`` matches every pair once and then evaluates J(dK1, dK2) from the fixed
correspondences (undistort, triangulate, PCA planes). Measured in the same run on the same pairs:
the fast search (along J's valley) against the exhaustive search of the same objective over all
2,601 cells, and one candidate done the published way (build the candidate's rectification,
rectify, SGBM, triangulate every pair, PCA planes) times 2,601, the extrapolated cost of the
original method. The pairs are simulated pipes in water (``hw.sim.capture --target pipes``, full
size, one sample per pixel to keep the set-up short) rendered once into a temporary folder, with
the true in-air calibration as the starting point.

    .venv/bin/python bench/maris.py [--pairs 5] [--dir DIR] [--points 10000]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from backend.calibration.underwater import (
    MarisResult,
    MarisSettings,
    corrected_model,
    plane_distances,
    refine_maris,
    scale_to_water,
)
from backend.stereo import (
    StereoModel,
    compute_disparity,
    disparity_search,
    rectification,
    rectify_pair,
)
from backend.stereo.calib_file import stereo_model_from_dict
from hw.sim import capture

T = TypeVar("T")


def read(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """The image at ``path``, or exit with a one-line error."""
    image = cv2.imread(str(path), flags)
    if image is None:
        raise SystemExit(f"cannot read {path}")
    return np.asarray(image)


def in_air_model(truth: dict[str, Any]) -> StereoModel:
    """The exact in-air pinhole calibration of the simulated rig, from its truth."""
    return stereo_model_from_dict(
        {
            "kind": "stereo",
            "model": "pinhole",
            "medium": "air",
            "image_size": truth["left"]["image_size"],
            **{
                side: {"K": truth[side]["K"], "dist": truth[side]["dist"], "rms_px": 0.0}
                for side in ("left", "right")
            },
            "R": truth["R"],
            "T": truth["T"],
        }
    )


def published_candidate(
    model: StereoModel,
    pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    settings: MarisSettings,
) -> float:
    """J of one candidate the published way: re-rectify, re-match, re-triangulate every pair."""
    rect = rectification(model)  # a new model: its maps are built, not cached
    search = disparity_search(rect.focal_px, rect.baseline_m, settings.range_m)
    clouds: list[np.ndarray] = []
    points: list[np.ndarray] = []
    for left, right, labels in pairs:
        rect_left, rect_right = rectify_pair(model, left, right)
        disparity = compute_disparity(rect_left, rect_right, search=search, settings=settings.sgbm)
        mx, my = rect.map_left
        u = np.clip(np.rint(mx).astype(int), 0, labels.shape[1] - 1)
        v = np.clip(np.rint(my).astype(int), 0, labels.shape[0] - 1)
        label = labels[v, u]
        ys, xs = np.nonzero(np.isfinite(disparity) & (label > 0))
        d = disparity[ys, xs].astype(np.float64)
        z = rect.focal_px * rect.baseline_m / d
        p = np.column_stack(
            [(xs - rect.P1[0, 2]) * z / rect.focal_px, (ys - rect.P1[1, 2]) * z / rect.focal_px, z]
        )
        points.append(p @ rect.R1)  # back into the left camera frame
        clouds.append(label[ys, xs].astype(np.int64) + 5 * len(clouds))
    cloud = np.concatenate(clouds)
    _, dense = np.unique(cloud, return_inverse=True)
    return float(np.sum(plane_distances(np.concatenate(points), dense, int(dense.max()) + 1)))


def timed(fn: Callable[[], T]) -> tuple[float, T]:
    """(wall time in seconds, result) of one run."""
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def describe(name: str, seconds: float, result: MarisResult) -> str:
    s = result.seconds
    return (
        f"{name:<11} {seconds:7.2f} s (match {s['match']:.2f}, search {s['search']:.2f}, refine "
        f"{s['refine']:.2f}), {result.evaluations:4d} evaluations, best cell "
        f"{result.best_cell} = ({result.best_cell_dk[0]:.3f}, {result.best_cell_dk[1]:.3f}), "
        f"refined ({result.dk1:.4f}, {result.dk2:.4f}) [{result.refinement}], "
        f"J {result.j_best_m:.5f} m (J(0,0) {result.j_zero_m:.5f} m), "
        f"boundary {list(result.boundary) or 'none'}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--dir", help="use (or render once into) this pipes folder")
    parser.add_argument("--points", type=int, default=MarisSettings().max_points_per_pair)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.dir or Path(tmp) / "pipes")
        if not (folder / "truth.json").is_file():
            start = time.perf_counter()
            capture(
                folder,
                target="pipes",
                pairs=args.pairs,
                medium="water",
                seed=args.seed,
                supersample=1,
            )
            print(f"rendered {args.pairs} pairs in {time.perf_counter() - start:.1f} s")
        truth = json.loads((folder / "truth.json").read_text(encoding="utf-8"))
        pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for view in truth["views"][: args.pairs]:
            pairs.append(
                (
                    read(folder / view["left"]),
                    read(folder / view["right"]),
                    read(folder / view["mask"], cv2.IMREAD_UNCHANGED),
                )
            )
        h, w = pairs[0][0].shape[:2]
        print(f"{len(pairs)} pairs at {w}x{h}, {cv2.getNumThreads()} OpenCV threads")
        scaled = scale_to_water(in_air_model(truth), n_water=truth["rig"]["n_water"])

        fast_settings = MarisSettings(search="fast", max_points_per_pair=args.points)
        full_settings = MarisSettings(search="exhaustive", max_points_per_pair=args.points)
        t_fast, fast = timed(lambda: refine_maris(scaled, pairs, settings=fast_settings))
        t_full, full = timed(lambda: refine_maris(scaled, pairs, settings=full_settings))
        print(f"points per pair {list(fast.points_per_pair)}, clouds {list(fast.clouds_per_pair)}")
        print(describe("fast", t_fast, fast))
        print(describe("exhaustive", t_full, full))
        cells = np.abs(np.subtract(fast.best_cell, full.best_cell)).max()
        steps = max(abs(fast.dk1 - full.dk1), abs(fast.dk2 - full.dk2)) / fast.settings.step
        print(
            f"ratio exhaustive / fast: {t_full / t_fast:.1f}x (search only "
            f"{full.seconds['search'] / fast.seconds['search']:.1f}x); best cells "
            f"{cells} grid steps apart, refined minima {steps:.2f} steps apart"
        )

        cells_total = len(fast.dk1_axis) * len(fast.dk2_axis)
        t_one, _ = timed(
            lambda: published_candidate(corrected_model(scaled, 0.15, 0.15), pairs, fast_settings)
        )
        print(
            f"published way: one candidate (re-rectify + SGBM + triangulate, {len(pairs)} pairs) "
            f"{t_one:.2f} s, x {cells_total} = {t_one * cells_total / 60:.1f} min "
            f"({t_one * cells_total / 60 / len(pairs):.1f} min per pair); "
            f"{t_one * cells_total / t_fast:.0f}x the fast search"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
