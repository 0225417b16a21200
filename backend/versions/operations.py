"""What ``vergecal store`` and ``/api/versions`` do with calibration versions, once.

Each function takes an open session (one transaction: the caller commits or rolls back) and
returns the plain JSON data both shells print or send: version objects are
``calib_store.versions.version_dict``'s. Errors are ``calib_store.db.StoreError`` (refused by the
store) or ``ValueError`` (``FormatError``: a bad file), one line each; the shells turn them into
exit 2 or a 4xx.
"""

from __future__ import annotations

import datetime
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from backend.calibration.documents import Document, export_document
from backend.versions import DEFAULT_RIG
from calib_store import blobs, diff, versions
from calib_store.models import Activation, Version

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from calib_store.db import Store


def list_rows(
    session: Session,
    *,
    rig: str | None = None,
    kind: str | None = None,
    medium: str | None = None,
    state: str | None = None,
    method: str | None = None,
    since: datetime.datetime | None = None,
    until: datetime.datetime | None = None,
    limit: int | None = None,
    metrics: bool = False,
) -> list[dict[str, Any]]:
    """The versions that pass the filters, oldest first; ``limit`` keeps the newest N of them.

    Args:
        since: keep versions created at or after this time (aware; ``parse_time``).
        until: keep versions created before this time.
        metrics: give each row ``metrics``, its top-level numeric metrics (``rms_px``,
            ``epipolar_rms_px``, ...; ``metric_summary``), read in one query.
    """
    found = versions.list_versions(
        session, rig=rig, kind=kind, medium=medium, state=state, method=method
    )
    rows = [versions.version_dict(v) for v in found]
    if since is not None or until is not None:
        low = since or datetime.datetime.min.replace(tzinfo=datetime.UTC)
        high = until or datetime.datetime.max.replace(tzinfo=datetime.UTC)
        rows = [r for r in rows if low <= datetime.datetime.fromisoformat(r["created_at"]) < high]
    if limit is not None:
        rows = rows[-limit:]
    if metrics and rows:
        found_metrics = versions.metrics_of(session, [r["id"] for r in rows])
        for row in rows:
            row["metrics"] = metric_summary(found_metrics.get(row["id"], {}))
    return rows


def metric_summary(metrics: dict[str, Any]) -> dict[str, float]:
    """The top-level finite numbers of a version's metrics (no lists, objects or booleans), and
    ``warning_count``, the length of its ``warnings`` (the stereo job's quality checks) when it
    has that list, so the list can mark such a version without reading its detail."""
    summary = {
        name: float(value)
        for name, value in metrics.items()
        if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    }
    if isinstance(metrics.get("warnings"), list):
        summary["warning_count"] = float(len(metrics["warnings"]))
    return summary


def parse_time(text: str, *, end_of_day: bool = False) -> datetime.datetime:
    """A time filter (``--since``, ``?since=``) as an aware UTC time.

    Args:
        text: an ISO date (``2026-12-01``) or date-time (``2026-12-01T14:00``, ``...Z``,
            ``...+02:00``); UTC unless it gives its offset.
        end_of_day: a bare date means the end of that day (the next midnight: ``until``
            includes the day it names), not its start.

    Raises:
        ValueError: not an ISO date or date-time (one line, with an example).
    """
    try:
        when = datetime.datetime.fromisoformat(text.strip())
    except ValueError:
        raise ValueError(f"not a date: {text!r} (give 2026-12-01 or 2026-12-01T14:00)") from None
    if end_of_day and _is_bare_date(text):
        when += datetime.timedelta(days=1)
    return when if when.tzinfo is not None else when.replace(tzinfo=datetime.UTC)


def _is_bare_date(text: str) -> bool:
    try:
        datetime.date.fromisoformat(text.strip())
    except ValueError:
        return False
    return True


def show(session: Session, version_id: int) -> dict[str, Any]:
    """One version with its ``parameters``, ``metrics`` and ``lineage`` (ids, itself first)."""
    version = versions.get_version(session, version_id)
    data = versions.version_dict(version, parameters=True)
    data["lineage"] = [v.id for v in versions.lineage(session, version)]
    return data


def lineage(session: Session, version_id: int) -> dict[str, Any]:
    """Where a version comes from and what was made from it.

    Returns:
        ``{"id", "ancestors", "descendants"}``: ``ancestors`` the version itself, its parent,
        the parent's parent ... (``vergecal store lineage``'s list); ``descendants`` every
        version derived from it, directly or not, by id (each one's ``parent`` says where it
        hangs in the tree).
    """
    from sqlalchemy import select

    chain = versions.lineage(session, version_id)
    parents = {
        row.id: row.parent_id for row in session.execute(select(Version.id, Version.parent_id))
    }
    below: set[int] = set()
    frontier = {version_id}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - below
        below |= frontier
    derived = [versions.get_version(session, i) for i in sorted(below)]
    return {
        "id": version_id,
        "ancestors": [versions.version_dict(v) for v in chain],
        "descendants": [versions.version_dict(v) for v in derived],
    }


def delete_draft(session: Session, version_id: int, *, by: str) -> dict[str, Any]:
    """Delete a draft nothing derives from (and its dataset if no other version uses it).

    Returns:
        ``{"deleted": version}``: the version as it was.

    Raises:
        StoreError: unknown, not a draft, or another version derives from it.
    """
    version = versions.version_dict(versions.get_version(session, version_id))
    versions.delete_draft(session, version_id, by=by)
    return {"deleted": version}


def backup_to(store: Store, path: Path) -> dict[str, Any]:
    """An online backup of the store (database and blobs) into the new folder ``path``.

    Returns:
        ``{"path", "versions", "blobs", "blob_bytes"}``.

    Raises:
        StoreError: a store on a database server (PostgreSQL: ``backup.SERVER_TOOLS``), or
            ``path`` exists and is not empty, or its parent is missing.
    """
    from calib_store import backup

    report = backup.backup(store, path)
    return backup_dict(report)


def backup_dict(report: Any) -> dict[str, Any]:
    """A ``calib_store.backup`` report as JSON data."""
    return {
        "path": str(report.path),
        "versions": report.versions,
        "blobs": report.blobs,
        "blob_bytes": report.blob_bytes,
    }


def diff_pair(session: Session, a_id: int, b_id: int) -> dict[str, Any]:
    """``calib_store.diff`` from version A (the reference) to B, with the rig and verge warnings."""
    a, b = versions.get_version(session, a_id), versions.get_version(session, b_id)
    result = diff.diff_versions(
        a.parameters,
        b.parameters,
        a.metrics,
        b.metrics,
        rigs=(a.rig.name, b.rig.name),
        verge_steps=(a.verge_steps, b.verge_steps),
    )
    return {"a": a.id, "b": b.id, **result.to_dict()}


def change_result(session: Session, result: Version | Activation) -> dict[str, Any]:
    """``{"version": ...}`` after a state change, plus ``"activation"`` when it made a record."""
    if isinstance(result, Activation):
        version = versions.get_version(session, result.version_id)
        return {
            "version": versions.version_dict(version),
            "activation": versions.activation_dict(result),
        }
    return {"version": versions.version_dict(result)}


def approve(session: Session, version_id: int, *, by: str) -> dict[str, Any]:
    """Approve a draft."""
    return change_result(session, versions.approve(session, version_id, by=by))


def activate(session: Session, version_id: int, *, by: str) -> dict[str, Any]:
    """Make a version the active one of its slot (a draft is approved first)."""
    return change_result(session, versions.activate(session, version_id, by=by, approve=True))


def retire(session: Session, version_id: int, *, by: str) -> dict[str, Any]:
    """Retire a version (the active one leaves its slot without an active version)."""
    return change_result(session, versions.retire(session, version_id, by=by))


def rollback(session: Session, rig: str, kind: str, medium: str, *, by: str) -> dict[str, Any]:
    """Re-activate the version that was active before the slot's current one."""
    return change_result(session, versions.rollback(session, rig, kind, medium, by=by))


def history_rows(session: Session, rig: str, kind: str, medium: str) -> list[dict[str, Any]]:
    """The activation records of a slot (activate, rollback, retire), oldest first."""
    return [versions.activation_dict(a) for a in versions.history(session, rig, kind, medium)]


def import_document(
    session: Session,
    blobs_dir: Path,
    doc: Document,
    sources: Sequence[Path],
    *,
    source_name: str,
    by: str,
    code_version: str,
    rig: str | None = None,
    parent_id: int | None = None,
    notes: str = "",
) -> dict[str, Any]:
    """Store a validated document as a draft, its source file(s) kept as the dataset.

    Args:
        session: an open transaction.
        blobs_dir: the store's blob folder.
        doc: the document ``read_document`` validated.
        sources: the file(s) it was read from (a ros export: its two camera files).
        source_name: the name the notes and the dataset mention (the file's name).
        by: the user recorded as its creator.
        code_version: recorded when the document's provenance does not say its own.
        rig: the rig; default the parent's, else ``DEFAULT_RIG``.
        parent_id: the version it derives from.
        notes: free text (default "imported from NAME").

    Returns:
        The new version's object plus ``same_as``: ids of the stored versions that hold the same
        calibration (``same_documents``).
    """
    provenance = doc.parameters.get("provenance")
    if not isinstance(provenance, dict):
        provenance = {}
    parent = None if parent_id is None else versions.get_version(session, parent_id)
    if rig is None:
        rig = parent.rig.name if parent is not None else DEFAULT_RIG
    same = same_documents(session, doc)
    dataset = blobs.put_dataset(
        session, blobs_dir, list(sources), notes=f"imported file(s) of {source_name}"
    )
    version = versions.save_version(
        session,
        rig,
        doc.kind,
        doc.medium,
        doc.parameters,
        doc.metrics,
        created_by=by,
        notes=notes or f"imported from {source_name}",
        code_version=str(provenance.get("code_version") or code_version),
        verge_steps=doc.verge_steps,
        dataset=dataset,
        parent=parent,
    )
    return {**versions.version_dict(version), "same_as": same}


def same_documents(session: Session, doc: Document) -> list[int]:
    """Ids of the stored versions that hold the same calibration as ``doc``.

    The same kind, medium and verge position (the version's ``verge_steps``: a calibration for
    S=0 is not the same as one for no recorded position, the live pipeline matches on it) and
    the same numbers (``calibration_key``): metrics, notes and where the file came from do not
    count, so an opencv export of a version imported back (RMS values lost) is still the same.
    """
    from sqlalchemy import select

    key = calibration_key(doc.kind, doc.parameters)
    rows = session.execute(
        select(Version.id, Version.parameters, Version.verge_steps)
        .where(Version.kind == doc.kind, Version.medium == doc.medium)
        .order_by(Version.id)
    )
    return [
        version_id
        for version_id, stored, steps in rows
        if steps == doc.verge_steps and calibration_key(doc.kind, stored) == key
    ]


STEREO_MODEL_KEYS = ("model", "image_size", "R", "T")
"""Fields of a stereo document that make its camera model (with each camera's K, dist, port)."""


def calibration_key(kind: str, parameters: Any) -> str:
    """What makes two documents of ``kind`` the same calibration, as comparable text.

    A stereo document: its model, image size, R, T and each camera's K, dist (trailing zero
    coefficients dropped: 4 and 5 coefficients with k3 = 0 are one model) and port. Other
    kinds: the whole document (a verged model's or a curve's numbers are all it holds).
    """
    if kind != "stereo" or not isinstance(parameters, dict):
        return _canonical(parameters)
    picked: dict[str, Any] = {k: parameters.get(k) for k in STEREO_MODEL_KEYS}
    for side in ("left", "right"):
        camera = parameters.get(side)
        camera = camera if isinstance(camera, dict) else {}
        dist = list(camera.get("dist") or [])
        while dist and dist[-1] == 0:
            dist.pop()
        picked[side] = {"K": camera.get("K"), "dist": dist, "port": camera.get("port")}
    return _canonical(picked)


def export_file(version: Version, fmt: str, path: Path) -> None:
    """Write a version's calibration in a format (``export_document``; a stereo json export
    carries the version's verge position, the other formats have no place for it).

    Raises:
        FormatError: a format that cannot hold the version.
    """
    export_document(version.kind, version.parameters, fmt, path, verge_steps=version.verge_steps)


def _canonical(document: Any) -> str:
    return json.dumps(document, sort_keys=True, separators=(",", ":"), allow_nan=False)
