"""Dives as the service runs them: at most one running, its log, and its CSV export.

``DiveLog`` wraps ``calib_store.dives`` for the routes and for the monitor's threads: it knows the
running dive (found again in the store after a restart), starts and stops dives (the store
records the active stereo calibration at the start; the dive's first event, ``calibration``,
lists the active version of every kind in the dive's medium), adds events to the log
(``log_current`` for the service's own lines: gaps, alarms, shutdowns) and exports a dive as CSV.
Every change is also published to the live clients (``{"type": "dive", ...}``).
"""

from __future__ import annotations

import datetime
import logging
import re
import secrets
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from backend.monitor.hub import Hub
from calib_store import dives, versions
from calib_store.db import Store, StoreError
from calib_store.models import Dive, DiveEvent, Rig

log = logging.getLogger(__name__)

EVENT_KIND = re.compile(r"^[a-z][a-z0-9_]{0,39}$")
"""What an event's ``kind`` looks like (``note``, ``sighting``, ``gap``, ``alarm`` ...)."""

POST_DIVE_NOTE = "post_dive_note"
"""The kind of a note added to a dive after its end (listed after the end in its CSV)."""

SERVICE_STOP = "service_stop"
"""The kind of the line a clean stop of the service writes into the running dive."""
SERVICE_RESTART = "service_restart"
"""The kind of the line the service writes into a dive it finds running at its start."""

T = TypeVar("T")


class DiveNotFoundError(LookupError):
    """No dive with that id."""


class DiveConflictError(RuntimeError):
    """The change does not fit the dive's state (one already running, already ended)."""


@dataclass(frozen=True)
class DiveInfo:
    """A dive as the API shows it.

    Attributes:
        id: the dive's id.
        rig: the rig's name.
        started_at: UTC start.
        ended_at: UTC end, None while it runs.
        calibration_version_id: the active stereo calibration when it started (or None).
        notes: free text given at the start.
        created_by: who started it.
    """

    id: int
    rig: str
    started_at: datetime.datetime
    ended_at: datetime.datetime | None
    calibration_version_id: int | None
    notes: str
    created_by: str

    @classmethod
    def of(cls, row: Dive) -> DiveInfo:
        """The info of a store row."""
        return cls(
            id=row.id,
            rig=row.rig.name,
            started_at=row.started_at,
            ended_at=row.ended_at,
            calibration_version_id=row.calibration_version_id,
            notes=row.notes,
            created_by=row.created_by,
        )


@dataclass(frozen=True)
class EventInfo:
    """A line of a dive's log.

    Attributes:
        id: the event's id.
        dive_id: its dive.
        at: UTC time.
        kind: ``note``, ``gap``, ``alarm`` ...
        text: what happened.
        by: who wrote it (``system`` for the service's own lines).
    """

    id: int
    dive_id: int
    at: datetime.datetime
    kind: str
    text: str
    by: str

    @classmethod
    def of(cls, row: DiveEvent) -> EventInfo:
        """The info of a store row."""
        return cls(row.id, row.dive_id, row.at, row.kind, row.text, row.by)


def _json(info: DiveInfo | EventInfo) -> dict[str, Any]:
    return {
        key: value.isoformat() if isinstance(value, datetime.datetime) else value
        for key, value in asdict(info).items()
    }


class DiveLog:
    """Dives of one rig (see the module docstring).

    Args:
        store: the open store.
        hub: where changes are published.
        rig: the rig's name in the store (created at the first dive if missing).
        export_dir: where CSV exports are written.
    """

    def __init__(self, store: Store, hub: Hub, *, rig: str, export_dir: Path) -> None:
        self._store = store
        self._hub = hub
        self.rig = rig
        self.export_dir = export_dir
        self._lock = threading.Lock()
        self._current: int | None = None

    def load(self) -> None:
        """Find the running dive, if the service stopped during one (the newest without an end)."""
        statement = (
            select(Dive.id).where(Dive.ended_at.is_(None)).order_by(Dive.started_at.desc()).limit(1)
        )
        with self._store.sessions() as session:
            self._current = session.scalar(statement)
        if self._current is not None:
            log.info("dive %d is still running", self._current)

    def log_restart(self, *, last_sample_s: float | None, now: datetime.datetime) -> None:
        """Record in the running dive (if one runs) that the service was down until ``now``.

        The outage began at the dive's last sample or its last event, whichever is later (a
        clean stop writes ``service_stop``, so then it began at that line).

        Args:
            last_sample_s: the newest telemetry sample of the dive, UTC seconds; None if none.
            now: when the service started again (UTC).
        """
        dive_id = self._current
        if dive_id is None:
            return
        with self._store.sessions() as session:
            row = self._row(session, dive_id)
            times = [e.at for e in dives.events(session, row)] or [row.started_at]
        if last_sample_s is not None:
            times.append(datetime.datetime.fromtimestamp(last_sample_s, datetime.UTC))
        since = max(times)
        down_s = max(0.0, (now - since).total_seconds())
        text = f"service restarted: no telemetry from {_utc(since)} to {_utc(now)} ({down_s:.0f} s)"
        log.warning("dive %d: %s", dive_id, text)
        self.log_current(SERVICE_RESTART, text, at=now)

    @property
    def current_id(self) -> int | None:
        """The running dive's id, or None."""
        return self._current

    # --- reading

    def recent(self, *, limit: int = 100) -> list[DiveInfo]:
        """The newest ``limit`` dives, newest first."""
        statement = select(Dive).order_by(Dive.started_at.desc(), Dive.id.desc()).limit(limit)
        with self._store.sessions() as session:
            return [DiveInfo.of(row) for row in session.scalars(statement)]

    def get(self, dive_id: int) -> DiveInfo:
        """One dive.

        Raises:
            DiveNotFoundError: no such dive.
        """
        with self._store.sessions() as session:
            return DiveInfo.of(self._row(session, dive_id))

    def events(self, dive_id: int) -> list[EventInfo]:
        """A dive's log in time order.

        Raises:
            DiveNotFoundError: no such dive.
        """
        with self._store.sessions() as session:
            self._row(session, dive_id)
            return [EventInfo.of(e) for e in dives.events(session, dive_id)]

    # --- changing

    def start(self, *, by: str, notes: str = "", medium: str = "water") -> DiveInfo:
        """Start a dive of the rig, recording its active stereo calibration in ``medium``.

        Raises:
            DiveConflictError: a dive is running already.
        """
        with self._lock:
            if self._current is not None:
                raise DiveConflictError(f"dive {self._current} is running: stop it first")
            with self._store.transaction() as session:
                rig = versions.get_rig(session, self.rig, create=True, by=by)
                row = dives.start_dive(session, rig, by=by, medium=medium, notes=notes)
                info = DiveInfo.of(row)
                text = _calibrations_text(session, rig, medium)
                dives.add_event(session, row, "calibration", text, by="system", at=row.started_at)
            self._current = info.id
        self._hub.publish({"type": "dive", "change": "started", "dive": _json(info)})
        return info

    def stop(self, dive_id: int, *, by: str) -> DiveInfo:
        """End a running dive.

        Raises:
            DiveNotFoundError: no such dive.
            DiveConflictError: it has ended already.
        """
        with self._lock:
            with self._store.transaction() as session:
                row = self._row(session, dive_id)
                if row.ended_at is not None:
                    raise DiveConflictError(f"dive {dive_id} ended at {row.ended_at.isoformat()}")
                info = DiveInfo.of(dives.end_dive(session, row, by=by))
            if self._current == dive_id:
                self._current = None
        self._hub.publish({"type": "dive", "change": "stopped", "dive": _json(info)})
        return info

    def add_event(self, dive_id: int, kind: str, text: str, *, by: str) -> EventInfo:
        """Add a line to a dive's log.

        On a running dive any ``kind``; on an ended one only a ``note`` (the debrief), stored as
        ``post_dive_note`` at the time it is written, after the dive's end: what happened during
        the dive is not written after it as if it had been seen then.

        Raises:
            DiveNotFoundError: no such dive.
            DiveConflictError: another kind than ``note`` on an ended dive, or a
                ``post_dive_note`` on a running one.
            ValueError: a ``kind`` that is not lower-case letters, digits and ``_``.
        """
        if not EVENT_KIND.match(kind):
            raise ValueError(f"an event kind is 1-40 of a-z, 0-9 and _, not {kind!r}")
        with self._store.transaction() as session:
            row = self._row(session, dive_id)
            if row.ended_at is None and kind == POST_DIVE_NOTE:
                raise DiveConflictError(f"dive {dive_id} is running: add a note")
            if row.ended_at is not None:
                if kind != "note":
                    raise DiveConflictError(
                        f"dive {dive_id} ended at {row.ended_at.isoformat()}: "
                        f"only a note can be added after its end, not a {kind}"
                    )
                kind = POST_DIVE_NOTE
            info = EventInfo.of(dives.add_event(session, dive_id, kind, text, by=by))
        self._hub.publish({"type": "dive_event", "event": _json(info)})
        return info

    def log_current(
        self, kind: str, text: str, *, at: datetime.datetime | None = None, by: str = "system"
    ) -> None:
        """Add a line of the service's to the running dive's log, if one runs; failures are logged.

        Args:
            kind: the event's kind (``gap``, ``alarm`` ...).
            text: what happened.
            at: when (UTC); None: now.
            by: who did it: ``system``, or the user whose request it records (``alarm_ack``).
        """
        dive_id = self._current
        if dive_id is None:
            return

        def write() -> EventInfo:
            with self._store.transaction() as session:
                event = dives.add_event(session, dive_id, kind, text, by=by, at=at)
                return EventInfo.of(event)

        info = retry_store(write, what=f"dive {dive_id} event {kind}")
        if info is not None:
            self._hub.publish({"type": "dive_event", "event": _json(info)})

    def export_csv(self, dive_id: int) -> Path:
        """Write the dive's telemetry and events as CSV under ``export_dir``; returns the file.

        Each export gets a file of its own (``dive-ID-RANDOM.csv``): the caller removes it once
        sent, and two exports of one dive never share one.

        Raises:
            DiveNotFoundError: no such dive.
        """
        self.get(dive_id)
        self.export_dir.mkdir(parents=True, exist_ok=True)
        path = self.export_dir / f"dive-{dive_id}-{secrets.token_hex(4)}.csv"
        return dives.export_dive_csv(self._store, dive_id, path)

    @staticmethod
    def _row(session: Any, dive_id: int) -> Dive:
        try:
            return dives.get_dive(session, dive_id)
        except StoreError:
            raise DiveNotFoundError(f"no dive with id {dive_id}") from None


def _utc(at: datetime.datetime) -> str:
    """``2026-12-15T01:02:03.4Z``: a UTC time to a tenth of a second."""
    return at.astimezone(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-5] + "Z"


def _calibrations_text(session: Session, rig: Rig, medium: str) -> str:
    """The active versions of every kind of ``rig`` in ``medium``, as the first line of a dive."""
    active = versions.list_versions(session, rig=rig, medium=medium, state="active")
    listed = ", ".join(f"{v.kind} #{v.id}" for v in active) or "none"
    return f"{medium}: active calibrations {listed}"


STORE_ATTEMPTS = 3


def retry_store(write: Callable[[], T], *, what: str, attempts: int = STORE_ATTEMPTS) -> T | None:
    """Run ``write`` (a store transaction), again if the database is busy or away.

    Returns:
        Its result, or None when every attempt failed (each failure is logged).
    """
    for attempt in range(1, attempts + 1):
        try:
            return write()
        except (SQLAlchemyError, StoreError) as exc:
            log.warning(
                "%s: store write failed (attempt %d of %d): %s", what, attempt, attempts, exc
            )
    return None
