"""Calibration jobs: upload a pairs archive, start a job (stereo, verged model, underwater,
distance curve), list, follow and cancel jobs."""

from __future__ import annotations

import datetime
import math
from pathlib import PurePosixPath
from typing import Annotated, Any, Literal, Self

from fastapi import APIRouter, Depends, File, HTTPException, Path, Query, Request, UploadFile
from fastapi import status as http
from pydantic import BaseModel, Field, model_validator

from backend.api.deps import CurrentUser, OperatorUser, SettingsDep, StoreDep
from backend.api.errors import invalid
from backend.api.params import MAX_ID, BoardText
from backend.config import Settings
from backend.jobs.curve import CurveInputs
from backend.jobs.inputs import JobInputError
from backend.jobs.kinds import check_inputs
from backend.jobs.runner import JobRunner
from backend.jobs.stereo import StereoInputs
from backend.jobs.underwater import UnderwaterInputs
from backend.jobs.uploads import UploadError, store_files, store_upload
from backend.jobs.verged import VergedInputs
from calib_store import jobs
from calib_store.db import StoreError
from calib_store.models import JOB_STATES
from hw.cameras.pairs import IMAGE_EXTENSIONS

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

JobId = Annotated[int, Path(ge=1, le=MAX_ID)]


def get_runner(request: Request) -> JobRunner:
    """The job runner started by the application's lifespan."""
    runner: JobRunner = request.app.state.jobs
    return runner


RunnerDep = Annotated[JobRunner, Depends(get_runner)]


class UploadPublic(BaseModel):
    """A stored pairs folder: its dataset id (for ``POST /api/jobs``), pairs and files, and
    the text documents of the upload left out (``skipped``)."""

    dataset: int = Field(
        description="the id of the new dataset: give it as a job's dataset (dataset ids are "
        "shared with the datasets jobs and capture sessions store)"
    )
    pairs: list[str]
    files: list[str]
    layout: str
    skipped: list[str] = Field(
        default_factory=list,
        description="files of the upload not stored: text documents (.yml, .json, .xml, .txt, "
        ".md, .csv, ...) that are plainly not pairs, by their path in the upload",
    )


Id = Annotated[int, Field(ge=1, le=MAX_ID, strict=True)]
Steps = Annotated[int, Field(ge=-10000, le=10000, strict=True)]
RigName = Annotated[str, Field(min_length=1, max_length=120, pattern=r"^[^\x00]*$")]
Square = Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)]
PairName = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[^\x00]*$")]


def _board(board: str | None, square_m: float | None) -> tuple[int | None, int | None]:
    """(cols, rows) of an optional ``COLSxROWS``; both or neither of board and square_m."""
    if (board is None) != (square_m is None):
        raise ValueError("give board and square_m together (or neither: the version's board)")
    if board is None:
        return None, None
    cols, rows = (int(n) for n in board.split("x"))
    return cols, rows


class StereoJobCreate(BaseModel):
    """A stereo calibration of an uploaded dataset of chessboard pairs.

    ``board`` counts inner corners ``COLSxROWS`` (``9x6``); ``square_m`` is in metres (every
    length of the result is in its unit); ``verge_steps`` is the stepper position of the pairs.
    To calibrate again without some views: ``exclude_views`` (pair names of the dataset, left
    out by hand) and ``parent`` (the stereo version re-calibrated: the new draft's parent);
    ``fix_k3`` holds the lenses' third radial term at 0.
    """

    kind: Literal["stereo"]
    dataset: Id
    board: BoardText
    square_m: Square
    medium: Literal["air", "water"] = "air"
    verge_steps: Steps | None = None
    rig: RigName | None = None
    exclude_views: list[PairName] = Field(
        default_factory=list,
        max_length=5000,
        description="pair names of the dataset to leave out of the solve (422 naming the ones "
        "that are not its pairs, or when fewer than 3 pairs would be left)",
    )
    parent: Id | None = Field(
        default=None, description="the stereo version this job re-calibrates (the new parent)"
    )
    fix_k3: bool = Field(
        default=False,
        description="hold the third radial distortion term k3 at 0 (few views fit a wild k3)",
    )

    def inputs(self, settings: Settings) -> StereoInputs:
        """The job's inputs."""
        cols, rows = _board(self.board, self.square_m)
        assert cols is not None and rows is not None
        return StereoInputs(
            dataset=self.dataset,
            cols=cols,
            rows=rows,
            square_m=self.square_m,
            medium=self.medium,
            verge_steps=self.verge_steps,
            rig=self.rig or settings.rig,
            exclude_views=tuple(dict.fromkeys(self.exclude_views)),
            parent=self.parent,
            fix_k3=self.fix_k3,
        )


class VergePosition(BaseModel):
    """One verge position of a verged-model job: its stepper position and its pairs."""

    verge_steps: Steps
    dataset: Id


class VergedJobCreate(BaseModel):
    """The quadratic verged-extrinsics model (``vergecal calibrate verged --intrinsics
    --position STEPS=DIR ...``): chessboard pairs at 3 or more verge positions, solved with the
    fixed intrinsics of a chessboard ``stereo`` version; ``board``/``square_m`` default to its
    board, ``rig`` to its rig."""

    kind: Literal["verged"]
    intrinsics: Id
    positions: list[VergePosition] = Field(max_length=100)
    board: BoardText | None = None
    square_m: Square | None = None
    rig: RigName | None = None

    @model_validator(mode="after")
    def _together(self) -> Self:
        _board(self.board, self.square_m)
        return self

    def inputs(self, settings: Settings) -> VergedInputs:
        """The job's inputs."""
        cols, rows = _board(self.board, self.square_m)
        return VergedInputs(
            intrinsics=self.intrinsics,
            positions=[p.model_dump() for p in self.positions],
            cols=cols,
            rows=rows,
            square_m=self.square_m,
            rig=self.rig,
        )


MARIS_FIELDS = ("search", "dk_max", "dk_step", "range_m")
REFRACTIVE_FIELDS = (
    "board",
    "square_m",
    "port_thickness_m",
    "n_glass",
    "port_distance_m",
    "port_from",
)


class UnderwaterJobCreate(BaseModel):
    """An in-air ``stereo`` version made fit for water (``vergecal calibrate underwater``).

    ``scale``: no dataset. ``maris``: a dataset of pipe pairs in water (label images
    ``masks/NAME.png`` optional) and the search options. ``refractive``: a dataset of in-water
    chessboard pairs (board default: the air version's) or ``port_from``, a refractive version
    whose ports are taken. Options of another method are refused; unset ones take the CLI's
    defaults.
    """

    kind: Literal["underwater"]
    air: Id
    method: Literal["scale", "maris", "refractive"]
    dataset: Id | None = None
    n_water: float = Field(default=1.333, gt=1.0, lt=2.0, allow_inf_nan=False)
    search: Literal["fast", "exhaustive"] | None = None
    dk_max: float | None = Field(default=None, gt=0.0, le=1.0, allow_inf_nan=False)
    dk_step: float | None = Field(default=None, ge=0.001, le=0.1, allow_inf_nan=False)
    range_m: tuple[float, float] | None = None
    board: BoardText | None = None
    square_m: Square | None = None
    port_thickness_m: float | None = Field(default=None, gt=0.0, lt=0.2, allow_inf_nan=False)
    n_glass: float | None = Field(default=None, ge=1.0, lt=4.0, allow_inf_nan=False)
    port_distance_m: float | None = Field(default=None, ge=0.0, lt=0.3, allow_inf_nan=False)
    port_from: Id | None = None
    rig: RigName | None = None

    @model_validator(mode="after")
    def _applies(self) -> Self:
        given = {name for name in self.model_fields_set if getattr(self, name) is not None}
        foreign = set(MARIS_FIELDS if self.method != "maris" else ())
        foreign |= set(REFRACTIVE_FIELDS if self.method != "refractive" else ())
        if self.port_from is not None:
            foreign |= set(REFRACTIVE_FIELDS) - {"port_from"}
        wrong = sorted(given & foreign)
        if wrong:
            verb = "does" if len(wrong) == 1 else "do"
            raise ValueError(f"{', '.join(wrong)} {verb} not apply to method {self.method}")
        if self.range_m is not None:
            low, high = self.range_m
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high <= 100):
                raise ValueError("range_m must be [min, max] metres with 0 < min < max <= 100")
        if self.dk_max is not None or self.dk_step is not None:
            cells = (self.dk_max or 0.3) / (self.dk_step or 0.006)
            if abs(cells - round(cells)) > 1e-6 or round(cells) > 1000:
                raise ValueError("dk_max must be a whole number (at most 1000) of dk_step")
        _board(self.board, self.square_m)
        return self

    def inputs(self, settings: Settings) -> UnderwaterInputs:
        """The job's inputs (the CLI's defaults for what is not given)."""
        cols, rows = _board(self.board, self.square_m)
        options = ("search", "dk_max", "dk_step", "port_thickness_m", "n_glass", "port_distance_m")
        given = {name: getattr(self, name) for name in options if getattr(self, name) is not None}
        return UnderwaterInputs(
            air=self.air,
            method=self.method,
            dataset=self.dataset,
            n_water=self.n_water,
            range_m=self.range_m or (1.0, 6.0),
            cols=cols,
            rows=rows,
            square_m=self.square_m,
            port_from=self.port_from,
            rig=self.rig,
            **given,
        )


Distance = Annotated[float, Field(gt=0.0, le=1000.0, allow_inf_nan=False)]


class CurveJobCreate(BaseModel):
    """The distance curve ``z = a * d^b`` of a single target (``vergecal calibrate curve``):
    a dataset with the background pair (``background``, the scene without the target) and one
    pair per known distance (``distances``: pair name -> metres); ``medium`` (default water)
    and ``verge_steps`` are recorded with the curve."""

    kind: Literal["curve"]
    dataset: Id
    background: PairName
    distances: dict[PairName, Distance] = Field(max_length=5000)
    medium: Literal["air", "water"] = "water"
    verge_steps: Steps | None = None
    include_outside: bool = False
    rig: RigName | None = None

    def inputs(self, settings: Settings) -> CurveInputs:
        """The job's inputs."""
        return CurveInputs(
            dataset=self.dataset,
            background=self.background,
            distances=dict(self.distances),
            medium=self.medium,
            verge_steps=self.verge_steps,
            rig=self.rig or settings.rig,
            include_outside=self.include_outside,
        )


JobCreate = Annotated[
    StereoJobCreate | VergedJobCreate | UnderwaterJobCreate | CurveJobCreate,
    Field(discriminator="kind"),
]
"""A job to run, by its ``kind``."""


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
        dataset=upload.dataset_id,
        pairs=upload.pairs,
        files=upload.files,
        layout=upload.layout,
        skipped=list(upload.skipped),
    )


def _is_image_name(name: str | None) -> bool:
    return PurePosixPath(name or "").suffix.lower() in IMAGE_EXTENSIONS


@router.post("", status_code=http.HTTP_201_CREATED)
def create_job(
    body: JobCreate, user: OperatorUser, store: StoreDep, settings: SettingsDep, runner: RunnerDep
) -> JobPublic:
    """Queue a job once its inputs are checked (422, 404 no such dataset); it starts when a
    worker is free."""
    inputs = body.inputs(settings)
    with store.transaction() as session:
        try:
            stored = check_inputs(session, body.kind, inputs)
        except JobInputError as exc:
            if exc.status == 404:
                raise HTTPException(404, str(exc)) from None
            raise invalid("body", exc.field, str(exc)) from None
        job = jobs.create_job(session, body.kind, stored, created_by=user.name)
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
