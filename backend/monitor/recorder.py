"""Telemetry to the store in batches, from its own thread; gaps in the telemetry recorded.

``TelemetryRecorder.on_sample`` is the ``TelemetryReader`` subscriber: it runs on the serial
reader thread and only appends the sample's rows to a buffer under a lock. The recorder's thread
writes the buffer with ``calib_store.telemetry.write_samples`` every ``batch_s`` seconds, or as
soon as ``batch_rows`` rows wait. A write that fails (the database busy past its timeout, or away)
keeps the rows for the next attempt; at most ``max_pending`` rows wait, the oldest dropped beyond
(counted), so a long outage of the store costs memory only up to that bound.

Rows: one per finite reading of a sample, but the DHT11's channels and the stepper positions
only when they change or every ``HOLD_S`` (``HeldChannels``): about 21 rows a second instead of
40 at 5 Hz.

Gaps: when no sample has arrived for ``gap_s`` seconds, a gap starts at the last sample; the next
sample ends it. Each end of a gap is recorded twice: in the telemetry itself, as the series
(``canister``, ``link_up``) with 0 at the last sample before the gap and 1 at the first after it
(so a chart and every CSV export show it, dive or not), and as an event of the running dive
(``gap`` / ``gap_end``, with the link's reason and the length).
"""

from __future__ import annotations

import datetime
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.exc import SQLAlchemyError

from backend.monitor.rules import CHANNELS
from calib_store import telemetry
from calib_store.db import Store, StoreError
from calib_store.models import TelemetrySample as SampleRow
from hw.serial.telemetry import TelemetrySample

log = logging.getLogger(__name__)

SOURCE = "canister"
"""The ``source`` of the canister's samples in the store."""
LINK_CHANNEL = "link_up"
"""The gap marker series: 0 at the last sample before a gap, 1 at the first after it."""
STEP_CHANNELS = ("left_steps", "right_steps")
"""Stepper positions, logical steps, stored with the readings."""
HELD_CHANNELS = ("air_c", "rh_pct", *STEP_CHANNELS)
"""Channels stored when they change (or every ``HOLD_S``): the DHT11's and the positions."""
HOLD_S = 10.0
"""A held channel is stored at least this often, seconds."""
RETENTION_EVERY_S = 3600.0
"""Retention runs this often, seconds."""
RETRY_S = 2.0
"""Wait after a failed write before the next attempt, seconds."""

Row = tuple[float, str, str, float]


def sample_rows(sample: TelemetrySample) -> list[Row]:
    """The store rows of one sample: every finite reading and the two stepper positions."""
    t = sample.t_host_s
    rows = [
        (t, SOURCE, channel, value)
        for channel in CHANNELS
        if math.isfinite(value := float(getattr(sample, channel)))
    ]
    rows += [
        (t, SOURCE, name, float(step))
        for name, step in zip(STEP_CHANNELS, sample.steps, strict=True)
    ]
    return rows


def last_sample_s(store: Store, *, since_s: float) -> float | None:
    """The time of the newest canister sample at or after ``since_s`` (UTC seconds), or None.

    One index lookup per channel (the series index is source, channel, time).
    """
    newest: float | None = None
    with store.sessions() as session:
        for channel in (*CHANNELS, *STEP_CHANNELS, LINK_CHANNEL):
            statement = select(func.max(SampleRow.time)).where(
                SampleRow.source == SOURCE, SampleRow.channel == channel, SampleRow.time >= since_s
            )
            t = session.scalar(statement)
            if t is not None and (newest is None or t > newest):
                newest = float(t)
    return newest


class HeldChannels:
    """Keeps the rows of slowly changing channels only when they change, or every ``hold_s``.

    The DHT11 (``air_c``, ``rh_pct``) reads every 2 s and each ``TEL`` repeats its reading; the
    stepper positions only change during a move. Storing every repeat would be nearly half the
    rows (40 a second at 5 Hz) for no information; a row at least every ``hold_s`` keeps every
    chart bucket of that width or wider filled. Rows of other channels pass as they are.

    Args:
        channels: the channels held.
        hold_s: write a held channel at least this often, seconds.
    """

    def __init__(self, channels: tuple[str, ...] = HELD_CHANNELS, *, hold_s: float = HOLD_S):
        self.channels = frozenset(channels)
        self.hold_s = hold_s
        self._last: dict[str, tuple[float, float]] = {}

    def filter(self, rows: list[Row]) -> list[Row]:
        """The rows to store (call in time order)."""
        out = []
        for row in rows:
            t, _source, channel, value = row
            if channel in self.channels:
                last = self._last.get(channel)
                if last is not None and last[1] == value and t - last[0] < self.hold_s:
                    continue
                self._last[channel] = (t, value)
            out.append(row)
        return out

    def reset(self) -> None:
        """Write every channel at its next row (after a gap)."""
        self._last.clear()


@dataclass(frozen=True)
class RecorderStats:
    """What the recorder has done, a snapshot.

    Attributes:
        samples: samples received.
        rows_written: rows in the store.
        batches: successful writes.
        pending: rows waiting to be written.
        dropped: rows lost because the store was away longer than the buffer lasts.
        write_errors: failed writes (each retried).
        gaps: gaps that started.
        in_gap: a gap is going on now.
        last_sample_s: host time of the newest sample (None before the first).
    """

    samples: int
    rows_written: int
    batches: int
    pending: int
    dropped: int
    write_errors: int
    gaps: int
    in_gap: bool
    last_sample_s: float | None


class TelemetryRecorder:
    """Write the canister's samples to the store (see the module docstring).

    Args:
        store: the open store.
        batch_s: write at least this often, seconds.
        batch_rows: write as soon as this many rows wait.
        gap_s: no sample for this long starts a gap, seconds.
        max_pending: rows kept while the store cannot be written.
        link_reason: says why telemetry stopped (the link's state), for the gap's event.
        on_gap: called ``(started, text, at)`` on the recorder thread at each end of a gap
            (the dive log's ``log_current``).
        retention_s: delete samples older than this, seconds (checked at start, then every
            ``RETENTION_EVERY_S``); None keeps everything.
        retry_s: wait after a failed write before the next attempt, seconds.
    """

    def __init__(
        self,
        store: Store,
        *,
        batch_s: float = 1.0,
        batch_rows: int = 50 * len(CHANNELS),
        gap_s: float = 2.0,
        max_pending: int = 500_000,
        link_reason: Callable[[], str] = lambda: "no telemetry",
        on_gap: Callable[[bool, str, datetime.datetime], None] | None = None,
        retention_s: float | None = None,
        retry_s: float = RETRY_S,
    ) -> None:
        self._store = store
        self.batch_s = batch_s
        self.batch_rows = batch_rows
        self.gap_s = gap_s
        self._link_reason = link_reason
        self._on_gap = on_gap
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._pending: deque[Row] = deque(maxlen=max_pending)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._samples = 0
        self._rows_written = 0
        self._batches = 0
        self._dropped = 0
        self._write_errors = 0
        self._gaps = 0
        self._last_sample_s: float | None = None
        self._gap_since: float | None = None
        """The last sample before the gap going on, or None."""
        self._back_s: float | None = None
        """The first sample after that gap, once it came."""
        self._retry_at = 0.0
        self.retention_s = retention_s
        self._held = HeldChannels()
        self.retry_s = retry_s
        self._retention_at = 0.0

    # --- life cycle

    def start(self) -> None:
        """Start the writer thread."""
        self._thread = threading.Thread(target=self._run, name="telemetry-recorder", daemon=True)
        self._thread.start()

    def stop(self, *, timeout_s: float = 10.0) -> None:
        """Stop the thread after a last write of what is pending."""
        self._stop.set()
        with self._wake:
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            if self._thread.is_alive():
                log.warning("the telemetry recorder did not stop within %.0f s", timeout_s)

    # --- the reader's side

    def on_sample(self, sample: TelemetrySample) -> None:
        """Queue a sample's rows (the serial reader thread; never waits for the store)."""
        if self._stop.is_set():
            return
        rows = sample_rows(sample)
        with self._wake:
            if self._gap_since is not None and self._back_s is None:
                # The marker goes in now so it is written in time order with the samples.
                self._back_s = sample.t_host_s
                self._queue([(sample.t_host_s, SOURCE, LINK_CHANNEL, 1.0)])
                self._held.reset()
            self._queue(self._held.filter(rows))
            self._samples += 1
            self._last_sample_s = sample.t_host_s
            if len(self._pending) >= self.batch_rows:
                self._wake.notify_all()

    def _queue(self, rows: list[Row]) -> None:
        overflow = len(self._pending) + len(rows) - (self._pending.maxlen or 0)
        if overflow > 0:
            self._dropped += overflow
        self._pending.extend(rows)

    # --- the recorder's thread

    def stats(self) -> RecorderStats:
        """A snapshot of the counters."""
        with self._lock:
            return RecorderStats(
                samples=self._samples,
                rows_written=self._rows_written,
                batches=self._batches,
                pending=len(self._pending),
                dropped=self._dropped,
                write_errors=self._write_errors,
                gaps=self._gaps,
                in_gap=self._gap_since is not None,
                last_sample_s=self._last_sample_s,
            )

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._wake:
                self._wake.wait_for(
                    lambda: self._stop.is_set() or len(self._pending) >= self.batch_rows,
                    timeout=self.batch_s,
                )
            self._check_gap(time.time())
            if time.monotonic() >= self._retry_at:
                self._flush()
            self._apply_retention()
        self._flush()

    def _apply_retention(self) -> None:
        if self.retention_s is None or time.monotonic() < self._retention_at:
            return
        self._retention_at = time.monotonic() + RETENTION_EVERY_S
        try:
            deleted = telemetry.apply_retention(self._store, time.time() - self.retention_s)
        except (SQLAlchemyError, StoreError) as exc:
            log.warning("telemetry retention failed, will retry: %s", exc)
            return
        if deleted:
            log.info("telemetry retention: %d samples deleted", deleted)

    def _check_gap(self, now_s: float) -> None:
        """Start a gap after ``gap_s`` of silence, end it at the first sample after one."""
        with self._lock:
            last, since, back = self._last_sample_s, self._gap_since, self._back_s
            if since is not None:
                if back is None:
                    return
                self._gap_since = self._back_s = None  # the gap has ended
            elif last is not None and now_s - last > self.gap_s:
                self._gap_since = last  # a gap starts
                self._gaps += 1
                self._queue([(last, SOURCE, LINK_CHANNEL, 0.0)])
            else:
                return
        if since is None and last is not None:
            reason = self._link_reason()
            log.warning("telemetry gap since %.3f: %s", last, reason)
            self._report(True, f"telemetry stopped: {reason}", last)
        elif since is not None and back is not None:
            text = f"telemetry back after {back - since:.1f} s"
            log.info(text)
            self._report(False, text, back)

    def _report(self, started: bool, text: str, at_s: float) -> None:
        if self._on_gap is None:
            return
        at = datetime.datetime.fromtimestamp(at_s, datetime.UTC)
        try:
            self._on_gap(started, text, at)
        except Exception:  # the dive log's problem must not stop the recording
            log.exception("recording a gap in the dive log failed")

    def _flush(self) -> None:
        with self._lock:
            rows = list(self._pending)
        if not rows:
            return
        try:
            written = telemetry.write_samples(self._store, rows, batch_rows=len(rows))
        except (SQLAlchemyError, StoreError, OSError) as exc:
            with self._lock:
                self._write_errors += 1
            self._retry_at = time.monotonic() + self.retry_s
            log.warning("telemetry write of %d rows failed, will retry: %s", len(rows), exc)
            return
        with self._lock:
            # Rows queued meanwhile stay; those written go (the oldest, unless some overflowed).
            for _ in range(min(written, len(self._pending))):
                self._pending.popleft()
            self._rows_written += written
            self._batches += 1
