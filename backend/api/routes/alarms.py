"""Alarms: the active ones and the history, acknowledging, the rules in force, shutdowns sent."""

from __future__ import annotations

import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from pydantic import BaseModel

from backend.api.deps import CurrentUser, OperatorUser
from backend.api.params import MAX_ID
from backend.monitor.alarms import AlarmConflictError, AlarmInfo, AlarmNotFoundError
from backend.monitor.deps import MonitorDep
from backend.monitor.rules import Rule

router = APIRouter(prefix="/api/alarms", tags=["alarms"])


class AlarmPublic(BaseModel):
    """An alarm: raised by a rule at a level, acknowledged (by whom), cleared (UTC times)."""

    id: int | None
    rule: str
    level: str
    value: float | None
    message: str
    dive_id: int | None
    raised_at: datetime.datetime
    acknowledged_by: str | None
    acknowledged_at: datetime.datetime | None
    cleared_at: datetime.datetime | None


class ShutdownPublic(BaseModel):
    """An attempt to send the controller ``SHUTDOWN`` at a critical alarm."""

    at: datetime.datetime
    rule: str
    sent: bool
    detail: str


def _public(info: AlarmInfo) -> AlarmPublic:
    return AlarmPublic.model_validate(info, from_attributes=True)


@router.get("")
def list_alarms(
    user: CurrentUser,
    monitor: MonitorDep,
    state: Literal["active", "unacknowledged", "all"] = "active",
    dive_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 200,
) -> list[AlarmPublic]:
    """The active alarms (oldest first), or the history (``state=all``, newest first), or the
    alarms nobody has acknowledged yet, open or cleared (``state=unacknowledged``, newest first:
    an alarm that came and went in seconds stays there until an operator has seen it)."""
    if state == "active":
        alarms = [a for a in monitor.alarms.active() if dive_id in (None, a.dive_id)][:limit]
    else:
        alarms = monitor.alarms.history(
            limit=limit, dive_id=dive_id, unacknowledged=state == "unacknowledged"
        )
    return [_public(a) for a in alarms]


@router.get("/rules")
def rules(user: CurrentUser, monitor: MonitorDep) -> list[Rule]:
    """The alarm rules in force (defaults changed by the ``alarm_rules`` file)."""
    return monitor.rules


@router.get("/shutdowns")
def shutdowns(user: CurrentUser, monitor: MonitorDep) -> list[ShutdownPublic]:
    """Every ``SHUTDOWN`` the service sent (or could not send) since it started, oldest first."""
    return [
        ShutdownPublic.model_validate(s, from_attributes=True) for s in monitor.alarms.shutdowns
    ]


@router.post("/{alarm_id}/acknowledge")
def acknowledge(
    user: OperatorUser, monitor: MonitorDep, alarm_id: Annotated[int, Path(ge=1, le=MAX_ID)]
) -> AlarmPublic:
    """Record that the caller has seen the alarm (operators)."""
    try:
        return _public(monitor.alarms.acknowledge(alarm_id, by=user.name))
    except AlarmNotFoundError as exc:
        raise HTTPException(404, str(exc)) from None
    except AlarmConflictError as exc:
        raise HTTPException(409, str(exc)) from None
