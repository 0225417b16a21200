"""Pinhole cameras with Brown distortion (OpenCV order k1, k2, p1, p2, k3) and their pixel rays."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ROUND_TRIP_TOLERANCE_PX = 1e-3


@dataclass(frozen=True)
class PinholeCamera:
    """An in-air pinhole camera with Brown distortion.

    Attributes:
        K: (3, 3) float64 camera matrix, pixels (origin at the centre of the top-left pixel).
        dist: (5,) float64 distortion (k1, k2, p1, p2, k3).
        image_size: (w, h) pixels.
    """

    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]

    def scaled(self, scale: float) -> PinholeCamera:
        """The same camera rendering ``scale`` times as many pixels per side (K and size together).

        A pixel edge stays a pixel edge: ``c' = (c + 0.5) * scale - 0.5``; distortion is unchanged
        (it acts on normalized coordinates).
        """
        w, h = self.image_size
        size = (round(w * scale), round(h * scale))
        sx, sy = size[0] / w, size[1] / h
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return PinholeCamera(K=K, dist=self.dist.copy(), image_size=size)

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Map (N, 2) undistorted normalized coordinates to (N, 2) distorted pixels."""
        xd = _brown(xy, self.dist)
        K = self.K
        return np.stack(
            [K[0, 0] * xd[:, 0] + K[0, 1] * xd[:, 1] + K[0, 2], K[1, 1] * xd[:, 1] + K[1, 2]],
            axis=1,
        )

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project (N, 3) points in the camera frame (metres, z > 0) to (N, 2) float64 pixels."""
        points_cam = np.asarray(points_cam, dtype=np.float64)
        return self.distort(points_cam[:, :2] / points_cam[:, 2:3])

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Invert ``distort``: (N, 2) pixels to (N, 2) undistorted normalized coordinates.

        ``cv2.undistortPointsIter`` iterated to convergence, then the round trip through ``distort``
        is checked against ``ROUND_TRIP_TOLERANCE_PX``.

        Raises:
            ValueError: the distortion is not invertible over these pixels (round trip too far off).
        """
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-14)
        src = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        identity = np.eye(3)
        xy = cv2.undistortPointsIter(src, self.K, self.dist, identity, identity, criteria)
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        error = np.abs(self.distort(xy) - pixels).max(initial=0.0)
        if not error < ROUND_TRIP_TOLERANCE_PX:
            raise ValueError(
                f"distortion {self.dist.tolist()} does not invert ({error:.2g} px off)"
            )
        return xy

    def pixel_rays(self, *, supersample: int = 1) -> np.ndarray:
        """Unit ray directions in the camera frame through the samples of every pixel.

        Args:
            supersample: ``s``: ``s * s`` samples per pixel on a rotated grid (``sample_offsets``).

        Returns:
            (h, w, s * s, 3) float64 unit directions, pixels in image order.
        """
        w, h = self.image_size
        offsets = sample_offsets(supersample)
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        u = (uu[:, :, None] + offsets[None, None, :, 0]).ravel()
        v = (vv[:, :, None] + offsets[None, None, :, 1]).ravel()
        xy = self.undistort(np.stack([u, v], axis=1))
        rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        rays /= np.sqrt(np.einsum("ij,ij->i", rays, rays))[:, None]
        return rays.reshape(h, w, len(offsets), 3)


def sample_offsets(s: int) -> np.ndarray:
    """(s * s, 2) sample offsets from the pixel centre, pixels: a rotated (n-rooks) grid.

    Every sample has its own x and its own y (s * s distinct values each), so near-vertical and
    near-horizontal edges are resolved to 1 / s^2 of a pixel, not 1 / s as on a regular grid; for
    s = 2 this is the classic rotated-grid pattern (+-1/8, +-3/8).
    """
    a, b = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
    x = (a + (b + 0.5) / s) / s - 0.5
    y = (b + (s - 1 - a + 0.5) / s) / s - 0.5
    return np.stack([x.ravel(), y.ravel()], axis=1).astype(np.float64)


def _brown(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Brown model on (N, 2) undistorted normalized coordinates -> (N, 2) distorted ones."""
    k1, k2, p1, p2, k3 = dist
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy2 = 2 * x * y
    return np.stack(
        [
            x * radial + p1 * xy2 + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + p2 * xy2,
        ],
        axis=1,
    )
