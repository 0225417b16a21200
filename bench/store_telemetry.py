"""Benchmark: canister telemetry in the store, write rate and the chart query of an 8-hour dive.

An 8-hour dive at 10 Hz is 288,000 samples per channel; the canister has 6 channels (three LM35
temperatures, the DHT11's air temperature and humidity, the power draw), 1,728,000 samples.
Measured in the same run, on SQLite files in one temporary folder:

- write rate: ``calib_store.telemetry.write_samples`` (batches of 10,000 rows, one transaction
  each, into the migrated store: WAL, ``synchronous = FULL``, the covering (source, channel,
  time, value) index) against plain ``sqlite3`` ``executemany`` into the same table and index
  with the same pragmas and batches;
- chart query: ``telemetry.query(..., max_points=2000)`` for one channel over the whole dive
  (min / max / mean per bucket, in SQL) against fetching that channel's 288,000 rows with plain
  ``sqlite3`` (what a chart without down-sampling would have to read); the median of 5 runs each.

    .venv/bin/python bench/store_telemetry.py [--hz 10] [--hours 8]
"""

from __future__ import annotations

import argparse
import sqlite3
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from calib_store import telemetry
from calib_store.db import DB_FILE, open_store

CHANNELS = ("cpu_c", "ssd_c", "battery_c", "air_c", "humidity_pct", "power_w")
T0 = 1_800_000_000.0
BATCH = 10_000
SCHEMA = (
    "CREATE TABLE telemetry_samples (id INTEGER PRIMARY KEY, time FLOAT NOT NULL, "
    "source VARCHAR(60) NOT NULL, channel VARCHAR(60) NOT NULL, value FLOAT NOT NULL)",
    "CREATE INDEX ix_series ON telemetry_samples (source, channel, time, value)",
)


def _rows(hz: float, hours: float) -> list[tuple[float, str, str, float]]:
    n = round(hours * 3600 * hz)
    rng = np.random.default_rng(0)
    t = (T0 + np.arange(n) / hz).tolist()
    rows: list[tuple[float, str, str, float]] = []
    for k, channel in enumerate(CHANNELS):
        values = (30.0 + 5 * k + rng.normal(0.0, 0.5, n)).tolist()
        rows.extend(zip(t, ["canister"] * n, [channel] * n, values, strict=True))
    rows.sort(key=lambda row: row[0])  # arrival order: all channels interleaved in time
    return rows


def _plain_write(path: Path, rows: list[tuple[float, str, str, float]]) -> None:
    connection = sqlite3.connect(path, isolation_level=None)
    connection.execute("PRAGMA journal_mode = WAL")
    connection.execute("PRAGMA synchronous = FULL")
    for statement in SCHEMA:
        connection.execute(statement)
    for i in range(0, len(rows), BATCH):
        connection.execute("BEGIN IMMEDIATE")
        connection.executemany(
            "INSERT INTO telemetry_samples (time, source, channel, value) VALUES (?, ?, ?, ?)",
            rows[i : i + BATCH],
        )
        connection.execute("COMMIT")
    connection.close()


def _median_s(run: Callable[[], object], repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hz", type=float, default=10.0)
    parser.add_argument("--hours", type=float, default=8.0)
    args = parser.parse_args()
    rows = _rows(args.hz, args.hours)
    per_channel = len(rows) // len(CHANNELS)
    end = T0 + args.hours * 3600
    print(f"{len(CHANNELS)} channels x {per_channel:,} samples = {len(rows):,} samples")
    with tempfile.TemporaryDirectory(prefix="vergecal-bench-") as folder:
        store = open_store(Path(folder) / "store")
        start = time.perf_counter()
        telemetry.write_samples(store, rows, batch_rows=BATCH)
        ours_s = time.perf_counter() - start
        plain_path = Path(folder) / "plain.db"
        start = time.perf_counter()
        _plain_write(plain_path, rows)
        plain_s = time.perf_counter() - start
        ours_rate, plain_rate = len(rows) / ours_s, len(rows) / plain_s
        print(
            f"write: vergecal {ours_rate:,.0f} samples/s ({ours_s:.2f} s), plain sqlite3 "
            f"executemany {plain_rate:,.0f} samples/s ({plain_s:.2f} s), "
            f"ratio {ours_rate / plain_rate:.2f}"
        )

        series = telemetry.query(store, "canister", "cpu_c", T0, end, max_points=2000)
        assert series.count.sum() == per_channel
        query_s = _median_s(
            lambda: telemetry.query(store, "canister", "cpu_c", T0, end, max_points=2000)
        )
        six_s = _median_s(
            lambda: [
                telemetry.query(store, "canister", c, T0, end, max_points=2000) for c in CHANNELS
            ],
            repeat=3,
        )
        plain = sqlite3.connect(Path(folder) / "store" / DB_FILE)

        def fetch_all() -> object:
            rows_read = plain.execute(
                "SELECT time, value FROM telemetry_samples WHERE source = ? AND channel = ? "
                "AND time >= ? AND time < ? ORDER BY time",
                ("canister", "cpu_c", T0, end),
            ).fetchall()
            assert len(rows_read) == per_channel
            return rows_read

        fetch_s = _median_s(fetch_all)
        plain.close()
        print(
            f"chart query, one channel of the dive: vergecal query(max_points=2000) "
            f"{query_s * 1000:.0f} ms ({len(series.time)} buckets), plain sqlite3 fetch of all "
            f"{per_channel:,} rows {fetch_s * 1000:.0f} ms, ratio {query_s / fetch_s:.2f}"
        )
        print(f"chart query, all {len(CHANNELS)} channels: {six_s * 1000:.0f} ms")
        start = time.perf_counter()
        deleted = telemetry.apply_retention(store, T0 + 3600)
        print(
            f"retention: the first hour ({deleted:,} samples) deleted in "
            f"{time.perf_counter() - start:.2f} s"
        )
        store.close()


if __name__ == "__main__":
    main()
