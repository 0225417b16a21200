"""The job kinds and the one way every kind runs in its worker.

A kind is its inputs dataclass, a ``check`` (run at ``POST /api/jobs`` before the job is
queued, and again in the worker) and a ``compute`` that turns the inputs into a ``JobResult``.
``run_kind`` is the rest, the same for every kind: read the job, check, compute in a temporary
folder of the job's own, and save the draft version with its dataset and the job's end in one
transaction (``backend.jobs.results``).
"""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from backend.jobs.curve import CurveInputs, check_curve, compute_curve
from backend.jobs.inputs import JobContext, JobError, Progress, inputs_from_dict
from backend.jobs.results import JobResult, save_result
from backend.jobs.stereo import StereoInputs, check_stereo, compute_stereo
from backend.jobs.underwater import UnderwaterInputs, check_underwater, compute_underwater
from backend.jobs.verged import VergedInputs, check_verged, compute_verged
from calib_store import jobs
from calib_store.db import Store

SAVE_AT = 0.95
"""The progress at which every kind saves its result."""


@dataclass(frozen=True)
class JobKind:
    """One kind of job.

    Attributes:
        name: the job's ``kind`` (``calib_store.models.JOB_KINDS``).
        inputs: its inputs dataclass.
        check: refuses bad inputs (``JobInputError``) against the store.
        compute: the work, in the worker.
    """

    name: str
    inputs: type
    check: Callable[[Session, Any], None]
    compute: Callable[[JobContext], JobResult]


KINDS = {
    kind.name: kind
    for kind in (
        JobKind("stereo", StereoInputs, check_stereo, compute_stereo),
        JobKind("verged", VergedInputs, check_verged, compute_verged),
        JobKind("underwater", UnderwaterInputs, check_underwater, compute_underwater),
        JobKind("curve", CurveInputs, check_curve, compute_curve),
    )
}


def check_inputs(session: Session, kind: str, inputs: Any) -> dict[str, Any]:
    """Check a new job's inputs; the JSON object to store with it.

    Raises:
        JobInputError: a refused input (naming its request field).
    """
    KINDS[kind].check(session, inputs)
    return dataclasses.asdict(inputs)


def run_kind(store: Store, job_id: int, progress: Progress) -> int:
    """Run job ``job_id`` of any kind; returns the id of the draft version it saved.

    Raises:
        JobError: inputs the store no longer supports, or the kind's own refusals.
        ValueError: the calibration engine's one-line errors.
        StoreError: the job was cancelled or failed before its result was saved.
    """
    with store.sessions() as session:
        job = jobs.get_job(session, job_id)
        if job.kind not in KINDS:
            raise JobError(f"{job.kind} jobs are not implemented")
        kind = KINDS[job.kind]
        inputs: Any = inputs_from_dict(kind.inputs, kind.name, job.inputs)
        created_by = job.created_by
        progress("unpack", 0.0)
        kind.check(session, inputs)
        with tempfile.TemporaryDirectory(prefix=f"vergecal-job{job_id}-") as tmp:
            ctx = JobContext(store, session, job_id, inputs, Path(tmp), progress)
            result = kind.compute(ctx)
            progress("save", SAVE_AT)
            return save_result(store, job_id, result, created_by=created_by)
