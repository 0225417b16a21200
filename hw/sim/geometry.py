"""Rotations and rigid transforms used by the simulated rig (right-handed, OpenCV camera axes)."""

from __future__ import annotations

import numpy as np


def rot_x(angle: float) -> np.ndarray:
    """(3, 3) float64 rotation about x by ``angle`` radians (pitch)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """(3, 3) float64 rotation about y by ``angle`` radians (yaw; positive turns +z toward +x)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """(3, 3) float64 rotation about z by ``angle`` radians (roll)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_ypr(*, yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(3, 3) rotation ``Rz(roll) @ Ry(yaw) @ Rx(pitch)``, angles in radians."""
    return rot_z(roll) @ rot_y(yaw) @ rot_x(pitch)


def ypr_of(R: np.ndarray) -> tuple[float, float, float]:
    """``(yaw, pitch, roll)`` radians of a (3, 3) rotation ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)``.

    The inverse of ``rot_ypr`` for ``|yaw| < pi / 2`` (ARCHITECTURE.md angle order).
    """
    yaw = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    pitch = float(np.arctan2(R[2, 1], R[2, 2]))
    roll = float(np.arctan2(R[1, 0], R[0, 0]))
    return yaw, pitch, roll


def rigid(R: np.ndarray, t: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return out


def invert(T_a_b: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform (``T_b_a`` from ``T_a_b``)."""
    R = T_a_b[:3, :3]
    return rigid(R.T, -R.T @ T_a_b[:3, 3])


def apply(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map (N, 3) points from frame ``b`` to frame ``a`` with a (4, 4) rigid transform."""
    return points_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]
