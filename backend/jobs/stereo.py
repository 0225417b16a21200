"""The stereo job: detect the board in every pair of an uploaded dataset, calibrate, save a draft.

Runs inside a worker process (``backend.jobs.worker``). The dataset's files are written to a
temporary pairs folder, the corners of each pair are found (progress per pair) into a corner
cache, ``calibrate_stereo`` solves, and one transaction stores a new dataset (the pairs plus their
corner cache files, ``corners/<image sha256>-<settings key>.json``), the draft ``stereo`` version
(document and metrics as ``vergecal store import`` files them, ``backend.calibration.documents``)
and the job's end. A worker killed before that commit leaves no version behind.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from backend.calibration import (
    CornerCache,
    DetectionSettings,
    SolveSettings,
    calibrate_stereo,
    detect_pairs,
)
from backend.calibration.board import ChessBoard
from backend.calibration.documents import document_from_dict
from backend.provenance import code_version
from calib_store import blobs, jobs, versions
from calib_store.db import Store
from calib_store.models import Dataset
from hw.cameras.pairs import scan_pairs

Progress = Callable[[str, float], None]
"""``progress(stage, fraction)``: fraction 0-1 of the whole job."""

DETECT_SHARE = 0.8
"""The part of a stereo job's progress that detection takes (the rest: solve, save)."""


class JobError(ValueError):
    """A job that cannot run on its inputs; one line for the operator."""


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

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StereoInputs:
        """The inputs stored with a job (``dataclasses.asdict`` of one)."""
        try:
            return cls(**data)
        except TypeError as exc:
            raise JobError(f"bad stereo job inputs: {exc}") from None


def materialise(store: Store, dataset: Dataset, folder: Path) -> None:
    """Write the dataset's files into ``folder`` under their dataset names."""
    for name, sha in blobs.manifest(dataset).items():
        path = folder / name
        if folder.resolve() not in path.resolve().parents:
            raise JobError(f"dataset {dataset.id}: file name {name!r} leaves the folder")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(blobs.read_blob(store.blobs_dir, sha))


def run_stereo(store: Store, job_id: int, progress: Progress) -> int:
    """Run stereo job ``job_id``; returns the id of the draft version it saved.

    Raises:
        JobError: the dataset is missing or holds no pairs.
        CalibrationError, DetectionError: the calibration engine's one-line errors.
        StoreError: the job was cancelled or failed before its result was saved.
    """
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        inputs = StereoInputs.from_dict(job.inputs)
        created_by = job.created_by
        dataset = session.get(Dataset, inputs.dataset)
        if dataset is None:
            raise JobError(f"no dataset {inputs.dataset} (upload the pairs first)")
        with tempfile.TemporaryDirectory(prefix=f"vergecal-job{job_id}-") as tmp:
            folder, cache_dir = Path(tmp) / "pairs", Path(tmp) / "corners"
            progress("unpack", 0.0)
            materialise(store, dataset, folder)
            return _calibrate(store, job_id, inputs, created_by, folder, cache_dir, progress)


def _calibrate(
    store: Store,
    job_id: int,
    inputs: StereoInputs,
    created_by: str,
    folder: Path,
    cache_dir: Path,
    progress: Progress,
) -> int:
    pairs = scan_pairs(folder).pairs
    if not pairs:
        raise JobError(f"dataset {inputs.dataset} holds no image pairs")
    board = ChessBoard(inputs.cols, inputs.rows, inputs.square_m)
    settings = DetectionSettings(subpix_window=inputs.subpix_window)
    cache = CornerCache(cache_dir)
    detections = []
    for k, pair in enumerate(pairs):
        progress(f"detect {k + 1}/{len(pairs)}", DETECT_SHARE * k / len(pairs))
        detections.extend(detect_pairs([pair], board, settings=settings, cache=cache).pairs)
    progress("solve", DETECT_SHARE)
    provenance = {
        "job": job_id,
        "dataset": inputs.dataset,
        "image_sha256": {p.name: [p.left.image_sha256, p.right.image_sha256] for p in detections},
        "detection": {"subpix_window": inputs.subpix_window},
        "code_version": code_version(),
    }
    result = calibrate_stereo(
        detections, board, medium=inputs.medium, settings=SolveSettings(), provenance=provenance
    )
    progress("save", 0.95)
    doc = document_from_dict(result.to_dict(), medium=inputs.medium)
    files: dict[str, blobs.BlobSource] = {
        str(p.relative_to(folder)): p for p in sorted(folder.rglob("*")) if p.is_file()
    }
    files.update({f"corners/{p.name}": p for p in sorted(cache_dir.glob("*.json"))})
    with store.transaction() as session:
        dataset = blobs.put_dataset(
            session, store.blobs_dir, files, notes=f"stereo job {job_id}: pairs and corners"
        )
        version = versions.save_version(
            session,
            inputs.rig,
            doc.kind,
            doc.medium,
            doc.parameters,
            doc.metrics,
            dataset=dataset,
            created_by=created_by,
            notes=f"stereo job {job_id} on dataset {inputs.dataset}",
            code_version=code_version(),
            verge_steps=inputs.verge_steps if inputs.verge_steps is not None else doc.verge_steps,
        )
        jobs.finish_job(session, job_id, version.id)
        return version.id
