"""Render a pairs folder (``left/NNNN.png``, ``right/NNNN.png``) plus ``truth.json``."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import cv2

from hw.sim.rig import RigDescription
from hw.sim.scenes import Board
from hw.sim.simulator import SimError, SimRig

log = logging.getLogger(__name__)

CAPTURE_SUPERSAMPLE = 2


def capture(
    out_dir: str | Path,
    *,
    rig: RigDescription | None = None,
    target: str = "chessboard",
    pairs: int = 10,
    medium: str = "air",
    verge_steps: int = 0,
    seed: int = 0,
    board: Board | None = None,
    image_scale: float = 1.0,
    supersample: int = CAPTURE_SUPERSAMPLE,
) -> dict[str, Any]:
    """Render ``pairs`` stereo pairs at ``verge(verge_steps)`` and write them with their truth.

    Args:
        out_dir: output folder (created; existing files of the same names are replaced).
        rig: rig description (default tank rig).
        target: "chessboard" (a new random board pose per pair), "scene" or "pipes" (a new layout
            per pair).
        pairs: number of pairs, >= 1.
        medium: "air" or "water".
        verge_steps: both cameras at this signed step position (< 0 converges).
        seed: session seed; the same arguments and seed give the same files.
        board: chessboard geometry (default 9x6 inner corners of 34 mm).
        image_scale: render scale (K scales with it).
        supersample: samples per pixel side (default 2: anti-aliased).

    Returns:
        The truth, as written to ``truth.json``.

    Raises:
        SimError: bad arguments or no visible board pose.
        OSError: the output folder or an image cannot be written.
    """
    if pairs < 1:
        raise ValueError(f"pairs must be >= 1, got {pairs}")
    out = Path(out_dir)
    _refuse_earlier_capture(out)
    for sub in ("left", "right"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    sim = SimRig(
        rig,
        medium=medium,
        target=target,
        seed=seed,
        image_scale=image_scale,
        supersample=supersample,
        board=board,
    )
    sim.set_steps(verge_steps, verge_steps)
    if target == "chessboard":
        sim.next_view()  # the first board pose must be visible at this verge position
    truth = sim.truth()
    for key in ("R_left_board", "T_left_board", "objects"):
        truth.pop(key, None)
    views = []
    for k in range(pairs):
        if k > 0:
            sim.next_view()
        name = f"{k + 1:04d}"
        images = sim.render()
        view: dict[str, Any] = {"name": name}
        for side, image in zip(("left", "right"), images, strict=True):
            path = out / side / f"{name}.png"
            if not cv2.imwrite(str(path), image):
                raise OSError(f"cannot write {path}")
            view[side] = f"{side}/{name}.png"
        view.update({k: v for k, v in sim.view_truth().items() if k != "board"})
        views.append(view)
        log.info("rendered pair %s of %d", name, pairs)
    truth["views"] = views
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return truth


def _refuse_earlier_capture(out: Path) -> None:
    """Raise ``SimError`` if ``out`` already holds a capture (``truth.json``, ``left/``, ``right/``
    with files): new views mixed with stale ones would not match the truth."""
    stale = [out / "truth.json"] + [p for sub in ("left", "right") for p in (out / sub).glob("*")]
    found = [p for p in stale if p.exists()]
    if found:
        raise SimError(
            f"{out} already holds a capture ({found[0].relative_to(out)}): pick a new --out"
        )
