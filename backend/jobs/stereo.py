"""The stereo job: detect the board in every pair of an uploaded dataset, calibrate, save a draft.

Runs inside a worker process (``backend.jobs.worker``, through ``backend.jobs.kinds``). The
dataset's files are written to the job's folder, the corners of each pair are found (progress per
pair) into a corner cache, ``calibrate_stereo`` solves with the same settings as ``vergecal
calibrate stereo DIR --board --square``, and the result is the draft ``stereo`` version (document
and metrics as ``vergecal store import`` files them, ``backend.calibration.documents``) with a
dataset of the pairs plus their corner cache files (``corners/<image sha256>-<settings key>.json``).

Calibrating again without some views (the wizard's "Calibrate again without N views"):
``exclude_views`` names pairs of the dataset that the solve leaves out by hand (checked before
the job is queued: every name a pair of the dataset, enough pairs left), recorded in the
version's metrics (``views_excluded``) and its document's provenance; ``parent`` is the version
it re-calibrates (the new draft's parent, so the lineage shows it). A dataset that a stereo job
saved holds its corner cache (``corners/``): it seeds this job's cache, so nothing is detected
twice.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass

from sqlalchemy.orm import Session

from backend.calibration import SolveSettings, calibrate_stereo
from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.calibration.stereo import MIN_VIEWS
from backend.jobs.detection import corner_files, detect_folder_pairs
from backend.jobs.inputs import (
    JobContext,
    JobInputError,
    input_dataset,
    input_version,
    materialise,
    pair_names,
)
from backend.jobs.results import JobResult, folder_files
from backend.provenance import code_version

DETECT_SHARE = 0.8
"""The part of a stereo job's progress that detection takes (the rest: solve, save)."""


@dataclass(frozen=True)
class StereoInputs:
    """What a stereo job calibrates.

    Attributes:
        dataset: the store's dataset id of the pairs folder (``POST /api/jobs/uploads``).
        cols: inner corners per row of the board.
        rows: inner corners per column.
        square_m: square size, metres.
        medium: ``"air"`` or ``"water"``.
        verge_steps: the stepper position the pairs were taken at, or None.
        rig: the rig's name in the store.
        subpix_window: ``cornerSubPix`` half window, pixels.
        exclude_views: pair names of the dataset left out by hand.
        parent: the stereo version this one re-calibrates (its parent), or None.
    """

    dataset: int
    cols: int
    rows: int
    square_m: float
    medium: str
    verge_steps: int | None
    rig: str
    subpix_window: int = 5
    exclude_views: tuple[str, ...] = ()
    parent: int | None = None


def check_stereo(session: Session, inputs: StereoInputs) -> None:
    """Refuse a missing dataset (404), one without pairs, views to leave out that are not its
    pairs or that leave fewer than ``MIN_VIEWS``, or a parent that is no stereo version (422)."""
    names = pair_names(input_dataset(session, inputs.dataset))
    excluded = set(inputs.exclude_views)
    unknown = sorted(excluded - set(names))
    if unknown:
        raise JobInputError(
            "exclude_views",
            f"not pairs of dataset {inputs.dataset}: {', '.join(unknown)}",
        )
    left = len(names) - len(excluded)
    if excluded and left < MIN_VIEWS:
        raise JobInputError(
            "exclude_views",
            f"leaving out {len(excluded)} of the {len(names)} pairs of dataset {inputs.dataset} "
            f"leaves {left}: a stereo calibration needs {MIN_VIEWS} or more",
        )
    if inputs.parent is not None:
        input_version(session, inputs.parent, field="parent", kind="stereo")


def compute_stereo(ctx: JobContext) -> JobResult:
    """Detect and solve; the draft version to save."""
    inputs: StereoInputs = ctx.inputs
    folder, cache_dir = ctx.work / "pairs", ctx.work / "corners"
    materialise(ctx.store, input_dataset(ctx.session, inputs.dataset), folder)
    if (folder / "corners").is_dir():  # a stereo job's dataset: its corner cache
        shutil.move(folder / "corners", cache_dir)
    excluded = sorted(set(inputs.exclude_views))
    board = ChessBoard(inputs.cols, inputs.rows, inputs.square_m)
    detections = detect_folder_pairs(
        folder,
        board,
        cache_dir=cache_dir,
        subpix_window=inputs.subpix_window,
        progress=ctx.progress,
        span=(0.0, DETECT_SHARE),
    )
    detections = [p for p in detections if p.name not in excluded]
    ctx.progress("solve", DETECT_SHARE)
    provenance = {
        "job": ctx.job_id,
        "dataset": inputs.dataset,
        "image_sha256": {p.name: [p.left.image_sha256, p.right.image_sha256] for p in detections},
        "detection": {"subpix_window": inputs.subpix_window},
        "exclude_views": excluded,
        "code_version": code_version(),
    }
    result = calibrate_stereo(
        detections, board, medium=inputs.medium, settings=SolveSettings(), provenance=provenance
    )
    notes = f"stereo job {ctx.job_id} on dataset {inputs.dataset}"
    if excluded:
        notes += f", without {len(excluded)} view(s) left out by hand ({', '.join(excluded)})"
    return JobResult(
        rig=inputs.rig,
        document=document_from_dict(result.to_dict(), medium=inputs.medium),
        notes=notes,
        files={**folder_files(folder), **corner_files(cache_dir)},
        metrics={"views_excluded": excluded},
        verge_steps=inputs.verge_steps,
        parent=inputs.parent,
    )
