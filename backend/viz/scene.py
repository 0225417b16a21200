"""``RigScene``: the live pipeline's results drawn in a viser scene.

Nodes (names under viser's scene tree; poses in the rig frame, see ``backend.viz.poses``):

- ``/rig``: the root frame, rotated by ``R_WORLD_RIG`` so the OpenCV rig frame stands upright in
  viser's z-up world;
- ``/rig/cloud``: the pipeline's point cloud (``LiveResult.cloud``: left camera frame = rig
  frame, metres), coloured by the rectified left image; hidden when a result has none;
- ``/rig/left``, ``/rig/right``: the camera frusta at their calibrated poses (the right one hidden
  without a calibration), textured with the shown left and right images at low resolution
  (rectified when a calibration is in use); rebuilt when the calibration's key changes (a new
  activation, or the verged model's prediction at a new position);
- ``/rig/label``: baseline, verge position and angles above the cameras; the side panel's
  markdown says the same at more length, with the calibration and the cloud's figures.

``show`` is called from one thread (the pipeline subscription's); each result is sent as one
atomic group of messages, so a browser never draws a half-updated scene.
"""

from __future__ import annotations

import math
import threading

import cv2
import numpy as np
import viser

from backend.live.results import LiveResult
from backend.viz.captions import panel_markdown, scene_label, verge_figures
from backend.viz.poses import R_WORLD_RIG, CameraPose, camera_poses, wxyz

POINT_SIZE_M = 0.01
"""Default point size, metres: the pipeline's voxel (1 cm)."""
TEXTURE_WIDTH_PX = 160
"""Width of the frustum textures, pixels (0: no textures)."""
FRUSTUM_SCALE_M = 0.1
"""Size of a frustum, metres (the rig's baselines are 0.11-0.29 m)."""
LEFT_RGB = (40, 120, 255)
RIGHT_RGB = (255, 90, 60)
UNCALIBRATED_FOV_RAD = math.radians(60.0)
"""Field of view drawn for the left camera without a calibration."""
LABEL_ABOVE_M = 0.15
"""The label sits this far above the cameras (along -y of the rig frame), metres."""


class RigScene:
    """The viewer's scene on a viser server.

    Args:
        server: the viser server (its scene and GUI are shared by every browser).
        deg_per_step: camera yaw per stepper step, degrees (for the commanded angle).
        point_size_m: drawn size of a point, metres.
        texture_width_px: width of the images on the frusta, pixels; 0: no images.

    Attributes:
        shown: results drawn so far.
        last_index: ``LiveResult.index`` of the last result drawn (0 before the first).
        key: the calibration key the frusta were drawn for (None before the first result).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        deg_per_step: float,
        point_size_m: float = POINT_SIZE_M,
        texture_width_px: int = TEXTURE_WIDTH_PX,
    ) -> None:
        self._server = server
        self._deg_per_step = deg_per_step
        self._point_size_m = point_size_m
        self._texture_width_px = texture_width_px
        self._lock = threading.Lock()
        self.shown = 0
        self.last_index = 0
        self.key: str | None = None
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_frame("/rig", wxyz=wxyz(R_WORLD_RIG), axes_length=0.1, axes_radius=0.004)
        server.initial_camera.position = (0.6, -1.2, 0.6)
        server.initial_camera.look_at = (0.0, 2.0, 0.0)
        self._label = scene.add_label(
            "/rig/label", "waiting for the live pipeline", anchor="bottom-center"
        )
        self._panel = server.gui.add_markdown("**vergecal** waiting for the live pipeline")
        self._left: viser.CameraFrustumHandle | None = None
        self._right: viser.CameraFrustumHandle | None = None
        self._draw_frusta(None)

    def show(self, result: LiveResult) -> None:
        """Draw one result (the newest): cloud, frusta if the calibration changed, texts."""
        with self._lock, self._server.atomic():
            if result.calibration.key != self.key:
                model = result.calibration.model
                self._draw_frusta(None if model is None else camera_poses(model))
                self.key = result.calibration.key
            self._draw_textures(result)
            self._draw_cloud(result)
            figures = verge_figures(result, deg_per_step=self._deg_per_step)
            self._label.text = scene_label(figures)
            self._panel.content = panel_markdown(result, figures)
            self.shown += 1
            self.last_index = result.index

    def message(self, text: str) -> None:
        """Put ``text`` (markdown) in the side panel, e.g. why nothing is drawn."""
        with self._lock:
            self._panel.content = text

    def _draw_frusta(self, poses: tuple[CameraPose, CameraPose] | None) -> None:
        scene = self._server.scene
        if poses is None:
            left = CameraPose(np.eye(3), np.zeros(3), UNCALIBRATED_FOV_RAD, 4 / 3)
            right = None
        else:
            left, right = poses
        label_at = np.zeros(3) if right is None else 0.5 * right.centre_m
        self._label.position = label_at + np.array([0.0, -LABEL_ABOVE_M, 0.0])
        for name, pose, rgb in (("left", left, LEFT_RGB), ("right", right, RIGHT_RGB)):
            shown = pose if pose is not None else left
            handle = scene.add_camera_frustum(
                f"/rig/{name}",
                fov=shown.fov_rad,
                aspect=shown.aspect,
                scale=FRUSTUM_SCALE_M,
                thickness=0.003,
                color=rgb,
                jpeg_quality=70,
                wxyz=wxyz(shown.R_rig_camera),
                position=shown.centre_m,
                visible=pose is not None,
            )
            if name == "left":
                self._left = handle
            else:
                self._right = handle

    def _draw_textures(self, result: LiveResult) -> None:
        if self._texture_width_px <= 0:
            return
        for handle, image in ((self._left, result.left), (self._right, result.right)):
            if handle is not None and handle.visible:
                handle.image = _thumbnail(image, self._texture_width_px)

    def _draw_cloud(self, result: LiveResult) -> None:
        scene = self._server.scene
        cloud = result.cloud
        if cloud is None or len(cloud.points_m) == 0:
            existing = scene.get_handle_by_name("/rig/cloud")
            if existing is not None:
                existing.visible = False
            return
        scene.add_point_cloud(
            "/rig/cloud",
            points=cloud.points_m,
            colors=cloud.colours,
            point_size=self._point_size_m,
            point_shape="rounded",
            point_shading="flat",
        )


def _thumbnail(image: np.ndarray, width: int) -> np.ndarray:
    """(h', width, 3) uint8 RGB of a BGR or grey image, shrunk to ``width`` pixels."""
    height = max(1, round(image.shape[0] * width / image.shape[1]))
    small = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    if small.ndim == 2:
        return np.ascontiguousarray(np.repeat(small[:, :, None], 3, axis=2))
    return np.ascontiguousarray(small[:, :, ::-1])
