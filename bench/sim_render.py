"""Benchmark: rendering rate of the simulated rig against a bare open3d ray-casting baseline.

For the tank scene (air and water) at 1292x964 and half size, with and without 2x2 supersampling,
prints the pairs per second of ``SimRig.render()`` (ray casting + texturing + shading + noise,
both cameras) next to ``RaycastingScene.cast_rays`` alone on the same number of rays and the same
meshes, measured in the same run, and their ratio. The one-time ray set-up per camera (pixel
undistortion, port refraction) is printed separately. Run: ``.venv/bin/python bench/sim_render.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np
import open3d as o3d

from hw.sim import SimRig

REPEATS = 3


def bare_scene(sim: SimRig) -> o3d.t.geometry.RaycastingScene:
    """The same meshes as ``sim`` in a plain ``RaycastingScene``."""
    scene = o3d.t.geometry.RaycastingScene()
    for obj in sim.objects:
        mesh = o3d.geometry.TriangleMesh(obj.mesh)
        mesh.transform(obj.T_mount_object)
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def measure(medium: str, scale: float, supersample: int) -> None:
    sim = SimRig(target="scene", medium=medium, image_scale=scale, supersample=supersample)
    start = time.perf_counter()
    for side in ("left", "right"):
        sim.renderer.rays(side)
    setup_s = time.perf_counter() - start
    sim.render()  # warm-up (texture tiles, allocations)
    start = time.perf_counter()
    for _ in range(REPEATS):
        sim.render()
    sim_rate = REPEATS / (time.perf_counter() - start)

    scene = bare_scene(sim)
    tensors = []
    for side in ("left", "right"):
        rays = sim.renderer.rays(side)
        pose = sim.pose(side)
        R, t = pose.R_mount_cam.astype(np.float32), pose.t_mount_cam.astype(np.float32)
        rays_mount = np.concatenate([rays.origins @ R.T + t, rays.directions @ R.T], axis=1)
        tensors.append(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays_mount)))
    scene.cast_rays(tensors[0])
    start = time.perf_counter()
    for _ in range(REPEATS):
        for tensor in tensors:
            scene.cast_rays(tensor)
    bare_rate = REPEATS / (time.perf_counter() - start)
    w, h = sim.image_size
    n_rays = len(sim.renderer.rays("left").directions)
    load = os.getloadavg()[0]
    print(
        f"{medium:5s} {w:4d}x{h:<4d} ss {supersample}  {n_rays / 1e6:5.2f} Mrays/cam  "
        f"setup {setup_s:5.2f} s  sim {sim_rate:6.2f} pairs/s  "
        f"bare cast_rays {bare_rate:6.2f} pairs/s  ratio {sim_rate / bare_rate:5.2f}  "
        f"(load {load:.1f})"
    )


def main() -> None:
    print(f"open3d {o3d.__version__}; {REPEATS} timed pairs per row after one warm-up pair")
    for medium in ("air", "water"):
        for scale in (1.0, 0.5):
            for supersample in (1, 2):
                measure(medium, scale, supersample)


if __name__ == "__main__":
    main()
