"""The real firmware (the ELF arduino-mk builds for the Nano) on simavr, through the real drivers.

``hw/firmware/build-sim/vergecal-avr`` runs the ELF in real time with UART0 on a pty; the test talks
to it with ``SerialLink`` / ``StepperController`` / ``TelemetryReader`` over pyserial, and sets the
sensor voltages and the DHT11 through the runner's stdin. Each test resets the AVR first.

Without avr-gcc, arduino-mk or simavr the tests fail and say what to install, unless
``VERGECAL_SKIP_FIRMWARE=1`` is set.
"""

from __future__ import annotations

import math
import os
import queue
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hw.serial.errors import CommandRejected
from hw.serial.link import SerialLink
from hw.serial.stepper import StepperController
from hw.serial.telemetry import TelemetryReader, TelemetrySample

pytestmark = pytest.mark.firmware

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "hw" / "firmware"
ELF = FIRMWARE / "build-nano" / "vergecal_rig.elf"
RUNNER = FIRMWARE / "build-sim" / "vergecal-avr"
PULSES_PER_STEP = 16  # hw/firmware/vergecal_rig/config.h
DEFAULT_ADC_V = {0: 0.35, 1: 0.30, 2: 0.25, 3: 0.75}  # the runner's defaults
TOOLS = {
    "avr-gcc": "gcc-avr avr-libc",
    "simavr": "simavr libsimavr-dev",
    "pkg-config": "pkg-config",
}


def _missing_tools() -> list[str]:
    missing = [f"{tool} ({pkgs})" for tool, pkgs in TOOLS.items() if shutil.which(tool) is None]
    if not Path("/usr/share/arduino/Arduino.mk").is_file():
        missing.append("/usr/share/arduino/Arduino.mk (arduino-mk arduino-core-avr)")
    if (
        shutil.which("pkg-config")
        and subprocess.run(["pkg-config", "--exists", "simavr"]).returncode
    ):
        missing.append("libsimavr (libsimavr-dev libelf-dev)")
    return missing


def _build() -> None:
    missing = _missing_tools()
    if missing:
        if os.environ.get("VERGECAL_SKIP_FIRMWARE") == "1":
            pytest.skip("VERGECAL_SKIP_FIRMWARE=1 and the AVR toolchain is missing")
        pytest.fail(
            "the firmware test needs " + ", ".join(missing) + ": install the Debian packages "
            "with `sudo bash scripts/system-deps.sh` (or set VERGECAL_SKIP_FIRMWARE=1 to skip)"
        )
    for target in ("sketch", "simavr"):
        done = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE), target], capture_output=True, text=True
        )
        if done.returncode != 0:
            pytest.fail(f"make -C hw/firmware {target} failed:\n{done.stdout}\n{done.stderr}")


class AvrRunner:
    """``vergecal-avr`` on the ELF: its pty path, its stdin commands, its stdout lines."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [str(RUNNER), str(ELF)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        assert self.proc.stdout is not None
        self.pty = self.proc.stdout.readline().strip()
        assert self.pty.startswith("/dev/"), f"no pty path from vergecal-avr: {self.pty!r}"
        self.lines: queue.Queue[str] = queue.Queue()
        self.power_off = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.strip()
            if line.startswith("power_off "):
                self.power_off = int(line.split()[1])
            else:
                self.lines.put(line)

    def ask(self, command: str) -> str:
        """Send one command; its reply line."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        reply = self.lines.get(timeout=10)
        assert not reply.startswith("error"), f"{command!r}: {reply}"
        return reply

    def pulses(self) -> tuple[int, int]:
        """Signed STEP pulses seen on the pins so far (left, right)."""
        words = self.ask("pulses").split()
        return int(words[2]), int(words[4])

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="module")
def runner() -> Iterator[AvrRunner]:
    _build()
    avr = AvrRunner()
    yield avr
    avr.close()


SLACK = 8.0
"""How much longer than ``timeout_s`` a wait may take: simavr runs the firmware slower than real
time on a loaded machine (a CI run at load 15 saw the watchdog's 4 s wait expire). What the tests
check is the order of things in the firmware's own time (the watchdog stops a move before its
end), never how fast the host is."""


def wait_for(condition: Callable[[], object], timeout_s: float) -> bool:
    """Poll ``condition`` until it is true or ``timeout_s * SLACK`` passed (a wait, not a limit)."""
    deadline = time.monotonic() + timeout_s * SLACK
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return bool(condition())


class Rig:
    """A freshly reset controller, and the drivers talking to it."""

    def __init__(self, avr: AvrRunner, *, ping_interval_s: float | None) -> None:
        self.avr = avr
        for channel, volts in DEFAULT_ADC_V.items():
            avr.ask(f"adc {channel} {volts}")
        avr.ask("dht 22 45")
        self.link = SerialLink(avr.pty, ping_interval_s=ping_interval_s)
        self.link.start()
        self.telemetry = TelemetryReader(self.link)
        self._arrivals = 0  # TEL lines received (counted on the link's reader thread)
        self._arrived: TelemetrySample | None = None  # the latest of them
        self.telemetry.subscribe(self._count)
        self.stepper = StepperController(self.link)
        self.pulses_at_reset = avr.pulses()
        avr.ask("reset")
        assert wait_for(lambda: self.event("BOOT"), 5.0), "no EVT BOOT after a reset"

    def event(self, *args: str) -> bool:
        return any(tuple(e.args) == args for e in self.telemetry.events)

    def next_sample(self, timeout_s: float = 3.0) -> TelemetrySample:
        """A TEL whose readings were taken after this call: the second one to arrive after it
        (the first may have been sampled just before the call, and still on the line)."""
        wanted = self._arrivals + 2
        assert wait_for(lambda: self._arrivals >= wanted, timeout_s), "no TEL"
        assert self._arrived is not None
        return self._arrived

    def _count(self, sample: TelemetrySample) -> None:
        self._arrived = sample
        self._arrivals += 1

    def pulses(self) -> tuple[int, int]:
        now = self.avr.pulses()
        return now[0] - self.pulses_at_reset[0], now[1] - self.pulses_at_reset[1]

    def close(self) -> None:
        self.link.close()


@pytest.fixture
def rig(runner: AvrRunner) -> Iterator[Rig]:
    r = Rig(runner, ping_interval_s=0.5)
    yield r
    r.close()


def test_boot_then_ping_is_acknowledged(rig: Rig) -> None:
    ack = rig.link.command("PING")
    assert ack.type == "ACK" and ack.args[1] == "PING"
    sample = rig.next_sample()
    assert sample.state == "IDLE" and sample.steps == (0, 0) and sample.bad_lines == 0


def test_verge_move_reaches_its_target(rig: Rig) -> None:
    rig.stepper.verge(-3)
    assert rig.next_sample().targets == (-3, -3)
    assert rig.stepper.wait_idle(5.0)
    sample = rig.next_sample()
    assert sample.steps == (-3, -3) and sample.state == "IDLE"
    # On the pins: 3 logical steps of PULSES_PER_STEP pulses each, inward (DIR low).
    assert rig.pulses() == (-3 * PULSES_PER_STEP, -3 * PULSES_PER_STEP)
    seen = {s.steps for s in rig.telemetry.samples()}
    assert (-1, -1) in seen or (-2, -2) in seen, "TEL shows the positions catching up"


def test_target_outside_the_soft_limits_is_refused(rig: Rig) -> None:
    with pytest.raises(CommandRejected) as err:
        rig.stepper.goto("L", 9)
    assert err.value.reason == "limit"
    rig.stepper.set_limits("L", -12, 12)
    rig.stepper.goto("L", 9)
    assert rig.stepper.status().targets == (9, 0)


def test_status_fields(rig: Rig) -> None:
    rig.stepper.set_limits("R", -20, 4)
    # A bad line written on the same pty (without pyserial, which would flush its input).
    fd = os.open(rig.avr.pty, os.O_WRONLY | os.O_NOCTTY)
    try:
        os.write(fd, b"garbage\n")
    finally:
        os.close(fd)
    status = rig.stepper.status()
    assert status.positions == (0, 0) and status.targets == (0, 0)
    assert status.limits == ((-8, 8), (-20, 4))
    assert status.state == "IDLE"
    assert status.bad_lines == 1


def test_telemetry_follows_the_injected_voltages(rig: Rig) -> None:
    volts = {0: 0.412, 1: 0.523, 2: 0.301, 3: 0.80}
    for channel, v in volts.items():
        rig.avr.ask(f"adc {channel} {v}")
    sample = rig.next_sample()
    # LM35: 10 mV/C; the 10-bit ADC on 1.1 V quantises by 1.07 mV = 0.11 C.
    assert sample.cpu_c == pytest.approx(41.2, abs=0.15)
    assert sample.ssd_c == pytest.approx(52.3, abs=0.15)
    assert sample.bat_c == pytest.approx(30.1, abs=0.15)
    assert sample.supply_v == pytest.approx(0.80 * 16, abs=0.03)  # 16:1 divider


@pytest.mark.slow
def test_dht11_emulated_on_its_pin(rig: Rig) -> None:
    # The first DHT11 reading comes 1 s after reset, then one every 2 s.
    assert wait_for(lambda: (s := rig.telemetry.latest()) and s.air_c == 22 and s.rh_pct == 45, 3)
    rig.avr.ask("dht 27 55")
    assert wait_for(lambda: (s := rig.telemetry.latest()) and s.air_c == 27 and s.rh_pct == 55, 4)
    rig.avr.ask("dht off")
    assert wait_for(lambda: (s := rig.telemetry.latest()) and math.isnan(s.rh_pct), 4)
    assert math.isnan(rig.next_sample().air_c)


@pytest.mark.slow
def test_watchdog_stops_a_move_when_the_host_goes_silent(runner: AvrRunner) -> None:
    rig = Rig(runner, ping_interval_s=None)  # no heartbeat: the host falls silent
    try:
        rig.stepper.set_limits("L", -64, 64)
        rig.stepper.goto("L", 60)  # 6 s at 10 logical steps per second
        assert wait_for(lambda: rig.event("WDOG"), 4.0), "no EVT WDOG"
        sample = rig.next_sample()
        assert sample.state == "WDOG"
        assert wait_for(lambda: (s := rig.telemetry.latest()) and s.steps == s.targets, 1.0)
        stopped = rig.telemetry.latest()
        assert stopped is not None and 10 <= stopped.steps[0] < 60
        assert rig.pulses()[0] == stopped.steps[0] * PULSES_PER_STEP
        # The next host line clears WDOG; the move is not resumed.
        rig.link.command("PING")
        sample = rig.next_sample()
        assert sample.state == "IDLE" and sample.steps == stopped.steps
    finally:
        rig.close()


def test_cpu_over_80_c_shuts_the_canister_down(rig: Rig) -> None:
    rig.avr.ask("adc 0 0.85")  # 85 C on the CPU heat sink
    assert wait_for(lambda: rig.event("SHUTDOWN", "cpu"), 3.0), "no EVT SHUTDOWN cpu"
    assert wait_for(lambda: rig.avr.power_off == 1, 1.0), "the power-off line was not pulled"
    with pytest.raises(CommandRejected) as err:
        rig.stepper.move("L", 1)
    assert err.value.reason == "shutdown"
    assert rig.stepper.status().state == "SHUTDOWN"
    rig.avr.ask("adc 0 0.35")
    assert rig.next_sample().state == "SHUTDOWN"  # latched until reset
