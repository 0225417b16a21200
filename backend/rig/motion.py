"""``MotionWatch``: when the verge steppers last moved and whether they have settled since.

A frame pair is only good for calibration when both cameras stood still at one position for its
whole exposure. The watch follows the controller's ``TEL``/``STA`` lines (every 200 ms) and the
moves the service commands (``RigService`` calls ``commanded`` after each accepted ``ACK``):

- **moving**: a command was accepted and no status at rest (positions at their targets, state
  not ``MOVING``) was received after it, or the latest status shows the motors moving;
- **settled**: the first status at rest received after the last motion; ``since`` is when it
  came (``time.time()`` clock, the clock of ``FramePair.t_left``), plus ``SETTLE_S``.

A pair is then fresh when its capture started after ``since`` and its own ``verge_steps`` (where
the source knows them) are the settled positions. Before any status was heard (no controller
link) the watch knows nothing and says so (``Motion.known`` False): the capture then relies on
the pairs' own ``verge_steps``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from hw.protocol.framing import Message
from hw.serial.link import SerialLink
from hw.serial.stepper import axes_of

SETTLE_S = 0.1
"""Margin after the first status at rest before a pair counts as still, seconds (the mount rings
briefly after the last step)."""


@dataclass(frozen=True)
class Motion:
    """What the watch knows now.

    Attributes:
        known: a status was heard from the controller (else nothing below means anything).
        settled: the motors are at rest since the last motion.
        since: from when a pair counts as still, seconds (``time.time()`` clock); meaningful only
            when ``settled``.
        positions: (left, right) positions of the latest status, logical steps.
    """

    known: bool
    settled: bool
    since: float
    positions: tuple[int, int]


class MotionWatch:
    """Follows the steppers' motion from the link's ``TEL``/``STA`` lines (see the module doc).

    Args:
        link: the controller's link, or None (no controller: the watch never knows anything).
    """

    def __init__(self, link: SerialLink | None) -> None:
        self._lock = threading.Lock()
        self._known = False
        self._moving = False
        self._since = 0.0
        self._positions = (0, 0)
        if link is not None:
            link.subscribe(self.observe)

    def commanded(self) -> None:
        """A move (or stop) was accepted: the motors count as moving until a status at rest."""
        with self._lock:
            self._moving = True

    def motion(self) -> Motion:
        """The motion now."""
        with self._lock:
            return Motion(
                self._known, self._known and not self._moving, self._since, self._positions
            )

    def observe(self, msg: Message) -> None:
        """Take one line from the controller (the link calls it for each; other types are left)."""
        axes = axes_of(msg)
        if axes is None:
            return  # another line, or a malformed one (the telemetry reader's to report)
        positions, targets, state = axes
        at_rest = positions == targets and state != "MOVING"
        now = time.time()
        with self._lock:
            self._known = True
            self._positions = positions
            if not at_rest:
                self._moving = True
            elif self._moving or self._since == 0.0:
                self._moving = False
                self._since = now + SETTLE_S
