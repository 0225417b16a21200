"""Stepper positions as camera angles: what was commanded, and what the calibration says is real.

Sign conventions (ARCHITECTURE.md): a positive stepper position turns a camera outward, so the
commanded yaw of the left camera about the rig's y axis is ``-l * deg_per_step`` and that of the
right camera ``+r * deg_per_step``. The angle between the two optical axes is the yaw of
``R_right_left`` (``R = Rz(roll) Ry(yaw) Rx(pitch)``): commanded, ``-(l + r) * deg_per_step``
(positive when converged, so ``verge(-2)`` at 5.625 degrees per step commands +22.5 degrees);
estimated, the yaw of the calibration's ``R_right_left``. The loose mount makes the two differ
(the studies measured -1.1 / 6.3 / 12.3 / 16.8 degrees for 0 / 10 / 20 / 30 commanded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.calibration.uncertainty import rotation_angles


def commanded_convergence_deg(positions: tuple[int, int], deg_per_step: float) -> float:
    """The commanded angle between the optical axes, degrees (+ converged): ``-(l + r) * step``."""
    return -(positions[0] + positions[1]) * deg_per_step


def convergence_deg(R_right_left: Any) -> float:
    """The yaw of a (3, 3) ``R_right_left`` (maps left to right), degrees: + converged."""
    return math.degrees(rotation_angles(np.asarray(R_right_left, dtype=np.float64))[0])


@dataclass(frozen=True)
class RigAngles:
    """Angles of the cameras, degrees (see the module doc for the signs).

    Attributes:
        deg_per_step: camera yaw per logical step, degrees.
        commanded_deg: (left, right) commanded stepper angles, ``position * deg_per_step``
            (stepper sign: + outward).
        target_deg: (left, right) the same for the targets.
        commanded_convergence_deg: commanded angle between the optical axes (+ converged).
        estimated_convergence_deg: the yaw of the calibration's ``R_right_left`` at this
            position, or None without a calibration.
        estimate_source: where the estimate comes from (``exact`` calibration, verged model
            ``predicted``, a calibration at ``other_position``), or None.
    """

    deg_per_step: float
    commanded_deg: tuple[float, float]
    target_deg: tuple[float, float]
    commanded_convergence_deg: float
    estimated_convergence_deg: float | None
    estimate_source: str | None

    def as_dict(self) -> dict[str, Any]:
        """JSON form (degrees)."""
        return {
            "deg_per_step": self.deg_per_step,
            "commanded_deg": {"L": self.commanded_deg[0], "R": self.commanded_deg[1]},
            "target_deg": {"L": self.target_deg[0], "R": self.target_deg[1]},
            "commanded_convergence_deg": self.commanded_convergence_deg,
            "estimated_convergence_deg": self.estimated_convergence_deg,
            "estimate_source": self.estimate_source,
        }


def rig_angles(
    positions: tuple[int, int],
    targets: tuple[int, int],
    *,
    deg_per_step: float,
    R_right_left: Any = None,
    estimate_source: str | None = None,
) -> RigAngles:
    """The angles of stepper ``positions`` and ``targets`` (logical steps).

    Args:
        positions: (left, right) current commanded positions, steps.
        targets: (left, right) targets, steps.
        deg_per_step: camera yaw per step, degrees.
        R_right_left: (3, 3) the calibration's rotation at this position, or None.
        estimate_source: how that calibration was chosen.
    """
    estimate = None if R_right_left is None else convergence_deg(R_right_left)
    return RigAngles(
        deg_per_step=deg_per_step,
        commanded_deg=(positions[0] * deg_per_step, positions[1] * deg_per_step),
        target_deg=(targets[0] * deg_per_step, targets[1] * deg_per_step),
        commanded_convergence_deg=commanded_convergence_deg(positions, deg_per_step),
        estimated_convergence_deg=estimate,
        estimate_source=None if estimate is None else estimate_source,
    )
