"""The alarm monitor on a real store and a real controller link (the firmware simulator on a
pty): stored alarms with their dive, SHUTDOWN once, not when the controller went first, retried
over a vanished port, and alarms left open by an earlier run."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from backend.monitor.alarms import AlarmMonitor
from backend.monitor.dives import DiveLog
from backend.monitor.hub import Hub
from backend.monitor.rules import DEFAULT_RULES
from calib_store import audit, dives
from calib_store.db import Store, open_store
from calib_store.models import AuditEntry
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.pty_server import simulated_link
from hw.serial.stepper import StepperController
from hw.serial.telemetry import TelemetrySample
from tests.backend.monitor.monitor_app import poll


def sample(cpu: float, *, ssd: float = 30.0, state: str = "IDLE") -> TelemetrySample:
    return TelemetrySample(
        t_host_s=time.time(), t_ms=0, cpu_c=cpu, ssd_c=ssd, bat_c=25.0, air_c=24.0,
        rh_pct=35.0, supply_v=12.5, steps=(0, 0), targets=(0, 0), state=state, bad_lines=0,
    )  # fmt: skip


@pytest.fixture
def store(tmp_path: Path) -> Iterator[Store]:
    opened = open_store(tmp_path)
    yield opened
    opened.close()


class Rig:
    """A monitor on ``store`` with the controller of a simulated canister."""

    def __init__(self, store: Store, tmp_path: Path, shutdown: Callable[[], None]) -> None:
        self.store = store
        self.dive_log = DiveLog(store, Hub(), rig="tank", export_dir=tmp_path / "exports")
        self.monitor = AlarmMonitor(
            store, Hub(), self.dive_log, list(DEFAULT_RULES), shutdown=shutdown
        )

    def feed(self, *cpu: float, ssd: float = 30.0, state: str = "IDLE") -> None:
        for value in cpu:
            self.monitor.on_sample(sample(value, ssd=ssd, state=state))

    def shutdown_audit(self) -> list[dict[str, Any]]:
        with self.store.sessions() as session:
            rows = session.query(AuditEntry).filter_by(action="controller.shutdown").all()
            return [row.details for row in rows]


def test_critical_sends_shutdown_once_and_everything_is_recorded(
    store: Store, tmp_path: Path
) -> None:
    sim = FirmwareSim()
    with simulated_link(sim) as (_server, link):
        rig = Rig(store, tmp_path, StepperController(link).shutdown)
        dive = rig.dive_log.start(by="olga")
        rig.monitor.start()
        try:
            rig.feed(50.0, 61.0, 61.0, 61.0)
            poll(rig.monitor.active, lambda a: [x.rule for x in a] == ["cpu_warning"])
            assert not rig.monitor.shutdowns
            rig.feed(71.0, 71.0, 71.0)
            poll(lambda: rig.monitor.shutdowns, lambda s: len(s) == 1)
            assert sim.shutdown_why == "host"
            # The controller now reports SHUTDOWN; another critical rule sends nothing more.
            rig.feed(72.0, 72.0, 72.0, ssd=66.0, state="SHUTDOWN")
            poll(rig.monitor.active, lambda a: "ssd_critical" in [x.rule for x in a])
            rig.feed(50.0, state="SHUTDOWN")
            poll(rig.monitor.active, lambda a: a == [])
        finally:
            rig.monitor.stop()
        assert [(s.rule, s.sent) for s in rig.monitor.shutdowns] == [("cpu_critical", True)]
        assert rig.shutdown_audit() == [{"rule": "cpu_critical", "sent": True, "detail": "sent"}]
        history = rig.monitor.history()
        rules = {"cpu_warning", "cpu_critical", "ssd_warning", "ssd_critical"}
        assert {a.rule for a in history} == rules and len(history) == 4
        assert all(a.dive_id == dive.id and a.cleared_at for a in history)
        kinds = [e.kind for e in rig.dive_log.events(dive.id)]
        assert kinds.count("alarm") == 4 and kinds.count("alarm_clear") == 4
        assert kinds.count("shutdown") == 1


def test_the_dive_log_names_who_acknowledged_and_the_clearing_value(
    store: Store, tmp_path: Path
) -> None:
    rig = Rig(store, tmp_path, lambda: None)
    dive = rig.dive_log.start(by="olga")
    rig.monitor.start()
    try:
        rig.feed(61.0, 61.0, 61.0)
        (warning,) = poll(rig.monitor.active, lambda a: len(a) == 1)
        rig.feed(57.4)  # back under 58 C: cleared before anyone saw it
        poll(rig.monitor.active, lambda a: a == [])
        seen = rig.monitor.acknowledge(warning.id, by="olga")  # still acknowledged
        assert seen.acknowledged_by == "olga" and seen.cleared_at is not None
    finally:
        rig.monitor.stop()
    log = {e.kind: e for e in rig.dive_log.events(dive.id)}
    assert log["alarm_clear"].text == "cpu_warning cleared: 57.4 C, back under 58 C (hysteresis)"
    assert log["alarm_clear"].by == "system"
    assert (log["alarm_ack"].text, log["alarm_ack"].by) == ("cpu_warning acknowledged by olga",
                                                            "olga")  # fmt: skip


def test_no_shutdown_is_sent_when_the_controller_has_shut_down_already(
    store: Store, tmp_path: Path
) -> None:
    sim = FirmwareSim()
    with simulated_link(sim) as (_server, link):
        rig = Rig(store, tmp_path, StepperController(link).shutdown)
        rig.monitor.start()
        try:
            rig.feed(81.0, 81.0, 81.0, state="SHUTDOWN")
            poll(lambda: rig.monitor.shutdowns, lambda s: len(s) == 1)
        finally:
            rig.monitor.stop()
        (record,) = rig.monitor.shutdowns
        assert not record.sent and "on its own" in record.detail
        assert sim.shutdown_why is None  # nothing was sent


def test_a_shutdown_over_a_vanished_port_is_retried_until_it_gets_through(
    store: Store, tmp_path: Path
) -> None:
    sim = FirmwareSim()
    link_path = str(tmp_path / "canister")
    with simulated_link(sim, link_path=link_path, reconnect_interval_s=0.05) as (server, link):
        rig = Rig(store, tmp_path, StepperController(link).shutdown)
        server.vanish()
        poll(lambda: link.connected, lambda up: not up)
        rig.monitor.start()
        try:
            rig.feed(71.0, 71.0, 71.0)
            poll(lambda: rig.monitor.shutdowns, lambda s: len(s) == 1)
            time.sleep(1.2)  # a few ticks of retries: recorded once
            assert len(rig.monitor.shutdowns) == 1 and not rig.monitor.shutdowns[0].sent
            server.reappear()
            poll(lambda: rig.monitor.shutdowns, lambda s: len(s) == 2)
        finally:
            rig.monitor.stop()
        assert [s.sent for s in rig.monitor.shutdowns] == [False, True]
        assert "LinkDown" in rig.monitor.shutdowns[0].detail
        assert sim.shutdown_why == "host"


def test_alarms_left_open_by_an_earlier_run_are_taken_over_not_raised_again(
    store: Store, tmp_path: Path
) -> None:
    with store.transaction() as session:
        kept = dives.raise_alarm(session, "cpu_warning", "warning", 63.0).id
        twin = dives.raise_alarm(session, "cpu_warning", "warning", 64.0).id
        stale = dives.raise_alarm(session, "retired_rule", "warning", 1.0).id
    rig = Rig(store, tmp_path, lambda: None)
    rig.monitor.start()
    try:
        assert [a.id for a in rig.monitor.active()] == [kept]  # the twin and the stale cleared
        rig.feed(63.0, 63.0, 63.0)  # still hot: no second alarm
        time.sleep(0.3)
        assert [a.id for a in rig.monitor.active()] == [kept]
        rig.feed(50.0)
        poll(rig.monitor.active, lambda a: a == [])
    finally:
        rig.monitor.stop()
    assert sorted(a.id for a in rig.monitor.history()) == sorted([kept, twin, stale])
    with store.sessions() as session:
        cleared = audit.entries(session, action_prefix="alarm.clear")
        assert sorted(e.after_id for e in cleared) == sorted([kept, twin, stale])
