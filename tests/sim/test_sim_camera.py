"""Pinhole + Brown distortion: OpenCV's forward model, and its inverse for the pixel rays."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hw.sim.camera import PinholeCamera, sample_offsets
from hw.sim.rig import RigDescription


def _camera(scale: float = 1.0, dist: tuple[float, ...] | None = None) -> PinholeCamera:
    rig = RigDescription()
    d = np.array(dist) if dist is not None else rig.dist("left")
    return PinholeCamera(K=rig.K("left"), dist=d, image_size=rig.image_size).scaled(scale)


@pytest.mark.parametrize("dist", [None, (-0.3, 0.12, 0.001, -0.002, -0.02)])
def test_projection_matches_opencv(dist: tuple[float, ...] | None) -> None:
    camera = _camera(dist=dist)
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.4, 0.4, (200, 2)), rng.uniform(0.5, 3.0, 200)])
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.K, camera.dist)
    np.testing.assert_allclose(camera.project(points), expected.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("dist", [None, (-0.3, 0.12, 0.001, -0.002, -0.02)])
def test_pixel_rays_round_trip_to_their_samples(dist: tuple[float, ...] | None) -> None:
    camera = _camera(scale=0.25, dist=dist)
    rays = camera.pixel_rays(supersample=2)
    w, h = camera.image_size
    assert rays.shape == (h, w, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    offsets = sample_offsets(2)
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    samples = np.stack([uu[..., None] + offsets[:, 0], vv[..., None] + offsets[:, 1]], axis=-1)
    projected = camera.project(rays.reshape(-1, 3)).reshape(samples.shape)
    assert np.abs(projected - samples).max() < 1e-3


def test_rotated_grid_has_distinct_rows_and_columns_centred_in_the_pixel() -> None:
    for s in (1, 2, 3):
        offsets = sample_offsets(s)
        assert len(np.unique(offsets[:, 0])) == s * s == len(np.unique(offsets[:, 1]))
        np.testing.assert_allclose(offsets.mean(axis=0), 0.0, atol=1e-12)
        assert np.abs(offsets).max() < 0.5
    np.testing.assert_allclose(np.sort(sample_offsets(2)[:, 0]), [-0.375, -0.125, 0.125, 0.375])


def test_scaling_keeps_pixel_edges() -> None:
    full = _camera()
    half = full.scaled(0.5)
    assert half.image_size == (646, 482)
    assert half.K[0, 0] == pytest.approx(full.K[0, 0] / 2)
    assert half.K[0, 2] == pytest.approx((646 + 0.5) / 2 - 0.5)
    point = np.array([[0.1, -0.05, 1.3]])
    np.testing.assert_allclose((half.project(point) + 0.5) * 2 - 0.5, full.project(point))


def test_non_invertible_distortion_is_refused() -> None:
    camera = _camera(scale=0.1, dist=(-1.9, 0, 0, 0, 0))  # folds over inside the image
    with pytest.raises(ValueError, match="does not invert"):
        camera.pixel_rays()
