"""The firmware simulator on its injectable clock: motion timing, telemetry, physics, threshold
shutdown. No sleeping: the clock is driven by the test."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from hw.protocol import spec
from hw.protocol.framing import Message, decode, encode
from hw.serial.firmware_sim import FirmwareSim
from hw.serial.sim_motion import MotionConfig
from hw.serial.sim_physics import AirReading, CanisterPhysics, Readings, lm35_celsius

STEP_80_MS = MotionConfig(pulses_per_step=64, pulse_rate_hz=800.0)
"""80 ms per logical step."""


class Host:
    """Drives a simulator like the vector runner does: framed commands, a clock in seconds."""

    def __init__(self, sim: FirmwareSim) -> None:
        self.sim = sim
        self.now_s = 0.0
        self.seq = 0
        self.received: list[Message] = [decode(line) for line in sim.tick(0.0)]

    def send(self, type_: str, *args: object) -> list[Message]:
        self.seq += 1
        out = [decode(line) for line in self.sim.feed(encode(self.seq, type_, *args), self.now_s)]
        self.received += out
        return [m for m in out if m.type != "TEL"]

    def wait(self, seconds: float, *, ping_every_s: float | None = 0.5) -> list[Message]:
        """Advance the clock, feeding the watchdog with PINGs unless ``ping_every_s`` is None."""
        out: list[Message] = []
        end = self.now_s + seconds
        while self.now_s < end - 1e-12:
            step = min(end - self.now_s, ping_every_s or seconds)
            self.now_s += step
            out += [decode(line) for line in self.sim.tick(self.now_s)]
            if ping_every_s is not None:
                out += self.send("PING")
        self.received += out
        return out

    def tel(self) -> list[dict[str, str]]:
        return [m.fields() for m in self.received if m.type == "TEL"]

    def events(self) -> list[tuple[str, ...]]:
        return [m.args for m in self.received if m.type == "EVT"]


def test_boot_event_then_telemetry_every_200_ms() -> None:
    host = Host(FirmwareSim())
    assert host.events() == [("BOOT",)]
    host.wait(1.0)
    times = [int(f["t"]) for f in host.tel()]
    assert times == [200, 400, 600, 800, 1000]
    fields = host.tel()[0]
    assert list(fields) == [
        *("t", "cpu", "ssd", "bat", "air", "rh", "v", "l", "r", "lt", "rt", "st", "bad")
    ]


def test_positions_advance_one_step_per_step_period() -> None:
    sim = FirmwareSim(motion=STEP_80_MS)
    seen: list[tuple[int, int]] = []
    sim.on_steps(seen.append)
    host = Host(sim)
    host.send("VERGE", -3)
    assert sim.state == "MOVING"
    host.wait(0.079, ping_every_s=None)
    assert sim.positions == (0, 0)
    host.wait(0.002, ping_every_s=None)
    assert sim.positions == (-1, -1)
    host.wait(0.2, ping_every_s=None)
    assert sim.positions == (-3, -3)
    assert sim.state == "IDLE"
    assert seen == [(-1, -1), (-2, -2), (-3, -3)]


def test_stop_mid_step_finishes_that_step_then_holds() -> None:
    host = Host(FirmwareSim(motion=STEP_80_MS))
    host.send("GOTO", "L", 8)
    host.wait(0.25, ping_every_s=None)  # three steps of 80 ms done, the fourth begun at 0.24 s
    replies = host.send("STOP")
    assert replies[0].args == (str(host.seq), "STOP")
    assert host.sim.positions == (3, 0)
    assert host.sim.targets == (4, 0)  # the step begun is finished: the count stays whole
    assert host.sim.state == "MOVING"
    host.wait(0.07, ping_every_s=None)  # the fourth step ends at 0.32 s
    assert host.sim.positions == host.sim.targets == (4, 0)
    assert host.sim.state == "IDLE"
    host.wait(1.0)
    assert host.sim.positions == (4, 0)


def test_a_new_target_mid_step_takes_effect_when_that_step_ends() -> None:
    sim = FirmwareSim(motion=STEP_80_MS)
    seen: list[tuple[int, int]] = []
    sim.on_steps(seen.append)
    host = Host(sim)
    host.send("GOTO", "L", 3)
    host.wait(0.1, ping_every_s=None)  # the first step ended at 0.08 s, the second is under way
    host.send("GOTO", "L", -1)
    assert sim.state == "MOVING"
    host.wait(0.4, ping_every_s=None)
    assert [left for left, _ in seen] == [1, 2, 1, 0, -1]  # the second step is finished first
    host.send("GOTO", "L", 0)
    host.wait(0.04, ping_every_s=None)
    host.send("GOTO", "L", -1)  # back to where the step in progress started
    assert sim.state == "MOVING"
    host.wait(0.2, ping_every_s=None)
    assert [left for left, _ in seen][-2:] == [0, -1]  # out and back, as the firmware does
    assert sim.state == "IDLE"


def test_stop_when_the_move_is_accepted_holds_at_once() -> None:
    host = Host(FirmwareSim(motion=STEP_80_MS))
    host.send("GOTO", "R", -5)
    host.send("STOP")  # no time has passed: no step begun
    assert host.sim.targets == (0, 0) and host.sim.state == "IDLE"
    host.send("GOTO", "R", -5)
    host.wait(0.16, ping_every_s=None)  # two steps end exactly now; the third has not begun
    host.send("STOP")
    assert host.sim.positions == host.sim.targets == (0, -2)


def test_the_watchdog_finishes_the_step_begun_then_holds() -> None:
    host = Host(FirmwareSim(motion=MotionConfig(pulses_per_step=60, pulse_rate_hz=200.0)))
    host.send("LIMIT", "L", -64, 64)
    host.send("GOTO", "L", 60)  # 0.3 s per step: the watchdog (2 s) comes in the 7th step
    out = host.wait(2.05, ping_every_s=None)
    assert ("WDOG",) in [m.args for m in out if m.type == "EVT"]
    assert host.sim.state == "WDOG"
    assert host.sim.positions == (6, 0)  # the 7th step, begun at 1.8 s, ends at 2.1 s
    assert host.sim.targets == (7, 0)
    host.wait(1.0, ping_every_s=None)
    assert host.sim.positions == host.sim.targets == (7, 0)


def test_shutdown_finishes_the_step_begun_then_holds() -> None:
    host = Host(FirmwareSim(motion=STEP_80_MS))
    host.send("GOTO", "L", -8)
    host.wait(0.1, ping_every_s=None)
    host.send("SHUTDOWN")
    assert host.sim.targets == (-2, 0) and host.sim.state == "SHUTDOWN"
    host.wait(0.5)
    assert host.sim.positions == host.sim.targets == (-2, 0)


def test_the_same_seed_gives_the_same_run() -> None:
    def run(seed: int) -> list[bytes]:
        sim = FirmwareSim(seed=seed)
        sim.feed(encode(1, "VERGE", -2), 0.0)
        return [line for t in range(1, 30) for line in sim.tick(t * 0.1)]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_a_status_retransmission_gets_a_fresh_sta() -> None:
    sim = FirmwareSim()
    sim.tick(0.0)
    line = encode(1, "STATUS")
    first = [decode(x) for x in sim.feed(line, 0.0)]
    again = [decode(x) for x in sim.feed(line, 0.01)]
    assert [m.type for m in first] == [m.type for m in again] == ["ACK", "STA"]
    assert again[0].args == first[0].args


def test_lm35_quantisation_is_the_10_bit_adc_on_1v1() -> None:
    assert lm35_celsius(1) == pytest.approx(0.1074, abs=1e-4)
    assert lm35_celsius(1023) == pytest.approx(109.9, abs=0.1)


def test_sensor_errors_stay_within_the_data_sheets() -> None:
    host = Host(FirmwareSim(seed=11))
    physics = host.sim.physics
    host.wait(1.1)  # the first DHT11 reading comes 1.02 s after reset
    for _ in range(50):
        host.wait(0.2)
        f = host.tel()[-1]
        for name in ("cpu", "ssd", "bat"):
            assert abs(float(f[name]) - physics.temps_c[name]) <= 0.8 + 0.11  # +-0.8 C + 1 count
        assert abs(int(f["air"]) - physics.temps_c["air"]) <= 2.5
        assert abs(int(f["rh"]) - physics.rh_pct) <= 5.5
        assert f["air"].isdigit() and f["rh"].isdigit()  # DHT11 integers


def test_a_sensor_that_does_not_answer_reads_nan() -> None:
    sim = FirmwareSim()
    sim.fail_sensor("ssd")
    sim.fail_sensor("dht")
    host = Host(sim)
    host.wait(0.4)
    f = host.tel()[-1]
    assert (f["ssd"], f["air"], f["rh"]) == ("nan", "nan", "nan")
    assert f["cpu"] != "nan"


def test_the_cpu_reaches_60_c_in_water_under_full_load() -> None:
    sim = FirmwareSim(medium="water", ambient_c=15.0, time_scale=60.0)  # a clock second = 1 min
    sim.load = 1.0
    assert sim.physics.steady_state_c("cpu") == pytest.approx(60.0, abs=1.0)
    host = Host(sim)
    host.wait(60.0, ping_every_s=1.0)
    assert float(host.tel()[-1]["cpu"]) == pytest.approx(60.0, abs=1.5)
    assert sim.state != "SHUTDOWN"


def test_the_cpu_reaches_72_c_in_air_after_15_minutes_then_shuts_down() -> None:
    sim = FirmwareSim(medium="air", ambient_c=22.0, cold_start=True, time_scale=60.0)
    sim.load = 1.0
    host = Host(sim)
    host.wait(15.0, ping_every_s=1.0)
    assert float(host.tel()[-1]["cpu"]) == pytest.approx(72.0, abs=2.0)
    assert sim.state != "SHUTDOWN"
    host.wait(30.0, ping_every_s=1.0)
    assert ("SHUTDOWN", "cpu") in host.events()
    assert sim.power_off
    # Three readings in a row past 80 C: the last TEL before the shutdown already read >= 80.
    cpu = [float(f["cpu"]) for f in host.tel()]
    first_shutdown = next(i for i, f in enumerate(host.tel()) if f["st"] == "SHUTDOWN")
    assert all(c >= 80.0 for c in cpu[first_shutdown - 2 : first_shutdown + 1])
    assert host.send("MOVE", "L", 1)[0].args[1] == "shutdown"
    # The computer is off: the heat sink cools down.
    host.wait(20.0, ping_every_s=1.0)
    assert float(host.tel()[-1]["cpu"]) < 50.0


def test_motors_heat_the_batteries_and_sag_the_supply() -> None:
    quiet = Host(FirmwareSim(seed=1))
    quiet.wait(2.0)
    busy = Host(FirmwareSim(seed=1))
    for i in range(5):
        busy.send("GOTO", "L", 8 if i % 2 else -8)
        busy.send("GOTO", "R", -8 if i % 2 else 8)
        busy.wait(0.4, ping_every_s=0.2)
    idle_v = [float(f["v"]) for f in quiet.tel()]
    moving_v = [float(f["v"]) for f in busy.tel() if f["st"] == "MOVING"]
    assert len(moving_v) >= 5
    assert sum(moving_v) / len(moving_v) < sum(idle_v) / len(idle_v) - 0.08
    physics = busy.sim.physics
    assert physics.steady_state_c("bat", motors=2) > physics.steady_state_c("bat", motors=0) + 5


def test_a_leak_raises_the_humidity_until_the_controller_shuts_down() -> None:
    sim = FirmwareSim(rh_pct=35.0, time_scale=60.0)
    host = Host(sim)
    sim.start_leak(5.0)  # % per physics minute: per clock second here
    host.wait(6.0)  # DHT11 readings at 1.02, 3.02, 5.02 s
    rh = [float(f["rh"]) for f in host.tel() if int(f["t"]) > 1020]
    assert rh[-1] > rh[0] + 12
    assert sim.state != "SHUTDOWN"
    host.wait(10.0)
    assert ("SHUTDOWN", "rh") in host.events()
    assert sim.shutdown_why == "rh"


def dht_reading_s(k: int) -> float:
    """When the controller takes its k-th DHT11 reading (1, 2, ...), seconds after reset."""
    return (spec.AIR_FIRST_MS + spec.AIR_START_MS + (k - 1) * spec.AIR_PERIOD_MS) / 1000.0


def test_the_humidity_is_read_and_counted_once_per_dht11_reading() -> None:
    sim = FirmwareSim()
    host = Host(sim)
    sim.physics.rh_pct = 90.0
    host.wait(1.0)
    assert all(f["air"] == f["rh"] == "nan" for f in host.tel())  # no DHT11 reading yet
    host.wait(dht_reading_s(3) - 1.0 - 0.01)  # two readings, 19 TEL lines at rh >= 75
    assert sim.state != "SHUTDOWN"
    between = {f["rh"] for f in host.tel() if 1020 < int(f["t"]) < 3020}
    assert len(between) == 1 and float(between.pop()) >= 75  # the same reading until the next
    out = host.wait(0.02)  # the third reading
    assert ("SHUTDOWN", "rh") in [m.args for m in out if m.type == "EVT"]


def test_two_readings_past_a_threshold_are_not_enough() -> None:
    sim = FirmwareSim()
    host = Host(sim)
    for k, rh in enumerate((90.0, 90.0, 30.0, 90.0, 90.0), start=1):
        sim.physics.rh_pct = rh
        host.wait(dht_reading_s(k) + 0.01 - host.now_s)
    host.wait(dht_reading_s(6) - 0.01 - host.now_s)
    assert sim.state != "SHUTDOWN"
    host.wait(0.02)  # the sixth reading: the third in a row
    assert sim.shutdown_why == "rh"


class _FixedCpu(CanisterPhysics):
    """The canister physics with the CPU's LM35 reading fixed at ``cpu_c``."""

    cpu_c = 25.0

    def read(self, *, motors: int, air: AirReading) -> Readings:
        return dataclasses.replace(super().read(motors=motors, air=air), cpu_c=self.cpu_c)


@pytest.mark.parametrize(("cpu_c", "shuts_down"), [(79.96, True), (79.94, False), (80.0, True)])
def test_a_threshold_compares_the_reading_as_printed(cpu_c: float, shuts_down: bool) -> None:
    sim = FirmwareSim()
    sim.physics = _FixedCpu(random.Random(0))
    sim.physics.cpu_c = cpu_c
    host = Host(sim)
    host.wait(1.0)
    assert host.tel()[-1]["cpu"] == f"{cpu_c:.1f}"
    assert (sim.shutdown_why == "cpu") is shuts_down  # 79.96 prints 80.0, as the firmware sees it


def test_time_scale_speeds_the_physics_not_the_protocol() -> None:
    slow, fast = FirmwareSim(), FirmwareSim(time_scale=600.0)
    for sim in (slow, fast):
        sim.load = 1.0
    hosts = [Host(slow), Host(fast)]
    for host in hosts:
        host.wait(1.0)
    assert [int(f["t"]) for f in hosts[1].tel()] == [200, 400, 600, 800, 1000]
    warm_slow, warm_fast = (h.sim.physics.temps_c["cpu"] for h in hosts)
    assert warm_fast > warm_slow + 10


def test_bad_arguments_and_a_bad_load_are_refused() -> None:
    with pytest.raises(ValueError):
        FirmwareSim(time_scale=0.0)
    with pytest.raises(ValueError):
        FirmwareSim().load = 1.5
    with pytest.raises(ValueError):
        FirmwareSim().fail_sensor("gps")
    assert math.isfinite(FirmwareSim().physics.steady_state_c("air"))
