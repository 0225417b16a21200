"""Canister telemetry from the controller's ``TEL`` lines, and its events (``EVT``)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from hw.protocol.framing import Message
from hw.serial.callbacks import Callbacks
from hw.serial.link import SerialLink

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TelemetrySample:
    """One ``TEL`` line; ``nan`` for a sensor that reads ``nan``.

    Attributes:
        t_host_s: when the host received it, seconds (``time.time()`` clock).
        t_ms: the controller's clock, milliseconds since its reset.
        cpu_c, ssd_c, bat_c: LM35 temperatures (CPU heat sink, SSD, batteries), degrees C.
        air_c: DHT11 air temperature in the canister, degrees C (whole degrees).
        rh_pct: DHT11 relative humidity, percent (whole percent).
        supply_v: supply voltage, volts.
        steps: (left, right) positions, logical steps.
        targets: (left, right) targets, logical steps.
        state: ``IDLE``, ``MOVING``, ``WDOG`` or ``SHUTDOWN``.
        bad_lines: bad lines the controller has received since its reset.
    """

    t_host_s: float
    t_ms: int
    cpu_c: float
    ssd_c: float
    bat_c: float
    air_c: float
    rh_pct: float
    supply_v: float
    steps: tuple[int, int]
    targets: tuple[int, int]
    state: str
    bad_lines: int

    def as_dict(self) -> dict[str, object]:
        """The sample as JSON-ready values (``nan`` becomes ``None``)."""
        out: dict[str, object] = {}
        for key, value in self.__dict__.items():
            if isinstance(value, float) and math.isnan(value):
                value = None
            out[key] = list(value) if isinstance(value, tuple) else value
        return out


def parse_telemetry(msg: Message, t_host_s: float) -> TelemetrySample:
    """A ``TEL`` message as a sample.

    Raises:
        ValueError: a field is missing or malformed.
    """
    fields = msg.fields()
    try:
        return TelemetrySample(
            t_host_s=t_host_s,
            t_ms=int(fields["t"]),
            cpu_c=float(fields["cpu"]),
            ssd_c=float(fields["ssd"]),
            bat_c=float(fields["bat"]),
            air_c=float(fields["air"]),
            rh_pct=float(fields["rh"]),
            supply_v=float(fields["v"]),
            steps=(int(fields["l"]), int(fields["r"])),
            targets=(int(fields["lt"]), int(fields["rt"])),
            state=fields["st"],
            bad_lines=int(fields["bad"]),
        )
    except KeyError as exc:
        raise ValueError(f"TEL without {exc.args[0]}=") from None


class TelemetryReader:
    """Keeps the latest ``history`` telemetry samples and every event seen on a link.

    Args:
        link: the link to listen on (subscribes at once).
        history: samples kept, newest last.
    """

    def __init__(self, link: SerialLink, *, history: int = 1000) -> None:
        self._lock = threading.Lock()
        self._samples: deque[TelemetrySample] = deque(maxlen=history)
        self._callbacks: Callbacks[TelemetrySample] = Callbacks(logger, "telemetry")
        self._new = threading.Condition(self._lock)
        self._total = 0
        self.events: list[Message] = []
        """``EVT`` messages seen (BOOT, WDOG, SHUTDOWN ...), oldest first."""
        self.parse_errors = 0
        link.subscribe(self._on_message)

    def latest(self) -> TelemetrySample | None:
        """The newest sample, or None before the first."""
        with self._lock:
            return self._samples[-1] if self._samples else None

    def samples(self) -> list[TelemetrySample]:
        """The samples kept, oldest first."""
        with self._lock:
            return list(self._samples)

    def subscribe(self, callback: Callable[[TelemetrySample], None]) -> None:
        """Call ``callback(sample)`` for every new sample, on the link's reader thread.

        An exception it raises is logged and ignored.
        """
        self._callbacks.add(callback)

    def wait_samples(self, count: int, timeout_s: float) -> list[TelemetrySample]:
        """Wait for ``count`` new samples (received after this call), at most ``timeout_s`` seconds.

        Returns:
            The new samples, oldest first; fewer than ``count`` on timeout.
        """
        deadline = time.monotonic() + timeout_s
        with self._new:
            start = self._total
            while self._total < start + count:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._new.wait(remaining)
            new = min(self._total - start, len(self._samples))
            return list(self._samples)[len(self._samples) - new :][:count]

    def _on_message(self, msg: Message) -> None:
        if msg.type == "EVT":
            with self._lock:
                self.events.append(msg)
            return
        if msg.type != "TEL":
            return
        try:
            sample = parse_telemetry(msg, time.time())
        except ValueError as exc:
            self.parse_errors += 1
            logger.warning("ignoring a malformed TEL line: %s", exc)
            return
        self._callbacks.emit(sample)  # before waiters wake: a returned sample has been delivered
        with self._new:
            self._samples.append(sample)
            self._total += 1
            self._new.notify_all()
