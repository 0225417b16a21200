"""``SimRig``: the simulated stereo rig (mount, cameras, port, scene) behind one small API."""

from __future__ import annotations

from typing import Any

import numpy as np

from hw.sim.camera import PinholeCamera
from hw.sim.geometry import apply, invert, rigid, rot_ypr
from hw.sim.mount import CameraPose, VergeMount
from hw.sim.port import air_ray_of
from hw.sim.render import Renderer, SceneCaster
from hw.sim.rig import SIDES, RigDescription
from hw.sim.scenes import (
    SPOT_RADIUS_M,
    TANK_FLOOR_Y_M,
    Board,
    SceneObject,
    chessboard_scene,
    pipes_scene,
    spot_scene,
    tank_scene,
)

MEDIA = ("air", "water")
TARGETS = ("chessboard", "scene", "pipes", "spot")
BOARD_DISTANCE_M = (0.6, 2.5)
BOARD_TILT_RAD = np.radians(35.0)
BOARD_ROLL_RAD = np.radians(15.0)
BOARD_MARGIN_PX = 24.0  # at full size; scaled with the image
BOARD_POSE_BATCH = 256
BOARD_POSE_BATCHES = 40
SPOT_DISTANCE_M = (0.8, 3.5)  # depth along the left optical axis


class SimError(ValueError):
    """The simulator cannot do what was asked (bad argument, no visible board pose)."""


class SimRig:
    """The simulated rig: a verging mount of two cameras looking at one scene, in air or water.

    Args:
        rig: the rig description (default: the Mako G125C tank rig).
        medium: "air" or "water" (water adds the flat port, attenuation and backscatter).
        target: "chessboard", "scene" (the tank objects), "pipes" (pipes on a seabed) or "spot"
            (one white ball in the empty tank, for the distance curve; the first view is the
            empty tank, the background, and every ``next_view`` places the ball anew).
        seed: session seed (slop of every move, board poses / pipe layouts, sensor noise).
        image_scale: render scale; K and the image size scale together (e.g. 0.5).
        supersample: ``s``, ``s * s`` samples per pixel (2 or more anti-aliases calibration images).
        board: the chessboard (default 9x6 inner corners of 34 mm).
    """

    def __init__(
        self,
        rig: RigDescription | None = None,
        *,
        medium: str = "air",
        target: str = "scene",
        seed: int = 0,
        image_scale: float = 1.0,
        supersample: int = 1,
        board: Board | None = None,
    ) -> None:
        if medium not in MEDIA:
            raise SimError(f"unknown medium {medium!r} (choose from {', '.join(MEDIA)})")
        if target not in TARGETS:
            raise SimError(f"unknown target {target!r} (choose from {', '.join(TARGETS)})")
        if not 0.05 <= image_scale <= 4.0:
            raise SimError(f"image_scale must be within 0.05..4, got {image_scale}")
        if not 1 <= supersample <= 8:
            raise SimError(f"supersample must be within 1..8, got {supersample}")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise SimError(f"seed must be a non-negative integer, got {seed!r}")
        self.rig = rig or RigDescription()
        self.medium = medium
        self.target = target
        self.seed = seed
        self.image_scale = image_scale
        self.supersample = supersample
        self.board = board or Board()
        slop_seed, view_seed, noise_seed = np.random.SeedSequence(seed).spawn(3)
        self._view_rng = np.random.default_rng(view_seed)
        self.mount = VergeMount(self.rig, rng=np.random.default_rng(slop_seed))
        self.cameras = {
            side: PinholeCamera(
                K=self.rig.K(side), dist=self.rig.dist(side), image_size=self.rig.image_size
            ).scaled(image_scale)
            for side in SIDES
        }
        self._renderer = Renderer(
            self.cameras,
            rig=self.rig,
            medium=medium,
            supersample=supersample,
            rng=np.random.default_rng(noise_seed),
        )
        self._T_mount_board: np.ndarray | None = None
        self._objects: list[SceneObject] = []
        self._caster: SceneCaster | None = None
        self._spot_left: np.ndarray | None = None
        if target == "scene":
            self._set_objects(tank_scene(seed=seed))
        elif target == "spot":
            self.show_spot(None)
        else:
            self.next_view()

    @property
    def image_size(self) -> tuple[int, int]:
        """(w, h) of the rendered images, pixels."""
        return self.cameras["left"].image_size

    @property
    def renderer(self) -> Renderer:
        """The renderer (its cached camera rays serve benchmarks and diagnostics)."""
        return self._renderer

    @property
    def objects(self) -> list[SceneObject]:
        """The objects of the current view (meshes in their own frames, poses, albedo)."""
        return list(self._objects)

    @property
    def steps(self) -> tuple[int, int]:
        """(left, right) commanded step positions."""
        return self.mount.steps

    def set_steps(self, left: int, right: int) -> None:
        """Move the mount to absolute steps (each moved camera draws new slop)."""
        self.mount.set_steps(left, right)

    def verge(self, n: int) -> None:
        """Add ``n`` steps to both cameras (``n < 0`` converges)."""
        self.mount.verge(n)

    def pose(self, side: str) -> CameraPose:
        """True pose of camera ``side`` in the mount frame."""
        return self.mount.pose(side)

    def T_cam_mount(self, side: str) -> np.ndarray:  # noqa: N802 (pose names say both frames)
        """(4, 4) transform mapping mount-frame points into camera ``side``'s frame."""
        pose = self.pose(side)
        return invert(rigid(pose.R_mount_cam, pose.t_mount_cam))

    def project(self, side: str, points_mount: np.ndarray) -> np.ndarray:
        """True image positions of (N, 3) mount-frame points in camera ``side``: (N, 2) pixels.

        In water the refraction of the port is included exactly (``port.air_ray_of``). Points
        behind the camera (in water: not beyond the port) give NaN.
        """
        points_cam = apply(self.T_cam_mount(side), np.asarray(points_mount, dtype=np.float64))
        camera = self.cameras[side]
        out = np.full((len(points_cam), 2), np.nan)
        if self.medium == "water":
            port = self.rig.port
            ok = points_cam[:, 2] > port.distance_m + port.thickness_m
            xy = air_ray_of(points_cam[ok], port, n_water=self.rig.n_water)
        else:
            ok = points_cam[:, 2] > 0
            xy = points_cam[ok, :2] / points_cam[ok, 2:3]
        out[ok] = camera.distort(xy)
        return out

    def next_view(self) -> None:
        """Chessboard: a new random board pose; pipes: a new pipe layout; spot: a new random ball
        position (0.8-3.5 m, seen whole by both cameras); scene: unchanged."""
        if self.target == "chessboard":
            self._T_mount_board = self._sample_board_pose()
            self._set_objects(chessboard_scene(self.board, self._T_mount_board, seed=self.seed))
        elif self.target == "pipes":
            self._set_objects(pipes_scene(self._view_rng, seed=self.seed))
        elif self.target == "spot":
            self.show_spot(self._sample_spot_position())

    def show_spot(self, position_left_m: np.ndarray | None) -> None:
        """Spot target: put the ball's centre at a (3,) left-camera-frame point, metres, or take
        it away (None: the background view). The mount must not move between the background and
        the views that use it."""
        if self.target != "spot":
            raise SimError(f"show_spot needs target 'spot', not {self.target!r}")
        if position_left_m is None:
            self._spot_left = None
            self._set_objects(spot_scene(None, seed=self.seed))
            return
        self._spot_left = np.asarray(position_left_m, np.float64).reshape(3).copy()
        T_mount_left = invert(self.T_cam_mount("left"))
        centre = apply(T_mount_left, self._spot_left[None])[0]
        self._set_objects(spot_scene(centre, seed=self.seed))

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Render both cameras: (H, W, 3) uint8 BGR left and right images."""
        left = self.render_side("left")
        return left, self.render_side("right")

    def render_side(self, side: str) -> np.ndarray:
        """Render camera ``side`` alone: (H, W, 3) uint8 BGR."""
        assert self._caster is not None
        lamp = 0.5 * (self.pose("left").t_mount_cam + self.pose("right").t_mount_cam)
        lamp = lamp + np.array([0.0, -0.05, 0.0])
        radiance = self._renderer.radiance(self._caster, self.pose(side), side, lamp_mount=lamp)
        return self._renderer.expose(radiance)

    def surface_hits(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """What every sample of camera ``side`` sees (the rays of ``render_side``).

        Returns:
            (h, w, samples) int32 index into ``objects`` (-1: nothing) and (h, w, samples) bool,
            True on an end face (a pipe's cap); see ``Renderer.surface_hits``.
        """
        assert self._caster is not None
        return self._renderer.surface_hits(self._caster, self.pose(side), side)

    def truth(self) -> dict[str, Any]:
        """Ground truth of the current state (JSON-ready): poses, K, dist, extrinsics, objects.

        ``K`` and ``dist`` are the in-air intrinsics of the rendered images (scaled with
        ``image_scale``); in water the port (``rig.port``, ``rig.n_water``) refracts on top.
        ``steps`` is always ``[left, right]``; ``verge_steps`` is the symmetric position ``n``
        when both cameras stand at ``n`` (``verge(n)`` from (0, 0)), else ``None`` (JSON null).
        """
        R_right_left, T_right_left = self.mount.extrinsics()
        left_steps, right_steps = self.steps
        out: dict[str, Any] = {
            "rig": self.rig.to_dict(),
            "medium": self.medium,
            "target": self.target,
            "seed": self.seed,
            "image_scale": self.image_scale,
            "supersample": self.supersample,
            "verge_steps": left_steps if left_steps == right_steps else None,
            "steps": [left_steps, right_steps],
        }
        for side in SIDES:
            pose = self.pose(side)
            camera = self.cameras[side]
            out[side] = {
                "K": camera.K.tolist(),
                "dist": camera.dist.tolist(),
                "image_size": list(camera.image_size),
                f"R_mount_{side}": pose.R_mount_cam.tolist(),
                f"t_mount_{side}": pose.t_mount_cam.tolist(),
                "yaw_deg": float(np.degrees(pose.yaw_rad)),
                "pitch_deg": float(np.degrees(pose.pitch_rad)),
                "roll_deg": float(np.degrees(pose.roll_rad)),
                "commanded_yaw_deg": float(np.degrees(self.mount.commanded_yaw_rad(side))),
                "pivot_yaw_deg": float(np.degrees(pose.pivot_yaw_rad)),
                "tilt_pitch_deg": float(np.degrees(pose.tilt_pitch_rad)),
                "tilt_roll_deg": float(np.degrees(pose.tilt_roll_rad)),
            }
        out["R"] = R_right_left.tolist()
        out["T"] = T_right_left.tolist()
        out["baseline_m"] = float(np.linalg.norm(T_right_left))
        out.update(self.view_truth())
        return out

    def view_truth(self) -> dict[str, Any]:
        """The truth of the current view only: the board pose or the objects, left camera frame."""
        T_left_mount = self.T_cam_mount("left")
        if self.target == "chessboard":
            assert self._T_mount_board is not None
            T_left_board = T_left_mount @ self._T_mount_board
            board = self.board
            return {
                "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
                "R_left_board": T_left_board[:3, :3].tolist(),
                "T_left_board": T_left_board[:3, 3].tolist(),
            }
        out: dict[str, Any] = {
            "objects": [_object_truth(obj, T_left_mount) for obj in self._objects if obj.truth]
        }
        if self.target == "spot":
            out["spot"] = self._spot_truth()
        return out

    def _spot_truth(self) -> dict[str, Any] | None:
        """The ball: distance_m (its centre's depth along the left optical axis), position_m
        (left camera frame), radius_m and the true image positions of its centre in both images
        (``pixel_left``, ``pixel_right``, pixels; NaN -> null when it is behind a camera)."""
        if self._spot_left is None:
            return None
        centre = apply(invert(self.T_cam_mount("left")), self._spot_left[None])
        pixels = {side: self.project(side, centre)[0] for side in SIDES}
        return {
            "distance_m": float(self._spot_left[2]),
            "position_m": self._spot_left.tolist(),
            "radius_m": SPOT_RADIUS_M,
            **{
                f"pixel_{side}": [float(v) if np.isfinite(v) else None for v in xy]
                for side, xy in pixels.items()
            },
        }

    def _sample_spot_position(self) -> np.ndarray:
        """A random left-frame ball centre at 0.8-3.5 m depth that both cameras see whole (a
        margin of one ball radius in pixels) and that hangs above the tank floor."""
        rng = self._view_rng
        camera = self.cameras["left"]
        w, h = camera.image_size
        T_mount_left = invert(self.T_cam_mount("left"))
        n = BOARD_POSE_BATCH
        for _ in range(BOARD_POSE_BATCHES):
            depth = rng.uniform(*SPOT_DISTANCE_M, n)
            rays = np.column_stack(
                [camera.undistort(rng.uniform((0, 0), (w, h), (n, 2))), np.ones(n)]
            )
            centres = rays * depth[:, None]
            mount = apply(T_mount_left, centres)
            good = mount[:, 1] < TANK_FLOOR_Y_M - 2 * SPOT_RADIUS_M
            margin = (2.0 * camera.K[0, 0] * SPOT_RADIUS_M / depth)[:, None]  # > the ball's radius
            high = np.array([w - 1.0, h - 1.0]) - margin
            for side in SIDES:
                image = self.project(side, mount)
                with np.errstate(invalid="ignore"):
                    good &= np.all((image >= margin) & (image <= high), axis=1)
            if np.any(good):
                return centres[int(np.argmax(good))]
        raise SimError(f"no spot position at 0.8-3.5 m is visible to both cameras at {self.steps}")

    def _set_objects(self, objects: list[SceneObject]) -> None:
        self._objects = objects
        self._caster = SceneCaster(objects)

    def _sample_board_pose(self) -> np.ndarray:
        """A random T_mount_board with every corner inside both images (with a margin).

        Candidates are drawn in batches: the board centre on the ray of a random left pixel at a
        random depth, random tilts; the first candidate that both cameras see whole (and from the
        printed side) is taken.
        """
        rng = self._view_rng
        corners = self.board.corners()
        centre = corners.mean(axis=0)
        T_mount_left = invert(self.T_cam_mount("left"))
        camera = self.cameras["left"]
        w, h = camera.image_size
        margin = BOARD_MARGIN_PX * self.image_scale
        n = BOARD_POSE_BATCH
        for _ in range(BOARD_POSE_BATCHES):
            depth = rng.uniform(*BOARD_DISTANCE_M, n)
            pixels = rng.uniform((0, 0), (w, h), (n, 2))
            angles = rng.uniform(
                (-BOARD_TILT_RAD, -BOARD_TILT_RAD, -BOARD_ROLL_RAD),
                (BOARD_TILT_RAD, BOARD_TILT_RAD, BOARD_ROLL_RAD),
                (n, 3),
            )
            rays = np.column_stack([camera.undistort(pixels), np.ones(n)])
            R_left_board = np.stack([rot_ypr(yaw=a, pitch=b, roll=c) for a, b, c in angles])
            T_left_board = rays * depth[:, None] - R_left_board @ centre
            corners_left = np.einsum("nij,mj->nmi", R_left_board, corners) + T_left_board[:, None]
            corners_mount = apply(T_mount_left, corners_left.reshape(-1, 3))
            good = np.ones(n, dtype=bool)
            for side in SIDES:
                image = self.project(side, corners_mount).reshape(n, -1, 2)
                good &= _inside(image, (w, h), margin)
                centre_left = apply(self.T_cam_mount("left"), self.pose(side).t_mount_cam[None])[0]
                centre_board = np.einsum("nji,nj->ni", R_left_board, centre_left - T_left_board)
                # the printed side (board z < 0), under ~75 degrees off the board normal
                good &= centre_board[:, 2] < -0.25 * np.linalg.norm(centre_board, axis=1)
            if np.any(good):
                k = int(np.argmax(good))
                return T_mount_left @ rigid(R_left_board[k], T_left_board[k])
        raise SimError(
            f"no {self.board.cols}x{self.board.rows} board pose at 0.6-2.5 m is visible to both "
            f"cameras at steps {self.steps} in {self.medium}"
        )


def _inside(pixels: np.ndarray, size: tuple[int, int], margin: float) -> np.ndarray:
    """(n,) bool: all (n, m, 2) pixels of each candidate finite and ``margin`` inside the image."""
    w, h = size
    with np.errstate(invalid="ignore"):
        ok = (
            (pixels[..., 0] >= margin)
            & (pixels[..., 1] >= margin)
            & (pixels[..., 0] <= w - 1 - margin)
            & (pixels[..., 1] <= h - 1 - margin)
        )
    return np.all(ok, axis=-1)


def _object_truth(obj: SceneObject, T_left_mount: np.ndarray) -> dict[str, Any]:
    """Name, kind, reference position (left camera frame, metres), z_m, range_m, axis, sizes.

    ``centre_m`` is the object's own origin: the middle of a bar's or pipe's axis (which runs
    ``length_m / 2`` either way along ``axis_direction``), a cone's base centre.
    """
    T_left_object = T_left_mount @ obj.T_mount_object
    position = apply(T_left_object, obj.reference_m[None, :])[0]
    out: dict[str, Any] = {
        "name": obj.name,
        "kind": obj.kind,
        "position_m": position.tolist(),
        "centre_m": T_left_object[:3, 3].tolist(),
        "z_m": float(position[2]),
        "range_m": float(np.linalg.norm(position)),
    }
    if obj.axis is not None:
        out["axis_point_m"] = position.tolist()
        out["axis_direction"] = (T_left_object[:3, :3] @ obj.axis).tolist()
    if obj.radius_m is not None:
        out["radius_m"] = obj.radius_m
    if obj.length_m is not None:
        out["length_m"] = obj.length_m
    if obj.width_m is not None:
        out["width_m"] = obj.width_m
    return out
