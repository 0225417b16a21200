"""Where the viewer draws the cameras: the rig frame in viser's world, and each camera's pose.

Frames. The rig frame is the left camera's OpenCV frame (x right, y down, z forward, metres), as
everywhere in vergecal; the point cloud and both frusta are placed in it. viser's world is z-up,
so the scene has one root node, ``/rig``, whose rotation ``R_WORLD_RIG`` maps rig coordinates
into the world: world x = rig x (right), world y = rig z (forward), world z = -rig y (up). The
cloud is then upright with the default z-up camera controls, and a node's pose under ``/rig`` is
its pose in the rig frame.

A camera's pose in the rig frame follows from the calibration in use (``X_right = R X_left +
T``): the left camera is the rig frame itself; the right camera's axes in the rig frame are
``R_rig_right = R.T`` and its centre is ``-R.T @ T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser.transforms as vtf

from backend.stereo.model import StereoModel

R_WORLD_RIG = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""(3, 3) maps rig (OpenCV left camera) coordinates to viser's z-up world."""


def wxyz(R: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) of a (3, 3) rotation, as viser's ``wxyz`` takes it."""
    return np.asarray(vtf.SO3.from_matrix(np.asarray(R, dtype=np.float64)).wxyz, dtype=np.float64)


def rotation(wxyz_: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a (4,) quaternion (w, x, y, z): the inverse of ``wxyz``."""
    return np.asarray(vtf.SO3(np.asarray(wxyz_, dtype=np.float64)).as_matrix(), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class CameraPose:
    """One camera as the viewer draws it.

    Attributes:
        R_rig_camera: (3, 3) maps the camera's coordinates into the rig frame.
        centre_m: (3,) the camera's optical centre in the rig frame, metres.
        fov_rad: vertical field of view, radians (``2 atan(h / 2 fy)``).
        aspect: image width over height.
    """

    R_rig_camera: np.ndarray
    centre_m: np.ndarray
    fov_rad: float
    aspect: float


def camera_poses(model: StereoModel) -> tuple[CameraPose, CameraPose]:
    """The (left, right) camera poses of a calibration, in the rig frame.

    Args:
        model: the calibration in use (``R_right_left``, ``T_right_left`` in metres).

    Returns:
        The left camera at the origin with identity axes; the right one at ``-R.T @ T`` with
        axes ``R.T``.
    """
    width, height = model.image_size
    R = np.asarray(model.R_right_left, dtype=np.float64)
    T = np.asarray(model.T_right_left, dtype=np.float64)
    left = CameraPose(np.eye(3), np.zeros(3), _fov(model.left.K_array, height), width / height)
    right = CameraPose(R.T, -R.T @ T, _fov(model.right.K_array, height), width / height)
    return left, right


def _fov(K: np.ndarray, height: int) -> float:
    return 2.0 * math.atan2(height / 2.0, float(K[1, 1]))
