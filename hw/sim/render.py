"""Ray-cast rendering: cached camera rays, open3d ``RaycastingScene``, shading, water, noise.

Radiometry (values in [0, 1], 1 = 255 DN): a Lambertian surface of albedo ``a`` lit by a lamp
next to the cameras plus ambient light gives ``I0 = a * (ambient + diffuse * cos(i) * falloff)``;
in water, along the water path ``r`` (outer port face to the surface),
``I = I0 exp(-c r) + B (1 - exp(-c r))`` with the veiling light
``B = backscatter * BACKSCATTER_BGR``. Then Gaussian sensor noise of ``noise_sigma`` DN and
clipping to uint8.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import open3d as o3d

from hw.sim.camera import PinholeCamera
from hw.sim.geometry import invert
from hw.sim.mount import CameraPose
from hw.sim.port import through_port
from hw.sim.rig import RigDescription
from hw.sim.scenes import SceneObject

AMBIENT = 0.3
DIFFUSE = 0.75
FALLOFF_REF_M = 1.5  # inverse-square falloff of the lamp, capped at 1 closer than this
AIR_BACKGROUND = 0.02
BACKSCATTER_BGR = np.array([0.95, 1.0, 0.45], dtype=np.float32)  # bluish-green veiling light
CHUNK_RAYS = 1 << 20


@dataclass(frozen=True)
class CameraRays:
    """The fixed rays of one camera in its own frame, one per sample, image order.

    Attributes:
        origins: (N, 3) float32 metres (the optical centre in air, the outer port face in water).
        directions: (N, 3) float32 unit directions (in water: after refraction).
        valid: (N,) bool, False for rays that graze the port.
        shape: (h, w, samples per pixel).
    """

    origins: np.ndarray
    directions: np.ndarray
    valid: np.ndarray
    shape: tuple[int, int, int]


_RAY_CACHE: dict[tuple[Any, ...], CameraRays] = {}  # least recently used first
_RAY_CACHE_LOCK = threading.Lock()
RAY_CACHE_SIZE = 4  # camera ray sets kept per process (a full-size 2x2 set is ~130 MB)


def camera_rays(
    camera: PinholeCamera, *, medium: str, rig: RigDescription, supersample: int
) -> CameraRays:
    """The rays of ``camera`` (pixel rays, then the port in water), read-only.

    They depend only on the camera, the medium, the port and the water, so the last
    ``RAY_CACHE_SIZE`` sets used are shared by every ``SimRig`` of the process (a new session at
    another verge position does not pay the set-up again). Thread-safe: a missing set is computed
    outside the lock (sessions on other threads keep rendering) and inserted under it; when two
    threads compute the same set, the first one stored is the one both get.
    """
    key = (
        camera.K.tobytes(),
        camera.dist.tobytes(),
        camera.image_size,
        supersample,
        medium,
        (rig.port, rig.n_water) if medium == "water" else None,
    )
    with _RAY_CACHE_LOCK:
        cached = _RAY_CACHE.pop(key, None)
        if cached is not None:
            _RAY_CACHE[key] = cached  # now the most recently used
            return cached
    rays = _compute_rays(camera, medium=medium, rig=rig, supersample=supersample)
    for array in (rays.origins, rays.directions, rays.valid):
        array.flags.writeable = False
    with _RAY_CACHE_LOCK:
        cached = _RAY_CACHE.get(key)
        if cached is not None:
            return cached
        while len(_RAY_CACHE) >= RAY_CACHE_SIZE:
            del _RAY_CACHE[next(iter(_RAY_CACHE))]
        _RAY_CACHE[key] = rays
    return rays


def _compute_rays(
    camera: PinholeCamera, *, medium: str, rig: RigDescription, supersample: int
) -> CameraRays:
    rays = camera.pixel_rays(supersample=supersample)
    shape = (rays.shape[0], rays.shape[1], rays.shape[2])
    directions = rays.reshape(-1, 3)
    if medium == "water":
        water = through_port(directions, rig.port, n_water=rig.n_water)
        return CameraRays(
            origins=water.origins.astype(np.float32),
            directions=water.directions.astype(np.float32),
            valid=water.valid,
            shape=shape,
        )
    return CameraRays(
        origins=np.zeros_like(directions, dtype=np.float32),
        directions=directions.astype(np.float32),
        valid=np.ones(len(directions), dtype=bool),
        shape=shape,
    )


class SceneCaster:
    """An open3d ``RaycastingScene`` over scene objects placed in the mount frame."""

    def __init__(self, objects: Sequence[SceneObject]) -> None:
        self.objects = list(objects)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._object_of_id: dict[int, int] = {}
        for k, obj in enumerate(self.objects):
            mesh = o3d.geometry.TriangleMesh(obj.mesh)
            mesh.transform(obj.T_mount_object)
            geometry_id = self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
            self._object_of_id[int(geometry_id)] = k
        self._T_object_mount = [invert(obj.T_mount_object) for obj in self.objects]

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
        """Cast (N, 3) float32 mount-frame rays: ``t_hit`` (N,), ``geometry_ids``, ``normals``."""
        tensor = o3d.core.Tensor.from_numpy(np.concatenate([origins, directions], axis=1))
        result = self._scene.cast_rays(tensor)
        return {
            "t_hit": result["t_hit"].numpy(),
            "geometry_ids": result["geometry_ids"].numpy(),
            "normals": result["primitive_normals"].numpy(),
        }

    def surfaces(self, hits: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Object index (N,) int32 (-1: no hit) and end-face flag (N,) bool of ``cast`` hits.

        An end face is a face whose normal lies within 45 degrees of its object's axis (a pipe's
        cap); objects without an axis have none.
        """
        ids = hits["geometry_ids"]
        index = np.full(len(ids), -1, dtype=np.int32)
        end = np.zeros(len(ids), dtype=bool)
        for geometry_id, k in self._object_of_id.items():
            rows = ids == geometry_id
            index[rows] = k
            obj = self.objects[k]
            if obj.axis is not None and np.any(rows):
                axis_mount = (obj.T_mount_object[:3, :3] @ obj.axis).astype(np.float32)
                end[rows] = np.abs(hits["normals"][rows] @ axis_mount) > np.float32(np.sqrt(0.5))
        index[~np.isfinite(hits["t_hit"])] = -1
        return index, end

    def albedo(
        self, geometry_ids: np.ndarray, points_mount: np.ndarray, normals_mount: np.ndarray
    ) -> np.ndarray:
        """(N, 3) float32 BGR albedo of hit points, each evaluated in its object's own frame."""
        out = np.zeros((len(points_mount), 3), dtype=np.float32)
        for geometry_id, k in self._object_of_id.items():
            rows = np.flatnonzero(geometry_ids == geometry_id)
            if len(rows):
                R = self._T_object_mount[k][:3, :3].astype(np.float32)
                t = self._T_object_mount[k][:3, 3].astype(np.float32)
                points_obj = points_mount[rows] @ R.T + t
                out[rows] = self.objects[k].albedo(points_obj, normals_mount[rows] @ R.T)
        return out


class Renderer:
    """Renders one medium for a set of cameras; the camera rays are computed once and cached.

    Args:
        cameras: camera per side ("left", "right").
        rig: the rig description (port, water, attenuation, backscatter, noise).
        medium: "air" or "water".
        supersample: ``s``, ``s * s`` samples per pixel on a rotated grid (box-filtered).
        rng: generator of the sensor noise.
    """

    def __init__(
        self,
        cameras: dict[str, PinholeCamera],
        *,
        rig: RigDescription,
        medium: str,
        supersample: int,
        rng: np.random.Generator,
    ) -> None:
        self._cameras = cameras
        self._rig = rig
        self._medium = medium
        self._supersample = supersample
        self._rng = rng
        self._rays: dict[str, CameraRays] = {}

    def rays(self, side: str) -> CameraRays:
        """The rays of camera ``side`` (computed on first use, then cached)."""
        if side not in self._rays:
            self._rays[side] = camera_rays(
                self._cameras[side],
                medium=self._medium,
                rig=self._rig,
                supersample=self._supersample,
            )
        return self._rays[side]

    def radiance(
        self, caster: SceneCaster, pose: CameraPose, side: str, *, lamp_mount: np.ndarray
    ) -> np.ndarray:
        """Noise-free (h, w, samples, 3) float32 BGR radiance in [0, 1] of every sample."""
        rays = self.rays(side)
        out = np.empty((len(rays.directions), 3), dtype=np.float32)
        for part, origins, directions in self._mount_rays(pose, side):
            out[part] = self._shade(caster, origins, directions, lamp_mount, rays.valid[part])
        return out.reshape(*rays.shape, 3)

    def surface_hits(
        self, caster: SceneCaster, pose: CameraPose, side: str
    ) -> tuple[np.ndarray, np.ndarray]:
        """What every sample of camera ``side`` hits: the same rays as ``radiance``.

        Returns:
            (h, w, samples) int32 index into ``caster.objects`` (-1: nothing, or a grazing ray)
            and (h, w, samples) bool "end face": the hit face's normal lies within 45 degrees of
            the object's axis (the caps of a pipe; False for objects without an axis).
        """
        rays = self.rays(side)
        index = np.empty(len(rays.directions), dtype=np.int32)
        end = np.empty(len(rays.directions), dtype=bool)
        for part, origins, directions in self._mount_rays(pose, side):
            index[part], end[part] = caster.surfaces(caster.cast(origins, directions))
            index[part][~rays.valid[part]] = -1
        return index.reshape(rays.shape), end.reshape(rays.shape)

    def _mount_rays(
        self, pose: CameraPose, side: str
    ) -> Iterator[tuple[slice, np.ndarray, np.ndarray]]:
        """Chunks of camera ``side``'s rays in the mount frame: (slice, origins, directions)."""
        rays = self.rays(side)
        R = pose.R_mount_cam.astype(np.float32)
        t = pose.t_mount_cam.astype(np.float32)
        for start in range(0, len(rays.directions), CHUNK_RAYS):
            part = slice(start, start + CHUNK_RAYS)
            yield part, rays.origins[part] @ R.T + t, rays.directions[part] @ R.T

    def expose(self, radiance: np.ndarray) -> np.ndarray:
        """Box-filter supersamples, add sensor noise, clip: (h, w, 3) uint8 BGR."""
        if radiance.shape[2] == 1:
            pixels = radiance[:, :, 0] * np.float32(255.0)
        else:
            pixels = radiance.mean(axis=2, dtype=np.float32) * np.float32(255.0)
        if self._rig.noise_sigma > 0:
            pixels += self._rng.standard_normal(pixels.shape, dtype=np.float32) * np.float32(
                self._rig.noise_sigma
            )
        return np.clip(np.rint(pixels), 0, 255).astype(np.uint8)

    def _shade(
        self,
        caster: SceneCaster,
        origins: np.ndarray,
        directions: np.ndarray,
        lamp: np.ndarray,
        valid: np.ndarray,
    ) -> np.ndarray:
        hits = caster.cast(origins, directions)
        t_hit = hits["t_hit"]
        hit = np.isfinite(t_hit) & valid
        miss = ~hit
        t_safe = np.where(hit, t_hit, np.float32(0.0))
        points = directions * t_safe[:, None]
        points += origins
        normals = hits["normals"]  # a fresh array: turned toward the ray in place
        normals *= -np.sign(np.einsum("ij,ij->i", normals, directions))[:, None]
        to_lamp = lamp.astype(np.float32) - points
        lamp_dist2 = np.maximum(np.einsum("ij,ij->i", to_lamp, to_lamp), np.float32(1e-12))
        cos_i = np.einsum("ij,ij->i", normals, to_lamp)
        cos_i /= np.sqrt(lamp_dist2)
        np.clip(cos_i, 0.0, 1.0, out=cos_i)
        falloff = np.minimum(np.float32(1.0), np.float32(FALLOFF_REF_M**2) / lamp_dist2)
        irradiance = cos_i * falloff
        irradiance *= np.float32(DIFFUSE)
        irradiance += np.float32(AMBIENT)
        direct = caster.albedo(np.where(hit, hits["geometry_ids"], -1), points, normals)
        direct *= irradiance[:, None]
        if self._medium == "water":
            transmission = np.exp(np.float32(-self._rig.attenuation_per_m) * t_safe)
            transmission[miss] = 0.0
            veil = np.float32(self._rig.backscatter) * BACKSCATTER_BGR
            direct *= transmission[:, None]
            direct += veil[None, :] * (np.float32(1.0) - transmission)[:, None]
            return direct
        direct[miss] = np.float32(AIR_BACKGROUND)
        return direct
