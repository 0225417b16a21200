"""Study: is the chessboard stereo calibration's stated uncertainty honest? (simulator truth)

Seeded simulated sessions of the tank rig in air at S=0, half size (646x482), one sample per pixel,
the default 34 mm 9x6 board: what the story test's ``sim://?target=chessboard&medium=air&scale=0.5``
cameras give the stereo job. Each session renders 15 pairs (a new random board pose each, the
mount's slop drawn per session), detects the corners (``find_corners``, cached under
``build/uncertainty_coverage/``) and calibrates (``calibrate_stereo``, default settings) from the
first 6 and from all 15 pairs. Against the session's truth (the true K, dist, R, T):

- yaw: (yaw of R - true yaw) / stated ``yaw_std`` (ARCHITECTURE.md angle order);
- range: true points at depth 1, 2, 3 m (half way between the optical centres) are
  projected with the TRUE cameras and triangulated with the ESTIMATED calibration; (range - true
  range) / stated ``range_error`` sigma at that distance.

Coverage = fraction of sessions with |error| <= 1 stated sigma (0.68 if the sigma is honest,
0.95 within 2 sigma). ``--synthetic`` replaces rendering by the true corner pixels plus Gaussian
noise (``--noise`` px): the same study in seconds, as the test does.

    .venv/bin/python bench/uncertainty_coverage.py [--sessions 30] [--views 6 15] [--synthetic]
                                                   [--fix-k3]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from backend.calibration import ChessBoard, calibrate_stereo
from backend.calibration.accuracy import true_pixels
from backend.calibration.detect import Detection, PairDetection, find_corners
from backend.calibration.stereo import SolveSettings
from backend.calibration.uncertainty import (
    range_test_points,
    rotation_angles,
    triangulate_midpoints,
)
from hw.sim import SimRig

CACHE = Path(__file__).resolve().parents[1] / "build" / "uncertainty_coverage"
SCALE = 0.5
DISTANCES = (1.0, 2.0, 3.0)
MAX_VIEWS = 15
BOARD = ChessBoard(9, 6, 0.034)  # the simulator's default board (hw.sim.scenes.Board)


@dataclass(frozen=True)
class Session:
    """One simulated session: truth and per-view corners (None where the board was not found)."""

    seed: int
    truth: dict[str, Any]
    image_size: tuple[int, int]
    left: list[np.ndarray | None]
    right: list[np.ndarray | None]


def render_session(seed: int, views: int = MAX_VIEWS, cache: Path | None = CACHE) -> Session:
    """Render ``views`` chessboard pairs of session ``seed`` and detect them (cached as .npz)."""
    path = None if cache is None else cache / f"seed{seed:03d}_v{views}.npz"
    sim = SimRig(medium="air", target="chessboard", seed=seed, image_scale=SCALE)
    truth = sim.truth()
    if path is not None and path.is_file():
        data = np.load(path)
        return Session(seed, truth, sim.image_size, *_unpack(data, views))
    left: list[np.ndarray | None] = []
    right: list[np.ndarray | None] = []
    for k in range(views):
        if k:
            sim.next_view()
        for image, out in zip(sim.render(), (left, right), strict=True):
            out.append(find_corners(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), BOARD))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **_pack(left, "l"), **_pack(right, "r"))
    return Session(seed, truth, sim.image_size, left, right)


def synthetic_session(seed: int, views: int = MAX_VIEWS, noise_px: float = 0.1) -> Session:
    """The board poses of session ``seed`` with the true corner pixels plus N(0, noise_px) noise."""
    sim = SimRig(medium="air", target="chessboard", seed=seed, image_scale=SCALE)
    truth = sim.truth()
    rng = np.random.default_rng([seed, 7])
    corners = sim.board.corners()
    left: list[np.ndarray | None] = []
    right: list[np.ndarray | None] = []
    for k in range(views):
        if k:
            sim.next_view()
        view = sim.view_truth()
        points = corners @ np.array(view["R_left_board"]).T + np.array(view["T_left_board"])
        for side, out in (("left", left), ("right", right)):
            pixels = true_pixels(truth, side, points)
            out.append(pixels + rng.normal(0.0, noise_px, pixels.shape))
    return Session(seed, truth, sim.image_size, left, right)


def _pack(corners: list[np.ndarray | None], prefix: str) -> dict[str, Any]:
    return {f"{prefix}{k}": c for k, c in enumerate(corners) if c is not None}


def _unpack(data: Any, views: int) -> tuple[list[np.ndarray | None], list[np.ndarray | None]]:
    return tuple(  # type: ignore[return-value]
        [data[f"{p}{k}"] if f"{p}{k}" in data else None for k in range(views)] for p in "lr"
    )


def pairs_of(session: Session, views: int) -> list[PairDetection]:
    """The first ``views`` pairs of a session as detections (unusable ones included)."""
    out = []
    for k in range(views):
        name = f"{k + 1:04d}"
        dets = [Detection(name, session.image_size, c[k]) for c in (session.left, session.right)]
        out.append(PairDetection(name, dets[0], dets[1]))
    return out


@dataclass(frozen=True)
class Outcome:
    """One calibration against its truth: errors and stated sigmas."""

    seed: int
    views: int
    yaw_error_deg: float
    yaw_std_deg: float
    range_error_m: tuple[float, ...]
    range_sigma_m: tuple[float, ...]
    seconds: float  # CPU time of calibrate_stereo (the machine may be shared)

    @property
    def yaw_z(self) -> float:
        return self.yaw_error_deg / self.yaw_std_deg if self.yaw_std_deg > 0 else math.inf

    @property
    def range_z(self) -> tuple[float, ...]:
        return tuple(
            e / s if s > 0 else math.inf
            for e, s in zip(self.range_error_m, self.range_sigma_m, strict=True)
        )


def evaluate(
    session: Session,
    views: int,
    settings: SolveSettings | None = None,
    distances: Sequence[float] = DISTANCES,
) -> Outcome:
    """Calibrate from the first ``views`` pairs and compare with the truth."""
    start = time.process_time()
    calib = calibrate_stereo(pairs_of(session, views), BOARD, settings=settings or SolveSettings())
    seconds = time.process_time() - start
    truth = session.truth
    yaw_true = rotation_angles(np.array(truth["R"]))[0]
    yaw_est = rotation_angles(np.asarray(calib.R_right_left))[0]
    points = range_test_points(np.array(truth["R"]), np.array(truth["T"]), distances)
    measured = triangulate_midpoints(
        (calib.left.K, calib.left.dist),
        (calib.right.K, calib.right.dist),
        calib.R_right_left,
        calib.T_right_left,
        true_pixels(truth, "left", points),
        true_pixels(truth, "right", points),
    )
    range_error = np.linalg.norm(measured, axis=1) - np.linalg.norm(points, axis=1)
    table = {r.distance: r.sigma for r in calib.uncertainty.range_error}
    return Outcome(
        session.seed,
        views,
        math.degrees(yaw_est - yaw_true),
        math.degrees(calib.uncertainty.yaw_std),
        tuple(float(e) for e in range_error),
        tuple(float(table[z]) for z in distances),
        seconds,
    )


def coverage(values: Sequence[float], k: float = 1.0) -> float:
    """Fraction of |values| <= k."""
    return float(np.mean(np.abs(np.asarray(values)) <= k))


def report(outcomes: Sequence[Outcome], distances: Sequence[float] = DISTANCES) -> list[str]:
    """Lines of the coverage table, one per view count."""
    lines = []
    for views in sorted({o.views for o in outcomes}):
        group = [o for o in outcomes if o.views == views]
        yaw = [o.yaw_z for o in group]
        parts = [
            f"{views:2d} views, {len(group)} sessions: yaw |err| median "
            f"{np.median([abs(o.yaw_error_deg) for o in group]):.3f} deg, stated std median "
            f"{np.median([o.yaw_std_deg for o in group]):.3f} deg, within 1/2 sigma "
            f"{coverage(yaw):.2f}/{coverage(yaw, 2):.2f}"
        ]
        for k, z in enumerate(distances):
            rz = [o.range_z[k] for o in group]
            parts.append(
                f"    range {z:g} m: |err| median "
                f"{1000 * np.median([abs(o.range_error_m[k]) for o in group]):.1f} mm, "
                f"stated sigma median {1000 * np.median([o.range_sigma_m[k] for o in group]):.1f}"
                f" mm, within 1/2 sigma {coverage(rz):.2f}/{coverage(rz, 2):.2f}"
            )
        parts.append(
            f"    calibrate_stereo CPU time median {np.median([o.seconds for o in group]):.2f} s"
        )
        lines.extend(parts)
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--views", type=int, nargs="+", default=[6, 15])
    parser.add_argument("--synthetic", action="store_true", help="true corners + noise")
    parser.add_argument("--noise", type=float, default=0.1, help="synthetic noise, px")
    parser.add_argument("--verbose", action="store_true", help="one line per calibration")
    parser.add_argument("--fix-k3", action="store_true", help="solve with k3 held at 0")
    args = parser.parse_args()
    settings = SolveSettings.for_views(fix_k3=args.fix_k3)
    outcomes = []
    for seed in range(args.first_seed, args.first_seed + args.sessions):
        start = time.perf_counter()
        session = (
            synthetic_session(seed, max(args.views), args.noise)
            if args.synthetic
            else render_session(seed, MAX_VIEWS)
        )
        prepared = time.perf_counter() - start
        for views in args.views:
            o = evaluate(session, views, settings)
            outcomes.append(o)
            if args.verbose:
                print(
                    f"seed {seed:3d} {views:2d} views: yaw {o.yaw_error_deg:+.3f} deg "
                    f"(std {o.yaw_std_deg:.3f}, z {o.yaw_z:+.1f}); range z "
                    + " ".join(f"{z:+.1f}" for z in o.range_z)
                    + f"; {o.seconds:.2f} s (+{prepared:.1f} s corners)",
                    flush=True,
                )
    for line in report(outcomes):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
