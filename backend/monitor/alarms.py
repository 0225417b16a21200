"""Alarms of the running service: rules applied to live telemetry, stored, pushed, acknowledged.

``AlarmMonitor.on_sample`` (the ``TelemetryReader`` subscriber, on the serial reader thread) only
queues the sample; the monitor's own thread feeds it to the ``RuleEngine`` and acts on what
starts and ends:

- a raised alarm is stored (``calib_store.dives.raise_alarm``, with the running dive), written to
  the dive's log and published (``{"type": "alarm", "change": "raised", "alarm": ...}``); if
  the store cannot take it (busy past its timeout, three times), it is published without an id;
- a condition that ends clears its alarm (``by="system"``), acknowledged or not;
- ``acknowledge(alarm_id, by=user)`` records who has seen it (a cleared alarm too: it stays in
  the history until someone has);
- a **critical** alarm sends the controller ``SHUTDOWN`` (``StepperController.shutdown()``),
  before it is stored (a busy store must not delay it), once:
  not again while the controller stays in ``SHUTDOWN`` (it latches until reset), not at all when
  it is there already (its own thresholds went first); a send that fails (the link down) is
  tried again every tick while a critical alarm is active. Every attempt is recorded (audit
  ``controller.shutdown``, the dive's log, ``shutdowns``).

Alarms left open by an earlier run are taken over at start: their rule counts as active, so
the first readings clear them or keep them, never raise them twice.
"""

from __future__ import annotations

import datetime
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

from sqlalchemy import select

from backend.monitor.dives import DiveLog, retry_store
from backend.monitor.hub import Hub
from backend.monitor.rules import CHANNELS, Rule, RuleEngine, Transition
from calib_store import audit, dives
from calib_store.db import Store, StoreError
from calib_store.models import Alarm
from hw.serial.errors import LinkError
from hw.serial.telemetry import TelemetrySample

log = logging.getLogger(__name__)

TICK_S = 0.5
"""The monitor's clock period, seconds (silence rules, retried shutdowns)."""
LATCH_S = 1.0
"""Samples older than this after a ``SHUTDOWN`` may predate it: they do not re-arm the send."""
QUEUE = 1000
"""Samples waiting for the monitor's thread; the oldest dropped beyond."""


class AlarmNotFoundError(LookupError):
    """No alarm with that id."""


class AlarmConflictError(RuntimeError):
    """The alarm cannot take that step (already acknowledged, already cleared)."""


@dataclass(frozen=True)
class AlarmInfo:
    """An alarm as the API shows it.

    Attributes:
        id: the alarm's id in the store; None when the store could not take it (still pushed).
        rule: the rule's name.
        level: ``warning`` or ``critical``.
        value: the reading that raised it (None for a sensor or silence rule).
        message: what happened.
        dive_id: the dive running when it was raised, or None.
        raised_at, acknowledged_at, cleared_at: UTC times (the last two None until then).
        acknowledged_by: who acknowledged it.
    """

    id: int | None
    rule: str
    level: str
    value: float | None
    message: str
    dive_id: int | None
    raised_at: datetime.datetime
    acknowledged_by: str | None
    acknowledged_at: datetime.datetime | None
    cleared_at: datetime.datetime | None

    @classmethod
    def of(cls, row: Alarm) -> AlarmInfo:
        """The info of a store row."""
        return cls(
            id=row.id,
            rule=row.rule,
            level=row.level,
            value=row.value,
            message=row.message,
            dive_id=row.dive_id,
            raised_at=row.raised_at,
            acknowledged_by=row.acknowledged_by,
            acknowledged_at=row.acknowledged_at,
            cleared_at=row.cleared_at,
        )

    def as_json(self) -> dict[str, Any]:
        """JSON-ready values (ISO times)."""
        return {
            key: value.isoformat() if isinstance(value, datetime.datetime) else value
            for key, value in asdict(self).items()
        }


@dataclass(frozen=True)
class ShutdownRecord:
    """One attempt to send the controller ``SHUTDOWN``.

    Attributes:
        at: UTC time of the attempt.
        rule: the critical rule that asked for it.
        sent: True when the controller acknowledged it.
        detail: the error, or what the controller was doing.
    """

    at: datetime.datetime
    rule: str
    sent: bool
    detail: str


class AlarmMonitor:
    """Apply the rules to live telemetry and keep the alarms (see the module docstring).

    Args:
        store: the open store.
        hub: where alarm changes are published.
        dive_log: the running dive (alarms and shutdowns are logged there).
        rules: the rules in force.
        shutdown: sends the controller ``SHUTDOWN`` (raises ``LinkError`` on failure); None
            when there is no controller.
    """

    def __init__(
        self,
        store: Store,
        hub: Hub,
        dive_log: DiveLog,
        rules: list[Rule],
        *,
        shutdown: Callable[[], None] | None,
    ) -> None:
        self._store = store
        self._hub = hub
        self._dives = dive_log
        self.rules = rules
        self._shutdown = shutdown
        self._engine = RuleEngine(rules)
        self._by_rule: dict[str, AlarmInfo] = {}
        """The open alarm of each rule whose condition holds (or was taken over)."""
        self._lock = threading.Lock()
        self._queue: deque[TelemetrySample] = deque(maxlen=QUEUE)
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._controller_state = "UNKNOWN"
        self._shutdown_latched = False
        self._latched_at = 0.0
        self._shutdown_wanted: str | None = None
        self.shutdowns: list[ShutdownRecord] = []
        self.dropped = 0

    # --- life cycle

    def start(self) -> None:
        """Take over the alarms left open, then start the monitor's thread."""
        self._adopt_open_alarms()
        self._thread = threading.Thread(target=self._run, name="alarm-monitor", daemon=True)
        self._thread.start()

    def stop(self, *, timeout_s: float = 10.0) -> None:
        """Stop the thread (samples still queued are evaluated first)."""
        self._stop.set()
        with self._ready:
            self._ready.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def on_sample(self, sample: TelemetrySample) -> None:
        """Queue a sample for the rules (the serial reader thread; never waits)."""
        with self._ready:
            if len(self._queue) == self._queue.maxlen:
                self.dropped += 1
            self._queue.append(sample)
            self._ready.notify()

    # --- what routes ask

    def active(self) -> list[AlarmInfo]:
        """The alarms not cleared, oldest first."""
        with self._store.sessions() as session:
            return [AlarmInfo.of(row) for row in dives.open_alarms(session)]

    def history(
        self, *, limit: int = 200, dive_id: int | None = None, unacknowledged: bool = False
    ) -> list[AlarmInfo]:
        """The newest ``limit`` alarms (of one dive, if given; only those nobody has acknowledged
        yet, open or cleared, if ``unacknowledged``), newest first."""
        statement = select(Alarm).order_by(Alarm.raised_at.desc(), Alarm.id.desc()).limit(limit)
        if unacknowledged:
            statement = statement.where(Alarm.acknowledged_at.is_(None))
        if dive_id is not None:
            statement = statement.where(Alarm.dive_id == dive_id)
        with self._store.sessions() as session:
            return [AlarmInfo.of(row) for row in session.scalars(statement)]

    def acknowledge(self, alarm_id: int, *, by: str) -> AlarmInfo:
        """Record that ``by`` has seen alarm ``alarm_id``, open or cleared already (at a fast
        physics time scale an alarm clears in seconds; it still needs someone to see it).

        Raises:
            AlarmNotFoundError: no such alarm.
            AlarmConflictError: acknowledged already.
        """
        with self._lock, self._store.transaction() as session:
            try:
                row = dives.get_alarm(session, alarm_id)
            except StoreError:
                raise AlarmNotFoundError(f"no alarm with id {alarm_id}") from None
            try:
                info = AlarmInfo.of(dives.acknowledge(session, row, by=by))
            except StoreError as exc:
                raise AlarmConflictError(str(exc)) from None
            for name, held in self._by_rule.items():
                if held.id is not None and held.id == info.id:
                    self._by_rule[name] = info
        self._publish("acknowledged", info)
        self._dives.log_current("alarm_ack", f"{info.rule} acknowledged by {by}", by=by)
        return info

    # --- the monitor's thread

    def _run(self) -> None:
        while True:
            with self._ready:
                if not self._queue and not self._stop.is_set():
                    self._ready.wait(TICK_S)
                samples = list(self._queue)
                self._queue.clear()
            for sample in samples:
                self._controller_state = sample.state
                if sample.state != "SHUTDOWN" and sample.t_host_s > self._latched_at + LATCH_S:
                    self._shutdown_latched = False  # the controller was reset: arm again
                values = {channel: float(getattr(sample, channel)) for channel in CHANNELS}
                self._apply(self._engine.observe(sample.t_host_s, values))
            self._apply(self._engine.tick(time.time()))
            self._try_shutdown()
            if self._stop.is_set() and not self._queue:
                return

    def _apply(self, transitions: list[Transition]) -> None:
        for transition in transitions:
            try:
                if transition.active:
                    self._raise(transition)
                else:
                    self._clear(transition)
            except Exception:  # one rule's trouble must not stop the others
                log.exception("alarm %s: acting on a change failed", transition.rule.name)

    def _raise(self, transition: Transition) -> None:
        rule = transition.rule
        value = transition.value
        if value is not None and not math.isfinite(value):
            value = None
        at = datetime.datetime.fromtimestamp(transition.t_s, datetime.UTC)
        dive_id = self._dives.current_id
        if rule.level == "critical" and self._shutdown_wanted is None:
            self._shutdown_wanted = rule.name
            self._try_shutdown()  # first: a busy store must not hold the shutdown up

        def write() -> AlarmInfo:
            with self._store.transaction() as session:
                row = dives.raise_alarm(
                    session,
                    rule.name,
                    rule.level,
                    value,
                    message=transition.message,
                    dive=dive_id,
                    at=at,
                )
                return AlarmInfo.of(row)

        info = retry_store(write, what=f"alarm {rule.name}")
        log.warning("alarm %s (%s): %s", rule.name, rule.level, transition.message)
        if info is None:  # not stored: the browsers still see it (without an id to acknowledge)
            info = AlarmInfo(
                None,
                rule.name,
                rule.level,
                value,
                transition.message,
                dive_id,
                at,
                None,
                None,
                None,
            )
        with self._lock:
            self._by_rule[rule.name] = info
        self._publish("raised", info)
        self._dives.log_current("alarm", f"{rule.level}: {transition.message}", at=at)

    def _clear(self, transition: Transition) -> None:
        name = transition.rule.name
        with self._lock:
            held = self._by_rule.pop(name, None)
        if held is None:
            return
        at = datetime.datetime.fromtimestamp(transition.t_s, datetime.UTC)

        def write() -> AlarmInfo | None:
            if held.id is None:
                return None  # never stored
            with self._store.transaction() as session:
                row = dives.get_alarm(session, held.id)
                if row.cleared_at is not None:
                    return AlarmInfo.of(row)
                return AlarmInfo.of(dives.clear(session, row, by="system", at=at))

        info = retry_store(write, what=f"clearing alarm {name}") or replace(held, cleared_at=at)
        log.info("alarm %s cleared", name)
        self._publish("cleared", info)
        self._dives.log_current("alarm_clear", f"{name} cleared: {transition.message}", at=at)
        if self._shutdown_wanted == name:
            self._shutdown_wanted = None

    def _try_shutdown(self) -> None:
        rule = self._shutdown_wanted
        if rule is None:
            return
        if self._shutdown_latched:
            self._shutdown_wanted = None
            return
        if self._controller_state == "SHUTDOWN":
            self._record_shutdown(rule, False, "the controller had shut down on its own")
            self._latched_at = time.time()
            self._shutdown_latched = True
            self._shutdown_wanted = None
            return
        if self._shutdown is None:
            self._record_shutdown(rule, False, "no controller")
            self._shutdown_wanted = None
            return
        try:
            self._shutdown()
        except LinkError as exc:
            if not self.shutdowns or self.shutdowns[-1].sent or self.shutdowns[-1].rule != rule:
                self._record_shutdown(rule, False, f"{type(exc).__name__}: {exc}")
            return  # tried again at the next tick while the critical alarm holds
        self._record_shutdown(rule, True, "sent")
        self._latched_at = time.time()
        self._shutdown_latched = True
        self._shutdown_wanted = None

    def last_shutdown_rule(self) -> str | None:
        """The rule of the last ``SHUTDOWN`` sent to the controller, or None."""
        sent = [record.rule for record in self.shutdowns if record.sent]
        return sent[-1] if sent else None

    def _record_shutdown(self, rule: str, sent: bool, detail: str) -> None:
        record = ShutdownRecord(datetime.datetime.now(datetime.UTC), rule, sent, detail)
        self.shutdowns.append(record)
        (log.warning if sent else log.error)("SHUTDOWN for %s: %s", rule, detail)

        def write() -> None:
            with self._store.transaction() as session:
                details = {"rule": rule, "sent": sent, "detail": detail}
                audit.record(session, who="system", action="controller.shutdown", details=details)

        retry_store(write, what="recording a shutdown")
        state = "sent" if sent else "not sent"
        self._dives.log_current("shutdown", f"SHUTDOWN {state} ({rule}): {detail}")
        self._hub.publish({"type": "shutdown", "shutdown": _record_json(record)})

    def _adopt_open_alarms(self) -> None:
        for info in self.active():
            if info.rule not in self._by_rule and self._engine.assume_active(info.rule):
                self._by_rule[info.rule] = info
                continue

            self._clear_stored(info, "not in force, or a duplicate")

    def _clear_stored(self, info: AlarmInfo, why: str) -> None:
        """Clear a stored alarm that no rule holds (taken over at start)."""
        alarm_id = info.id
        if alarm_id is None:
            return

        def write() -> None:
            with self._store.transaction() as session:
                dives.clear(session, alarm_id, by="system")

        log.info("clearing alarm %d of %s: %s", alarm_id, info.rule, why)
        retry_store(write, what=f"clearing alarm {alarm_id}")

    def _publish(self, change: str, info: AlarmInfo) -> None:
        self._hub.publish({"type": "alarm", "change": change, "alarm": info.as_json()})


def _record_json(record: ShutdownRecord) -> dict[str, Any]:
    out = asdict(record)
    out["at"] = record.at.isoformat()
    return out
