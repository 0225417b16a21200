"""The monitor as the application runs it: recorder, alarms, dives and the live hub, wired.

``Monitor(settings, store, runtime)`` subscribes to the runtime's ``TelemetryReader`` (each
sample goes to the recorder's buffer, the alarm monitor's queue and the live hub, all without
waiting), and is started after the runtime and stopped before it by the application's lifespan.
"""

from __future__ import annotations

import asyncio
import datetime
import logging
from dataclasses import asdict
from typing import Any

from backend.config import Settings
from backend.monitor.alarms import AlarmMonitor
from backend.monitor.dives import SERVICE_STOP, DiveLog
from backend.monitor.hub import Hub
from backend.monitor.recorder import TelemetryRecorder, last_sample_s
from backend.monitor.rules import Rule, load_rules
from backend.runtime import RigRuntime
from calib_store.db import Store
from hw.serial.telemetry import TelemetrySample

log = logging.getLogger(__name__)

DAY_S = 86400.0


class Monitor:
    """Telemetry, alarms and dives of the service's rig.

    Args:
        settings: ``alarm_rules``, ``telemetry_*``, ``rig``, ``medium``, ``data_dir``.
        store: the open store.
        runtime: the started rig runtime (its telemetry reader and stepper controller).
        rules: the alarm rules; None: ``load_rules(settings.alarm_rules)``.

    Raises:
        RulesError: the alarm rules file is missing or invalid.
    """

    def __init__(
        self,
        settings: Settings,
        store: Store,
        runtime: RigRuntime,
        *,
        rules: list[Rule] | None = None,
    ) -> None:
        self.settings = settings
        self.runtime = runtime
        self._store = store
        self.rules = load_rules(settings.alarm_rules) if rules is None else rules
        self.hub = Hub()
        self.dives = DiveLog(
            store, self.hub, rig=settings.rig, export_dir=settings.data_dir / "exports"
        )
        stepper = runtime.stepper
        self.alarms = AlarmMonitor(
            store,
            self.hub,
            self.dives,
            self.rules,
            shutdown=stepper.shutdown if stepper is not None else None,
        )
        runtime.shutdown_rule = self.alarms.last_shutdown_rule  # the health names the rule
        retention = settings.telemetry_retention_days
        self.recorder = TelemetryRecorder(
            store,
            batch_s=settings.telemetry_batch_s,
            gap_s=settings.telemetry_gap_s,
            link_reason=self._link_reason,
            on_gap=self._on_gap,
            retention_s=retention * DAY_S if retention > 0 else None,
        )
        self._running = False

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Find the running dive, start the threads and subscribe to the telemetry."""
        self.hub.bind(loop)
        self.dives.load()
        self._log_restart()
        self.recorder.start()
        self.alarms.start()
        self._running = True
        if self.runtime.telemetry is not None:
            self.runtime.telemetry.subscribe(self._on_sample)
        else:
            log.warning("no telemetry reader: nothing to record or watch")

    def stop(self) -> None:
        """Stop watching and recording (the pending samples are written first)."""
        self._running = False  # the reader has no unsubscribe: the callback does nothing now
        self.alarms.stop()
        self.recorder.stop()
        self.dives.log_current(SERVICE_STOP, "service stopped")

    def _log_restart(self) -> None:
        """A dive found running at the start gets a line saying how long the service was away."""
        dive_id = self.dives.current_id
        if dive_id is None:
            return
        started = self.dives.get(dive_id).started_at.timestamp()
        last = last_sample_s(self._store, since_s=started)
        self.dives.log_restart(last_sample_s=last, now=datetime.datetime.now(datetime.UTC))

    def latest(self) -> TelemetrySample | None:
        """The newest telemetry sample, or None."""
        reader = self.runtime.telemetry
        return reader.latest() if reader is not None else None

    def _on_sample(self, sample: TelemetrySample) -> None:
        if not self._running:
            return
        self.recorder.on_sample(sample)
        self.alarms.on_sample(sample)
        self.hub.publish({"type": "sample", "sample": sample.as_dict()})

    def _link_reason(self) -> str:
        return self.runtime.status()["controller"].detail

    def _on_gap(self, started: bool, text: str, at: datetime.datetime) -> None:
        self.dives.log_current("gap" if started else "gap_end", text, at=at)
        gap: dict[str, Any] = {"started": started, "text": text, "at": at.isoformat()}
        self.hub.publish({"type": "gap", "gap": gap, "recorder": asdict(self.recorder.stats())})
