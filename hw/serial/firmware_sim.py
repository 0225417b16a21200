"""The canister controller's firmware, simulated: the protocol of PROTOCOL.md as a pure class.

``FirmwareSim`` takes the bytes the host sends (``feed``) and the passing of time (``tick``) on an
injectable clock, and returns the framed lines the controller sends back. It does no I/O and never
sleeps, so the test vectors can drive it step by step; ``PtyServer`` (``pty_server.py``) serves it
on a pseudo-terminal with real timing. Motion is in ``sim_motion.py``, the canister's heating, leak,
supply and sensors in ``sim_physics.py``.

Clock: ``now_s`` arguments are seconds on any monotonic clock; the controller was reset at
``start_s``. The protocol's timing (``TEL`` period, watchdog, motion) follows that clock; the
physics runs ``time_scale`` times faster.
"""

from __future__ import annotations

import logging
import math
import random
import re
import threading
from collections.abc import Callable, Sequence
from typing import ClassVar

from hw.protocol import spec
from hw.protocol.framing import FrameError, LineSplitter, Message, decode, encode
from hw.serial.callbacks import Callbacks
from hw.serial.sim_motion import MotionConfig, StepperAxis
from hw.serial.sim_physics import NO_AIR_READING, AirReading, CanisterPhysics, Readings

logger = logging.getLogger(__name__)

_INT = re.compile(r"[+-]?[0-9]+")
_Follow = list[tuple[str, ...]]
"""Messages a command sends after its ACK, each as (TYPE, args...)."""
_EPS_S = 1e-9
_DECIMALS = {"cpu": 1, "ssd": 1, "bat": 1, "air": 0, "rh": 0, "v": 2}
"""Decimals of each reading in ``TEL``."""


class _NakError(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def format_number(value: float, decimals: int) -> str:
    """A reading as the firmware prints it: fixed decimals, or ``nan``."""
    return "nan" if math.isnan(value) else f"{value:.{decimals}f}"


class FirmwareSim:
    """The controller's protocol logic, motion and canister physics on an injectable clock.

    Args:
        start_s: the clock reading at reset, seconds.
        seed: seed of the random generator (sensor offsets and noise).
        time_scale: physics time per clock second (heating and leaks in seconds in tests).
        medium: "water" or "air" around the canister.
        ambient_c: temperature of that medium, degrees C (default 15 in water, 22 in air).
        rh_pct: relative humidity in the sealed canister at reset, percent.
        motion: stepper drive parameters.
        cold_start: the canister starts at ambient temperature instead of its idle equilibrium.
    """

    def __init__(
        self,
        *,
        start_s: float = 0.0,
        seed: int = 0,
        time_scale: float = 1.0,
        medium: str = "water",
        ambient_c: float | None = None,
        rh_pct: float = 35.0,
        motion: MotionConfig | None = None,
        cold_start: bool = False,
    ) -> None:
        if time_scale <= 0.0:
            raise ValueError("time_scale must be positive")
        self._lock = threading.RLock()
        self._rng = random.Random(seed)
        self.time_scale = time_scale
        self.motion = motion or MotionConfig()
        if ambient_c is None:
            ambient_c = 15.0 if medium == "water" else 22.0
        self.physics = CanisterPhysics(
            self._rng, medium=medium, ambient_c=ambient_c, rh_pct=rh_pct, cold_start=cold_start
        )
        self._axes = (StepperAxis(self.motion), StepperAxis(self.motion))
        self._step_callbacks: Callbacks[tuple[int, int]] = Callbacks(logger, "on_steps")
        self._splitter = LineSplitter()
        self._boot_s = start_s
        self._clock_s = start_s
        self._next_tel_s = start_s + spec.TEL_PERIOD_MS / 1000.0
        self._next_air_s = start_s + (spec.AIR_FIRST_MS + spec.AIR_START_MS) / 1000.0
        self._air: AirReading = NO_AIR_READING
        self._last_host_s = start_s
        self._wdog_fired = False
        self._mode = "RUN"  # RUN, WDOG or SHUTDOWN; IDLE/MOVING follow from the axes
        self._seq = 0
        self._bad = 0
        self._last_line: Message | None = None
        self._last_reply: tuple[str, ...] = ()
        self._over = {name: 0 for name, _ in spec.SHUTDOWN_THRESHOLDS}
        self.shutdown_why: str | None = None
        self.last_readings: Readings | None = None
        self._out: list[bytes] = []
        self._send("EVT", "BOOT")

    # --- the two entry points

    def feed(self, data: bytes, now_s: float) -> list[bytes]:
        """Receive bytes from the host at ``now_s``; return the lines sent since the last call.

        Periodic work up to ``now_s`` runs first, so the returned lines are in time order.
        """
        with self._lock:
            self._advance(now_s)
            for line in self._splitter.feed(data):
                self._receive(line)
            return self._flush()

    def tick(self, now_s: float) -> list[bytes]:
        """Run the periodic work (``TEL``, watchdog, motion, physics) up to ``now_s``."""
        with self._lock:
            self._advance(now_s)
            return self._flush()

    # --- what the simulated cameras, the server and the tests look at

    @property
    def state(self) -> str:
        """``IDLE``, ``MOVING``, ``WDOG`` or ``SHUTDOWN``."""
        with self._lock:
            if self._mode != "RUN":
                return self._mode
            return "MOVING" if any(axis.moving for axis in self._axes) else "IDLE"

    @property
    def positions(self) -> tuple[int, int]:
        """(left, right) reported positions, logical steps."""
        with self._lock:
            return (self._axes[0].position, self._axes[1].position)

    @property
    def targets(self) -> tuple[int, int]:
        """(left, right) targets, logical steps."""
        with self._lock:
            return (self._axes[0].target, self._axes[1].target)

    @property
    def bad_lines(self) -> int:
        """Bad lines received since reset (``bad=`` of ``TEL``/``STA``)."""
        with self._lock:
            return self._bad

    @property
    def power_off(self) -> bool:
        """True once the controller has pulled the power-off line (``SHUTDOWN``)."""
        with self._lock:
            return self._mode == "SHUTDOWN"

    @property
    def load(self) -> float:
        """Compute load of the canister's computer, 0..1 (heats the CPU, SSD, batteries, air)."""
        return self.physics.load

    @load.setter
    def load(self, value: float) -> None:
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"load must be within 0..1, not {value}")
        with self._lock:
            self.physics.load = value

    def start_leak(self, rate_pct_per_min: float) -> None:
        """Let water in: humidity rises by ``rate_pct_per_min`` % per physics minute (0 stops)."""
        with self._lock:
            self.physics.leak_pct_per_min = rate_pct_per_min

    def fail_sensor(self, name: str, failed: bool = True) -> None:
        """Make a sensor stop answering (it reads ``nan``): "cpu", "ssd", "bat", "dht" or "v"."""
        if name not in ("cpu", "ssd", "bat", "dht", "v"):
            raise ValueError(f"unknown sensor {name!r}")
        with self._lock:
            if failed:
                self.physics.failed.add(name)
            else:
                self.physics.failed.discard(name)

    def on_steps(self, callback: Callable[[tuple[int, int]], None]) -> None:
        """Call ``callback((left, right))`` whenever a reported position changes.

        It runs on the thread that drives the simulator (``PtyServer``'s thread), inside ``feed`` or
        ``tick``; an exception it raises is logged and ignored.
        """
        self._step_callbacks.add(callback)

    # --- periodic work

    def _advance(self, now_s: float) -> None:
        while True:
            due = [self._next_tel_s, self._next_air_s, *self._step_times()]
            deadline = self._watchdog_deadline()
            if deadline is not None:
                due.append(deadline)
            t_next = min(due)
            if t_next > now_s + _EPS_S:
                break
            self._physics_to(t_next)
            self._on_time(t_next)
        self._physics_to(max(now_s, self._clock_s))

    def _step_times(self) -> list[float]:
        return [axis.next_step_s for axis in self._axes if axis.next_step_s is not None]

    def _watchdog_deadline(self) -> float | None:
        if self._wdog_fired or self._mode == "SHUTDOWN":
            return None
        return self._last_host_s + spec.WATCHDOG_MS / 1000.0

    def _physics_to(self, t_s: float) -> None:
        if t_s > self._clock_s:
            motors = sum(axis.moving for axis in self._axes)
            self.physics.advance((t_s - self._clock_s) * self.time_scale, motors=motors)
            self._clock_s = t_s

    def _on_time(self, t_s: float) -> None:
        stepped = False
        for axis in self._axes:
            if axis.next_step_s is not None and axis.next_step_s <= t_s + _EPS_S:
                axis.step()
                stepped = True
        if stepped:
            self._step_callbacks.emit(self.positions)
        deadline = self._watchdog_deadline()
        if deadline is not None and deadline <= t_s + _EPS_S:
            self._stop_axes()
            self._wdog_fired = True
            self._mode = "WDOG"
            self._send("EVT", "WDOG")
        if self._next_air_s <= t_s + _EPS_S:  # the firmware reads the DHT11 before the TEL
            self._next_air_s += spec.AIR_PERIOD_MS / 1000.0
            self._air = self.physics.read_air()
            self._check_thresholds({"rh": self._air.rh_pct})
        if self._next_tel_s <= t_s + _EPS_S:
            self._next_tel_s += spec.TEL_PERIOD_MS / 1000.0
            self._telemetry()

    def _check_thresholds(self, values: dict[str, float]) -> None:
        """Count new readings toward the threshold shutdown, compared as ``TEL`` prints them."""
        why = None
        for name, threshold in spec.SHUTDOWN_THRESHOLDS:
            if name not in values:
                continue
            # nan compares false: a sensor that does not answer never counts toward a shutdown.
            printed = float(format_number(values[name], _DECIMALS[name]))
            self._over[name] = self._over[name] + 1 if printed >= threshold else 0
            if why is None and self._over[name] >= spec.SHUTDOWN_READINGS:
                why = name
        if why is not None and self._mode != "SHUTDOWN":
            self._shutdown(why)
            self._send("EVT", "SHUTDOWN", why)

    def _telemetry(self) -> None:
        motors = sum(axis.moving for axis in self._axes)
        readings = self.physics.read(motors=motors, air=self._air)
        self.last_readings = readings
        self._check_thresholds(
            {"cpu": readings.cpu_c, "ssd": readings.ssd_c, "bat": readings.bat_c}
        )
        left, right = self._axes
        values = {
            "cpu": readings.cpu_c,
            "ssd": readings.ssd_c,
            "bat": readings.bat_c,
            "air": readings.air_c,
            "rh": readings.rh_pct,
            "v": readings.supply_v,
        }
        self._send(
            "TEL",
            f"t={self._millis()}",
            *(f"{name}={format_number(value, _DECIMALS[name])}" for name, value in values.items()),
            f"l={left.position}",
            f"r={right.position}",
            f"lt={left.target}",
            f"rt={right.target}",
            f"st={self.state}",
            f"bad={self._bad}",
        )

    def _millis(self) -> int:
        return round((self._clock_s - self._boot_s) * 1000.0)

    # --- receiving

    def _receive(self, line: bytes) -> None:
        try:
            msg = decode(line)
        except FrameError:
            self._bad += 1
            return
        self._last_host_s = self._clock_s
        self._wdog_fired = False
        if self._mode == "WDOG":
            self._mode = "RUN"
        if msg == self._last_line:  # a retransmission: the same reply again, not carried out again
            self._send(*self._last_reply)
            if self._last_reply[0] == "ACK" and msg.type == "STATUS":
                self._send(*self._status())
            return
        self._last_line = msg
        handler = self._handlers.get(msg.type)
        try:
            if handler is None:
                raise _NakError("unknown")
            follow = handler(self, msg.args)
        except _NakError as nak:
            self._last_reply = ("NAK", str(msg.seq), nak.reason)
            follow = []
        else:
            self._last_reply = ("ACK", str(msg.seq), msg.type)
        for parts in [self._last_reply, *follow]:
            self._send(*parts)

    # --- commands: each checks its arguments, then the state, then the limits, and returns the
    # messages that follow its ACK

    def _cmd_move(self, args: Sequence[str]) -> _Follow:
        axis, steps = _parse(args, "axis", "int")
        self._require_running()
        self._set_targets({axis: self._axes[axis].target + steps})
        return []

    def _cmd_goto(self, args: Sequence[str]) -> _Follow:
        axis, position = _parse(args, "axis", "int")
        self._require_running()
        self._set_targets({axis: position})
        return []

    def _cmd_verge(self, args: Sequence[str]) -> _Follow:
        (steps,) = _parse(args, "int")
        self._require_running()
        self._set_targets({i: self._axes[i].target + steps for i in (0, 1)})
        return []

    def _cmd_home(self, args: Sequence[str]) -> _Follow:
        _parse(args)
        self._require_running()
        self._set_targets({0: 0, 1: 0})
        return []

    def _cmd_stop(self, args: Sequence[str]) -> _Follow:
        _parse(args)
        self._stop_axes()
        return []

    def _cmd_limit(self, args: Sequence[str]) -> _Follow:
        axis, lo, hi = _parse(args, "axis", "int", "int")
        if not -spec.LIMIT_BOUND <= lo <= 0 <= hi <= spec.LIMIT_BOUND:
            raise _NakError("args")
        self._require_running()
        if not lo <= self._axes[axis].target <= hi:
            raise _NakError("limit")
        self._axes[axis].lo, self._axes[axis].hi = lo, hi
        return []

    def _cmd_shutdown(self, args: Sequence[str]) -> _Follow:
        _parse(args)
        if self._mode == "SHUTDOWN":
            return []
        self._shutdown("host")
        return [("EVT", "SHUTDOWN", "host")]

    def _cmd_ping(self, args: Sequence[str]) -> _Follow:
        _parse(args)
        return []

    def _cmd_status(self, args: Sequence[str]) -> _Follow:
        _parse(args)
        return [self._status()]

    _handlers: ClassVar[dict[str, Callable[[FirmwareSim, Sequence[str]], _Follow]]] = {
        "MOVE": _cmd_move,
        "GOTO": _cmd_goto,
        "VERGE": _cmd_verge,
        "HOME": _cmd_home,
        "STOP": _cmd_stop,
        "LIMIT": _cmd_limit,
        "SHUTDOWN": _cmd_shutdown,
        "PING": _cmd_ping,
        "STATUS": _cmd_status,
    }

    def _require_running(self) -> None:
        if self._mode == "SHUTDOWN":
            raise _NakError("shutdown")

    def _set_targets(self, targets: dict[int, int]) -> None:
        for index, target in targets.items():
            axis = self._axes[index]
            if not axis.lo <= target <= axis.hi:
                raise _NakError("limit")  # all or nothing: checked before anything moves
        for index, target in targets.items():
            self._axes[index].set_target(target, self._clock_s)

    def _stop_axes(self) -> None:
        """``STOP``, the watchdog, ``SHUTDOWN``: finish the logical steps begun, then hold."""
        for axis in self._axes:
            axis.stop(self._clock_s)

    def _shutdown(self, why: str) -> None:
        """Stop, latch ``SHUTDOWN`` and pull the power-off line (the caller announces it)."""
        self._stop_axes()
        self._mode = "SHUTDOWN"
        self.physics.powered = False  # the canister's computer goes down: its heat stops
        self.shutdown_why = why

    def _status(self) -> tuple[str, ...]:
        left, right = self._axes
        return (
            "STA",
            f"l={left.position}",
            f"r={right.position}",
            f"lt={left.target}",
            f"rt={right.target}",
            f"lmin={left.lo}",
            f"lmax={left.hi}",
            f"rmin={right.lo}",
            f"rmax={right.hi}",
            f"st={self.state}",
            f"bad={self._bad}",
        )

    # --- sending

    def _send(self, type_: str, *args: str) -> None:
        self._out.append(encode(self._seq, type_, *args))
        self._seq = (self._seq + 1) % 65536

    def _flush(self) -> list[bytes]:
        out, self._out = self._out, []
        return out


def _parse(args: Sequence[str], *kinds: str) -> list[int]:
    """Check a command's arguments against ``kinds`` ("axis" -> 0/1, "int" -> int), else NAK."""
    if len(args) != len(kinds):
        raise _NakError("args")
    values: list[int] = []
    for arg, kind in zip(args, kinds, strict=True):
        if kind == "axis":
            if arg not in spec.AXES:
                raise _NakError("args")
            values.append(spec.AXES.index(arg))
        else:
            if not _INT.fullmatch(arg) or not spec.INT_MIN <= int(arg) <= spec.INT_MAX:
                raise _NakError("args")
            values.append(int(arg))
    return values
