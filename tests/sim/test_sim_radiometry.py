"""Renderer radiometry: Lambert + lamp falloff in air, attenuation and backscatter in water."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hw.sim.camera import PinholeCamera
from hw.sim.geometry import rigid
from hw.sim.mount import CameraPose
from hw.sim.render import (
    AIR_BACKGROUND,
    AMBIENT,
    BACKSCATTER_BGR,
    DIFFUSE,
    FALLOFF_REF_M,
    Renderer,
    SceneCaster,
)
from hw.sim.rig import RigDescription
from hw.sim.scenes import SceneObject, rectangle

ALBEDO = np.array([0.2, 0.5, 0.8], dtype=np.float32)
IDENTITY = CameraPose(np.eye(3), np.zeros(3), 0.0, 0.0, 0.0)


def _render(medium: str, distance: float, *, lamp: np.ndarray, size: float = 50.0) -> np.ndarray:
    rig = replace(RigDescription(), noise_sigma=0.0)
    camera = PinholeCamera(rig.K("left"), rig.dist("left"), rig.image_size).scaled(0.1)
    wall = SceneObject(
        "wall",
        "wall",
        rectangle(-size, size, -size, size),
        rigid(np.eye(3), (0.0, 0.0, distance)),
        lambda p, n: np.tile(ALBEDO, (len(p), 1)),
    )
    renderer = Renderer(
        {"left": camera}, rig=rig, medium=medium, supersample=1, rng=np.random.default_rng(0)
    )
    radiance = renderer.radiance(SceneCaster([wall]), IDENTITY, "left", lamp_mount=lamp)
    return radiance[radiance.shape[0] // 2, radiance.shape[1] // 2, 0]


def test_air_is_lambert_with_inverse_square_falloff() -> None:
    lamp = np.zeros(3)
    for distance in (1.0, 3.0):
        falloff = min(1.0, (FALLOFF_REF_M / distance) ** 2)
        expected = ALBEDO * (AMBIENT + DIFFUSE * falloff)  # lamp on the axis: cos = 1
        np.testing.assert_allclose(_render("air", distance, lamp=lamp), expected, rtol=2e-3)
    oblique = np.array([2.0, 0.0, 0.0])  # lamp off to the side: cos = 2 / sqrt(2^2 + 2^2)
    expected = ALBEDO * (AMBIENT + DIFFUSE * np.sqrt(0.5) * (FALLOFF_REF_M**2 / 8.0))
    np.testing.assert_allclose(_render("air", 2.0, lamp=oblique), expected, rtol=5e-3)


def test_air_misses_are_the_background() -> None:
    centre = _render("air", 2.0, lamp=np.zeros(3), size=0.0001)
    np.testing.assert_allclose(centre, AIR_BACKGROUND)


@pytest.mark.parametrize("distance", [1.0, 4.0])
def test_water_attenuates_along_the_water_path(distance: float) -> None:
    rig = RigDescription()
    c, veil = rig.attenuation_per_m, rig.backscatter * BACKSCATTER_BGR
    direct = ALBEDO * (AMBIENT + DIFFUSE * min(1.0, (FALLOFF_REF_M / distance) ** 2))
    r = distance - rig.port.distance_m - rig.port.thickness_m  # the centre ray is the axis
    expected = direct * np.exp(-c * r) + veil * (1 - np.exp(-c * r))
    np.testing.assert_allclose(_render("water", distance, lamp=np.zeros(3)), expected, rtol=2e-3)
    far = _render("water", distance, lamp=np.zeros(3), size=0.0001)  # a miss: all veiling light
    np.testing.assert_allclose(far, veil, rtol=1e-6)
