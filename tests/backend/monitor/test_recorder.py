"""The telemetry recorder on a real SQLite store: batches, gaps, a busy store, a clean stop."""

from __future__ import annotations

import datetime
import math
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import sessionmaker

from backend.monitor.recorder import (
    LINK_CHANNEL,
    SOURCE,
    HeldChannels,
    TelemetryRecorder,
    sample_rows,
)
from calib_store import telemetry
from calib_store.db import DB_FILE, WRITE_OPTION, Store, make_engine, open_store, sqlite_url
from hw.serial.telemetry import TelemetrySample


def sample(t: float, *, cpu: float = 40.0, held: float | None = None) -> TelemetrySample:
    """A sample; the held channels (DHT11, positions) change with every sample unless ``held``."""
    tick = round(t * 5.0) % 30 if held is None else held
    return TelemetrySample(
        t_host_s=t, t_ms=int(t * 1000), cpu_c=cpu, ssd_c=30.0, bat_c=25.0, air_c=20.0 + tick,
        rh_pct=30.0 + tick, supply_v=12.5, steps=(int(tick), -int(tick)), targets=(0, 0),
        state="IDLE", bad_lines=0,
    )  # fmt: skip


def wait_for(condition, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    opened = open_store(tmp_path)
    yield opened
    opened.close()


def stored(store: Store, channel: str) -> list[tuple[float, float]]:
    rows = telemetry.raw_samples(store, [(SOURCE, channel)], 0.0, 1e11)
    return [(t, v) for t, _s, _c, v in rows]


def test_sample_rows_skip_nan_and_add_the_steps() -> None:
    rows = sample_rows(sample(5.0, cpu=math.nan))
    channels = [c for _t, _s, c, _v in rows]
    assert "cpu_c" not in channels
    assert {"ssd_c", "rh_pct", "supply_v", "left_steps", "right_steps"} <= set(channels)
    assert all(t == 5.0 and s == SOURCE for t, s, _c, _v in rows)


def test_held_channels_are_stored_when_they_change_or_every_hold_s() -> None:
    held = HeldChannels(("rh_pct",), hold_s=10.0)
    rows = [
        (float(t), SOURCE, "rh_pct", v)
        for t, v in [(0, 35.0), (2, 35.0), (4, 36.0), (6, 36.0), (14, 36.0), (15, 36.0)]
    ]
    kept = [held.filter([row, (row[0], SOURCE, "cpu_c", 1.0)]) for row in rows]
    assert [[r[0] for r in k if r[2] == "rh_pct"] for k in kept] == [[0], [], [4], [], [14], []]
    assert all(len([r for r in k if r[2] == "cpu_c"]) == 1 for k in kept)  # others pass
    held.reset()
    assert held.filter([rows[-1]]) == [rows[-1]]


def test_a_canister_at_rest_costs_about_half_the_rows(store: Store) -> None:
    recorder = TelemetryRecorder(store, batch_s=0.05, gap_s=60.0)
    recorder.start()
    t0 = time.time()
    for i in range(55):  # 11 s at 5 Hz, the DHT11 reading and the positions steady
        recorder.on_sample(sample(t0 + i * 0.2, held=5.0))
    recorder.stop()
    assert recorder.stats().rows_written == 8 + 54 * 4 + 4  # the held ones again after 10 s
    assert len(stored(store, "rh_pct")) == 2 and len(stored(store, "cpu_c")) == 55


def test_samples_are_written_in_batches_and_flushed_at_stop(store: Store) -> None:
    recorder = TelemetryRecorder(store, batch_s=30.0, batch_rows=80, gap_s=60.0)
    recorder.start()
    t0 = time.time()
    for i in range(10):  # 8 rows each: 80 rows make a batch
        recorder.on_sample(sample(t0 + i * 0.2, cpu=40.0 + i))
    wait_for(lambda: recorder.stats().batches == 1)
    for i in range(10, 15):  # 40 rows: they wait for batch_s, or the stop
        recorder.on_sample(sample(t0 + i * 0.2, cpu=40.0 + i))
    stats = recorder.stats()
    assert (stats.rows_written, stats.pending, stats.batches) == (80, 40, 1)
    recorder.stop()
    stats = recorder.stats()
    assert (stats.rows_written, stats.pending, stats.batches, stats.samples) == (120, 0, 2, 15)
    assert [v for _t, v in stored(store, "cpu_c")] == [40.0 + i for i in range(15)]
    recorder.on_sample(sample(t0 + 10.0))  # after the stop: ignored
    assert recorder.stats().samples == 15


def test_a_gap_is_marked_in_the_telemetry_and_reported(store: Store) -> None:
    reports: list[tuple[bool, str, datetime.datetime]] = []
    recorder = TelemetryRecorder(
        store,
        batch_s=0.05,
        gap_s=0.3,
        link_reason=lambda: "cable pulled",
        on_gap=lambda started, text, at: reports.append((started, text, at)),
    )
    recorder.start()
    t0 = time.time()
    recorder.on_sample(sample(t0))
    wait_for(lambda: recorder.stats().in_gap)
    t1 = time.time()
    recorder.on_sample(sample(t1))
    recorder.on_sample(sample(t1 + 0.2))
    wait_for(lambda: len(reports) == 2)
    recorder.stop()
    assert [(started, text) for started, text, _ in reports] == [
        (True, "telemetry stopped: cable pulled"),
        (False, f"telemetry back after {t1 - t0:.1f} s"),
    ]
    assert [at.timestamp() for _s, _t, at in reports] == pytest.approx([t0, t1])
    assert stored(store, LINK_CHANNEL) == [(t0, 0.0), (t1, 1.0)]
    assert recorder.stats().gaps == 1 and not recorder.stats().in_gap


def busy_store(data_dir: Path, busy_timeout_s: float) -> Store:
    """The store with a short busy timeout, as a store under a long write lock behaves."""
    engine = make_engine(sqlite_url(data_dir), busy_timeout_s=busy_timeout_s)
    return Store(
        engine=engine,
        sessions=sessionmaker(engine, expire_on_commit=False),
        writers=sessionmaker(engine.execution_options(**{WRITE_OPTION: True}),
                             expire_on_commit=False),
        data_dir=data_dir,
    )  # fmt: skip


def test_a_busy_store_keeps_the_rows_until_it_can_write(store: Store, tmp_path: Path) -> None:
    short = busy_store(tmp_path, 0.05)
    recorder = TelemetryRecorder(short, batch_s=0.05, gap_s=60.0, retry_s=0.1)
    recorder.start()
    lock = sqlite3.connect(tmp_path / DB_FILE, isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")  # another writer holds the database
    t0 = time.time()
    try:
        for i in range(10):
            recorder.on_sample(sample(t0 + i * 0.2, cpu=50.0 + i))
        wait_for(lambda: recorder.stats().write_errors >= 2)
        assert recorder.stats().rows_written == 0 and recorder.stats().pending == 80
    finally:
        lock.execute("ROLLBACK")
        lock.close()
    wait_for(lambda: recorder.stats().rows_written == 80)
    recorder.stop()
    short.close()
    assert [v for _t, v in stored(store, "cpu_c")] == [50.0 + i for i in range(10)]


def test_the_buffer_is_bounded_while_the_store_is_away(store: Store, tmp_path: Path) -> None:
    short = busy_store(tmp_path, 0.01)
    recorder = TelemetryRecorder(short, batch_s=0.05, gap_s=60.0, max_pending=40, retry_s=0.05)
    lock = sqlite3.connect(tmp_path / DB_FILE, isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")
    recorder.start()
    t0 = time.time() - 10.0
    try:
        for i in range(10):
            recorder.on_sample(sample(t0 + i))
        stats = recorder.stats()
        assert stats.pending == 40 and stats.dropped == 40
    finally:
        lock.execute("ROLLBACK")
        lock.close()
    recorder.stop()
    short.close()
    assert [t - t0 for t, _v in stored(store, "cpu_c")] == [5.0, 6.0, 7.0, 8.0, 9.0]


def test_retention_deletes_old_samples(store: Store) -> None:
    now = time.time()
    telemetry.write_samples(store, [(now - 100 * 86400, SOURCE, "cpu_c", 1.0),
                                    (now - 10, SOURCE, "cpu_c", 2.0)])  # fmt: skip
    recorder = TelemetryRecorder(store, batch_s=0.05, retention_s=90 * 86400.0)
    recorder.start()
    wait_for(lambda: len(stored(store, "cpu_c")) == 1)
    recorder.stop()
    assert [v for _t, v in stored(store, "cpu_c")] == [2.0]
