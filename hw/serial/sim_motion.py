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

    Args:
        config: drive parameters.
    """

    def __init__(self, config: MotionConfig) -> None:
        self.config = config
        self.position = 0
        self.target = 0
        self.lo, self.hi = spec.DEFAULT_LIMITS
        self.next_step_s: float | None = None
        """Time of the next step's completion, seconds on the simulator clock; None at rest."""

    @property
    def moving(self) -> bool:
        """True while the position differs from the target."""
        return self.position != self.target

    def set_target(self, target: int, now_s: float) -> None:
        """Aim at ``target``; the first step completes one step period after ``now_s``."""
        self.target = target
        if not self.moving:
            self.next_step_s = None
        elif self.next_step_s is None:
            self.next_step_s = now_s + self.config.step_period_s

    def stop(self, now_s: float) -> None:
        """Finish the logical step already begun at ``now_s`` (at most one step period), then hold.

        A stepper cannot stop between logical steps without losing its count, so, as in the
        firmware, the target becomes the end of the step in progress. A step begins as soon as
        time passes after it is due to start: a stop at the very instant a move is accepted (or a
        step ends) holds at the current position.
        """
        begun_s = None if self.next_step_s is None else self.next_step_s - self.config.step_period_s
        if begun_s is not None and now_s > begun_s + _EPS_S:
            self.target = self.position + (1 if self.target > self.position else -1)
        else:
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
