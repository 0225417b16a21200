"""Calibration jobs: upload a pairs archive, start a stereo job, list, follow and cancel jobs."""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import PurePosixPath
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, File, HTTPException, Path, Query, Request, UploadFile
from fastapi import status as http
from pydantic import BaseModel, Field

from backend.api.deps import CurrentUser, OperatorUser, SettingsDep, StoreDep
from backend.api.params import MAX_ID, BoardText
from backend.jobs.runner import JobRunner
from backend.jobs.stereo import StereoInputs
from backend.jobs.uploads import UploadError, store_files, store_upload
from calib_store import jobs
from calib_store.db import StoreError
from calib_store.models import JOB_STATES, Dataset
from hw.cameras.pairs import IMAGE_EXTENSIONS

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

JobId = Annotated[int, Path(ge=1, le=MAX_ID)]


def get_runner(request: Request) -> JobRunner:
    """The job runner started by the application's lifespan."""
    runner: JobRunner = request.app.state.jobs
    return runner


RunnerDep = Annotated[JobRunner, Depends(get_runner)]


class UploadPublic(BaseModel):
    """A stored pairs folder: its dataset id (for ``POST /api/jobs``), pairs and files."""

    dataset: int
    pairs: list[str]
    files: list[str]
    layout: str


class JobCreate(BaseModel):
    """A job to run: a stereo calibration of an uploaded dataset of pairs.

    ``board`` counts inner corners ``COLSxROWS`` (``9x6``); ``square_m`` is in metres (every
    length of the result is in its unit); ``verge_steps`` is the stepper position of the pairs.
    """

    kind: Literal["stereo"]
    dataset: int = Field(ge=1, le=MAX_ID)
    board: BoardText
    square_m: float = Field(gt=0.0, le=10.0, allow_inf_nan=False)
    medium: Literal["air", "water"] = "air"
    verge_steps: int | None = Field(default=None, ge=-10000, le=10000, strict=True)
    rig: str | None = Field(default=None, min_length=1, max_length=120, pattern=r"^[^\x00]*$")


class JobPublic(BaseModel):
    """A job: state, progress (stage, percent, estimated seconds left), inputs and result."""

    id: int
    kind: str
    state: str
    created_by: str
    created_at: datetime.datetime
    started_at: datetime.datetime | None
    finished_at: datetime.datetime | None
    stage: str
    percent: float
    eta_s: float | None
    inputs: dict[str, Any]
    worker_pid: int | None
    result_version_id: int | None
    error: str


@router.post("/uploads", status_code=http.HTTP_201_CREATED)
def upload_pairs(
    user: OperatorUser,
    store: StoreDep,
    settings: SettingsDep,
    file: Annotated[
        list[UploadFile],
        File(
            description="a zip or tar archive of a pairs folder; or the files of a pairs "
            "folder (a browser's folder upload), each named by its path in the folder"
        ),
    ],
) -> UploadPublic:
    """Store a pairs folder (an archive, or its files) as a dataset (413 too large, 400 bad)."""
    limit = settings.jobs_upload_max_bytes
    names = ", ".join(f.filename or "upload" for f in file[:3]) + (", ..." if len(file) > 3 else "")
    notes = f"upload of {names} by {user.name}"
    try:
        if len(file) == 1 and not _is_image_name(file[0].filename):
            data = file[0].file.read(limit + 1)
            upload = store_upload(store, data, max_bytes=limit, notes=notes)
        else:
            members = [(f.filename or "", f.file.read(limit + 1)) for f in file]
            upload = store_files(store, members, max_bytes=limit, notes=notes)
    except UploadError as exc:
        raise HTTPException(exc.status, f"{names}: {exc}") from None
    return UploadPublic(
        dataset=upload.dataset_id, pairs=upload.pairs, files=upload.files, layout=upload.layout
    )


def _is_image_name(name: str | None) -> bool:
    return PurePosixPath(name or "").suffix.lower() in IMAGE_EXTENSIONS


@router.post("", status_code=http.HTTP_201_CREATED)
def create_job(
    body: JobCreate, user: OperatorUser, store: StoreDep, settings: SettingsDep, runner: RunnerDep
) -> JobPublic:
    """Queue a job (404 no such dataset); it starts when a worker is free."""
    cols, rows = (int(n) for n in body.board.split("x"))
    inputs = StereoInputs(
        dataset=body.dataset,
        cols=cols,
        rows=rows,
        square_m=body.square_m,
        medium=body.medium,
        verge_steps=body.verge_steps,
        rig=body.rig or settings.rig,
    )
    with store.transaction() as session:
        if session.get(Dataset, body.dataset) is None:
            raise HTTPException(404, f"no dataset {body.dataset}: upload the pairs first")
        job = jobs.create_job(session, body.kind, dataclasses.asdict(inputs), created_by=user.name)
        data = jobs.job_dict(job)
    runner.submit()
    return JobPublic.model_validate(data)


@router.get("")
def list_jobs(
    user: CurrentUser,
    store: StoreDep,
    state: Annotated[Literal[JOB_STATES] | None, Query()] = None,  # type: ignore[valid-type]
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[JobPublic]:
    """The newest jobs, newest first (optionally of one state)."""
    with store.sessions() as session:
        return [
            JobPublic.model_validate(jobs.job_dict(j))
            for j in jobs.list_jobs(session, state=state, limit=limit)
        ]


@router.get("/{job_id}")
def get_job(job_id: JobId, user: CurrentUser, store: StoreDep) -> JobPublic:
    """One job (404 if there is none)."""
    with store.sessions() as session:
        try:
            return JobPublic.model_validate(jobs.job_dict(jobs.get_job(session, job_id)))
        except StoreError as exc:
            raise HTTPException(404, str(exc)) from None


@router.post("/{job_id}/cancel")
def cancel_job(job_id: JobId, user: OperatorUser, store: StoreDep, runner: RunnerDep) -> JobPublic:
    """Cancel a queued or running job, killing its worker (409 when it has already ended)."""
    try:
        data = runner.cancel(job_id)
    except StoreError as exc:
        raise HTTPException(404, str(exc)) from None
    if data is None:
        with store.sessions() as session:
            state = jobs.get_job(session, job_id).state
        raise HTTPException(409, f"job {job_id} has already ended ({state})")
    return JobPublic.model_validate(data)
