"""The verging mount: two cameras turning about vertical pivot axes, with slop and fixed tilt.

Mount frame = the left camera's frame at steps (0, 0) with no slop or tilt (x right, y down,
z forward). The left pivot axis is parallel to the mount's y axis and passes through
``-pivot_offset_m``, the right one ``baseline_m`` further along x. Steps are signed per camera,
positive = outward (diverging).

Each camera is a rigid body turning about its pivot axis: its fixed mounting tilt
``R_tilt = Rz(roll) @ Rx(pitch)`` is part of the body, so at pivot angle ``theta``
``R_mount_cam = Ry(theta) @ R_tilt`` and the optical centre is ``pivot + Ry(theta) @ offset``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hw.sim.geometry import rot_x, rot_y, rot_z, ypr_of
from hw.sim.rig import SIDES, RigDescription


@dataclass(frozen=True)
class CameraPose:
    """True pose of one camera in the mount frame.

    Attributes:
        R_mount_cam: (3, 3) rotation, maps camera-frame vectors to the mount frame.
        t_mount_cam: (3,) optical centre in the mount frame, metres.
        pivot_yaw_rad: true turn about the pivot axis (commanded + slop), radians.
        tilt_pitch_rad: fixed mounting pitch of the camera on its arm, radians.
        tilt_roll_rad: fixed mounting roll of the camera on its arm, radians
            (``R_mount_cam = Ry(pivot_yaw) @ Rz(tilt_roll) @ Rx(tilt_pitch)``).
    """

    R_mount_cam: np.ndarray
    t_mount_cam: np.ndarray
    pivot_yaw_rad: float
    tilt_pitch_rad: float
    tilt_roll_rad: float

    @property
    def yaw_rad(self) -> float:
        """Yaw of ``R_mount_cam`` in ARCHITECTURE order (``Rz(roll) @ Ry(yaw) @ Rx(pitch)``)."""
        return ypr_of(self.R_mount_cam)[0]

    @property
    def pitch_rad(self) -> float:
        """Pitch of ``R_mount_cam`` in ARCHITECTURE order, radians."""
        return ypr_of(self.R_mount_cam)[1]

    @property
    def roll_rad(self) -> float:
        """Roll of ``R_mount_cam`` in ARCHITECTURE order, radians."""
        return ypr_of(self.R_mount_cam)[2]


class VergeMount:
    """The mount of the simulated rig; ``set_steps`` moves it, the poses are the truth.

    Args:
        rig: the rig description (baseline, pivot offset, step angle, slop, tilt bounds, rig seed).
        rng: generator for the slop drawn at every move of a camera.
    """

    def __init__(self, rig: RigDescription, *, rng: np.random.Generator) -> None:
        self._rig = rig
        self._rng = rng
        tilt_rng = np.random.default_rng(rig.seed)
        bounds = np.radians([rig.mount_tilt_deg.pitch, rig.mount_tilt_deg.roll])
        self._tilt = {side: tilt_rng.uniform(-bounds, bounds) for side in SIDES}
        offset = np.asarray(rig.pivot_offset_m, dtype=np.float64)
        self._offset = offset
        self._pivot = {"left": -offset, "right": -offset + np.array([rig.baseline_m, 0.0, 0.0])}
        self._steps = {"left": 0, "right": 0}
        self._slop = {side: self._draw_slop() for side in SIDES}

    @property
    def steps(self) -> tuple[int, int]:
        """(left, right) commanded step positions."""
        return self._steps["left"], self._steps["right"]

    def set_steps(self, left: int, right: int) -> None:
        """Move to absolute step positions; each camera that moves gets a new slop error."""
        for side, target in zip(SIDES, (left, right), strict=True):
            if int(target) != self._steps[side]:
                self._steps[side] = int(target)
                self._slop[side] = self._draw_slop()

    def verge(self, n: int) -> None:
        """Add ``n`` steps to both cameras (``n < 0`` converges)."""
        self.set_steps(self._steps["left"] + n, self._steps["right"] + n)

    def commanded_yaw_rad(self, side: str) -> float:
        """Commanded yaw, radians: ``-steps_L * deg_per_step`` left, ``+steps_R * ...`` right."""
        sign = -1.0 if side == "left" else 1.0
        return float(np.radians(sign * self._steps[side] * self._rig.deg_per_step))

    def pose(self, side: str) -> CameraPose:
        """The true pose of camera ``side`` ("left" or "right") in the mount frame."""
        theta = self.commanded_yaw_rad(side) + self._slop[side]
        pitch, roll = (float(a) for a in self._tilt[side])
        return CameraPose(
            R_mount_cam=rot_y(theta) @ rot_z(roll) @ rot_x(pitch),
            t_mount_cam=self._pivot[side] + rot_y(theta) @ self._offset,
            pivot_yaw_rad=float(theta),
            tilt_pitch_rad=pitch,
            tilt_roll_rad=roll,
        )

    def extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """True ``(R_right_left (3, 3), T_right_left (3,) metres)``: X_right = R X_left + T."""
        left, right = self.pose("left"), self.pose("right")
        R_right_left = right.R_mount_cam.T @ left.R_mount_cam
        T_right_left = right.R_mount_cam.T @ (left.t_mount_cam - right.t_mount_cam)
        return R_right_left, T_right_left

    def _draw_slop(self) -> float:
        bound = np.radians(self._rig.verge_slop_deg)
        return float(self._rng.uniform(-bound, bound))
