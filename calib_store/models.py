"""Tables of the store (SQLAlchemy 2 declarative): rigs, calibration versions, activations,
datasets and blobs, users, the audit log.

Every time is stored in UTC (``UTCDateTime`` gives aware datetimes back, on SQLite too). The
closed sets (kind, medium, state, role, action) are strings with a CHECK constraint, so the
schema reads the same on SQLite and PostgreSQL. "Exactly one active version per rig, kind and
medium" is a partial unique index (``WHERE state = 'active'``).
"""

from __future__ import annotations

import datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    event,
    inspect,
    text,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator

from calib_store.db import StoreError

KINDS = ("intrinsics", "stereo", "verged_model", "underwater", "distance_curve")
MEDIA = ("air", "water")
STATES = ("draft", "approved", "active", "retired")
ROLES = ("operator", "support", "lab", "admin")
ACTIONS = ("activate", "rollback", "retire")

NAMING = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utc_now() -> datetime.datetime:
    """The current time, timezone-aware UTC."""
    return datetime.datetime.now(datetime.UTC)


class UTCDateTime(TypeDecorator[datetime.datetime]):
    """A timestamp stored in UTC and read back timezone-aware (SQLite keeps no zone)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(
        self, value: datetime.datetime | None, dialect: Dialect
    ) -> datetime.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime: the store keeps UTC times only")
        return value.astimezone(datetime.UTC)

    def process_result_value(
        self, value: datetime.datetime | None, dialect: Dialect
    ) -> datetime.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=datetime.UTC)
        return value.astimezone(datetime.UTC)


def _one_of(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    """Declarative base with the constraint naming convention the migrations use."""

    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map: ClassVar[dict[Any, Any]] = {
        dict[str, Any]: JSON,
        datetime.datetime: UTCDateTime,
    }


class Rig(Base):
    """A stereo rig: a unique name, its cameras (free JSON: models, serials, lenses), notes."""

    __tablename__ = "rigs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(120), unique=True)
    cameras: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)


class Blob(Base):
    """A content-addressed file under ``DATA_DIR/blobs``: its sha256 (hex) is its name."""

    __tablename__ = "blobs"

    sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    size: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)


class Dataset(Base):
    """The inputs of a calibration: a manifest of named blobs (images, corner caches)."""

    __tablename__ = "datasets"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    manifest_sha256: Mapped[str] = mapped_column(String(64), index=True)
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)
    entries: Mapped[list[DatasetBlob]] = relationship(
        back_populates="dataset", cascade="all, delete-orphan", order_by="DatasetBlob.name"
    )


class DatasetBlob(Base):
    """One manifest line: the name of a file in a dataset and the blob holding its bytes."""

    __tablename__ = "dataset_blobs"

    dataset_id: Mapped[int] = mapped_column(
        ForeignKey("datasets.id", ondelete="CASCADE"), primary_key=True
    )
    name: Mapped[str] = mapped_column(String(500), primary_key=True)
    blob_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"), index=True)
    dataset: Mapped[Dataset] = relationship(back_populates="entries")


class Version(Base):
    """An immutable calibration version; only ``state`` changes after it is saved.

    ``verge_steps`` is the stepper position(s) it holds for (JSON: null, an integer or a list),
    ``parameters`` the calibration document, ``metrics`` the quality figures, ``method`` how a
    stereo version was made (``calib_store.calibration.calibration_method``; null otherwise).
    """

    __tablename__ = "calibration_versions"
    __table_args__ = (
        CheckConstraint(_one_of("kind", KINDS), name="kind"),
        CheckConstraint(_one_of("medium", MEDIA), name="medium"),
        CheckConstraint(_one_of("state", STATES), name="state"),
        Index(
            "uq_one_active_version",
            "rig_id",
            "kind",
            "medium",
            unique=True,
            sqlite_where=text("state = 'active'"),
            postgresql_where=text("state = 'active'"),
        ),
        Index("ix_calibration_versions_slot", "rig_id", "kind", "medium"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id"))
    kind: Mapped[str] = mapped_column(String(20))
    medium: Mapped[str] = mapped_column(String(10))
    method: Mapped[str | None] = mapped_column(String(40), nullable=True)
    verge_steps: Mapped[Any] = mapped_column(JSON, nullable=True)
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_by: Mapped[str] = mapped_column(String(120))
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)
    notes: Mapped[str] = mapped_column(Text, default="")
    code_version: Mapped[str] = mapped_column(String(120), default="")
    parent_id: Mapped[int | None] = mapped_column(
        ForeignKey("calibration_versions.id"), nullable=True, index=True
    )
    dataset_id: Mapped[int | None] = mapped_column(
        ForeignKey("datasets.id"), nullable=True, index=True
    )
    state: Mapped[str] = mapped_column(String(10), default="draft")

    rig: Mapped[Rig] = relationship(lazy="joined", innerjoin=True)
    parent: Mapped[Version | None] = relationship(remote_side=[id])
    dataset: Mapped[Dataset | None] = relationship()


IMMUTABLE_COLUMNS = tuple(c for c in Version.__table__.columns.keys() if c not in ("id", "state"))
"""Columns of a version that never change once it is saved (a trigger and an ORM guard)."""


class Activation(Base):
    """A state change of a slot (rig, kind, medium): who, when, which version, the previous one."""

    __tablename__ = "activations"
    __table_args__ = (CheckConstraint(_one_of("action", ACTIONS), name="action"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    version_id: Mapped[int] = mapped_column(ForeignKey("calibration_versions.id"), index=True)
    action: Mapped[str] = mapped_column(String(10))
    by: Mapped[str] = mapped_column(String(120))
    at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)
    previous_id: Mapped[int | None] = mapped_column(
        ForeignKey("calibration_versions.id"), nullable=True
    )

    version: Mapped[Version] = relationship(foreign_keys=[version_id])


class User(Base):
    """A user with a role; ``password_hash`` is an scrypt hash string (``calib_store.users``)."""

    __tablename__ = "users"
    __table_args__ = (CheckConstraint(_one_of("role", ROLES), name="role"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(120), unique=True)
    role: Mapped[str] = mapped_column(String(10))
    password_hash: Mapped[str] = mapped_column(String(300))
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)


class AuditEntry(Base):
    """One line of the audit log: who did what, when, to which ids, with JSON details."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    who: Mapped[str] = mapped_column(String(120))
    action: Mapped[str] = mapped_column(String(60), index=True)
    at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now, index=True)
    before_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    after_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    details: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


@event.listens_for(Version, "before_update")
def _refuse_changes(_mapper: Any, _connection: Any, version: Version) -> None:
    """ORM guard: a saved version changes only its ``state`` (the database has a trigger too)."""
    changed = [
        name for name in IMMUTABLE_COLUMNS if inspect(version).attrs[name].history.has_changes()
    ]
    if changed:
        raise StoreError(
            f"version {version.id} is immutable (tried to change {', '.join(changed)}): "
            "derive a new version instead"
        )


LEVELS = ("warning", "critical")


class TelemetrySample(Base):
    """One telemetry reading: UTC time in float seconds since the epoch, source, channel, value.

    Time is a float (seconds, UTC epoch), not a timestamp: the chart query buckets it with plain
    arithmetic in SQL on SQLite and PostgreSQL alike, it is 8 bytes, compares fast in the index,
    and costs no datetime conversion per row on write or read (hundreds of thousands per query).
    The series index ends with ``value``, so the chart query reads the index only (covering).
    """

    __tablename__ = "telemetry_samples"
    __table_args__ = (Index("ix_telemetry_samples_series", "source", "channel", "time", "value"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    time: Mapped[float] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(60))
    channel: Mapped[str] = mapped_column(String(60))
    value: Mapped[float] = mapped_column(Float)


class Dive(Base):
    """A dive of a rig: start, end (None while running), the active calibration at its start."""

    __tablename__ = "dives"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id"), index=True)
    started_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    calibration_version_id: Mapped[int | None] = mapped_column(
        ForeignKey("calibration_versions.id"), nullable=True
    )
    notes: Mapped[str] = mapped_column(Text, default="")
    created_by: Mapped[str] = mapped_column(String(120))

    rig: Mapped[Rig] = relationship(lazy="joined", innerjoin=True)


class DiveEvent(Base):
    """A line of a dive's log: when, what kind (``note``, ``verge``, ``alarm`` ...), text, who."""

    __tablename__ = "dive_events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    dive_id: Mapped[int] = mapped_column(ForeignKey("dives.id"), index=True)
    at: Mapped[datetime.datetime] = mapped_column(UTCDateTime)
    kind: Mapped[str] = mapped_column(String(40))
    text: Mapped[str] = mapped_column(Text, default="")
    by: Mapped[str] = mapped_column(String(120))


class Alarm(Base):
    """An alarm: raised by a rule at a level with a value, acknowledged (by whom), cleared."""

    __tablename__ = "alarms"
    __table_args__ = (CheckConstraint(_one_of("level", LEVELS), name="level"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    rule: Mapped[str] = mapped_column(String(120), index=True)
    level: Mapped[str] = mapped_column(String(10))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)
    message: Mapped[str] = mapped_column(Text, default="")
    dive_id: Mapped[int | None] = mapped_column(ForeignKey("dives.id"), nullable=True, index=True)
    raised_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime)
    acknowledged_by: Mapped[str | None] = mapped_column(String(120), nullable=True)
    acknowledged_at: Mapped[datetime.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    cleared_at: Mapped[datetime.datetime | None] = mapped_column(UTCDateTime, nullable=True)


JOB_KINDS = ("stereo", "verged", "underwater", "curve")
JOB_STATES = ("queued", "running", "finished", "failed", "cancelled")


class Job(Base):
    """A calibration job: what it computes from which inputs, where it is, and what it made.

    ``stage``, ``percent`` and ``eta_s`` (seconds left, estimated) are the worker's progress;
    ``result_version_id`` the draft version a finished job saved; ``error`` why it failed.
    """

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint(_one_of("kind", JOB_KINDS), name="kind"),
        CheckConstraint(_one_of("state", JOB_STATES), name="state"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(20))
    state: Mapped[str] = mapped_column(String(10), default="queued", index=True)
    created_by: Mapped[str] = mapped_column(String(120))
    created_at: Mapped[datetime.datetime] = mapped_column(UTCDateTime, default=utc_now)
    started_at: Mapped[datetime.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    finished_at: Mapped[datetime.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    stage: Mapped[str] = mapped_column(String(40), default="")
    percent: Mapped[float] = mapped_column(Float, default=0.0)
    eta_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    inputs: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    worker_pid: Mapped[int | None] = mapped_column(Integer, nullable=True)
    result_version_id: Mapped[int | None] = mapped_column(
        ForeignKey("calibration_versions.id"), nullable=True
    )
    error: Mapped[str] = mapped_column(Text, default="")
