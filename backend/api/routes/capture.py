"""Capture sessions: open, grab still pairs from the live source (corners and coverage), finish
into a dataset for a stereo job, or drop; list the open and recently closed ones."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from fastapi import status as http
from pydantic import BaseModel, Field

from backend.api.deps import CurrentUser, OperatorUser, StoreDep
from backend.api.params import MAX_ID, BoardText
from backend.calibration.board import ChessBoard
from backend.capture.session import CaptureError, CaptureSessions

router = APIRouter(prefix="/api/capture", tags=["capture"])

SessionId = Annotated[int, Path(ge=1, le=MAX_ID)]


def get_sessions(request: Request) -> CaptureSessions:
    """The capture sessions started by the application's lifespan."""
    sessions: CaptureSessions = request.app.state.capture
    return sessions


SessionsDep = Annotated[CaptureSessions, Depends(get_sessions)]


class SessionCreate(BaseModel):
    """A capture session: board (inner corners ``COLSxROWS``), square (metres), medium."""

    board: BoardText
    square_m: float = Field(gt=0.0, le=10.0, allow_inf_nan=False)
    medium: Literal["air", "water"] = "air"


class CoveragePublic(BaseModel):
    """Coverage of one camera's image by the kept views, each 0..1; ``low``: what is missing."""

    x: float
    y: float
    size: float
    skew: float
    low: list[str]


class KeptPublic(BaseModel):
    """A kept pair: its source ``seq`` and stepper positions (left, right), logical steps."""

    seq: int
    verge_steps: list[int] | None


class SessionPublic(BaseModel):
    """A capture session: its board, grabs, kept pairs and coverage per camera.

    ``state``: ``open``, ``finished`` (``dataset``: its dataset id) or ``dropped``;
    ``verge_steps``: the symmetric verge position S of its pairs (None before the first kept
    one, or when unknown); ``auto_reason``: why the auto mode did not keep the last pair it
    looked at ("" when it kept it).
    """

    id: int
    board: str
    square_m: float
    medium: str
    created_by: str
    created_at: str
    grabs: int
    pairs: int
    min_pairs: int
    auto: bool
    auto_checked: int
    auto_reason: str
    state: Literal["open", "finished", "dropped"]
    dataset: int | None
    closed_at: str | None
    verge_steps: int | None
    coverage: dict[str, CoveragePublic | None]
    kept: list[KeptPublic]


class GrabPublic(BaseModel):
    """One grab: found per camera, kept or why not, corners (pixels), coverage so far."""

    session: int
    seq: int | None
    kept: bool
    reason: str
    found: dict[str, bool]
    pairs: int
    coverage: dict[str, CoveragePublic | None]
    verge_steps: list[int] | None
    auto: bool
    corners: dict[str, list[list[float]] | None]


class AutoRequest(BaseModel):
    """Turn the auto mode on (keep a pair when the board is steady and adds coverage) or off."""

    on: bool = Field(strict=True)


class FinishedPublic(BaseModel):
    """A finished session: the dataset (for ``POST /api/jobs``), its pairs, their verge position."""

    session: int
    dataset: int
    pairs: list[str]
    verge_steps: int | None


def _http(exc: CaptureError) -> HTTPException:
    return HTTPException(exc.status, str(exc))


def _session(data: dict[str, Any]) -> SessionPublic:
    return SessionPublic.model_validate(data)


@router.post("/sessions", status_code=http.HTTP_201_CREATED)
def open_session(body: SessionCreate, user: OperatorUser, sessions: SessionsDep) -> SessionPublic:
    """Open a capture session (409 while another one is open)."""
    cols, rows = (int(n) for n in body.board.split("x"))
    board = ChessBoard(cols, rows, body.square_m)
    try:
        return _session(sessions.open(board, medium=body.medium, by=user.name).to_dict())
    except CaptureError as exc:
        raise _http(exc) from None


@router.get("/sessions")
def list_sessions(user: CurrentUser, sessions: SessionsDep) -> list[SessionPublic]:
    """The open session and the recently closed ones (finished: their dataset), newest first."""
    return [_session(data) for data in sessions.recent()]


@router.get("/sessions/{session_id}")
def get_session(session_id: SessionId, user: CurrentUser, sessions: SessionsDep) -> SessionPublic:
    """An open or recently closed session (404 if unknown)."""
    try:
        return _session(sessions.describe(session_id))
    except CaptureError as exc:
        raise _http(exc) from None


@router.delete("/sessions/{session_id}")
def drop_session(session_id: SessionId, user: OperatorUser, sessions: SessionsDep) -> SessionPublic:
    """Close the session and drop its pairs (404 unknown, 409 already closed)."""
    try:
        return _session(sessions.drop(session_id))
    except CaptureError as exc:
        raise _http(exc) from None


@router.post("/sessions/{session_id}/grab")
def grab(session_id: SessionId, user: OperatorUser, sessions: SessionsDep) -> GrabPublic:
    """Grab the newest still pair: kept when the whole board shows in both images, at the
    session's verge position (not kept is not an error: ``reason`` says why)."""
    try:
        return GrabPublic.model_validate(sessions.grab(session_id).to_dict())
    except CaptureError as exc:
        raise _http(exc) from None


@router.post("/sessions/{session_id}/auto")
def auto(
    session_id: SessionId, body: AutoRequest, user: OperatorUser, sessions: SessionsDep
) -> SessionPublic:
    """Start or stop the auto mode; its kept pairs are published on the hub (``"auto": true``)."""
    try:
        return _session(sessions.set_auto(session_id, body.on).to_dict())
    except CaptureError as exc:
        raise _http(exc) from None


@router.post("/sessions/{session_id}/finish", status_code=http.HTTP_201_CREATED)
def finish(
    session_id: SessionId, user: OperatorUser, sessions: SessionsDep, store: StoreDep
) -> FinishedPublic:
    """Store the kept pairs as a dataset and close the session (409 too few pairs)."""
    try:
        done = sessions.finish(session_id, store, by=user.name)
    except CaptureError as exc:
        raise _http(exc) from None
    return FinishedPublic(
        session=done.session, dataset=done.dataset, pairs=done.pairs, verge_steps=done.verge_steps
    )
