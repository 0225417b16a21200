"""Stepper motion of the firmware simulator: one open-loop axis, a logical step at a time.

A logical step (``deg_per_step`` of camera yaw, 5.625 degrees by default) takes ``pulses_per_step``
driver pulses at ``pulse_rate_hz``, so the position advances by one every
``pulses_per_step / pulse_rate_hz`` seconds toward the target. The controller only counts steps: the
*reported* position is the commanded count, while the *true* camera angle carries the loose mount's
error, drawn again (uniform within +-``slop_deg``) each time the axis comes to rest.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True)
class MotionConfig:
    """Stepper drive parameters.

    Attributes:
        pulses_per_step: driver pulses per logical step.
        pulse_rate_hz: driver pulse rate, pulses per second.
        deg_per_step: camera yaw per logical step, degrees.
        slop_deg: bound of the mount's angle error after a move, degrees.
    """

    pulses_per_step: int = 64
    pulse_rate_hz: float = 640.0
    deg_per_step: float = 5.625
    slop_deg: float = 0.3

    @property
    def step_period_s(self) -> float:
        """Time of one logical step, seconds."""
        return self.pulses_per_step / self.pulse_rate_hz


class StepperAxis:
    """One camera's stepper: position and target in logical steps, and the mount's true angle.

    Args:
        config: drive parameters.
        rng: the simulator's seeded random generator (mount error).
    """

    def __init__(self, config: MotionConfig, rng: random.Random) -> None:
        self.config = config
        self._rng = rng
        self.position = 0
        self.target = 0
        self.lo = -8
        self.hi = 8
        self.error_deg = 0.0
        self.next_step_s: float | None = None
        """Time of the next step's completion, seconds on the simulator clock; None at rest."""

    @property
    def moving(self) -> bool:
        """True while the position differs from the target."""
        return self.position != self.target

    @property
    def true_yaw_deg(self) -> float:
        """The camera's true yaw from its home, degrees (outward positive, like the steps)."""
        return self.position * self.config.deg_per_step + self.error_deg

    def set_target(self, target: int, now_s: float) -> None:
        """Aim at ``target``; the first step completes one step period after ``now_s``."""
        self.target = target
        if not self.moving:
            self.next_step_s = None
        elif self.next_step_s is None:
            self.next_step_s = now_s + self.config.step_period_s

    def stop(self) -> None:
        """Stop at the current step (the step in progress is abandoned)."""
        if self.moving:
            self._arrive()
        self.target = self.position
        self.next_step_s = None

    def step(self) -> None:
        """Complete the step that is due: one logical step toward the target."""
        self.position += 1 if self.target > self.position else -1
        if self.moving:
            assert self.next_step_s is not None
            self.next_step_s += self.config.step_period_s
        else:
            self.next_step_s = None
            self._arrive()

    def _arrive(self) -> None:
        slop = self.config.slop_deg
        self.error_deg = self._rng.uniform(-slop, slop)
