"""``TelemetryReader`` over a real pty: fields, rate, units, nan, and the canister heating, leaking
and shutting itself down with ``time_scale``."""

from __future__ import annotations

import itertools
import math
import time

import pytest

from hw.protocol.framing import Message
from hw.serial import (
    CommandRejected,
    FirmwareSim,
    StepperController,
    TelemetryReader,
    TelemetrySample,
    simulated_link,
)
from hw.serial.telemetry import parse_telemetry

PATIENCE_S = 10.0
"""Upper bound when waiting for something that should happen (a guard against hangs)."""


def wait_for_event(telemetry: TelemetryReader, args: tuple[str, ...]) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not any(e.args == args for e in telemetry.events):
        assert time.monotonic() < deadline, f"no EVT {' '.join(args)}"
        time.sleep(0.02)


def test_samples_every_200_ms_with_plausible_units() -> None:
    with simulated_link() as (_, link):
        telemetry = TelemetryReader(link)
        samples = telemetry.wait_samples(6, PATIENCE_S)
    assert len(samples) == 6
    assert [b.t_ms - a.t_ms for a, b in itertools.pairwise(samples)] == [200] * 5
    host_period = (samples[-1].t_host_s - samples[0].t_host_s) / 5
    assert 0.1 < host_period < 0.4
    latest = samples[-1]
    assert latest == telemetry.latest()
    for value in (latest.cpu_c, latest.ssd_c, latest.bat_c, latest.air_c):
        assert 5.0 < value < 45.0  # degrees C, an idle canister in 15 C water
    assert 20.0 <= latest.rh_pct <= 50.0
    assert 11.5 < latest.supply_v < 13.0
    assert latest.air_c == int(latest.air_c) and latest.rh_pct == int(latest.rh_pct)
    assert (latest.steps, latest.targets, latest.state, latest.bad_lines) == (
        (0, 0),
        (0, 0),
        "IDLE",
        0,
    )


def test_history_is_bounded_and_subscribers_are_protected() -> None:
    got: list[TelemetrySample] = []

    def broken(sample: TelemetrySample) -> None:
        raise RuntimeError("a subscriber bug")

    with simulated_link() as (_, link):
        telemetry = TelemetryReader(link, history=3)
        telemetry.subscribe(broken)
        telemetry.subscribe(got.append)
        telemetry.wait_samples(5, PATIENCE_S)
        assert len(telemetry.samples()) == 3
        assert len(got) >= 5
        assert link.command("PING").type == "ACK"


def test_a_sensor_that_does_not_answer_is_nan() -> None:
    sim = FirmwareSim()
    sim.fail_sensor("bat")
    sim.fail_sensor("dht")
    with simulated_link(sim) as (_, link):
        sample = TelemetryReader(link).wait_samples(1, PATIENCE_S)[0]
    assert math.isnan(sample.bat_c) and math.isnan(sample.air_c) and math.isnan(sample.rh_pct)
    assert not math.isnan(sample.cpu_c)
    assert sample.as_dict()["bat_c"] is None


def test_a_malformed_tel_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="without"):
        parse_telemetry(Message(1, "TEL", ("t=1", "cpu=3")), 0.0)
    with pytest.raises(ValueError):
        parse_telemetry(Message(1, "TEL", tuple(f"{k}=x" for k in "t cpu ssd".split())), 0.0)


def test_heating_under_load_rises_toward_the_steady_state() -> None:
    sim = FirmwareSim(time_scale=600.0)  # ten physics minutes per second
    with simulated_link(sim) as (_, link):
        telemetry = TelemetryReader(link)
        cold = telemetry.wait_samples(1, PATIENCE_S)[0]
        sim.load = 1.0
        steady = sim.physics.steady_state_c("cpu")
        samples = telemetry.wait_samples(15, PATIENCE_S)  # 3 s = 30 physics minutes
    cpu = [s.cpu_c for s in samples]
    assert cold.cpu_c < 30.0
    assert cpu[-1] > cold.cpu_c + 25.0
    assert cpu[-1] == pytest.approx(steady, abs=2.0)  # 60 C: the i7 canister in water
    assert cpu[len(cpu) // 2] <= cpu[-1] + 1.0


@pytest.mark.slow  # the DHT11 cadence: three readings 2 s apart after the first at 1.02 s
def test_a_leak_shuts_the_controller_down_on_humidity() -> None:
    sim = FirmwareSim(time_scale=60.0)  # physics minutes per second
    with simulated_link(sim) as (_, link):
        telemetry = TelemetryReader(link)
        rig = StepperController(link)
        before = math.nan
        while math.isnan(before):  # the first DHT11 reading comes 1.02 s after reset
            before = telemetry.wait_samples(1, PATIENCE_S)[0].rh_pct
        sim.start_leak(40.0)  # % per physics minute: per second here
        # The controller reads the DHT11 every 2 s: three readings >= 75 % take 4 to 6 s.
        wait_for_event(telemetry, ("SHUTDOWN", "rh"))
        latest = telemetry.wait_samples(1, PATIENCE_S)[0]
        assert latest.rh_pct >= 75.0 > before
        assert latest.state == "SHUTDOWN"
        with pytest.raises(CommandRejected) as err:
            rig.verge(-1)
        assert err.value.reason == "shutdown"


def test_overheating_in_air_shuts_the_controller_down_on_cpu() -> None:
    sim = FirmwareSim(medium="air", time_scale=600.0)
    sim.load = 1.0
    with simulated_link(sim) as (_, link):
        telemetry = TelemetryReader(link)
        rig = StepperController(link)
        wait_for_event(telemetry, ("SHUTDOWN", "cpu"))
        with pytest.raises(CommandRejected) as err:
            rig.move("R", 1)
        assert err.value.reason == "shutdown"
    cpu = [s.cpu_c for s in telemetry.samples()]
    assert max(cpu) >= 80.0
