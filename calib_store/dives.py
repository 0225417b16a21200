"""Dives, their event log and alarms; every state change audited in the caller's transaction.

A dive records its rig, start, end and the calibration that was active when it started (the
active ``stereo`` version of the rig in the dive's medium, ``water`` by default). Alarms move
``raised -> acknowledged -> cleared`` (clearing an unacknowledged alarm is allowed: the
condition went away); each step is one ``audit_log`` line, like the version transitions.

The functions take the session of a writer's transaction (``Store.transaction()``) and flush;
``export_dive_csv`` reads on its own.
"""

from __future__ import annotations

import csv
import datetime
import io
from pathlib import Path
from typing import TypeVar

from sqlalchemy import select
from sqlalchemy.orm import Session

from calib_store import audit, telemetry, versions
from calib_store.db import Store, StoreError
from calib_store.formats.common import write_text_atomic
from calib_store.models import LEVELS, Alarm, Dive, DiveEvent, Rig, utc_now

CSV_COLUMNS = ("time_utc", "time_s", "record", "source", "channel", "value", "kind", "text", "by")
"""Columns of ``export_dive_csv``: a sample fills source/channel/value, an event kind/text/by;
the ``dive`` records (``dive_start`` first, ``dive_end`` last when it ended) say which dive, rig,
calibration and notes, and who started it."""


def start_dive(
    session: Session,
    rig: Rig | str,
    *,
    by: str,
    medium: str = "water",
    notes: str = "",
    at: datetime.datetime | None = None,
) -> Dive:
    """Start a dive of ``rig``, recording the active stereo calibration of ``medium`` (or None).

    Raises:
        StoreError: unknown rig, a naive time.
    """
    rig_row = versions.get_rig(session, rig) if isinstance(rig, str) else rig
    active = versions.active_version(session, rig_row, "stereo", medium)
    dive = Dive(
        rig=rig_row,
        started_at=_when(at),
        calibration_version_id=active.id if active else None,
        notes=notes,
        created_by=by,
    )
    session.add(dive)
    session.flush()
    audit.record(
        session,
        who=by,
        action="dive.start",
        after_id=dive.id,
        details={"rig": rig_row.name, "calibration_version": dive.calibration_version_id},
    )
    return dive


def end_dive(
    session: Session, dive: Dive | int, *, by: str, at: datetime.datetime | None = None
) -> Dive:
    """End a running dive.

    Raises:
        StoreError: unknown dive, already ended, an end before the start.
    """
    row = get_dive(session, dive)
    if row.ended_at is not None:
        raise StoreError(f"dive {row.id} already ended at {row.ended_at.isoformat()}")
    end = _when(at)
    if end < row.started_at:
        raise StoreError(f"dive {row.id} cannot end before it started")
    row.ended_at = end
    session.flush()
    audit.record(session, who=by, action="dive.end", after_id=row.id, details={})
    return row


def get_dive(session: Session, dive: Dive | int) -> Dive:
    """The dive with this id (or the row itself).

    Raises:
        StoreError: no such dive.
    """
    return _row(session, Dive, dive, "dive")


def add_event(
    session: Session,
    dive: Dive | int,
    kind: str,
    text: str = "",
    *,
    by: str,
    at: datetime.datetime | None = None,
) -> DiveEvent:
    """Add a line to a dive's log (``kind`` e.g. ``note``, ``verge``, ``sighting``).

    Raises:
        StoreError: unknown dive, an empty kind.
    """
    row = get_dive(session, dive)
    if not kind:
        raise StoreError("an event needs a kind")
    event = DiveEvent(dive_id=row.id, at=_when(at), kind=kind, text=text, by=by)
    session.add(event)
    session.flush()
    return event


def events(session: Session, dive: Dive | int) -> list[DiveEvent]:
    """The events of a dive in time order."""
    row = get_dive(session, dive)
    statement = (
        select(DiveEvent).where(DiveEvent.dive_id == row.id).order_by(DiveEvent.at, DiveEvent.id)
    )
    return list(session.scalars(statement))


def raise_alarm(
    session: Session,
    rule: str,
    level: str,
    value: float | None = None,
    *,
    message: str = "",
    dive: Dive | int | None = None,
    by: str = "system",
    at: datetime.datetime | None = None,
) -> Alarm:
    """Raise an alarm of ``rule`` (e.g. ``"cpu_c > 60"``) at ``level`` with the value that fired it.

    Raises:
        StoreError: a level not in ``LEVELS``, an empty rule, an unknown dive.
    """
    if level not in LEVELS:
        raise StoreError(f"alarm level must be one of {', '.join(LEVELS)}, got {level!r}")
    if not rule:
        raise StoreError("an alarm needs a rule")
    dive_id = None if dive is None else get_dive(session, dive).id
    alarm = Alarm(
        rule=rule,
        level=level,
        value=None if value is None else float(value),
        message=message,
        dive_id=dive_id,
        raised_at=_when(at),
    )
    session.add(alarm)
    session.flush()
    audit.record(
        session,
        who=by,
        action="alarm.raise",
        after_id=alarm.id,
        details={"rule": rule, "level": level, "value": alarm.value, "dive": dive_id},
    )
    return alarm


def acknowledge(
    session: Session, alarm: Alarm | int, *, by: str, at: datetime.datetime | None = None
) -> Alarm:
    """Record that ``by`` has seen the alarm, open or cleared already (an alarm may clear in
    seconds, before anyone could see it: it still needs someone to).

    Raises:
        StoreError: unknown alarm, already acknowledged.
    """
    row = get_alarm(session, alarm)
    if row.acknowledged_at is not None:
        raise StoreError(f"alarm {row.id} was already acknowledged by {row.acknowledged_by}")
    row.acknowledged_by, row.acknowledged_at = by, _when(at)
    session.flush()
    audit.record(session, who=by, action="alarm.acknowledge", after_id=row.id, details={})
    return row


def clear(
    session: Session, alarm: Alarm | int, *, by: str, at: datetime.datetime | None = None
) -> Alarm:
    """Clear an alarm (its condition is over), acknowledged or not.

    Raises:
        StoreError: unknown alarm, already cleared.
    """
    row = get_alarm(session, alarm)
    if row.cleared_at is not None:
        raise StoreError(f"alarm {row.id} is already cleared")
    row.cleared_at = _when(at)
    session.flush()
    audit.record(
        session,
        who=by,
        action="alarm.clear",
        after_id=row.id,
        details={"acknowledged": row.acknowledged_at is not None},
    )
    return row


def get_alarm(session: Session, alarm: Alarm | int) -> Alarm:
    """The alarm with this id (or the row itself).

    Raises:
        StoreError: no such alarm.
    """
    return _row(session, Alarm, alarm, "alarm")


RowT = TypeVar("RowT", Dive, Alarm)


def _row(session: Session, cls: type[RowT], value: RowT | int, what: str) -> RowT:
    """``value`` itself when it is a row of ``cls``, else the row with that id."""
    if isinstance(value, cls):
        return value
    row = session.get(cls, value)
    if row is None:
        raise StoreError(f"no {what} with id {value}")
    return row


def open_alarms(session: Session) -> list[Alarm]:
    """The alarms not cleared yet, oldest first."""
    statement = select(Alarm).where(Alarm.cleared_at.is_(None)).order_by(Alarm.raised_at, Alarm.id)
    return list(session.scalars(statement))


def export_dive_csv(store: Store, dive_id: int, path: str | Path) -> Path:
    """Write a dive's telemetry (every series) and events as one CSV, in time order.

    Rows are a ``dive`` record at its start, samples in ``[start, end]`` of the dive (up to now
    while it runs), the dive's events, and a ``dive`` record at its end once it ended; columns
    ``CSV_COLUMNS``, times as ISO 8601 UTC and float seconds. Written through a temporary file
    and renamed, so a reader never sees half a file.

    Returns:
        The path written.

    Raises:
        StoreError: no such dive.
    """
    with store.sessions() as session:
        dive = get_dive(session, dive_id)
        start, end = dive.started_at, dive.ended_at or utc_now()
        log = [(e.at.timestamp(), e.kind, e.text, e.by) for e in events(session, dive)]
        calibration = dive.calibration_version_id
        started = (
            f"dive {dive.id} on rig {dive.rig.name}; calibration "
            + (f"v{calibration}" if calibration is not None else "none active")
            + (f"; notes: {dive.notes}" if dive.notes else "")
        )
        marks: list[tuple[float, int, list[object]]] = [
            (start.timestamp(), -1, ["dive", "", "", "", "dive_start", started, dive.created_by])
        ]
        if dive.ended_at is not None:  # who ended it is in the audit log (dive.end)
            marks.append(
                (end.timestamp(), 2, ["dive", "", "", "", "dive_end", f"dive {dive.id} ended", ""])
            )
    samples = telemetry.raw_samples(store, telemetry.series_names(store), start, end)
    records: list[tuple[float, int, list[object]]] = [
        (t, 0, ["sample", source, channel, repr(value), "", "", ""])
        for t, source, channel, value in samples
    ]
    records += [(t, 1, ["event", "", "", "", kind, text, by]) for t, kind, text, by in log]
    records += marks
    records.sort(key=lambda record: (record[0], record[1]))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for t, _order, fields in records:
        when = datetime.datetime.fromtimestamp(t, datetime.UTC).isoformat()
        writer.writerow([when, repr(t), *fields])
    target = Path(path)
    write_text_atomic(target, buffer.getvalue())
    return target


def _when(at: datetime.datetime | None) -> datetime.datetime:
    if at is None:
        return utc_now()
    if at.tzinfo is None:
        raise StoreError("naive datetime: the store keeps UTC times only")
    return at.astimezone(datetime.UTC)
