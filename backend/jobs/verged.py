"""The verged-model job: chessboard pairs at several verge positions -> the quadratic model.

As ``vergecal calibrate verged --intrinsics CALIB.json --position STEPS=DIR ...``: the
intrinsics of a chessboard stereo version are kept fixed, each position's dataset of pairs is
detected (progress per pair) and solved with them (``calibrate_stereo(..., intrinsics=...)``),
and ``fit_verged`` fits each extrinsic parameter as a quadratic of the verge position, with its
fit residuals and leave-one-position-out cross-validation. The result is a draft
``verged_model`` version (its ``verge_steps`` the positions, its parent the intrinsics version,
its metrics the residuals and the folds) with a dataset of every position's pairs and corners
under ``verge<S>/`` (``verge-2/left/0001.png``, ``verge-2/corners/...``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from backend.calibration import StereoCalibration, calibrate_stereo
from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.calibration.verged import MIN_POSITIONS, fit_verged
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
from calib_store.models import Version

DETECT_SHARE = 0.85
"""The part of the job's progress that detection and the per-position solves take."""


@dataclass(frozen=True)
class VergedInputs:
    """What a verged-model job fits.

    Attributes:
        intrinsics: id of the chessboard ``stereo`` version whose intrinsics are kept.
        positions: ``{"verge_steps": S, "dataset": D}`` per verge position, 3 or more.
        cols: inner corners per row of the board, or None: the intrinsics' board.
        rows: inner corners per column (with ``cols``).
        square_m: square size, metres (with ``cols``).
        subpix_window: ``cornerSubPix`` half window, pixels.
        rig: the rig's name in the store, or None: the intrinsics version's rig.
    """

    intrinsics: int
    positions: list[dict[str, int]]
    cols: int | None = None
    rows: int | None = None
    square_m: float | None = None
    subpix_window: int = 5
    rig: str | None = None


def intrinsics_calibration(version: Version, *, field: str = "intrinsics") -> StereoCalibration:
    """The chessboard calibration of a stereo version (``StereoCalibration``).

    Raises:
        JobInputError: a stereo version made another way (no per-view metrics to read).
    """
    if version.method not in (None, "chessboard"):
        raise JobInputError(
            field,
            f"version {version.id} is a {version.method} calibration: {field} must be a "
            "chessboard stereo calibration",
        )
    try:
        return StereoCalibration.from_dict(version.parameters)
    except ValueError as exc:
        raise JobInputError(field, f"version {version.id}: {exc}") from None


def check_verged(session: Session, inputs: VergedInputs) -> None:
    """Refuse a missing or non-chessboard intrinsics version, too few positions, bad datasets."""
    version = input_version(
        session,
        inputs.intrinsics,
        field="intrinsics",
        kind="stereo",
        what="a chessboard stereo calibration",
    )
    intrinsics_calibration(version)
    steps = [p["verge_steps"] for p in inputs.positions]
    if len(set(steps)) != len(steps):
        raise JobInputError("positions", f"a verge position is given more than once: {steps}")
    if len(steps) < MIN_POSITIONS:
        raise JobInputError(
            "positions", f"need {MIN_POSITIONS} or more verge positions, got {len(steps)}"
        )
    for position in inputs.positions:
        pair_names(input_dataset(session, position["dataset"], field="positions"))


def compute_verged(ctx: JobContext) -> JobResult:
    """Detect and solve every position with the fixed intrinsics, then fit the model."""
    inputs: VergedInputs = ctx.inputs
    version = input_version(ctx.session, inputs.intrinsics, field="intrinsics", kind="stereo")
    intrinsics = intrinsics_calibration(version)
    board = intrinsics.board
    if inputs.cols is not None and inputs.rows is not None and inputs.square_m is not None:
        board = ChessBoard(inputs.cols, inputs.rows, inputs.square_m)
    positions = sorted(inputs.positions, key=lambda p: p["verge_steps"])
    share = DETECT_SHARE / len(positions)
    calibrations, files, records = [], {}, []
    for k, position in enumerate(positions):
        steps = position["verge_steps"]
        under = f"verge{steps:+d}/"
        folder, cache_dir = ctx.work / under / "pairs", ctx.work / under / "corners"
        materialise(ctx.store, input_dataset(ctx.session, position["dataset"]), folder)
        detections = detect_folder_pairs(
            folder,
            board,
            cache_dir=cache_dir,
            subpix_window=inputs.subpix_window,
            progress=ctx.progress,
            span=(k * share, (k + 0.9) * share),
            label=f"S={steps} ",
        )
        sizes = {p.left.image_size for p in detections if p.usable}
        if sizes and sizes != {intrinsics.image_size}:
            raise JobError(
                f"position {steps} (dataset {position['dataset']}): images of "
                f"{sorted(sizes)[0]} but the intrinsics are for {tuple(intrinsics.image_size)}"
            )
        ctx.progress(f"S={steps} solve", (k + 0.9) * share)
        try:
            calib = calibrate_stereo(
                detections,
                board,
                medium=intrinsics.medium,
                intrinsics=(intrinsics.left, intrinsics.right),
            )
        except ValueError as exc:
            raise JobError(f"position {steps} (dataset {position['dataset']}): {exc}") from None
        calibrations.append((steps, calib))
        records.append(_position_record(position, calib))
        files.update(folder_files(folder, under=under))
        files.update(corner_files(cache_dir, under=f"{under}corners/"))
    ctx.progress("fit", DETECT_SHARE)
    provenance = {
        "job": ctx.job_id,
        "intrinsics_version": inputs.intrinsics,
        "positions": records,
        "detection": {"subpix_window": inputs.subpix_window},
        "code_version": code_version(),
    }
    model = fit_verged(calibrations, provenance=provenance)
    data = model.to_dict()
    datasets = ", ".join(f"{p['verge_steps']}: {p['dataset']}" for p in positions)
    return JobResult(
        rig=inputs.rig or version.rig.name,
        document=document_from_dict(data),
        notes=f"verged job {ctx.job_id} on intrinsics {inputs.intrinsics}, datasets {datasets}",
        files=files,
        metrics={
            "fit_residual_rms": data["fit_residual_rms"],
            "cross_validation": data["cross_validation"],
        },
        parent=version.id,
    )


def _position_record(position: dict[str, int], calib: StereoCalibration) -> dict[str, Any]:
    return {
        "verge_steps": position["verge_steps"],
        "dataset": position["dataset"],
        "views_used": len(calib.views_used),
        "views_rejected": list(calib.views_rejected),
        "rms_px": calib.rms_px,
    }
