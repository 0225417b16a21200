"""Stepper motion of the firmware simulator: one open-loop axis, a logical step at a time.

A logical step takes ``pulses_per_step`` driver pulses at ``pulse_rate_hz``, so the position
advances by one every ``pulses_per_step / pulse_rate_hz`` seconds toward the target. Like the
firmware, the axis only counts steps: it has no idea of the camera's true angle. The mechanical
truth (what a step turns the camera by, the loose mount's slop) belongs to the simulated rig
(``hw/sim/mount.py``), which follows the reported positions (``FirmwareSim.on_steps``).
"""

from __future__ import annotations

from dataclasses import dataclass

from hw.protocol import spec

_EPS_S = 1e-9
"""Clock readings closer than this are the same instant (float schedules drift by far less)."""


@dataclass(frozen=True)
class MotionConfig:
    """Stepper drive parameters.

    Attributes:
        pulses_per_step: driver pulses per logical step.
        pulse_rate_hz: driver pulse rate, pulses per second.
    """

    pulses_per_step: int = 64
    pulse_rate_hz: float = 640.0

    @property
    def step_period_s(self) -> float:
        """Time of one logical step, seconds."""
        return self.pulses_per_step / self.pulse_rate_hz


class StepperAxis:
    """One camera's stepper: position, target and soft limits in logical steps.

    Like the firmware, a logical step once begun is always finished in its direction (a stepper
    cannot stop between logical steps without losing its count): a new target or a stop takes
    effect at the end of the step in progress. A step begins as soon as any time passes after it
    is due to start, so at the very instant a move is accepted (or a step ends) the axis can still
    be re-aimed or stopped without a step.

    Args:
        config: drive parameters.
    """

    def __init__(self, config: MotionConfig) -> None:
        self.config = config
        self.position = 0
        self.target = 0
        self.lo, self.hi = spec.DEFAULT_LIMITS
        self.next_step_s: float | None = None
        """Completion time of the step in progress, seconds on the simulator clock; None at rest."""
        self._direction = 0
        """+1 (outward) or -1 (inward): the direction of the step in progress."""

    @property
    def moving(self) -> bool:
        """True while a step is in progress (the position differs from the target, or a step
        begun before the target changed is being finished)."""
        return self.next_step_s is not None

    def set_target(self, target: int, now_s: float) -> None:
        """Aim at ``target``; from rest, the first step ends one step period after ``now_s``."""
        self.target = target
        if self.next_step_s is None:
            if target != self.position:
                self._direction = 1 if target > self.position else -1
                self.next_step_s = now_s + self.config.step_period_s
        elif not self._begun(now_s):  # scheduled at this very instant: plan it again
            if target == self.position:
                self.next_step_s = None
            else:
                self._direction = 1 if target > self.position else -1

    def stop(self, now_s: float) -> None:
        """Finish the logical step begun by ``now_s`` (at most one step period), then hold."""
        if self.next_step_s is not None and self._begun(now_s):
            self.target = self.position + self._direction
        else:
            self.target = self.position
            self.next_step_s = None

    def step(self) -> None:
        """Complete the step in progress, and begin the next one if the target is not reached."""
        assert self.next_step_s is not None
        self.position += self._direction
        if self.position == self.target:
            self.next_step_s = None
        else:
            self._direction = 1 if self.target > self.position else -1
            self.next_step_s += self.config.step_period_s

    def _begun(self, now_s: float) -> bool:
        assert self.next_step_s is not None
        return now_s > self.next_step_s - self.config.step_period_s + _EPS_S
