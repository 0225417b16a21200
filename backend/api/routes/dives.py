"""Dives: list, start, stop, the log (notes and events) and the CSV export."""

from __future__ import annotations

import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query, status
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field
from starlette.background import BackgroundTask

from backend.api.deps import CurrentUser, OperatorUser, SettingsDep
from backend.api.params import MAX_ID
from backend.monitor.deps import MonitorDep
from backend.monitor.dives import DiveConflictError, DiveInfo, DiveNotFoundError, EventInfo

router = APIRouter(prefix="/api/dives", tags=["dives"])

DiveId = Annotated[int, Path(ge=1, le=MAX_ID)]
NO_NUL = r"^[^\x00]*$"
"""Text without NUL characters (PostgreSQL refuses them in text columns)."""


class DivePublic(BaseModel):
    """A dive: its rig, start and end (UTC; no end while it runs), the calibration at its start."""

    id: int
    rig: str
    started_at: datetime.datetime
    ended_at: datetime.datetime | None
    calibration_version_id: int | None
    notes: str
    created_by: str


class DiveCreate(BaseModel):
    """A dive to start: notes, and the medium whose active calibration is recorded."""

    notes: str = Field(default="", max_length=4000, pattern=NO_NUL)
    medium: Literal["air", "water"] | None = None


class EventPublic(BaseModel):
    """A line of a dive's log."""

    id: int
    dive_id: int
    at: datetime.datetime
    kind: str
    text: str
    by: str


class EventCreate(BaseModel):
    """A line to add to a dive's log: a ``note`` unless another kind is given."""

    kind: str = Field(default="note", pattern=r"^[a-z][a-z0-9_]{0,39}$")
    text: str = Field(min_length=1, max_length=4000, pattern=NO_NUL)


def _dive(info: DiveInfo) -> DivePublic:
    return DivePublic.model_validate(info, from_attributes=True)


def _event(info: EventInfo) -> EventPublic:
    return EventPublic.model_validate(info, from_attributes=True)


@router.get("")
def list_dives(
    user: CurrentUser, monitor: MonitorDep, limit: Annotated[int, Query(ge=1, le=1000)] = 100
) -> list[DivePublic]:
    """The newest dives, newest first."""
    return [_dive(d) for d in monitor.dives.recent(limit=limit)]


@router.get("/current")
def current_dive(user: CurrentUser, monitor: MonitorDep) -> DivePublic | None:
    """The running dive, or null."""
    dive_id = monitor.dives.current_id
    return None if dive_id is None else _dive(monitor.dives.get(dive_id))


@router.post("", status_code=status.HTTP_201_CREATED)
def start_dive(
    user: OperatorUser, monitor: MonitorDep, settings: SettingsDep, body: DiveCreate
) -> DivePublic:
    """Start a dive (operators); 409 while another runs."""
    try:
        info = monitor.dives.start(
            by=user.name, notes=body.notes, medium=body.medium or settings.medium
        )
    except DiveConflictError as exc:
        raise HTTPException(409, str(exc)) from None
    return _dive(info)


@router.get("/{dive_id}")
def get_dive(user: CurrentUser, monitor: MonitorDep, dive_id: DiveId) -> DivePublic:
    """One dive."""
    try:
        return _dive(monitor.dives.get(dive_id))
    except DiveNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None


@router.post("/{dive_id}/stop")
def stop_dive(user: OperatorUser, monitor: MonitorDep, dive_id: DiveId) -> DivePublic:
    """End a running dive (operators); 409 if it has ended."""
    try:
        return _dive(monitor.dives.stop(dive_id, by=user.name))
    except DiveNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None
    except DiveConflictError as exc:
        raise HTTPException(409, str(exc)) from None


@router.get("/{dive_id}/events")
def dive_events(user: CurrentUser, monitor: MonitorDep, dive_id: DiveId) -> list[EventPublic]:
    """A dive's log in time order: notes, gaps, alarms, shutdowns."""
    try:
        return [_event(e) for e in monitor.dives.events(dive_id)]
    except DiveNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None


@router.post("/{dive_id}/events", status_code=status.HTTP_201_CREATED)
def add_event(
    user: OperatorUser, monitor: MonitorDep, dive_id: DiveId, body: EventCreate
) -> EventPublic:
    """Add a note (or another kind of line) to a running dive's log (operators); after its end
    only a note, stored as ``post_dive_note`` (409 for another kind)."""
    try:
        return _event(monitor.dives.add_event(dive_id, body.kind, body.text, by=user.name))
    except DiveNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None
    except DiveConflictError as exc:
        raise HTTPException(409, str(exc)) from None


@router.get(
    "/{dive_id}/export.csv",
    response_class=FileResponse,
    responses={200: {"content": {"text/csv": {}}}},
)
def export_dive(user: CurrentUser, monitor: MonitorDep, dive_id: DiveId) -> FileResponse:
    """The dive's telemetry and events as one CSV, in time order."""
    try:
        path = monitor.dives.export_csv(dive_id)
    except DiveNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None
    return FileResponse(
        path,
        media_type="text/csv",
        filename=f"dive-{dive_id}.csv",
        background=BackgroundTask(path.unlink, missing_ok=True),
    )
