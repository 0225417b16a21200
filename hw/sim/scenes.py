"""Scenes of the simulated rig: open3d meshes with procedural albedo and their ground truth.

Every object is a mesh in its own frame, a pose ``T_mount_object`` (4x4, maps object to mount
frame), an albedo function of object-frame hit points and the reference geometry reported as truth.
Depths in the tank layout are along the mount z axis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from hw.sim.geometry import rigid, rot_x, rot_y, rot_ypr
from hw.sim.textures import noise3, tinted

Albedo = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(N, 3) object-frame points (metres), (N, 3) object-frame unit normals -> (N, 3) float32 BGR
albedo in [0, 1]."""

WHITE = 0.85
BLACK = 0.04
CYLINDER_SEGMENT_M = 0.05  # longest triangle side along a cylinder's axis


@dataclass(frozen=True)
class Board:
    """A chessboard target.

    Attributes:
        cols: inner corners along a row (x).
        rows: inner corners down a column (y).
        square_m: square side, metres.
        margin_m: white margin around the squares, metres.
    """

    cols: int = 9
    rows: int = 6
    square_m: float = 0.034
    margin_m: float = 0.034

    def corners(self) -> np.ndarray:
        """(cols * rows, 3) float64 inner corners in the board frame, row by row: (i*s, j*s, 0)."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * self.square_m

    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the whole board including the margin, board frame, metres."""
        s, m = self.square_m, self.margin_m
        return (-s - m, self.cols * s + m, -s - m, self.rows * s + m)

    def albedo(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
        """Exact black/white squares (the square holding corner-grid cell (-1, -1) is black)."""
        s = self.square_m
        i = np.floor(points[:, 0] / s)
        j = np.floor(points[:, 1] / s)
        inside = (i >= -1) & (i <= self.cols - 1) & (j >= -1) & (j <= self.rows - 1)
        black = inside & ((i + j) % 2 == 0)
        value = np.where(black, BLACK, WHITE).astype(np.float32)
        return np.repeat(value[:, None], 3, axis=1)


@dataclass(frozen=True)
class SceneObject:
    """One object of a scene.

    Attributes:
        name: unique name, e.g. "bar_left".
        kind: what it is ("board", "bar", "cone", "pipe", "wall", ...).
        mesh: triangle mesh in the object frame, metres.
        T_mount_object: (4, 4) pose, maps object-frame points to the mount frame.
        albedo: texture function of object-frame points.
        reference_m: (3,) object-frame point reported as the object's position.
        axis: (3,) object-frame unit axis (bars, pipes) or None.
        radius_m: radius of round objects, metres, or None.
        length_m: length along the axis, metres, or None.
        width_m: side of square bars, metres, or None.
        truth: whether the object is reported in the truth (walls and seabed are not).
    """

    name: str
    kind: str
    mesh: o3d.geometry.TriangleMesh
    T_mount_object: np.ndarray
    albedo: Albedo
    reference_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis: np.ndarray | None = None
    radius_m: float | None = None
    length_m: float | None = None
    width_m: float | None = None
    truth: bool = True


def rectangle(x0: float, x1: float, y0: float, y1: float) -> o3d.geometry.TriangleMesh:
    """A rectangle in the z = 0 plane of its frame, two triangles."""
    vertices = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
    return o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
    )


def cylinder_y(radius: float, length: float) -> o3d.geometry.TriangleMesh:
    """A closed cylinder about the y axis of its frame, centred, 256 facets (sub-0.01% of r).

    Each facet is cut into pieces of at most ``CYLINDER_SEGMENT_M`` along the axis: the same
    surface, but compact triangles, so the ray caster's bounding volumes stay tight (a 2 m pipe of
    single 2 m x 2.5 mm facets made the pipes scene cast ~3 times slower).
    """
    split = max(1, int(np.ceil(length / CYLINDER_SEGMENT_M)))
    mesh = o3d.geometry.TriangleMesh.create_cylinder(radius, length, resolution=256, split=split)
    return _rotated(mesh, rot_x(np.pi / 2))


def _box(x: float, y: float, z: float) -> o3d.geometry.TriangleMesh:
    """A box of sides x, y, z metres centred on its frame's origin."""
    mesh = o3d.geometry.TriangleMesh.create_box(x, y, z)
    mesh.translate((-x / 2, -y / 2, -z / 2))
    return mesh


def _rotated(mesh: o3d.geometry.TriangleMesh, R: np.ndarray) -> o3d.geometry.TriangleMesh:
    """``mesh`` rotated in place by (3, 3) ``R`` about its frame's origin."""
    mesh.rotate(R, center=(0.0, 0.0, 0.0))
    return mesh


def textured(
    dark: tuple[float, float, float],
    light: tuple[float, float, float],
    *,
    texel_m: float,
    seed: int,
    bands_m: float | None = None,
) -> Albedo:
    """An albedo function: noise blended between two BGR colours, optional dark bands along y."""

    def albedo(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        value = noise3(points, normals, texel_m=texel_m, seed=seed)
        if bands_m is not None:
            value = value * np.where(np.mod(points[:, 1], bands_m) < 0.25 * bands_m, 0.45, 1.0)
        return tinted(value, dark, light)

    return albedo


def chessboard_scene(board: Board, T_mount_board: np.ndarray, *, seed: int) -> list[SceneObject]:
    """The board in front of a dim textured wall 4.5 m away (plain mount z)."""
    wall = SceneObject(
        name="wall",
        kind="wall",
        mesh=rectangle(-8.0, 8.0, -6.0, 6.0),
        T_mount_object=rigid(np.eye(3), (0.0, 0.0, 4.5)),
        albedo=textured((0.08, 0.10, 0.12), (0.30, 0.32, 0.30), texel_m=0.01, seed=seed),
        truth=False,
    )
    return [
        SceneObject(
            name="board",
            kind="board",
            mesh=rectangle(*board.extent()),
            T_mount_object=T_mount_board,
            albedo=board.albedo,
            truth=False,
        ),
        wall,
    ]


def _bar(name: str, x: float, z: float, *, width: float, floor_y: float, seed: int) -> SceneObject:
    """A vertical square aluminium bar, 1.2 m tall, standing on the tank floor at ``floor_y``."""
    height = 1.2
    return SceneObject(
        name=name,
        kind="bar",
        mesh=_box(width, height, width),
        T_mount_object=rigid(np.eye(3), (x, floor_y - height / 2, z)),
        albedo=textured((0.35, 0.36, 0.38), (0.85, 0.86, 0.88), texel_m=0.002, seed=seed),
        reference_m=np.array([0.0, height / 2 - floor_y, 0.0]),
        axis=np.array([0.0, 1.0, 0.0]),
        length_m=height,
        width_m=width,
    )


TANK_FLOOR_Y_M = 0.45
TANK_BACK_WALL_M = 4.0


def tank_scene(*, seed: int) -> list[SceneObject]:
    """The tank of the convergent-camera study: bars at 1.125 m, cone 2.125, pipe 2.675, bar 3.125.

    The camera height is y = 0 with the floor at y = 0.45 m (y down); walls at x = -1.6 m and
    x = 1.9 m, back wall at z = 4 m. Objects sit around the rig's midline so that both cameras see
    them in water too (where the field of view narrows by ~n_water). Reference points lie on each
    object's axis at camera height (the cone: its centroid).
    """
    floor_y = TANK_FLOOR_Y_M
    cone_height, cone_radius = 0.4, 0.15
    pipe_radius, pipe_length = 0.055, 1.1
    cone = o3d.geometry.TriangleMesh.create_cone(cone_radius, cone_height, resolution=128)
    _rotated(cone, rot_x(np.pi / 2))  # apex toward -y (up), base at y = 0
    objects = [
        _bar("bar_left", 0.04, 1.125, width=0.025, floor_y=floor_y, seed=seed + 10),
        _bar("bar_right", 0.25, 1.125, width=0.025, floor_y=floor_y, seed=seed + 11),
        SceneObject(
            name="cone",
            kind="cone",
            mesh=cone,
            T_mount_object=rigid(np.eye(3), (-0.05, floor_y, 2.125)),
            albedo=textured((0.02, 0.20, 0.55), (0.10, 0.45, 0.98), texel_m=0.003, seed=seed + 12),
            reference_m=np.array([0.0, -cone_height / 4, 0.0]),
            axis=np.array([0.0, -1.0, 0.0]),
            radius_m=cone_radius,
            length_m=cone_height,
        ),
        SceneObject(
            name="pvc_pipe",
            kind="pipe",
            mesh=cylinder_y(pipe_radius, pipe_length),
            T_mount_object=rigid(np.eye(3), (0.5, floor_y - pipe_length / 2, 2.675)),
            albedo=textured(
                (0.45, 0.47, 0.48), (0.92, 0.92, 0.90), texel_m=0.003, seed=seed + 13, bands_m=0.12
            ),
            reference_m=np.array([0.0, pipe_length / 2 - floor_y, 0.0]),
            axis=np.array([0.0, 1.0, 0.0]),
            radius_m=pipe_radius,
            length_m=pipe_length,
        ),
        _bar("bar_far", -0.1, 3.125, width=0.04, floor_y=floor_y, seed=seed + 14),
    ]
    return objects + tank_walls(seed=seed)


def tank_walls(*, seed: int) -> list[SceneObject]:
    """The empty tank: textured back wall (z = 4 m), floor (y = 0.45 m) and side walls."""
    floor_y = TANK_FLOOR_Y_M
    wall_albedo = textured((0.18, 0.22, 0.20), (0.62, 0.66, 0.60), texel_m=0.006, seed=seed + 20)
    floor_albedo = textured((0.25, 0.32, 0.36), (0.55, 0.68, 0.75), texel_m=0.004, seed=seed + 21)
    surroundings = [
        ("back_wall", rigid(np.eye(3), (0.0, 0.0, TANK_BACK_WALL_M)), rectangle(-3, 3, -2, 1)),
        ("floor", rigid(rot_x(np.pi / 2), (0.0, floor_y, 0.0)), rectangle(-3, 3, -0.5, 5)),
        ("wall_left", rigid(rot_y(np.pi / 2), (-1.6, 0.0, 0.0)), rectangle(-5, 0.5, -2, 1)),
        ("wall_right", rigid(rot_y(np.pi / 2), (1.9, 0.0, 0.0)), rectangle(-5, 0.5, -2, 1)),
    ]
    objects = []
    for name, pose, mesh in surroundings:
        albedo = floor_albedo if name == "floor" else wall_albedo
        objects.append(SceneObject(name, "wall", mesh, pose, albedo, truth=False))
    return objects


SPOT_RADIUS_M = 0.05
SPOT_ALBEDO = 0.9


def spot_scene(
    position_mount: np.ndarray | None, *, seed: int, radius_m: float = SPOT_RADIUS_M
) -> list[SceneObject]:
    """A single bright target (a white ball, like a buoy) hanging in the empty tank.

    The target of the FPGA rig's distance curve: found by background subtraction, so the rest of
    the scene is the same in every view (``tank_walls``, no other objects).

    Args:
        position_mount: (3,) centre of the ball in the mount frame, metres; None: the empty tank
            (the background view).
        seed: texture seed of the walls.
        radius_m: ball radius, metres.
    """
    objects = tank_walls(seed=seed)
    if position_mount is None:
        return objects
    ball = o3d.geometry.TriangleMesh.create_sphere(radius_m, resolution=64)

    def albedo(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        return np.full((len(points), 3), SPOT_ALBEDO, dtype=np.float32)

    spot = SceneObject(
        name="spot",
        kind="ball",
        mesh=ball,
        T_mount_object=rigid(np.eye(3), np.asarray(position_mount, np.float64)),
        albedo=albedo,
        radius_m=radius_m,
    )
    return [spot, *objects]


SEABED_DEPTH_M = 1.0
SEABED_SLOPE_RAD = np.radians(25.0)
PIPE_LAYOUT_ATTEMPTS = 200


def _apart(axis_a: np.ndarray, radius_a: float, axis_b: np.ndarray, radius_b: float) -> bool:
    """Whether two pipes, (M, 2) samples of their axes in the seabed plane, do not touch."""
    gap = np.linalg.norm(axis_a[:, None, :] - axis_b[None, :, :], axis=2).min()
    return bool(gap > radius_a + radius_b + 0.05)


def pipes_scene(rng: np.random.Generator, *, seed: int, count: int = 4) -> list[SceneObject]:
    """Straight pipes lying on a textured seabed, for the in-air-to-underwater refinement.

    The seabed passes 1 m below the mount origin and rises away at 25 degrees (as if the rig looked
    down), so it fills the view from about 1.3 m. Pipes (diameter 0.1-0.2 m, length 1-2 m) lie on it
    1.6-3.4 m along the slope, mostly across the view and apart from each other (no crossings);
    ``rng`` draws the layout.
    """
    T_mount_seabed = rigid(rot_x(SEABED_SLOPE_RAD), (0.0, SEABED_DEPTH_M, 0.0))
    objects = [
        SceneObject(
            name="seabed",
            kind="seabed",
            mesh=_rotated(rectangle(-4, 4, -0.5, 9), rot_x(np.pi / 2)),
            T_mount_object=T_mount_seabed,
            albedo=textured((0.20, 0.35, 0.42), (0.55, 0.75, 0.85), texel_m=0.003, seed=seed + 30),
            truth=False,
        )
    ]
    placed: list[tuple[np.ndarray, float]] = []  # (samples along the axis in the seabed plane, r)
    along = np.linspace(1.6, 3.4, count)
    for k, distance in enumerate(along):
        for _ in range(PIPE_LAYOUT_ATTEMPTS):
            radius = float(rng.uniform(0.05, 0.1))
            length = float(rng.uniform(1.0, 2.0))
            heading = float(rng.uniform(-0.7, 0.7)) + (0.0 if k == 1 else np.pi / 2)
            centre = np.array([rng.uniform(-0.2, 0.5), -radius, distance + rng.uniform(-0.2, 0.2)])
            direction = np.array([np.sin(heading), np.cos(heading)])
            axis = centre[[0, 2]] + np.linspace(-length / 2, length / 2, 64)[:, None] * direction
            if all(_apart(axis, radius, other, r) for other, r in placed):
                break
        placed.append((axis, radius))
        # the pipe frame: y along the pipe axis, lying in the seabed plane
        R_seabed_pipe = rot_ypr(yaw=heading, pitch=np.pi / 2, roll=0.0)
        objects.append(
            SceneObject(
                name=f"pipe_{k + 1}",
                kind="pipe",
                mesh=cylinder_y(radius, length),
                T_mount_object=T_mount_seabed @ rigid(R_seabed_pipe, centre),
                albedo=textured(
                    (0.10, 0.25, 0.30),
                    (0.50, 0.70, 0.80),
                    texel_m=0.002,
                    seed=seed + 40 + k,
                    bands_m=0.25,
                ),
                axis=np.array([0.0, 1.0, 0.0]),
                radius_m=radius,
                length_m=length,
            )
        )
    return objects
