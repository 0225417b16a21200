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
it re-calibrates (the new draft's parent, so the lineage shows it); ``fix_k3`` holds the
lenses' third radial term at 0 (the answer to the "k3 = -86" warning of few views). A dataset
that a stereo job saved holds its corner cache (``corners/``): it seeds this job's cache, so
nothing is detected twice.

Quality checks (``backend.calibration.quality``): the draft's ``metrics.warnings`` lists, one line
each, what a small RMS does not show (too few distinct board poses, a large epipolar RMS, an
extreme distortion coefficient, a baseline far from the rig's active stereo version's); empty
when none. The draft is saved with them: the lab decides. A calibration the live pipeline would
refuse outright (the right camera not to the right of the left one) is no draft: the job fails
with that line, the other findings after it.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.calibration import SolveSettings, calibrate_stereo
from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.calibration.quality import live_refusal, stereo_warnings, wild_distortion
from backend.calibration.stereo import MIN_VIEWS
from backend.jobs.detection import corner_files, detect_folder_pairs
from backend.jobs.inputs import (
    JobContext,
    JobError,
    JobInputError,
    input_dataset,
    input_version,
    materialise,
    pair_names,
)
from backend.jobs.results import JobResult, folder_files
from backend.provenance import code_version
from calib_store.models import Rig, Version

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
        fix_k3: hold the third radial distortion term at 0 (``SolveSettings.for_views``).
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
    fix_k3: bool = False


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
        detections,
        board,
        medium=inputs.medium,
        settings=SolveSettings.for_views(fix_k3=inputs.fix_k3),
        provenance=provenance,
    )
    document = result.to_dict()
    warnings = stereo_warnings(
        document,
        detections,
        board,
        active_baseline_m=active_baseline(ctx.session, inputs.rig, inputs.medium),
    )
    refusal = live_refusal(document)
    if refusal:
        raise JobError("; ".join([refusal, *(w for w in warnings if w != refusal)]))
    notes = f"stereo job {ctx.job_id} on dataset {inputs.dataset}"
    if excluded:
        notes += f", without {len(excluded)} view(s) left out by hand ({', '.join(excluded)})"
    if inputs.fix_k3:
        notes += ", k3 held at 0"
    return JobResult(
        rig=inputs.rig,
        document=document_from_dict(document, medium=inputs.medium),
        notes=notes,
        files={**folder_files(folder), **corner_files(cache_dir)},
        metrics={
            "views_excluded": excluded,
            "warnings": warnings,
            "wild_distortion": sorted(set().union(*wild_distortion(document).values())),
        },
        verge_steps=inputs.verge_steps,
        parent=inputs.parent,
    )


def active_baseline(session: Session, rig: str, medium: str) -> float | None:
    """The baseline of the rig's active stereo version in ``medium``, metres, or None."""
    version = session.scalars(
        select(Version)
        .join(Rig, Version.rig_id == Rig.id)
        .where(
            Rig.name == rig,
            Version.kind == "stereo",
            Version.medium == medium,
            Version.state == "active",
        )
        .order_by(Version.id.desc())
    ).first()
    if version is None:
        return None
    try:
        baseline = float(np.linalg.norm(np.asarray(version.parameters["T"], dtype=float)))
    except (KeyError, TypeError, ValueError):  # an imported document of another shape
        return None
    return baseline if baseline > 0 else None
