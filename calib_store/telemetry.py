"""Canister telemetry: samples written in batches, down-sampled range queries for charts, retention.

A sample is (time, source, channel, value): ``time`` UTC in float seconds since the epoch (see
``calib_store.models.TelemetrySample`` for why a float), ``source`` the device (``"canister"``),
``channel`` the reading (``"cpu_c"``, ``"humidity_pct"``), ``value`` a float in the channel's unit.
The chart query splits ``[start, end)`` into at most ``max_points`` equal buckets and returns
per bucket the min, max and mean computed in SQL (``GROUP BY`` the bucket number), so a one-sample
spike stays visible on a chart of an 8-hour dive.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sqlalchemy import ColumnElement, Integer, case, cast, delete, func, select

from calib_store.db import Store, StoreError
from calib_store.models import TelemetrySample

BATCH_ROWS = 10_000
"""Samples per transaction in ``write_samples``."""

RETENTION_CHUNK = 20_000
"""Samples deleted per transaction in ``apply_retention`` (short locks for live writers)."""

INSERT_SQL = "INSERT INTO telemetry_samples (time, source, channel, value) VALUES"

Row = tuple[float | datetime.datetime, str, str, float]
"""A sample to write: (time, source, channel, value)."""


@dataclass(frozen=True)
class Series:
    """A down-sampled series of one (source, channel); only buckets holding samples appear.

    Attributes:
        time: (N,) float64 seconds (UTC epoch), the start of each bucket.
        min: (N,) float64, the smallest value in each bucket.
        max: (N,) float64, the largest value in each bucket.
        mean: (N,) float64, the mean value in each bucket.
        count: (N,) int64, the number of samples in each bucket.
        bucket_s: the bucket width, seconds.
    """

    time: npt.NDArray[np.float64]
    min: npt.NDArray[np.float64]
    max: npt.NDArray[np.float64]
    mean: npt.NDArray[np.float64]
    count: npt.NDArray[np.int64]
    bucket_s: float


def to_seconds(value: float | datetime.datetime) -> float:
    """UTC seconds since the epoch from a float or an aware datetime.

    Raises:
        StoreError: a naive datetime, or a time that is not finite.
    """
    if isinstance(value, datetime.datetime):
        if value.tzinfo is None:
            raise StoreError("naive datetime: the store keeps UTC times only")
        return value.timestamp()
    seconds = float(value)
    if not math.isfinite(seconds):
        raise StoreError(f"a time must be finite, got {value!r}")
    return seconds


def write_samples(store: Store, rows: Iterable[Row], *, batch_rows: int = BATCH_ROWS) -> int:
    """Append samples, one transaction (one ``executemany``) per batch of ``batch_rows``.

    A batch is written whole or not at all; the batches before a failing one stay written.

    Args:
        store: the open store.
        rows: (time, source, channel, value) tuples; time in UTC seconds or an aware datetime.
        batch_rows: samples per transaction.

    Returns:
        The number of samples written.

    Raises:
        StoreError: a time or value that is not a finite number, an empty source or channel
            (nothing of that batch is written).
    """
    written = 0
    batch: list[tuple[float, str, str, float]] = []
    for time, source, channel, value in rows:
        batch.append(_sample(time, source, channel, value))
        if len(batch) >= batch_rows:
            written += _insert(store, batch)
            batch = []
    if batch:
        written += _insert(store, batch)
    return written


def query(
    store: Store,
    source: str,
    channel: str,
    start: float | datetime.datetime,
    end: float | datetime.datetime,
    *,
    max_points: int = 2000,
) -> Series:
    """The samples of (source, channel) in ``[start, end)``, down-sampled to ``max_points`` buckets.

    Args:
        store: the open store.
        source: e.g. ``"canister"``.
        channel: e.g. ``"cpu_c"``.
        start: UTC seconds or an aware datetime (inclusive).
        end: UTC seconds or an aware datetime (exclusive), after ``start``.
        max_points: the number of equal buckets ``[start, end)`` is split into (at least 1).

    Returns:
        The non-empty buckets in time order, with min / max / mean / count of each.

    Raises:
        StoreError: ``end`` not after ``start``, ``max_points`` < 1.
    """
    t0, t1 = to_seconds(start), to_seconds(end)
    if not t1 > t0:
        raise StoreError(f"the end of a query ({t1}) must be after its start ({t0})")
    if max_points < 1:
        raise StoreError(f"max_points must be at least 1, got {max_points}")
    width = (t1 - t0) / max_points
    bucket = _bucket(store, t0, width, max_points)
    statement = (
        select(
            bucket.label("bucket"),
            func.min(TelemetrySample.value),
            func.max(TelemetrySample.value),
            func.avg(TelemetrySample.value),
            func.count(),
        )
        .where(
            TelemetrySample.source == source,
            TelemetrySample.channel == channel,
            TelemetrySample.time >= t0,
            TelemetrySample.time < t1,
        )
        .group_by("bucket")
        .order_by("bucket")
    )
    with store.sessions() as session:
        rows = session.execute(statement).all()
    table = np.array(rows, dtype=np.float64).reshape(-1, 5)
    return Series(
        time=t0 + table[:, 0] * width,
        min=table[:, 1].copy(),
        max=table[:, 2].copy(),
        mean=table[:, 3].copy(),
        count=table[:, 4].astype(np.int64),
        bucket_s=width,
    )


def series_names(store: Store) -> list[tuple[str, str]]:
    """Every (source, channel) holding samples, sorted."""
    statement = (
        select(TelemetrySample.source, TelemetrySample.channel)
        .distinct()
        .order_by(TelemetrySample.source, TelemetrySample.channel)
    )
    with store.sessions() as session:
        return [(s, c) for s, c in session.execute(statement)]


def raw_samples(
    store: Store,
    series: Sequence[tuple[str, str]],
    start: float | datetime.datetime,
    end: float | datetime.datetime,
) -> list[tuple[float, str, str, float]]:
    """Every sample of ``series`` in ``[start, end]``, (time, source, channel, value) by time."""
    t0, t1 = to_seconds(start), to_seconds(end)
    out: list[tuple[float, str, str, float]] = []
    with store.sessions() as session:
        for source, channel in series:
            statement = select(TelemetrySample.time, TelemetrySample.value).where(
                TelemetrySample.source == source,
                TelemetrySample.channel == channel,
                TelemetrySample.time >= t0,
                TelemetrySample.time <= t1,
            )
            out.extend((t, source, channel, v) for t, v in session.execute(statement))
    out.sort(key=lambda row: (row[0], row[1], row[2]))
    return out


def apply_retention(
    store: Store, older_than: float | datetime.datetime, *, chunk_rows: int = RETENTION_CHUNK
) -> int:
    """Delete the samples older than ``older_than``, ``chunk_rows`` per transaction.

    Short transactions keep the write lock free for live writers between chunks.

    Args:
        store: the open store.
        older_than: UTC seconds or an aware datetime; samples strictly before it go.
        chunk_rows: samples deleted per transaction.

    Returns:
        The number of samples deleted.
    """
    cutoff = to_seconds(older_than)
    deleted = 0
    while True:
        ids = (
            select(TelemetrySample.id)
            .where(TelemetrySample.time < cutoff)
            .limit(chunk_rows)
            .scalar_subquery()
        )
        with store.transaction() as session:
            result = session.execute(
                delete(TelemetrySample).where(TelemetrySample.id.in_(ids)),
                execution_options={"synchronize_session": False},
            )
            count = int(getattr(result, "rowcount", 0) or 0)
        deleted += count
        if count < chunk_rows:
            return deleted


def _sample(
    time: float | datetime.datetime, source: str, channel: str, value: float
) -> tuple[float, str, str, float]:
    if not source or not channel:
        raise StoreError("a telemetry sample needs a non-empty source and channel")
    number = float(value)
    if not math.isfinite(number):
        raise StoreError(f"telemetry value of {source}/{channel} must be finite, got {value!r}")
    return (to_seconds(time), source, channel, number)


def _insert(store: Store, batch: list[tuple[float, str, str, float]]) -> int:
    # The driver's executemany on plain tuples: SQLAlchemy's per-row parameter processing of a
    # Core insert() cost more than the insert itself (profiled: 0.8 s vs 0.55 s per 200,000).
    with store.transaction() as session:
        connection = session.connection()
        mark = "?" if connection.dialect.paramstyle == "qmark" else "%s"
        connection.exec_driver_sql(f"{INSERT_SQL} ({', '.join([mark] * 4)})", batch)
    return len(batch)


def _bucket(store: Store, t0: float, width: float, buckets: int) -> ColumnElement[int]:
    """The bucket number of ``time`` in SQL: ``floor((time - t0) / width)``, at most buckets - 1.

    SQLite's ``CAST(x AS INTEGER)`` truncates (the same as floor for ``x >= 0``, which the
    ``time >= t0`` filter ensures); PostgreSQL's rounds, so it gets ``floor`` first.
    """
    scaled = (TelemetrySample.time - t0) / width
    if store.engine.dialect.name == "sqlite":
        number: ColumnElement[int] = cast(scaled, Integer)
    else:
        number = cast(func.floor(scaled), Integer)
    return case((number >= buckets, buckets - 1), else_=number)
