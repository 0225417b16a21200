"""Procedural textures: functions of a hit point in an object's own frame, no image files.

Noise comes from a tileable 1/f noise tile made once per seed (FFT-filtered white noise) and looked
up bilinearly; triplanar lookups give any surface texture without parametrising it.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

TILE = 512
_ROW = 4096  # cv2.remap wants maps under SHRT_MAX per side: lookups go in rows of this length


@lru_cache(maxsize=256)
def noise_tile(seed: int) -> np.ndarray:
    """(TILE, TILE) float32 tileable noise in [0, 1] with a 1/f spectrum (texel scale free)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E47]))
    white = rng.standard_normal((TILE, TILE))
    f = np.hypot(*np.meshgrid(np.fft.fftfreq(TILE), np.fft.fftfreq(TILE)))
    f[0, 0] = 1.0
    spectrum = np.fft.fft2(white) / f**1.1
    spectrum[0, 0] = 0.0
    tile = np.real(np.fft.ifft2(spectrum))
    lo, hi = np.percentile(tile, [1, 99])
    return np.clip((tile - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def noise2(u: np.ndarray, v: np.ndarray, *, texel_m: float, seed: int) -> np.ndarray:
    """Bilinear noise at surface coordinates ``u, v`` (N,) metres; (N,) float32 in [0, 1]."""
    n = len(u)
    rows = max(1, -(-n // _ROW))
    maps = []
    for coord in (u, v):
        padded = np.zeros(rows * _ROW, dtype=np.float32)
        padded[:n] = np.mod(coord / texel_m, TILE)
        maps.append(padded.reshape(rows, _ROW))
    out = cv2.remap(
        noise_tile(seed), maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP
    )
    return out.reshape(-1)[:n]


def noise3(points: np.ndarray, normals: np.ndarray, *, texel_m: float, seed: int) -> np.ndarray:
    """Triplanar noise on a surface: (N,) float32 in [0, 1] with mean ~0.5.

    Args:
        points: (N, 3) object-frame points, metres.
        normals: (N, 3) object-frame unit normals; the three planar lookups are weighted by the
            squared normal components, so no surface sees a stretched projection.
    """
    coords = [np.ascontiguousarray(points[:, i]) for i in range(3)]
    weights = np.square(normals, dtype=np.float32)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    total = np.zeros(len(points), dtype=np.float32)
    # (plane normal axis, u axis, v axis, offset): lookups only where the weight matters, so a
    # wall or a floor costs one lookup, not three
    for axis, u, v, offset in ((2, 0, 1, 0.0), (0, 1, 2, 17.3), (1, 2, 0, 31.7)):
        rows = np.flatnonzero(weights[:, axis] > 1e-4)
        if len(rows) == len(points):
            total += weights[:, axis] * noise2(
                coords[u] + offset, coords[v], texel_m=texel_m, seed=seed + axis
            )
        elif len(rows):
            total[rows] += weights[rows, axis] * noise2(
                coords[u][rows] + offset, coords[v][rows], texel_m=texel_m, seed=seed + axis
            )
    return np.clip((total - 0.5) * 1.3 + 0.5, 0.0, 1.0)


def tinted(
    value: np.ndarray, dark_bgr: tuple[float, float, float], light_bgr: tuple[float, float, float]
) -> np.ndarray:
    """Blend two BGR albedos (in [0, 1]) by (N,) weights in [0, 1]; (N, 3) float32."""
    dark = np.asarray(dark_bgr, dtype=np.float32)
    light = np.asarray(light_bgr, dtype=np.float32)
    return dark[None, :] + value[:, None].astype(np.float32) * (light - dark)[None, :]
