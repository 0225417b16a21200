"""The two verge steppers, driven through a ``SerialLink`` (positions in signed logical steps).

Sign convention (ARCHITECTURE.md): a positive position turns a camera outward, so ``verge(n)`` with
``n < 0`` converges. A move is acknowledged when the controller accepts it, not when it ends:
``wait_idle`` waits for the positions in ``TEL``/``STA`` to reach the targets.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from hw.protocol import spec
from hw.protocol.framing import Message
from hw.serial.errors import LinkTimeout
from hw.serial.link import SerialLink


@dataclass(frozen=True)
class RigStatus:
    """A ``STA`` answer.

    Attributes:
        positions: (left, right) positions, logical steps.
        targets: (left, right) targets, logical steps.
        limits: ((left min, left max), (right min, right max)) soft limits, logical steps.
        state: ``IDLE``, ``MOVING``, ``WDOG`` or ``SHUTDOWN``.
        bad_lines: bad lines the controller has received since its reset.
    """

    positions: tuple[int, int]
    targets: tuple[int, int]
    limits: tuple[tuple[int, int], tuple[int, int]]
    state: str
    bad_lines: int

    def as_dict(self) -> dict[str, object]:
        """The status as JSON-ready values."""
        return {
            "positions": list(self.positions),
            "targets": list(self.targets),
            "limits": {"L": list(self.limits[0]), "R": list(self.limits[1])},
            "state": self.state,
            "bad_lines": self.bad_lines,
        }


def parse_status(msg: Message) -> RigStatus:
    """A ``STA`` message as a ``RigStatus``.

    Raises:
        ValueError: a field is missing or malformed.
    """
    f = msg.fields()
    try:
        return RigStatus(
            positions=(int(f["l"]), int(f["r"])),
            targets=(int(f["lt"]), int(f["rt"])),
            limits=((int(f["lmin"]), int(f["lmax"])), (int(f["rmin"]), int(f["rmax"]))),
            state=f["st"],
            bad_lines=int(f["bad"]),
        )
    except KeyError as exc:
        raise ValueError(f"STA without {exc.args[0]}=") from None


def _check_axis(axis: str) -> None:
    if axis not in spec.AXES:
        raise ValueError(f"axis must be 'L' or 'R', not {axis!r}")


def axes_of(msg: Message) -> tuple[tuple[int, int], tuple[int, int], str] | None:
    """The steppers' part of a ``TEL`` or ``STA`` line: positions (L, R) and targets (L, R) in
    logical steps, and the state (``IDLE``, ``MOVING``, ...); None for another type of line or a
    malformed one (the telemetry reader reports those)."""
    if msg.type not in ("TEL", "STA"):
        return None
    f = msg.fields()
    try:
        return (int(f["l"]), int(f["r"])), (int(f["lt"]), int(f["rt"])), f["st"]
    except (KeyError, ValueError):
        return None


class StepperController:
    """Commands for the verge steppers, and their latest known state.

    ``positions``, ``targets`` and ``state`` follow the latest ``TEL`` or ``STA`` line (the
    controller sends ``TEL`` every 200 ms); before the first one they are (0, 0) and ``UNKNOWN``.
    Every command raises what ``SerialLink.command`` raises (``CommandRejected`` with reason
    ``limit`` for a target outside the soft limits, ``shutdown`` after a shutdown).

    Args:
        link: a started link.
    """

    def __init__(self, link: SerialLink) -> None:
        self.link = link
        self._changed = threading.Condition()
        self._status_lock = threading.Lock()
        """One ``status()`` at a time: any ``STA`` ends the wait, so two waits could swap them."""
        self._updates = 0
        self._status: RigStatus | None = None
        self._status_updates = 0
        self.positions: tuple[int, int] = (0, 0)
        self.targets: tuple[int, int] = (0, 0)
        self.state = "UNKNOWN"
        link.subscribe(self._on_message)

    def move(self, axis: str, steps: int) -> None:
        """Move ``axis`` ("L" or "R") by ``steps`` (relative)."""
        _check_axis(axis)
        self.link.command("MOVE", axis, int(steps))

    def goto(self, axis: str, position: int) -> None:
        """Move ``axis`` ("L" or "R") to ``position`` (absolute)."""
        _check_axis(axis)
        self.link.command("GOTO", axis, int(position))

    def verge(self, n: int) -> None:
        """Add ``n`` to both positions: ``n < 0`` converges, ``n > 0`` diverges."""
        self.link.command("VERGE", int(n))

    def home(self) -> None:
        """Move both axes to 0."""
        self.link.command("HOME")

    def stop(self) -> None:
        """Stop both axes at the current step."""
        self.link.command("STOP")

    def shutdown(self) -> None:
        """Stop the motors and latch the controller's ``SHUTDOWN`` (pulls the power-off line)."""
        self.link.command("SHUTDOWN")

    def set_limits(self, axis: str, lo: int, hi: int) -> None:
        """Set the soft limits of ``axis``: ``lo <= 0 <= hi``, within +-64 logical steps."""
        _check_axis(axis)
        self.link.command("LIMIT", axis, int(lo), int(hi))

    def status(self) -> RigStatus:
        """Ask for a ``STA`` line and return it.

        Calls from several threads are served one at a time, so each gets the ``STA`` that
        followed its own ``STATUS``.

        Raises:
            LinkTimeout: the ``ACK`` came but no ``STA`` after it.
        """
        with self._status_lock:
            with self._changed:
                before = self._status_updates
            self.link.command("STATUS")
            deadline = time.monotonic() + self.link.ack_timeout_s
            with self._changed:
                while self._status_updates == before:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        raise LinkTimeout("STATUS acknowledged but no STA line")
                    self._changed.wait(remaining)
                assert self._status is not None
                return self._status

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until a ``TEL``/``STA`` received after this call shows both axes at their targets.

        Returns:
            True when the motors are at rest (state ``IDLE``, or ``WDOG``/``SHUTDOWN`` where the
            controller stopped them), False after ``timeout_s`` seconds.
        """
        deadline = time.monotonic() + timeout_s
        with self._changed:
            seen = self._updates
            while True:
                if self._updates > seen and self._at_rest():
                    return True
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._changed.wait(remaining)

    def _at_rest(self) -> bool:
        return self.positions == self.targets and self.state not in ("MOVING", "UNKNOWN")

    def _on_message(self, msg: Message) -> None:
        axes = axes_of(msg)
        if axes is None:
            return
        positions, targets, state = axes
        try:
            status = parse_status(msg) if msg.type == "STA" else None
        except (KeyError, ValueError):
            return  # a malformed line is the telemetry reader's to report
        with self._changed:
            self.positions, self.targets, self.state = positions, targets, state
            self._updates += 1
            if status is not None:
                self._status = status
                self._status_updates += 1
            self._changed.notify_all()
