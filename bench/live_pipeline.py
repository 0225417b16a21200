"""Benchmark: live pipeline throughput against bare OpenCV rectify + SGBM on the same frames.

The frames are the simulated tank scene in water (``hw.sim.SimRig``, a few pairs with fresh
sensor noise), at full size (1292x964) and half size (646x482), with their true refractive
calibration stored as an active version in a temporary store, so the pipeline chooses it as it
does in the service. For each size, in the same run:

- bare OpenCV: ``cv2.remap`` with the rectification maps (built once, not timed) and
  ``StereoSGBM.compute`` with the same parameters and search range, one pair after the other;
- the pipeline (``LivePipeline``, its thread fed a new pair at every call, so none is dropped)
  with the stages that match the bare loop (rectify, SGBM without the left pad, no cloud); then
  with the full-width SGBM of ``vergecal measure`` (the default: both images padded on the left
  by ``min + num`` columns so every column gets a disparity); then with everything on (contrast
  mask, CLAHE, attenuation restoration, the open3d cloud).

Ratios are pairs per second of the pipeline over the bare loop's, of wall time and of this
process's CPU time (less sensitive to other processes on the machine; the cloud worker's child
process is not in it).

    .venv/bin/python bench/live_pipeline.py [--pairs 3] [--repeat 3] [--range 1.5,6]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from backend.live import LivePipeline, LiveResult, LiveSettings, store_loader
from backend.live.settings import CloudSettings, EnhanceSettings, MatcherSettings
from backend.stereo.calib_file import stereo_model_from_dict
from backend.stereo.disparity import disparity_search
from backend.stereo.model import StereoModel
from backend.stereo.rectify import rectification
from calib_store import versions
from calib_store.db import Store, open_store
from hw.cameras import FramePair
from hw.sim import SimRig

SIZES = (("full", 1.0), ("half", 0.5))


def render(scale: float, pairs: int) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict[str, Any]]:
    """``pairs`` renders of the tank scene in water at ``scale`` and the rig's truth."""
    rig = SimRig(medium="water", target="scene", image_scale=scale)
    frames = [rig.render() for _ in range(pairs)]
    return frames, rig.truth()


def water_doc_from_truth(truth: dict[str, Any]) -> dict[str, Any]:
    """The exact refractive calibration of the simulated rig in water, from its truth (as
    ``tests/backend/live/helpers.py`` builds it; a script cannot import the tests)."""
    rig = truth["rig"]
    port = {key: rig["port"][key] for key in ("distance_m", "thickness_m", "n_glass")}
    cameras = {
        side: {
            "K": truth[side]["K"],
            "dist": truth[side]["dist"],
            "rms_px": 0.0,
            "port": {**port, "n_water": rig["n_water"]},
        }
        for side in ("left", "right")
    }
    return {
        "kind": "stereo",
        "model": "refractive",
        "medium": "water",
        "image_size": truth["left"]["image_size"],
        **cameras,
        "R": truth["R"],
        "T": truth["T"],
    }


@dataclass(frozen=True)
class Rates:
    """Pairs per second of wall time, and per second of this process's CPU time (all threads;
    the cloud worker's child process is not counted)."""

    wall: float
    cpu: float

    def best(self, other: Rates) -> Rates:
        """The higher of each."""
        return Rates(max(self.wall, other.wall), max(self.cpu, other.cpu))


def bare_opencv(
    model: StereoModel, frames: list[tuple[np.ndarray, np.ndarray]], range_m: tuple[float, float]
) -> Rates:
    """Pairs per second of remap + StereoSGBM (the pipeline's default SGBM parameters)."""
    rect = rectification(model)  # the maps, built once
    search = disparity_search(rect.focal_px, rect.baseline_m, range_m)
    block = 5
    sgbm = cv2.StereoSGBM.create(
        minDisparity=search.min_disparity,
        numDisparities=search.num_disparities,
        blockSize=block,
        P1=8 * 3 * block**2,
        P2=32 * 3 * block**2,
        disp12MaxDiff=1,
        preFilterCap=63,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
    )

    def one(left: np.ndarray, right: np.ndarray) -> None:
        lr = cv2.remap(left, *rect.map_left, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        rr = cv2.remap(right, *rect.map_right, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        sgbm.compute(lr, rr)

    one(*frames[0])  # warm-up, as the pipeline's first pair is
    start, cpu = time.perf_counter(), time.process_time()
    for left, right in frames:
        one(left, right)
    return Rates(
        len(frames) / (time.perf_counter() - start), len(frames) / (time.process_time() - cpu)
    )


def pipeline_rate(
    store: Store, frames: list[tuple[np.ndarray, np.ndarray]], settings: LiveSettings
) -> tuple[Rates, dict[str, float]]:
    """Pairs per second of the pipeline over ``len(frames)`` pairs, and its mean stage times."""
    counter = itertools.count()

    def source() -> FramePair:
        seq = next(counter)
        left, right = frames[seq % len(frames)]
        t = time.time()
        return FramePair(seq, t, t, left, right, (0, 0))

    pipeline = LivePipeline(source, store_loader(store, "bench", "water"), settings=settings)
    stages: dict[str, list[float]] = {}

    def record(result: LiveResult) -> None:
        for name, ms in result.stages_ms:
            stages.setdefault(name, []).append(ms)

    pipeline.subscribe(record)
    pipeline.start()
    try:
        first = pipeline.wait_result(after=0, timeout=600)  # maps built, open3d imported
        assert first is not None and first.error is None, first and first.error
        start, cpu, index = time.perf_counter(), time.process_time(), first.index
        result = first
        while result.index < index + len(frames):
            waited = pipeline.wait_result(after=result.index, timeout=600)
            assert waited is not None
            result = waited
        done = result.index - index
        rates = Rates(done / (time.perf_counter() - start), done / (time.process_time() - cpu))
    finally:
        pipeline.stop()
    return rates, {name: float(np.mean(ms)) for name, ms in stages.items()}


def show(label: str, rates: Rates, stage_ms: dict[str, float] | None = None) -> None:
    print(f"  {label:<36} {rates.wall:6.2f} pairs/s, {rates.cpu:6.2f} pairs per CPU second")
    if stage_ms:
        print(f"      stage ms: {', '.join(f'{k} {v:.1f}' for k, v in stage_ms.items())}")


def measure_size(
    tmp: Path, name: str, scale: float, pairs: int, repeat: int, matcher: MatcherSettings
) -> None:
    """Render the frames of one size, store their calibration, print the rates and ratios.

    The bare loop and each pipeline configuration take turns, ``repeat`` rounds, and the best
    rate of each counts: a load that comes and goes (other processes on the machine) then
    weighs on every configuration alike.
    """
    frames, truth = render(scale, pairs)
    store = open_store(tmp / name)
    try:
        doc = water_doc_from_truth(truth)
        with store.transaction() as session:
            v = versions.save_version(
                session, "bench", "stereo", "water", doc, created_by="bench", verge_steps=0
            )
            versions.activate(session, v, by="bench", approve=True)
        model = stereo_model_from_dict(doc)
        rect = rectification(model)
        search = disparity_search(rect.focal_px, rect.baseline_m, matcher.range_m)
        w, h = model.image_size
        print(
            f"{name} size {w}x{h}: {search.num_disparities} disparities from "
            f"{search.min_disparity} px, {pairs} pairs, best of {repeat}"
        )
        runs = {
            "rectify + SGBM, no pad": LiveSettings(
                matcher=dataclasses.replace(matcher, full_width=False),
                cloud=CloudSettings(enabled=False),
            ),
            "rectify + SGBM (full width)": LiveSettings(
                matcher=matcher, cloud=CloudSettings(enabled=False)
            ),
            "everything on": LiveSettings(
                matcher=matcher,
                enhance=EnhanceSettings(contrast_mask=True, clahe=True, attenuation_per_m=0.2),
                cloud=CloudSettings(),
            ),
        }
        bare = Rates(0.0, 0.0)
        best: dict[str, tuple[Rates, dict[str, float]]] = {}
        for _ in range(repeat):
            bare = bare.best(bare_opencv(model, frames, matcher.range_m))
            for label, settings in runs.items():
                rates, stage_ms = pipeline_rate(store, frames, settings)
                previous = best.get(label)
                if previous is None or rates.wall > previous[0].wall:
                    best[label] = (rates if previous is None else previous[0].best(rates), stage_ms)
                else:
                    best[label] = (previous[0].best(rates), previous[1])
        show("bare OpenCV remap + SGBM", bare)
        for label, (rates, stage_ms) in best.items():
            show(f"pipeline, {label}", rates, stage_ms)
        for kind in ("wall", "cpu"):
            ratios = [
                f"{getattr(r, kind) / getattr(bare, kind):.2f}x {label}"
                for label, (r, _) in best.items()
            ]
            print(f"  ratio pipeline / bare ({kind}): {'; '.join(ratios)}")
    finally:
        store.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3, help="pairs per measurement")
    parser.add_argument("--repeat", type=int, default=3, help="rounds; the best of each counts")
    parser.add_argument("--range", default="1.5,6", help="working depths MIN,MAX, metres")
    args = parser.parse_args()
    low, high = (float(v) for v in args.range.split(","))
    matcher = MatcherSettings(range_m=(low, high))
    print(f"{cv2.getNumThreads()} OpenCV threads, working range {low:g}-{high:g} m")
    with tempfile.TemporaryDirectory() as tmp:
        for name, scale in SIZES:
            measure_size(Path(tmp), name, scale, args.pairs, args.repeat, matcher)
    return 0


if __name__ == "__main__":
    sys.exit(main())
