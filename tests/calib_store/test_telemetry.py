"""Telemetry samples: batch writes, down-sampled chart queries (SQLite and PostgreSQL), retention;
migration 0002 from empty and from 0001 with data in it."""

from __future__ import annotations

import datetime
import math
from pathlib import Path

import numpy as np
import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import func, inspect, select

from calib_store import telemetry, versions
from calib_store.db import Store, StoreError, alembic_config, make_engine, open_store, sqlite_url
from calib_store.models import Base, TelemetrySample, Version

T0 = 1_800_000_000.0
NEW_TABLES = {"telemetry_samples", "dives", "dive_events", "alarms"}


def _series(n: int, *, hz: float = 10.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n) / hz
    v = 40.0 + 5.0 * np.sin(np.arange(n) / 50.0) + rng.normal(0.0, 0.3, n)
    return t, v


def _write(store: Store, channel: str, t: np.ndarray, v: np.ndarray, **kwargs: int) -> int:
    rows = ((float(a), "canister", channel, float(b)) for a, b in zip(t, v, strict=True))
    return telemetry.write_samples(store, rows, **kwargs)


def _count(store: Store) -> int:
    with store.sessions() as session:
        return int(session.scalar(select(func.count()).select_from(TelemetrySample)) or 0)


def test_query_gives_min_max_mean_per_bucket_as_numpy_does(any_store: Store) -> None:
    t, v = _series(5000)
    v[1234] = 95.0  # a one-sample spike
    assert _write(any_store, "cpu_c", t, v, batch_rows=700) == 5000
    _write(any_store, "ssd_c", t, v + 100.0)
    start, end = T0, T0 + 500.0
    series = telemetry.query(any_store, "canister", "cpu_c", start, end, max_points=100)
    assert series.bucket_s == pytest.approx(5.0)
    index = np.floor((t - start) / 5.0).astype(int)
    expected = [v[index == b] for b in range(100)]
    assert series.time.shape == (100,)
    np.testing.assert_allclose(series.time, start + 5.0 * np.arange(100))
    np.testing.assert_array_equal(series.count, [len(e) for e in expected])
    np.testing.assert_allclose(series.min, [e.min() for e in expected], rtol=1e-12)
    np.testing.assert_allclose(series.max, [e.max() for e in expected], rtol=1e-12)
    np.testing.assert_allclose(series.mean, [e.mean() for e in expected], rtol=1e-9)
    assert series.max.max() == 95.0
    assert series.count.sum() == 5000


def test_range_is_half_open_and_empty_buckets_are_left_out(any_store: Store) -> None:
    t = np.array([T0, T0 + 1.0, T0 + 9.5, T0 + 10.0])
    _write(any_store, "cpu_c", t, np.array([1.0, 2.0, 3.0, 4.0]))
    series = telemetry.query(any_store, "canister", "cpu_c", T0, T0 + 10.0, max_points=10)
    np.testing.assert_allclose(series.time, [T0, T0 + 1.0, T0 + 9.0])
    np.testing.assert_allclose(series.mean, [1.0, 2.0, 3.0])
    one = telemetry.query(any_store, "canister", "cpu_c", T0, T0 + 10.0, max_points=1)
    assert one.count.tolist() == [3] and one.max.tolist() == [3.0]
    none = telemetry.query(any_store, "canister", "nope", T0, T0 + 10.0)
    assert none.time.shape == (0,) and none.count.dtype == np.int64


def test_the_last_bucket_takes_a_time_rounded_up_to_the_end(any_store: Store) -> None:
    end = T0 + 0.3
    _write(any_store, "cpu_c", np.array([np.nextafter(end, 0.0)]), np.array([7.0]))
    series = telemetry.query(any_store, "canister", "cpu_c", T0, end, max_points=3)
    assert series.count.tolist() == [1]
    assert series.time[0] == pytest.approx(T0 + 0.2)


def test_aware_datetimes_are_utc_seconds_and_naive_ones_are_refused(any_store: Store) -> None:
    when = datetime.datetime(2027, 1, 1, 12, tzinfo=datetime.timezone(datetime.timedelta(hours=2)))
    telemetry.write_samples(any_store, [(when, "canister", "hum_pct", 55.0)])
    series = telemetry.query(
        any_store, "canister", "hum_pct", when.timestamp() - 1, when + datetime.timedelta(hours=1)
    )
    assert series.count.tolist() == [1]
    with pytest.raises(StoreError, match="naive"):
        telemetry.write_samples(any_store, [(datetime.datetime(2027, 1, 1), "c", "x", 1.0)])


@pytest.mark.parametrize(
    "row",
    [
        (T0, "canister", "cpu_c", math.nan),
        (T0, "canister", "cpu_c", math.inf),
        (math.nan, "canister", "cpu_c", 1.0),
        (T0, "", "cpu_c", 1.0),
        (T0, "canister", "", 1.0),
    ],
)
def test_a_bad_sample_refuses_its_whole_batch_only(
    store: Store, row: tuple[float, str, str, float]
) -> None:
    good = [(T0 + i, "canister", "cpu_c", float(i)) for i in range(10)]
    with pytest.raises(StoreError):
        telemetry.write_samples(store, [*good, row, *good], batch_rows=10)
    assert _count(store) == 10


def test_bad_queries_are_refused(store: Store) -> None:
    with pytest.raises(StoreError, match="after its start"):
        telemetry.query(store, "canister", "cpu_c", T0, T0)
    with pytest.raises(StoreError, match="max_points"):
        telemetry.query(store, "canister", "cpu_c", T0, T0 + 1, max_points=0)


def test_retention_deletes_only_older_samples_in_chunks(any_store: Store) -> None:
    t, v = _series(2500)
    _write(any_store, "cpu_c", t, v)
    _write(any_store, "ssd_c", t, v)
    cutoff = T0 + 100.0  # 1000 samples per channel before it
    assert telemetry.apply_retention(any_store, cutoff, chunk_rows=300) == 2000
    assert _count(any_store) == 3000
    with any_store.sessions() as session:
        assert session.scalar(select(func.min(TelemetrySample.time))) == cutoff
    assert telemetry.apply_retention(any_store, cutoff) == 0


def test_series_names_and_raw_samples(store: Store) -> None:
    telemetry.write_samples(
        store,
        [(T0 + 2, "canister", "ssd_c", 2.0), (T0 + 1, "canister", "cpu_c", 1.0)],
    )
    assert telemetry.series_names(store) == [("canister", "cpu_c"), ("canister", "ssd_c")]
    rows = telemetry.raw_samples(store, telemetry.series_names(store), T0, T0 + 2)
    assert rows == [(T0 + 1, "canister", "cpu_c", 1.0), (T0 + 2, "canister", "ssd_c", 2.0)]


def test_chart_query_reads_the_covering_series_index_only(store: Store) -> None:
    with store.engine.connect() as connection:
        plan = connection.exec_driver_sql(
            "EXPLAIN QUERY PLAN SELECT min(value) FROM telemetry_samples "
            "WHERE source = 'a' AND channel = 'b' AND time >= 0 AND time < 1"
        ).all()
    assert "COVERING INDEX ix_telemetry_samples_series" in " ".join(str(row) for row in plan)


# Migration 0002


_HEAD = ScriptDirectory.from_config(alembic_config(make_engine("sqlite://"))).get_current_head()


def _head(store: Store) -> str | None:
    with store.engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def test_0002_from_empty_creates_the_tables_and_matches_the_models(tmp_path: Path) -> None:
    store = open_store(tmp_path)
    assert _head(store) == _HEAD
    with store.engine.connect() as connection:
        assert NEW_TABLES <= set(inspect(connection).get_table_names())
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
        indexes = {
            i["name"]: i["column_names"]
            for i in inspect(connection).get_indexes("telemetry_samples")
        }
    assert indexes["ix_telemetry_samples_series"] == ["source", "channel", "time", "value"]
    store.close()


def test_0002_from_0001_with_data_keeps_the_versions_and_downgrades(tmp_path: Path) -> None:
    engine = make_engine(sqlite_url(tmp_path))
    config = alembic_config(engine)
    command.upgrade(config, "0001")
    with engine.begin() as connection:
        connection.exec_driver_sql(
            "INSERT INTO rigs (name, cameras, notes, created_at) "
            "VALUES ('tank', '{}', '', '2026-01-01 00:00:00')"
        )
        connection.exec_driver_sql(
            "INSERT INTO calibration_versions (rig_id, kind, medium, parameters, metrics, "
            "created_by, created_at, notes, code_version, state) VALUES (1, 'stereo', 'water', "
            "'{\"a\": 1}', '{}', 'ann', '2026-01-01 00:00:00', 'old', '', 'active')"
        )
    engine.dispose()
    store = open_store(tmp_path)
    assert _head(store) == _HEAD
    with store.sessions() as session:
        (version,) = session.scalars(select(Version)).all()
        assert (version.parameters, version.notes, version.state) == ({"a": 1}, "old", "active")
        assert versions.active_version(session, "tank", "stereo", "water") is not None
    telemetry.write_samples(store, [(T0, "canister", "cpu_c", 40.0)])
    command.downgrade(alembic_config(store.engine), "0001")
    with store.engine.connect() as connection:
        assert not NEW_TABLES & set(inspect(connection).get_table_names())
        assert connection.exec_driver_sql("SELECT notes FROM calibration_versions").all() == [
            ("old",)
        ]
    command.upgrade(alembic_config(store.engine), "head")
    assert _head(store) == _HEAD
    store.close()


def test_0002_on_postgresql_matches_the_models_and_downgrades(
    postgres_url: str, tmp_path: Path
) -> None:
    store = open_store(tmp_path, url=postgres_url)
    with store.engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
    config = alembic_config(store.engine)
    command.downgrade(config, "0001")
    with store.engine.connect() as connection:
        assert not NEW_TABLES & set(inspect(connection).get_table_names())
    command.upgrade(config, "head")
    assert _head(store) == _HEAD
    store.close()
