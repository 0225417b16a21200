"""``StepperController`` over a real pty: moves, limits, stop, status, shutdown, the watchdog."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

from hw.serial import (
    CommandRejected,
    FirmwareSim,
    LinkTimeout,
    MotionConfig,
    RigStatus,
    StepperController,
    TelemetryReader,
    simulated_link,
)

PATIENCE_S = 10.0
"""Upper bound when waiting for something that should happen (a guard against hangs)."""


def test_relative_absolute_verge_and_home_moves() -> None:
    with simulated_link() as (server, link):
        rig = StepperController(link)
        rig.move("L", 3)
        assert rig.wait_idle(PATIENCE_S)
        assert rig.positions == (3, 0)
        rig.move("L", -1)
        rig.goto("R", -4)
        assert rig.wait_idle(PATIENCE_S)
        assert rig.positions == (2, -4)
        rig.verge(-2)
        assert rig.wait_idle(PATIENCE_S)
        assert rig.positions == rig.targets == (0, -6)
        assert server.sim.positions == (0, -6)
        rig.home()
        assert rig.wait_idle(PATIENCE_S)
        assert rig.positions == (0, 0)
        assert rig.state == "IDLE"


def test_a_target_outside_the_limits_is_rejected_and_nothing_moves() -> None:
    with simulated_link() as (server, link):
        rig = StepperController(link)
        rig.goto("L", 6)
        with pytest.raises(CommandRejected) as err:
            rig.move("L", 3)
        assert err.value.reason == "limit"
        with pytest.raises(CommandRejected) as err:
            rig.verge(3)  # right could go to 3, left not to 9: all or nothing
        assert err.value.reason == "limit"
        assert server.sim.targets == (6, 0)
        with pytest.raises(ValueError):
            rig.move("X", 1)


def test_new_limits_widen_and_narrow_the_range() -> None:
    with simulated_link() as (_, link):
        rig = StepperController(link)
        rig.set_limits("R", -16, 4)
        rig.goto("R", -12)
        status = rig.status()
        assert status.limits == ((-8, 8), (-16, 4))
        assert status.targets == (0, -12)
        with pytest.raises(CommandRejected):
            rig.set_limits("R", -8, 8)  # the target -12 would be outside
        with pytest.raises(CommandRejected) as err:
            rig.set_limits("L", 1, 8)  # 0 must stay inside
        assert err.value.reason == "args"


def test_stop_mid_move_stops_at_the_current_step() -> None:
    slow = MotionConfig(pulses_per_step=64, pulse_rate_hz=320.0)  # 0.2 s per step
    with simulated_link(FirmwareSim(motion=slow)) as (server, link):
        rig = StepperController(link)
        rig.goto("L", 8)
        deadline = time.monotonic() + PATIENCE_S
        while server.sim.positions[0] < 2:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        rig.stop()
        assert rig.wait_idle(PATIENCE_S)
        stopped = rig.positions
        assert 2 <= stopped[0] < 8
        assert rig.targets == stopped
        time.sleep(0.5)
        assert rig.status().positions == stopped


def test_status_reports_every_field() -> None:
    with simulated_link() as (_, link):
        rig = StepperController(link)
        rig.goto("R", 1)
        rig.wait_idle(PATIENCE_S)
        status = rig.status()
        assert status.positions == (0, 1)
        assert status.state == "IDLE"
        assert status.bad_lines == 0
        assert status.as_dict()["limits"] == {"L": [-8, 8], "R": [-8, 8]}


def eventually(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, f"never happened: {what}"
        time.sleep(0.01)


def test_concurrent_status_calls_never_take_each_others_sta() -> None:
    with simulated_link(ack_timeout_s=0.5) as (server, link):
        rig = StepperController(link)
        server.drop_to_host(1, "STA")  # the first caller's STA is lost: it waits for it
        first: list[RigStatus | Exception] = []

        def ask() -> None:
            try:
                first.append(rig.status())
            except LinkTimeout as exc:
                first.append(exc)

        thread = threading.Thread(target=ask)
        thread.start()
        eventually(lambda: server.lines_dropped == 1, "the first STA dropped")
        rig.goto("L", 3)  # after the first STATUS: its answer must not show this
        second = rig.status()
        thread.join()
        assert second.targets == (3, 0)
        assert len(first) == 1 and isinstance(first[0], LinkTimeout)


def test_shutdown_latches_and_moves_are_refused() -> None:
    with simulated_link() as (server, link):
        telemetry = TelemetryReader(link)
        rig = StepperController(link)
        rig.shutdown()
        with pytest.raises(CommandRejected) as err:
            rig.move("L", 1)
        assert err.value.reason == "shutdown"
        rig.stop()  # still accepted
        assert rig.status().state == "SHUTDOWN"
        assert any(e.args == ("SHUTDOWN", "host") for e in telemetry.events)
        assert server.sim.power_off


def test_the_watchdog_stops_the_motors_when_the_host_goes_silent() -> None:
    slow = MotionConfig(pulses_per_step=64, pulse_rate_hz=100.0)  # 0.64 s per step: 5 s for 8
    with simulated_link(FirmwareSim(motion=slow), ping_interval_s=None) as (server, link):
        telemetry = TelemetryReader(link)
        rig = StepperController(link)
        rig.goto("L", 8)
        silent_from = server.now_s()
        deadline = time.monotonic() + PATIENCE_S
        while not any(e.args == ("WDOG",) for e in telemetry.events):
            assert time.monotonic() < deadline, "no EVT WDOG"
            time.sleep(0.02)
        assert server.now_s() - silent_from >= 2.0
        assert rig.wait_idle(PATIENCE_S)  # TEL only: no command, the silence goes on
        assert rig.state == "WDOG"
        assert 1 <= rig.positions[0] < 8
        assert rig.targets == rig.positions
        # The next command clears WDOG and is carried out.
        rig.move("L", -1)
        assert rig.status().state in ("MOVING", "IDLE")
