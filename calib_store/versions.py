"""Calibration versions: save, derive, approve, activate, roll back, retire, list, lineage.

A version is immutable once saved; a "change" is ``derive``, a new version whose parent is the
old one. Only ``state`` moves, along these transitions (anything else is a ``StoreError``):

- ``draft -> approved`` (``approve``);
- ``approved | retired -> active`` (``activate``; re-activating a retired version is how an older
  calibration is brought back on purpose). A draft is activated only with ``approve=True``, which
  records the approval first. The previously active version of the same rig, kind and medium
  becomes ``retired`` in the same transaction;
- ``active -> retired`` and ``retired -> active`` by ``rollback``: the version that was active
  before the current one was (last) activated comes back, and the current one is retired;
  repeated rollbacks walk further back;
- ``draft | approved | active -> retired`` (``retire``); a retired version stays in the history.

Every function works in the caller's session and transaction (``Store.transaction()``), adds its
audit lines there, and flushes; nothing is committed here, so a failure leaves the store as it was.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from typing import Any

from sqlalchemy import exists, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, defer

from calib_store import audit
from calib_store.calibration import METHODS, calibration_method
from calib_store.db import StoreError
from calib_store.models import KINDS, MEDIA, STATES, Activation, Dataset, Rig, Version

DERIVABLE = ("medium", "verge_steps", "parameters", "metrics", "notes", "code_version", "dataset")
"""What ``derive`` may change; the rig and the kind of a version are its identity."""


def get_rig(
    session: Session,
    name: str,
    *,
    create: bool = False,
    cameras: dict[str, Any] | None = None,
    notes: str = "",
    by: str = "system",
) -> Rig:
    """The rig called ``name``; created (and audited) when missing and ``create`` is set.

    Raises:
        StoreError: no such rig and ``create`` is False (the message lists the rigs there
            are), or an empty name.
    """
    if not name or not name.strip():
        raise StoreError("a rig needs a non-empty name")
    rig = session.scalar(select(Rig).where(Rig.name == name))
    if rig is not None:
        return rig
    if not create:
        names = list(session.scalars(select(Rig.name).order_by(Rig.name)))
        known = f" (the store's rigs: {', '.join(names)})" if names else ""
        raise StoreError(f"no rig named {name!r}{known}")
    rig = Rig(name=name, cameras=_json_copy(cameras or {}, "cameras"), notes=notes)
    try:
        with session.begin_nested():  # a savepoint: a lost race leaves the transaction usable
            session.add(rig)
            session.flush()
    except IntegrityError:
        # Another transaction created it since the select above and has committed (PostgreSQL
        # waits for it on the unique index; SQLite writers take turns and never get here).
        created = session.scalar(select(Rig).where(Rig.name == name))
        if created is None:
            raise
        return created
    audit.record(session, who=by, action="rig.add", after_id=rig.id, details={"name": name})
    return rig


def save_version(
    session: Session,
    rig: Rig | str,
    kind: str,
    medium: str,
    parameters: dict[str, Any],
    metrics: dict[str, Any] | None = None,
    *,
    parent: Version | int | None = None,
    dataset: Dataset | int | None = None,
    created_by: str,
    notes: str = "",
    code_version: str = "",
    verge_steps: Any = None,
) -> Version:
    """Store a new draft version (a rig given by name is created if missing).

    Args:
        session: the session of the caller's transaction.
        rig: the rig, or its name.
        kind: one of ``KINDS``.
        medium: ``"air"`` or ``"water"``.
        parameters: the calibration document (JSON object; copied).
        metrics: quality figures (JSON object; copied).
        parent: the version this one derives from.
        dataset: the dataset (images, corner caches) it was computed from.
        created_by: user name.
        notes: free text.
        code_version: the code that computed it.
        verge_steps: the stepper position(s) it holds for: None, an integer or a JSON list.

    Raises:
        StoreError: bad kind or medium, parameters not a JSON object, unknown parent or dataset.
    """
    if kind not in KINDS:
        raise StoreError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if medium not in MEDIA:
        raise StoreError(f"medium must be one of {', '.join(MEDIA)}, got {medium!r}")
    if not isinstance(parameters, dict):
        raise StoreError("the parameters of a version must be a JSON object")
    if not created_by:
        raise StoreError("a version needs created_by (a user name)")
    if isinstance(rig, str):
        rig = get_rig(session, rig, create=True, by=created_by)
    parent_version = None if parent is None else get_version(session, parent)
    if parent_version is not None and parent_version.rig_id != rig.id:
        raise StoreError(
            f"parent version {parent_version.id} belongs to rig {parent_version.rig.name!r}, "
            f"not {rig.name!r}"
        )
    dataset_row = None if dataset is None else _dataset(session, dataset)
    version = Version(
        rig=rig,
        kind=kind,
        medium=medium,
        method=calibration_method(parameters),
        verge_steps=_json_copy(verge_steps, "verge_steps"),
        parameters=_json_copy(parameters, "parameters"),
        metrics=_json_copy(metrics or {}, "metrics"),
        created_by=created_by,
        notes=notes,
        code_version=code_version,
        parent=parent_version,
        dataset=dataset_row,
        state="draft",
    )
    session.add(version)
    session.flush()
    audit.record(
        session,
        who=created_by,
        action="version.save",
        before_id=parent_version.id if parent_version else None,
        after_id=version.id,
        details={"rig": rig.name, "kind": kind, "medium": medium},
    )
    return version


def derive(session: Session, version: Version | int, *, created_by: str, **changes: Any) -> Version:
    """A new draft version equal to ``version`` but for ``changes``, with ``version`` as parent.

    Args:
        session: the session of the caller's transaction.
        version: the version to derive from.
        created_by: user name.
        **changes: any of ``DERIVABLE`` (``dataset`` a Dataset, an id or None).

    Raises:
        StoreError: a change outside ``DERIVABLE``, or what ``save_version`` refuses.
    """
    old = get_version(session, version)
    unknown = sorted(set(changes) - set(DERIVABLE))
    if unknown:
        raise StoreError(
            f"cannot change {', '.join(unknown)} of a version (derivable: {', '.join(DERIVABLE)})"
        )
    fields: dict[str, Any] = {
        "medium": old.medium,
        "verge_steps": old.verge_steps,
        "parameters": old.parameters,
        "metrics": old.metrics,
        "notes": old.notes,
        "code_version": old.code_version,
        "dataset": old.dataset_id,
        **changes,
    }
    return save_version(
        session,
        old.rig,
        old.kind,
        fields["medium"],
        fields["parameters"],
        fields["metrics"],
        parent=old,
        dataset=fields["dataset"],
        created_by=created_by,
        notes=fields["notes"],
        code_version=fields["code_version"],
        verge_steps=fields["verge_steps"],
    )


def get_version(session: Session, version: Version | int) -> Version:
    """The version with this id (or the given one, re-read in ``session``).

    Raises:
        StoreError: no such version.
    """
    version_id = version.id if isinstance(version, Version) else version
    if isinstance(version_id, bool) or not isinstance(version_id, int):
        raise StoreError(f"a version id is an integer, got {version_id!r}")
    found = session.get(Version, version_id, populate_existing=True)
    if found is None:
        raise StoreError(f"no calibration version {version_id}")
    return found


def approve(session: Session, version: Version | int, *, by: str) -> Version:
    """Mark a draft approved (audited).

    Raises:
        StoreError: the version is not a draft.
    """
    found = get_version(session, version)
    if found.state != "draft":
        raise StoreError(f"version {found.id} is {found.state}: only a draft can be approved")
    _set_state(session, found, "approved", by=by, action="version.approve")
    return found


def active_version(session: Session, rig: Rig | str, kind: str, medium: str) -> Version | None:
    """The active version of this rig, kind and medium, or None."""
    rig_row = _rig(session, rig)
    return session.scalar(
        select(Version)
        .where(
            Version.rig_id == rig_row.id,
            Version.kind == kind,
            Version.medium == medium,
            Version.state == "active",
        )
        .with_for_update(of=Version)
    )


def activate(
    session: Session, version: Version | int, *, by: str, approve: bool = False
) -> Activation:
    """Make ``version`` the active one of its rig, kind and medium; retire the previous one.

    Args:
        session: the session of the caller's transaction.
        version: an approved or retired version (a draft with ``approve=True``).
        by: user name.
        approve: approve a draft first (recorded as its own audit line).

    Returns:
        The activation record (who, when, previous active id).

    Raises:
        StoreError: the version is active already, or a draft without ``approve``.
    """
    found = get_version(session, version)
    if found.state == "draft":
        if not approve:
            raise StoreError(f"version {found.id} is a draft: approve it before activating it")
        _set_state(session, found, "approved", by=by, action="version.approve")
    elif found.state == "active":
        raise StoreError(f"version {found.id} is active already")
    return _make_active(session, found, by=by, action="activate")


def rollback(session: Session, rig: Rig | str, kind: str, medium: str, *, by: str) -> Activation:
    """Re-activate the version that was active before the current one was last activated.

    Raises:
        StoreError: no active version, or nothing was active before it.
    """
    current = active_version(session, rig, kind, medium)
    rig_name = _rig(session, rig).name
    if current is None:
        raise StoreError(f"rig {rig_name!r} has no active {kind} version in {medium} to roll back")
    previous_id = session.scalar(
        select(Activation.previous_id)
        .where(Activation.version_id == current.id, Activation.action == "activate")
        .order_by(Activation.id.desc())
        .limit(1)
    )
    if previous_id is None:
        raise StoreError(
            f"version {current.id} of rig {rig_name!r} ({kind}, {medium}) was the first active "
            "one: nothing to roll back to"
        )
    return _make_active(session, get_version(session, previous_id), by=by, action="rollback")


def retire(session: Session, version: Version | int, *, by: str) -> Version:
    """Retire a version; retiring the active one leaves its slot with no active version.

    Raises:
        StoreError: the version is retired already.
    """
    found = get_version(session, version)
    if found.state == "retired":
        raise StoreError(f"version {found.id} is retired already")
    was_active = found.state == "active"
    _set_state(session, found, "retired", by=by, action="version.retire")
    if was_active:
        session.add(Activation(version_id=found.id, action="retire", by=by, previous_id=found.id))
        session.flush()
    return found


def delete_draft(session: Session, version: Version | int, *, by: str) -> None:
    """Delete a draft that nothing derives from; its dataset goes too if no other version uses it.

    The dataset's blobs stay on disk until ``blobs.gc`` finds them unreferenced.

    Raises:
        StoreError: not a draft, or another version has it as parent.
    """
    found = get_version(session, version)
    if found.state != "draft":
        raise StoreError(f"version {found.id} is {found.state}: only a draft can be deleted")
    derived = list(
        session.scalars(
            select(Version.id).where(Version.parent_id == found.id).order_by(Version.id)
        )
    )
    if derived:
        raise StoreError(
            f"version {found.id} has derived versions ({', '.join(map(str, derived))}): "
            "it cannot be deleted"
        )
    dataset_id = found.dataset_id
    session.delete(found)
    session.flush()
    if dataset_id is not None:
        used = session.scalar(select(exists().where(Version.dataset_id == dataset_id)))
        if not used:
            session.delete(_dataset(session, dataset_id))
    audit.record(
        session,
        who=by,
        action="version.delete",
        before_id=found.id,
        details={"dataset": dataset_id},
    )
    session.flush()


def history(session: Session, rig: Rig | str, kind: str, medium: str) -> list[Activation]:
    """Activations, rollbacks and retirements of this slot, oldest first."""
    rig_row = _rig(session, rig)
    return list(
        session.scalars(
            select(Activation)
            .join(Version, Activation.version_id == Version.id)
            .where(Version.rig_id == rig_row.id, Version.kind == kind, Version.medium == medium)
            .order_by(Activation.id)
        )
    )


def lineage(session: Session, version: Version | int) -> list[Version]:
    """The version, its parent, the parent's parent ... up to the first one."""
    chain = [get_version(session, version)]
    while chain[-1].parent_id is not None:
        chain.append(get_version(session, chain[-1].parent_id))
    return chain


def list_versions(
    session: Session,
    *,
    rig: Rig | str | None = None,
    kind: str | None = None,
    medium: str | None = None,
    state: str | None = None,
    method: str | None = None,
) -> list[Version]:
    """Versions matching every filter given, by id (``method``: see ``calibration_method``).

    Raises:
        StoreError: a filter value outside its closed set, or an unknown rig.
    """
    # The documents stay in the database until a caller reads one (lists of years of versions).
    query = (
        select(Version)
        .options(defer(Version.parameters), defer(Version.metrics))
        .order_by(Version.id)
    )
    filters = (("kind", kind, KINDS), ("medium", medium, MEDIA), ("method", method, METHODS))
    for name, value, allowed in filters:
        if value is not None:
            if value not in allowed:
                raise StoreError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
            query = query.where(getattr(Version, name) == value)
    if state is not None:
        if state not in STATES:
            raise StoreError(f"state must be one of {', '.join(STATES)}, got {state!r}")
        query = query.where(Version.state == state)
    if rig is not None:
        query = query.where(Version.rig_id == _rig(session, rig).id)
    return list(session.scalars(query))


def metrics_of(session: Session, ids: Sequence[int]) -> dict[int, dict[str, Any]]:
    """The ``metrics`` of the versions ``ids``, one query per 500 ids (``list_versions`` defers
    them); unknown ids are left out."""
    found: dict[int, dict[str, Any]] = {}
    for start in range(0, len(ids), 500):
        query = select(Version.id, Version.metrics).where(Version.id.in_(ids[start : start + 500]))
        found.update({row.id: row.metrics or {} for row in session.execute(query)})
    return found


def count_versions(session: Session) -> int:
    """How many versions the store holds."""
    return session.scalar(select(func.count()).select_from(Version)) or 0


def version_dict(version: Version, *, parameters: bool = False) -> dict[str, Any]:
    """The JSON object of a version (the ``vergecal store`` contract fields and more).

    Args:
        version: the version.
        parameters: include the calibration document and the metrics.
    """
    data: dict[str, Any] = {
        "id": version.id,
        "rig": version.rig.name,
        "kind": version.kind,
        "medium": version.medium,
        "method": version.method,
        "state": version.state,
        "parent": version.parent_id,
        "created_at": version.created_at.isoformat(timespec="seconds"),
        "created_by": version.created_by,
        "verge_steps": version.verge_steps,
        "dataset": version.dataset_id,
        "code_version": version.code_version,
        "notes": version.notes,
    }
    if parameters:
        data["parameters"] = version.parameters
        data["metrics"] = version.metrics
    return data


def activation_dict(activation: Activation) -> dict[str, Any]:
    """The JSON object of an activation record."""
    return {
        "version": activation.version_id,
        "action": activation.action,
        "by": activation.by,
        "at": activation.at.isoformat(timespec="seconds"),
        "previous": activation.previous_id,
    }


def _make_active(session: Session, version: Version, *, by: str, action: str) -> Activation:
    """Retire the slot's active version (if any), then activate ``version``; both audited.

    The rig's row is locked first (``SELECT ... FOR NO KEY UPDATE`` on PostgreSQL; SQLite
    writers are serialised by ``BEGIN IMMEDIATE``), so two activations in one rig run one after
    the other. Not ``FOR UPDATE``: a transaction that inserted a version of the rig holds a
    ``KEY SHARE`` lock on its row (the foreign key), which ``FOR UPDATE`` waits for, so two
    save-and-activate transactions deadlocked; ``NO KEY UPDATE`` conflicts only with itself.
    """
    session.execute(select(Rig.id).where(Rig.id == version.rig_id).with_for_update(key_share=True))
    current = active_version(session, version.rig, version.kind, version.medium)
    if current is not None:
        _set_state(session, current, "retired", by=by, action="version.retire", after_id=version.id)
    try:
        _set_state(
            session,
            version,
            "active",
            by=by,
            action=f"version.{action}",
            before_id=current.id if current else None,
        )
        record = Activation(
            version_id=version.id,
            action=action,
            by=by,
            previous_id=current.id if current else None,
        )
        session.add(record)
        session.flush()
    except IntegrityError:
        raise StoreError(
            f"another version of rig {version.rig.name!r} ({version.kind}, {version.medium}) "
            "became active at the same time: try again"
        ) from None
    return record


def _set_state(
    session: Session,
    version: Version,
    state: str,
    *,
    by: str,
    action: str,
    before_id: int | None = None,
    after_id: int | None = None,
) -> None:
    old = version.state
    version.state = state
    # Flush now: the partial unique index sees one active version per slot at every step.
    session.flush()
    audit.record(
        session,
        who=by,
        action=action,
        before_id=before_id if before_id is not None else version.id,
        after_id=after_id if after_id is not None else version.id,
        details={"version": version.id, "from": old, "to": state},
    )


def _rig(session: Session, rig: Rig | str) -> Rig:
    return rig if isinstance(rig, Rig) else get_rig(session, rig)


def _dataset(session: Session, dataset: Dataset | int) -> Dataset:
    dataset_id = dataset.id if isinstance(dataset, Dataset) else dataset
    found = session.get(Dataset, dataset_id)
    if found is None:
        raise StoreError(f"no dataset {dataset_id}")
    return found


def _json_copy(value: Any, name: str) -> Any:
    """A deep copy of ``value`` after checking it is strict JSON (no NaN, no foreign types)."""
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{name} must be plain JSON: {exc}") from None
    return copy.deepcopy(value)


__all__ = [
    "DERIVABLE",
    "activate",
    "activation_dict",
    "active_version",
    "approve",
    "count_versions",
    "delete_draft",
    "derive",
    "get_rig",
    "get_version",
    "history",
    "lineage",
    "list_versions",
    "retire",
    "rollback",
    "save_version",
    "version_dict",
]
