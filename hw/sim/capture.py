"""Render a pairs folder (``left/NNNN.png``, ``right/NNNN.png``) plus ``truth.json``.

With the pipes target, ``masks/NNNN.png`` labels the pipes of each left image (``pipe_mask``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np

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
            per pair; each view also gets ``masks/NNNN.png``, see ``pipe_mask``, named in the
            truth as ``view["mask"]``).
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
    for sub in ("left", "right", "masks") if target == "pipes" else ("left", "right"):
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
        if target == "pipes":
            mask, names = pipe_mask(sim)
            path = out / "masks" / f"{name}.png"
            if not cv2.imwrite(str(path), mask):
                raise OSError(f"cannot write {path}")
            view["mask"] = f"masks/{name}.png"
            view["mask_labels"] = names
        view.update({k: v for k, v in sim.view_truth().items() if k != "board"})
        views.append(view)
        log.info("rendered pair %s of %d", name, pairs)
    truth["views"] = views
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return truth


def pipe_mask(sim: SimRig, side: str = "left") -> tuple[np.ndarray, dict[str, str]]:
    """The pipe labels of camera ``side``'s current image, from the ray caster's hits.

    The same rays as the render: a pixel is pipe ``k`` when a strict majority of its
    ``supersample**2`` samples hit the curved surface of the ``k``-th pipe (``pipe_k`` of the
    truth); pixels split between surfaces, the pipes' end caps, the seabed and misses are 0. So a
    mask stays inside the pipe's outline (anti-aliased edge pixels only when mostly pipe).

    Returns:
        (h, w) uint8 labels (0 = not a pipe, k = pipe k) and {"k": object name} of the labels.
    """
    index, end = sim.surface_hits(side)
    samples = index.shape[2]
    mask = np.zeros(index.shape[:2], dtype=np.uint8)
    names: dict[str, str] = {}
    pipes = [(k, obj) for k, obj in enumerate(sim.objects) if obj.kind == "pipe"]
    if len(pipes) > 255:
        raise SimError(f"{len(pipes)} pipes do not fit an 8-bit mask")
    for label, (k, obj) in enumerate(pipes, start=1):
        votes = np.count_nonzero((index == k) & ~end, axis=2)
        mask[2 * votes > samples] = label
        names[str(label)] = obj.name
    return mask, names


def _refuse_earlier_capture(out: Path) -> None:
    """Raise ``SimError`` if ``out`` already holds a capture (``truth.json``, ``left/``, ``right/``,
    ``masks/`` with files): new views mixed with stale ones would not match the truth."""
    subs = ("left", "right", "masks")
    stale = [out / "truth.json"] + [p for sub in subs for p in (out / sub).glob("*")]
    found = [p for p in stale if p.exists()]
    if found:
        raise SimError(
            f"{out} already holds a capture ({found[0].relative_to(out)}): pick a new --out"
        )
