"""The audit log: one row per state change, written in the caller's transaction."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from calib_store.models import AuditEntry


def record(
    session: Session,
    *,
    who: str,
    action: str,
    before_id: int | None = None,
    after_id: int | None = None,
    details: dict[str, Any] | None = None,
) -> AuditEntry:
    """Add an audit line to ``session`` (committed, or rolled back, with the change it records).

    Args:
        session: the session of the change being recorded.
        who: user name.
        action: what happened, e.g. ``"version.activate"``.
        before_id: id of the object before the change (e.g. the previously active version).
        after_id: id of the object after it (e.g. the version activated).
        details: JSON-serialisable context.
    """
    entry = AuditEntry(
        who=who, action=action, before_id=before_id, after_id=after_id, details=details or {}
    )
    session.add(entry)
    return entry


def entries(session: Session, *, action_prefix: str = "", limit: int = 1000) -> list[AuditEntry]:
    """The newest audit lines first, optionally only actions starting with ``action_prefix``."""
    query = select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit)
    if action_prefix:
        query = query.where(AuditEntry.action.startswith(action_prefix))
    return list(session.scalars(query))
