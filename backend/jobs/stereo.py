"""The stereo job: detect the board in every pair of an uploaded dataset, calibrate, save a draft.

Runs inside a worker process (``backend.jobs.worker``, through ``backend.jobs.kinds``). The
dataset's files are written to the job's folder, the corners of each pair are found (progress per
pair) into a corner cache, ``calibrate_stereo`` solves with the same settings as ``vergecal
calibrate stereo DIR --board --square``, and the result is the draft ``stereo`` version (document
and metrics as ``vergecal store import`` files them, ``backend.calibration.documents``) with a
dataset of the pairs plus their corner cache files (``corners/<image sha256>-<settings key>.json``).
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from backend.calibration import SolveSettings, calibrate_stereo
from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.jobs.detection import corner_files, detect_folder_pairs
from backend.jobs.inputs import JobContext, input_dataset, materialise, pair_names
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
    """

    dataset: int
    cols: int
    rows: int
    square_m: float
    medium: str
    verge_steps: int | None
    rig: str
    subpix_window: int = 5


def check_stereo(session: Session, inputs: StereoInputs) -> None:
    """Refuse a missing dataset (404) or one without pairs (422)."""
    pair_names(input_dataset(session, inputs.dataset))


def compute_stereo(ctx: JobContext) -> JobResult:
    """Detect and solve; the draft version to save."""
    inputs: StereoInputs = ctx.inputs
    folder, cache_dir = ctx.work / "pairs", ctx.work / "corners"
    materialise(ctx.store, input_dataset(ctx.session, inputs.dataset), folder)
    board = ChessBoard(inputs.cols, inputs.rows, inputs.square_m)
    detections = detect_folder_pairs(
        folder,
        board,
        cache_dir=cache_dir,
        subpix_window=inputs.subpix_window,
        progress=ctx.progress,
        span=(0.0, DETECT_SHARE),
    )
    ctx.progress("solve", DETECT_SHARE)
    provenance = {
        "job": ctx.job_id,
        "dataset": inputs.dataset,
        "image_sha256": {p.name: [p.left.image_sha256, p.right.image_sha256] for p in detections},
        "detection": {"subpix_window": inputs.subpix_window},
        "code_version": code_version(),
    }
    result = calibrate_stereo(
        detections, board, medium=inputs.medium, settings=SolveSettings(), provenance=provenance
    )
    return JobResult(
        rig=inputs.rig,
        document=document_from_dict(result.to_dict(), medium=inputs.medium),
        notes=f"stereo job {ctx.job_id} on dataset {inputs.dataset}",
        files={**folder_files(folder), **corner_files(cache_dir)},
        verge_steps=inputs.verge_steps,
    )
